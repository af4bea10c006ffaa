"""A failing run shrunk on the cluster, written as a runnable DIR/failures/<id>.toml.

Candidates (hil.campaign.shrink.candidates) are walked in order, as many at
once as the cluster has threads; the first that still fails the same check
becomes the course to shrink further, until none does or the run budget is
spent. Candidate runs go to DIR/shrink.jsonl, so a resumed campaign does not
walk them again.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from hil.campaign.execute import Executor, Plan, Run, row_of
from hil.campaign.generate import Course
from hil.campaign.shrink import candidates, failed_signatures, failure_text, target as target_of
from hil.campaign.store import ResultStore

FAILURES_DIR = "failures"
SHRINK_FILE = "shrink.jsonl"


def shrink_run(executor: Executor, store: ResultStore, run: Run, result: dict[str, Any], budget: int,
               width: int) -> tuple[Run, dict[str, Any], int]:
    """The smallest run found that fails run's first failed check: (run, its result, runs walked)."""
    target = target_of(result)
    walked = 0
    while walked < budget:
        found = None
        pending = list(candidates(run.course))
        while pending and walked < budget and found is None:
            batch = [replace(run, course=c) for c in pending[:min(width, budget - walked)]]
            pending = pending[len(batch):]
            todo = [r for r in batch if r.run_id not in store.done]
            for r, out in executor.collect(todo):
                store.add(row_of(r, out, executor.attempts(r.run_id)))
            walked += len(todo)
            for r in batch:
                res = store.done[r.run_id]["result"]
                if target in failed_signatures(res):
                    found = (r, res)
                    break
        if found is None:
            break
        run, result = found
    return run, result, walked


def write_failure(folder: Path, plan: Plan, original: Course, run: Run, result: dict[str, Any], *,
                  check: tuple[str, str], walked: int, model_note: str) -> Path:
    """DIR/failures/<id>.toml (and the gait table it names, beside it); check: the signature it keeps failing."""
    out = folder / FAILURES_DIR
    out.mkdir(parents=True, exist_ok=True)
    fid = f"{original.id}-s{run.seed}{run.config.suffix()}"
    gaits_name = f"gaits-{run.config.name}.toml"
    if run.config.gaits is not None:
        (out / gaits_name).write_text(run.config.gaits_text(), encoding="utf-8")
    header = (f"# Failure {fid} (stack {run.config.name}): {failure_text(result, check)}\n"
              f"# Shrunk from {original.describe()} ({len(original.segments)} segment(s)) to "
              f"{len(run.course.segments)} segment(s) in {walked} run(s); the same emulator seed {run.seed}.\n"
              f"# Reproduce: amos-hil run {out / (fid + '.toml')}{model_note}\n")
    path = out / f"{fid}.toml"
    named = replace(run.course, id=f"{original.id}{run.config.suffix()}")
    path.write_text(plan.scenario_text(replace(run, course=named), gaits_name, header),
                    encoding="utf-8")
    return path
