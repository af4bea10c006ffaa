"""Time one Controller.step() (target: median ≤ 100 µs) and print the reference figures.

Usage: .venv/bin/python benchmarks/control_step.py [--steps N] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from amos.control import Controller, Walk
from amos.control.stats import measure

REFERENCE = {  # c: (period in steps, PCPG rise, fall), amos2.md section 2
    0.04: (75.3, 13, 63),
    0.06: (60.2, 10, 50),
    0.19: (29.3, 4, 25),
}


def time_steps(steps: int) -> dict[str, float]:
    """Per-step wall time in µs over ``steps`` steps, switching c and walk as a runtime would."""
    ctl = Controller(c=0.19)
    for _ in range(500):
        ctl.step()
    samples = []
    clock = time.perf_counter_ns
    for k in range(steps):
        if k % 1000 == 0:
            ctl.c = (0.04, 0.06, 0.19)[(k // 1000) % 3]
            ctl.walk = (Walk.FORWARD, Walk.LEFT)[(k // 3000) % 2]
        t0 = clock()
        ctl.step()
        samples.append((clock() - t0) / 1000.0)
    samples.sort()
    return {
        "steps": steps,
        "median_us": statistics.median(samples),
        "p99_us": samples[int(0.99 * (len(samples) - 1))],
        "max_us": samples[-1],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    timing = time_steps(args.steps)
    figures = {c: measure(c) for c in REFERENCE}
    if args.json:
        print(json.dumps({"timing": timing, "figures": {str(c): vars(f) for c, f in figures.items()}}))
        return 0
    print(f"python {platform.python_version()} on {platform.machine()}")
    print(
        f"Controller.step(): median {timing['median_us']:.1f} µs, p99 {timing['p99_us']:.1f} µs, "
        f"max {timing['max_us']:.1f} µs over {timing['steps']} steps"
    )
    print(
        "| c | period (ref) | PCPG rise (ref) | PCPG fall (ref) | TR range | duty "
        "| lift phases R0 R1 R2 L0 L1 L2 |"
    )
    print("|---|---|---|---|---|---|---|")
    for c, f in figures.items():
        period, rise, fall = REFERENCE[c]
        phases = " ".join(f"{f.lift_phases[leg]:.3f}" for leg in ("R0", "R1", "R2", "L0", "L1", "L2"))
        print(
            f"| {c} | {f.cpg_period:.2f} ({period}) | {f.rise_steps:.2f} ({rise}) "
            f"| {f.fall_steps:.2f} ({fall}) "
            f"| [{f.tr_range[0]:.4f}, {f.tr_range[1]:.4f}] | {f.duty_factor:.3f} | {phases} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
