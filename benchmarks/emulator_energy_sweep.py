"""Energy per metre against c on the four terrain groups, and the body's lockstep speed.

Runs `amos-emulator sweep --group G --json` for each group (the controller's
commands come from `python -m amos control trace`), writes
benchmarks/emulator_energy_sweep.json and benchmarks/emulator_energy_sweep.png,
and times one control period of physics while walking (median of 1000). It ends with 1 if loose or
rough no longer picks the paper's c over the whole sweep (this check left the test suite in issue 22:
tests/test_emulator_sweep.py keeps it on each ground's closest rivals).

    .venv/bin/python benchmarks/emulator_energy_sweep.py
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from emulator.body import CONTROL_PERIOD_S, Robot
from emulator.course import Course
from emulator.joints import command_to_degrees
from emulator.sweep import controller_trace, plot

HERE = Path(__file__).resolve().parent
GROUPS = ("stiff", "loose", "rough", "vegetated")
#: The paper's c where the emulator matches it over the whole sweep (RESULTS-emulator-energy.md).
PAPER_BEST = {"loose": 0.04, "rough": 0.06}


def step_time_ms(group: str, c: float = 0.19, steps: int = 1000) -> float:
    trace = controller_trace(c, 200 + steps)
    robot = Robot(Course.uniform(group))
    times = []
    for row in command_to_degrees(trace.commands[200:]):
        robot.set_targets(row)
        start = time.perf_counter()
        robot.step(CONTROL_PERIOD_S)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def main() -> int:
    results = []
    for group in GROUPS:
        start = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "emulator", "sweep", "--group", group, "--json"],
            capture_output=True, text=True, check=True,
        ).stdout
        result = json.loads(out)
        result["wall_s"] = round(time.perf_counter() - start, 1)
        results.append(result)
        print(f"{group}: best c = {result['best_c']} ({result['wall_s']} s)", flush=True)
    (HERE / "emulator_energy_sweep.json").write_text(json.dumps(results, indent=1) + "\n")
    plot(results, str(HERE / "emulator_energy_sweep.png"))
    for group in GROUPS:
        ms = step_time_ms(group)
        print(f"{group}: one control period of physics, median {ms:.3f} ms ({CONTROL_PERIOD_S * 1e3 / ms:.0f}x real time)")
    off = {r["group"]: r["best_c"] for r in results if PAPER_BEST.get(r["group"], r["best_c"]) != r["best_c"]}
    for group, c in off.items():
        print(f"{group}: best c {c}, not the paper's {PAPER_BEST[group]}")
    return 1 if off else 0


if __name__ == "__main__":
    sys.exit(main())
