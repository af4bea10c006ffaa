"""CPU time of the emulator's physics per control step, without the pty, for one or more source trees.

Steps `Robot` through the 400 recorded motor frames of
fixtures/emulator/reference-stream.npz (tripod then tetrapod over floor,
sand, gravel, grass, pavement) in a fresh process per run, and reports the
process CPU time per step. With several --tree folders the runs alternate, so
a before/after comparison shares the machine's load.

    .venv/bin/python benchmarks/emulator_step_cost.py [--repeats 5] [--tree DIR ...] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "fixtures" / "emulator" / "reference-stream.npz"
COURSE = ROOT / "tests" / "test_emulator_reference.py"

_CHILD = """
import sys, time
import numpy as np
from emulator.body import CONTROL_PERIOD_S, Robot
from emulator.course import parse_course
from emulator.wiring import bytes_to_degrees
frames = np.load(sys.argv[1])["frames"]
robot = Robot(parse_course(sys.argv[2]), seed=5)
targets = [bytes_to_degrees(f[1:-1].tobytes()) for f in frames]
t0 = time.process_time()
for target in targets:
    robot.set_targets(target)
    robot.step(CONTROL_PERIOD_S)
print((time.process_time() - t0) / len(frames) * 1e3)
"""


def course_toml() -> str:
    """The reference run's course (tests/test_emulator_reference.py COURSE_TOML)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_emulator_reference import COURSE_TOML

    return COURSE_TOML


def run_once(tree: Path, course: str) -> float:
    """CPU ms per step of one fresh process running tree's emulator."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(FIXTURE), course], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tree", type=Path, action="append", help="source tree whose emulator runs (repeatable)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.tree] if args.tree else [ROOT]
    course = course_toml()
    runs: dict[Path, list[float]] = {tree: [] for tree in trees}
    load_before = os.getloadavg()[0]
    for _ in range(args.repeats):
        for tree in trees:
            runs[tree].append(run_once(tree, course))
    results = [{"tree": str(tree), "median_cpu_ms_per_step": round(statistics.median(v), 3),
                "runs_cpu_ms_per_step": [round(x, 3) for x in v]} for tree, v in runs.items()]
    load = f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after"
    if args.json:
        print(json.dumps({"load": load, "results": results}, indent=1))
    else:
        print("| tree | median CPU ms/step | runs |")
        print("|---|---|---|")
        for r in results:
            print(f"| {r['tree']} | {r['median_cpu_ms_per_step']:.2f} | "
                  f"{', '.join(f'{v:.2f}' for v in r['runs_cpu_ms_per_step'])} |")
        print(f"\n{load}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
