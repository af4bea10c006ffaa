"""Bench speed: lockstep course wall time by phase, and the real-time loop's period and jitter.

Lockstep: each scenario runs --repeats times through hil.runner.run_scenario
(emulator without wire time, the stack as its own process); reported are
the whole run's wall time, the stack process's, the stack's own run time
(classifier start + loop), the CPU seconds of the stack (with its classifier
process) and of the emulator — which do not depend on the machine's load —
and the per-classification latency.
Real time: realtime-floor.toml with the runner's SCHED_FIFO requests (stack
loop and emulator) and with normal scheduling for both: median period, p99 and max |period −
37.2 ms|, classifications per second.

Usage: .venv/bin/python benchmarks/hil_bench_speed.py [--repeats 3] [--lockstep fig12a,fault-corrupt]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import hil.runner as runner
from amos.capture import read_capture

SCENARIOS = Path(__file__).resolve().parents[1] / "hil" / "scenarios"


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.2f}" if values else "-"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lockstep", default="fig12a,fault-corrupt")
    ap.add_argument("--realtime", default="realtime-floor")
    args = ap.parse_args()
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        print("\n| scenario | sim s | steps | run wall s | stack process s | stack run s | stack CPU s | "
              "emulator CPU s | classify ms | passed | load |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for name in filter(None, args.lockstep.split(",")):
            for _ in range(args.repeats):
                r = runner.run_scenario(SCENARIOS / f"{name}.toml", runs_dir=runs)
                cls = [m.message["latency_ms"] for m in read_capture(r.capture).topic("/vision/classification")]
                print(f"| {name} | {r.scenario.duration_s:g} | {r.summary['steps']} | {r.wall_s:.2f} | "
                      f"{r.phases['stack_process_s']:.2f} | {r.phases['stack_run_s']:.2f} | "
                      f"{r.phases['stack_cpu_s']:.2f} | {r.phases.get('emulator_cpu_s', float('nan')):.2f} | {_median(cls)} | "
                      f"{r.passed} | {os.getloadavg()[0]:.1f} |", flush=True)
        print("\n| scenario | scheduling | period median ms | jitter p99 ms | jitter max ms | overruns | "
              "classifications/s | passed | load |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name in filter(None, args.realtime.split(",")):
            loop_priority, emulator_priority = runner.RT_PRIORITY, runner.EMULATOR_RT_PRIORITY
            for priority in (loop_priority, 0):
                runner.RT_PRIORITY = priority
                runner.EMULATOR_RT_PRIORITY = emulator_priority if priority else 0
                for _ in range(args.repeats):
                    r = runner.run_scenario(SCENARIOS / f"{name}.toml", runs_dir=runs)
                    t = r.summary.get("timing") or {}
                    rate = r.summary.get("classifications", 0) / r.scenario.duration_s
                    sched = f"SCHED_FIFO {priority} (emulator {emulator_priority})" if priority else "normal"
                    if any("real-time priority" in w for w in r.summary.get("warnings", ())):
                        sched += " (refused)"
                    print(f"| {name} | {sched} | {t.get('period_median_ms', 0):.3f} | "
                          f"{t.get('period_p99_abs_jitter_ms', 0):.3f} | {t.get('period_max_abs_jitter_ms', 0):.2f} | "
                          f"{t.get('overruns')} | {rate:.0f} | {r.passed} | {os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
