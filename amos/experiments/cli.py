"""``amos vision experiments``: run the experiments, write their CSVs, draw the figures, write the report."""

from __future__ import annotations

import argparse
import json
import shlex
from dataclasses import replace
from pathlib import Path

from amos.experiments.measure import run_experiments
from amos.experiments.plots import render
from amos.experiments.results import QUICK_PLAN, ExperimentPlan, write_results
from amos.vision.errors import VisionError


def command_line(args: argparse.Namespace) -> str:
    """The command that reproduces this run, from its parsed arguments (stored in run.json and the report)."""
    words = ["--terrain", str(args.terrain), "--objects", str(args.objects), "--out", str(args.out)]
    words += ["--quick"] * args.quick + ["--seed", str(args.seed), "--threads", str(args.threads)]
    words += ["--progress"] * args.progress
    return "amos vision experiments " + shlex.join(words)


def run_cli(args: argparse.Namespace) -> int:
    """Run the plan the arguments choose, write every file to ``args.out`` and list them."""
    for name in ("terrain", "objects"):
        if not Path(getattr(args, name)).is_dir():
            raise VisionError(f"--{name} {getattr(args, name)} is not a directory of <class>/<image> folders")
    plan = replace(QUICK_PLAN if args.quick else ExperimentPlan(), seed=args.seed, cv_threads=args.threads)
    results = run_experiments(args.terrain, args.objects, plan, progress=args.progress)
    files = write_results(results, args.out, command_line(args)) + render(args.out)
    if args.json:
        print(json.dumps({"files": [str(f) for f in files], "seconds": round(results.seconds, 1)}))
    else:
        for f in files:
            print(f)
        print(f"done in {results.seconds / 60:.1f} min; report: {Path(args.out) / 'report.md'}")
    return 0
