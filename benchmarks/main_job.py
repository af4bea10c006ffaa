"""The main job's wall time: `amos-hil run hil/scenarios/fig12a.toml` (the adaptive walk, its three
fixed-gait walks for the saving check, the checks and the report), the model already trained.

Each repeat runs every --tree in turn (source trees, e.g. from `git archive` or a worktree; each in
its own interpreter with PYTHONPATH=tree, run from it, with this tree's terrain images), so a before/after comparison shares the
machine's load. Reported per run: wall seconds, the CPU seconds of the job and all its processes,
the exit code and the printed saving; then the median wall per tree.

    .venv/bin/python benchmarks/main_job.py --model models/bench-terrain.npz [--repeats 2]
        [--scenario hil/scenarios/fig12a.toml] [--tree DIR ...]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hil.bench.model import terrain_data
from hil.paths import DATA_ENV

ROOT = Path(__file__).resolve().parents[1]


def one_job(tree: Path, scenario: str, model: Path, runs: Path) -> dict:
    """One `amos-hil run` of the scenario with the code of ``tree``: wall and CPU seconds, exit, saving."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from hil.cli import main; sys.exit(main())", "run", scenario,
         "--model", str(model), "--runs", str(runs)],
        capture_output=True, text=True, cwd=tree, env=dict(os.environ, PYTHONPATH=str(tree), **{DATA_ENV: str(terrain_data().resolve())}))
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    saving = re.search(r"saving ([0-9.]+%)", done.stdout)
    return {"wall_s": wall, "cpu_s": after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime,
            "exit": done.returncode, "saving": saving.group(1) if saving else "-"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path, required=True, help="terrain model (trained beforehand)")
    ap.add_argument("--scenario", default="hil/scenarios/fig12a.toml")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--tree", type=Path, action="append", default=[], help="a source tree to run (repeatable)")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.tree] or [ROOT]
    walls: dict[Path, list[float]] = {t: [] for t in trees}
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.1f}\n")
    print("| repeat | tree | wall s | CPU s | exit | saving | load after |")
    print("|---|---|---:|---:|---:|---|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for tree in trees:
                r = one_job(tree, args.scenario, args.model.resolve(), Path(tmp))
                walls[tree].append(r["wall_s"])
                print(f"| {k + 1} | {tree} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['exit']} | {r['saving']} | "
                      f"{os.getloadavg()[0]:.1f} |", flush=True)
    print("\n| tree | median wall s |\n|---|---:|")
    for tree, w in walls.items():
        print(f"| {tree} | {statistics.median(w):.1f} |")


if __name__ == "__main__":
    main()
