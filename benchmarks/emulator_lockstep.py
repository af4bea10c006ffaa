"""Lockstep speed of the emulator through its real pty.

A pyserial client does what the production driver does once per control
step: write a 34-byte motor frame, write the 2-byte sensor request, read the
33-byte reply. Measured with and without wire-time emulation; reported as
steps per second and as a multiple of real time (one step = 0.0372 s), with
the emulator process's CPU time per step (which does not depend on how busy
the machine is).

    .venv/bin/python benchmarks/emulator_lockstep.py [--steps 1000] [--repeats 5] [--json] [--tree DIR ...]

With several --tree folders (source trees, e.g. `git worktree add /tmp/base
main`), each case runs each tree's emulator in turn, repeat by repeat, so a
before/after comparison shares the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import serial

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from emulator.joints import degrees_to_command  # noqa: E402
from emulator.wiring import commands_to_ports  # noqa: E402

PERIOD_S = 0.0372
STAND_DEG = np.array([25.0, -5.0, -35.0] * 2 + [45.0] * 6 + [-125.0] * 6 + [0.0])


def cpu_s(pid: int) -> float:
    """User + system CPU seconds a process has used so far (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_once(steps: int, wire_time: bool, truth: bool, request_buffer: int, tree: Path = ROOT) -> tuple[float, float]:
    """Steps per second, and emulator CPU ms per step, for one emulator process of a source tree."""
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "ttyAMOS"
        cmd = [sys.executable, "-m", "emulator", "--link", str(link)]
        if not wire_time:
            cmd.append("--no-wire-time")
        if truth:
            cmd += ["--truth", str(Path(tmp) / "truth.jsonl")]
        env = {**os.environ, "PYTHONPATH": str(tree)}
        proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, text=True)
        try:
            while proc.stdout.readline().strip() != "ready":
                if proc.poll() is not None:
                    raise SystemExit("emulator did not start")
            port = serial.Serial(str(link), 57600, timeout=2)
            request = (b"\x02\x00" + bytes(98))[:request_buffer]
            frames = [b"\x01" + commands_to_ports(degrees_to_command(STAND_DEG + 10 * np.sin(k / 8)))
                      + b"\x00" for k in range(64)]
            for k in range(20):  # warm up
                port.write(frames[k % 64])
                port.write(request)
                port.read(33)
            t0, cpu0 = time.perf_counter(), cpu_s(proc.pid)
            for k in range(steps):
                port.write(frames[k % 64])
                port.write(request)
                if len(port.read(33)) != 33:
                    raise SystemExit("short reply")
            elapsed = time.perf_counter() - t0
            cpu = cpu_s(proc.pid) - cpu0
            port.close()
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    return steps / elapsed, cpu / steps * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--tree", type=Path, action="append", help="source tree whose emulator runs (repeatable)")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.tree] if args.tree else [ROOT]
    cases = [
        ("no wire time, truth file", False, True, 2),
        ("no wire time, no truth", False, False, 2),
        ("wire time, truth file", True, True, 2),
        ("wire time, 100-byte request buffer", True, True, 100),
    ]
    results = []
    load_before = os.getloadavg()[0]
    for name, wire, truth, buf in cases:
        runs: dict[Path, list[tuple[float, float]]] = {tree: [] for tree in trees}
        for _ in range(args.repeats):
            for tree in trees:
                runs[tree].append(run_once(args.steps if not wire else args.steps // 4, wire, truth, buf, tree))
        for tree, tree_runs in runs.items():
            rates = [r for r, _ in tree_runs]
            med = statistics.median(rates)
            label = name if len(trees) == 1 else f"{name} [{tree}]"
            results.append({"case": label, "median_steps_per_s": round(med, 1),
                            "x_real_time": round(med * PERIOD_S, 2),
                            "emulator_cpu_ms_per_step": round(statistics.median(c for _, c in tree_runs), 3),
                            "runs_steps_per_s": [round(r, 1) for r in rates]})
    load = f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after"
    if args.json:
        print(json.dumps({"load": load, "results": results}, indent=1))
    else:
        print("| case | median steps/s | × real time | emulator CPU ms/step | runs (steps/s) |")
        print("|---|---|---|---|---|")
        for r in results:
            runs = ", ".join(f"{v:.0f}" for v in r["runs_steps_per_s"])
            print(f"| {r['case']} | {r['median_steps_per_s']:.0f} | {r['x_real_time']:.1f} "
                  f"| {r['emulator_cpu_ms_per_step']:.2f} | {runs} |")
        print(f"\n{load}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
