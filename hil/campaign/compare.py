"""`amos-hil compare SCENARIO`: the adaptive stack against each fixed gait on the same course.

The scenario's course is walked by the adaptive stack as ``amos-hil run``
walks it (the scenario's gait table, the camera and the classifier) and,
beside it, once per fixed gait: a copy of the scenario's table with every
terrain group mapped to the tripod, the tetrapod or the wave c (no camera:
nothing could change the gait), same seed and course. The fixed walks start
with the adaptive one, at a lower priority (FIXED_WALK_NICE), may last
FIXED_DURATION_FACTOR times as long, because a wrong gait crosses a ground
slowly (the tripod digs into sand at 0.02 m/s), and stop as soon as the body
is past the adaptive run's reach, once that is known (the steps up to it are
those of a walk that went on: lockstep runs are deterministic).

A fixed run that still falls short of the adaptive run's reach walks once
more, long enough at the speed it showed. The stretch compared is the same
for every run: from the start to where the adaptive run stopped. Energy per metre over it is Σ energy / Σ distance
of the *whole segment* figure (``hil.energy_figures``: steps from the body's
crossing into a segment to its crossing out, transients included, since the
adaptive stack's switches cost what they cost), per segment and over the course. The saving
is 1 − adaptive / best fixed. Needs the emulator's truth for the distances,
so on the rig it is not measured.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from emulator.progress import progress
from hil.bench.capture import StopPoint
from hil.bench.target import EmulatorTarget
from hil.bench.walk import run_scenario
from hil.check.assertions import Check, Evaluation, Observation, saving_check
from hil.check.energy_figures import WHOLE_SEGMENT, whole_segments
from hil.check.numbers import rounded
from hil.errors import HilError
from hil.gaits import GAITS
from hil.scenario import Camera, Scenario, load_scenario

log = logging.getLogger(__name__)

#: Fixed runs walk this many times the scenario's duration: the slowest wrong gait of the
#: shipped courses (tripod on sand, 0.019 m/s) needs about 1.7 times the adaptive run's time.
FIXED_DURATION_FACTOR = 2.5
#: A fixed run that falls short walks again, this much longer than its speed needs.
RETRY_MARGIN = 1.3
#: A fixed run stops this far past the adaptive run's reach (it is measured up to the reach only).
REACH_MARGIN_M = 0.05
#: Added to the niceness of the fixed runs' processes: they take what the adaptive walk beside them
#: leaves of the cores, so they do not walk far past its reach before it is known.
FIXED_WALK_NICE = 10


class CompareError(HilError):
    """The comparison could not run or measure (a run fell short of the stretch, no truth)."""


@dataclass(frozen=True)
class SegmentEnergy:
    terrain: str
    gait: str
    energy_J_per_m: float | None
    distance_m: float
    energy_J: float

    def to_dict(self) -> dict[str, Any]:
        return {"terrain": self.terrain, "gait": self.gait, "energy_J_per_m": rounded(self.energy_J_per_m),
                "distance_m": rounded(self.distance_m)}


@dataclass(frozen=True)
class RunEnergy:
    """One walk of the stretch: ``table`` is "adaptive" or a fixed gait's name."""

    table: str
    segments: tuple[SegmentEnergy, ...]

    @property
    def distance_m(self) -> float:
        return sum(s.distance_m for s in self.segments)

    @property
    def energy_J_per_m(self) -> float:
        return sum(s.energy_J for s in self.segments) / self.distance_m

    def to_dict(self) -> dict[str, Any]:
        return {"table": self.table, "energy_J_per_m": rounded(self.energy_J_per_m), "distance_m": rounded(self.distance_m),
                "segments": [s.to_dict() for s in self.segments]}


@dataclass(frozen=True)
class Comparison:
    scenario: str
    runs: tuple[RunEnergy, ...]
    #: The folder holding the runs (and, from the CLI, the chart).
    folder: Path | None = None

    @property
    def adaptive(self) -> RunEnergy:
        return next(r for r in self.runs if r.table == "adaptive")

    @property
    def best_fixed(self) -> RunEnergy:
        return min((r for r in self.runs if r.table != "adaptive"), key=lambda r: r.energy_J_per_m)

    @property
    def saving(self) -> float:
        return 1.0 - self.adaptive.energy_J_per_m / self.best_fixed.energy_J_per_m

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "energy_figure": {WHOLE_SEGMENT.name: WHOLE_SEGMENT.text},
                "runs": [r.to_dict() for r in self.runs], "saving": rounded(self.saving)}


def _gait_per_step(decisions: tuple[tuple[int, str, float], ...], steps: int) -> np.ndarray:
    gaits = np.full(steps, "unknown", dtype=object)
    for step, gait, _ in sorted(decisions):
        gaits[max(step, 0):] = gait
    return gaits


def course_energy(table: str, scenario: Scenario, obs: Observation, x_end_m: float) -> RunEnergy:
    """Energy and distance per segment of the stretch [0, x_end_m] of one run (an assertions.Observation)."""
    if obs.x_m is None or not len(obs.x_m):
        raise CompareError(f"the {table} run has no ground truth: compare needs the emulator")
    x = np.concatenate([[0.0], obs.x_m])
    if x.max() < x_end_m:
        raise CompareError(f"the {table} run walked {x.max():.2f} m, short of the {x_end_m:.2f} m the adaptive "
                           f"run walked; it ran {len(obs.current_A) * obs.period_s:.0f} s "
                           f"(FIXED_DURATION_FACTOR = {FIXED_DURATION_FACTOR:g})")
    gaits = _gait_per_step(obs.decisions, len(obs.current_A))
    spans = whole_segments(obs.current_A, x, [0.0, *scenario.boundaries_m(), np.inf], x_end_m, obs.period_s)
    out = []
    for seg, span in zip(scenario.segments, spans):
        a, b = span.first, span.stop
        gait = Counter(gaits[a:b]).most_common(1)[0][0] if b > a else "unknown"
        out.append(SegmentEnergy(seg.terrain, str(gait), span.energy_J_per_m, span.distance_m, span.energy_J))
    return RunEnergy(table, tuple(out))


def fixed_scenario(scenario: Scenario, gait: str, work: Path) -> Scenario:
    """The scenario with every group of its gait table mapped to the c of `gait`."""
    import tomli_w

    from amos.gait import load_gait_table

    base = load_gait_table(scenario.gait_table_path())
    if gait not in base.gaits:
        raise CompareError(f"the gait table {base.source} has no {gait!r} in [gaits]")
    path = work / f"{scenario.name}-{gait}-gaits.toml"
    path.write_text(tomli_w.dumps({"default_group": base.default_group,
                                   "groups": {g: base.gaits[gait] for g in base.groups},
                                   "gaits": dict(base.gaits)}), encoding="utf-8")
    return dataclasses.replace(
        scenario, name=f"{scenario.name}-{gait}", gaits=str(path.resolve()), camera=Camera("none"),
        duration_s=scenario.duration_s * FIXED_DURATION_FACTOR)


def _reach(obs: Observation) -> float:
    if obs.x_m is None or not len(obs.x_m):
        raise CompareError("a run has no ground truth: compare needs the emulator")
    return float(np.max(obs.x_m))


def _walk(run: Scenario, table: str, work: Path, model: Path | None, data: Path | None,
          stop_at: StopPoint | None = None) -> Observation:
    """One walk's observation; with stop_at it stops once the body is past that point (told while the
    walk goes on), or at its duration. A plain walk: no amendments, so nothing walks again."""
    result = run_scenario(run, EmulatorTarget(model, data), runs_dir=work, stop_at_m=stop_at)
    obs = result.observation
    stopped_there = stop_at is not None and result.evaluation.outcome == "interrupted" \
        and _reach(obs) >= stop_at.wait() - REACH_MARGIN_M
    if result.evaluation.outcome != "ok" and not stopped_there:  # a safety stop, or Ctrl-C before the reach
        raise CompareError(f"the {table} run stopped early ({result.evaluation.outcome}: "
                           f"{result.summary.get('stop_reason', '?')}); see {result.capture}")
    return obs


class FixedWalks:
    """The fixed gaits' walks of a course, all started at once beside the adaptive walk, each in a thread
    of this process with its own emulator and stack. They walk until told the adaptive run's reach
    (``measure``) and stop REACH_MARGIN_M past it: lockstep walks do not depend on the machine's load,
    so their steps up to the reach are those of walks made once it is known."""

    def __init__(self, scenario: Scenario, runs_dir: Path, model: Path | None, data: Path | None) -> None:
        self.scenario = scenario
        self.work = Path(runs_dir) / f"{scenario.name}-compare-{time.strftime('%Y%m%d-%H%M%S')}"
        self.work.mkdir(parents=True, exist_ok=True)
        self.stop_at = StopPoint()
        self._pool = ThreadPoolExecutor(len(GAITS), thread_name_prefix="fixed-walk")
        self._walks = {gait: self._pool.submit(_fixed_walk, scenario, gait, self.work, model, data, self.stop_at)
                       for gait in GAITS}

    def measure(self, adaptive_obs: Observation) -> Comparison:
        """Tell the walks the adaptive run's reach, wait for them, measure the stretch up to it."""
        observed = {"adaptive": adaptive_obs}
        try:
            x_end = _reach(adaptive_obs)
            self.stop_at.set(x_end + REACH_MARGIN_M)
            for gait in progress(GAITS, f"compare {self.scenario.name}"):
                observed[gait] = self._walks[gait].result()
            self._pool.shutdown()
        except BaseException:  # a Ctrl-C reaches this thread only: the other walks stop too
            self.abandon()
            raise
        runs = tuple(course_energy(t, self.scenario, observed[t], x_end) for t in ("adaptive", *GAITS))
        return Comparison(self.scenario.name, runs, self.work)

    def abandon(self) -> None:
        """Stop the walks where they are (each stands; nothing is measured) and wait for them."""
        self.stop_at.set(0.0)
        self._pool.shutdown()
        for walk in self._walks.values():
            if walk.exception() is not None:
                log.info("%s: an abandoned fixed walk ended with %s", self.scenario.name, walk.exception())


def compare(scenario: Scenario | str | Path, *, runs_dir: Path, model: Path | None = None,
            data: Path | None = None) -> Comparison:
    """Walk the adaptive stack and, beside it, the fixed gaits (FixedWalks); measure the stretch."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    walks = FixedWalks(scenario, runs_dir, model, data)
    try:
        adaptive_obs = _walk(scenario, "adaptive", walks.work, model, data)
    except BaseException:
        walks.abandon()
        raise
    return walks.measure(adaptive_obs)


def _fixed_walk(scenario: Scenario, gait: str, work: Path, model: Path | None, data: Path | None,
                stop_at: StopPoint) -> Observation:
    """The fixed gait's walk to stop_at; one that falls short walks once more, long enough at the speed it showed."""
    os.nice(FIXED_WALK_NICE)  # on Linux a thread's own niceness, which the processes it starts inherit
    run = fixed_scenario(scenario, gait, work)
    obs = _walk(run, gait, work, model, data, stop_at)
    reach, x_end = _reach(obs), stop_at.wait() - REACH_MARGIN_M
    if reach < x_end:  # slower than FIXED_DURATION_FACTOR allowed for
        longer = dataclasses.replace(run, duration_s=run.duration_s * RETRY_MARGIN * x_end / max(reach, 0.05))
        log.warning("%s: the %s run walked %.2f of %.2f m; walking %.0f s", scenario.name, gait, reach, x_end,
                    longer.duration_s)
        obs = _walk(longer, gait, work, model, data, stop_at)
    return obs


@dataclass
class SavingCheck:
    """The ``adaptive saving`` check of ``[expect] adaptive_saving_min``, an amendment of the adaptive walk
    (hil.bench.walk.Amendment): the fixed gaits walk beside it on ``on`` (the walk's target's
    ``compare_on``; None on the rig, where the check cannot run)."""

    on: EmulatorTarget | None
    _walks: FixedWalks | None = field(default=None, init=False, repr=False)  # begun by ``begin``

    def begin(self, scenario: Scenario, run_dir: Path) -> None:
        if self.on is not None:
            self._walks = FixedWalks(scenario, run_dir, self.on.model, self.on.data)

    def abandon(self) -> None:
        if self._walks is not None:
            self._walks.abandon()

    def __call__(self, evaluation: Evaluation, scenario: Scenario, obs: Observation, run_dir: Path) -> Evaluation:
        if self._walks is None:
            demanded = "adaptive_saving" in scenario.expect.demand_on_rig
            check = Check("adaptive saving", None, ("not run" if demanded else "not applicable on the rig")
                          + ": the comparison walks the fixed gaits on the emulator, with its ground truth", demanded)
        elif evaluation.outcome != "ok":
            self.abandon()
            check = Check("adaptive saving", False, f"not compared: the adaptive run stopped early ({evaluation.outcome})")
        else:
            try:
                check = saving_check(self._walks.measure(obs), scenario.expect.adaptive_saving_min)
            except HilError as exc:
                check = Check("adaptive saving", False, f"could not compare: {exc}")
        return dataclasses.replace(evaluation, checks=(*evaluation.checks, check))


def plot(comparison: Comparison, path: Path) -> Path:
    """Bar chart: energy per metre per segment and over the course, one bar per table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [s.terrain for s in comparison.adaptive.segments] + ["course"]
    width = 0.8 / len(comparison.runs)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, run in enumerate(comparison.runs):
        values = [s.energy_J_per_m or 0.0 for s in run.segments] + [run.energy_J_per_m]
        xs = np.arange(len(labels)) + (k - (len(comparison.runs) - 1) / 2) * width
        ax.bar(xs, values, width, label=f"{run.table} ({run.energy_J_per_m:.0f} J/m)")
    ax.set_xticks(np.arange(len(labels)), labels)
    ax.set_ylabel(f"energy per metre, {WHOLE_SEGMENT.label}")
    ax.set_title(f"{comparison.scenario}: adaptive vs fixed gaits, saving {comparison.saving:.1%} "
                 f"over the best fixed ({comparison.best_fixed.table})")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def format_table(comparison: Comparison) -> str:
    lines = [f"{comparison.scenario}: energy per metre over the same {comparison.adaptive.distance_m:.2f} m"]
    gait_w = max(len(s.gait) for run in comparison.runs for s in run.segments)  # whole names: "tetrapod", not "tetrap"
    width = max(8 + gait_w, *(len(s.terrain) for s in comparison.adaptive.segments))
    lines.append(f"{'table':<9} {'course J/m':>10} " + " ".join(f"{s.terrain:>{width}}" for s in comparison.adaptive.segments))
    for run in comparison.runs:
        cells = [f"{s.energy_J_per_m:7.1f} {s.gait:>{gait_w}}" if s.energy_J_per_m else "-" for s in run.segments]
        lines.append(f"{run.table:<9} {run.energy_J_per_m:10.1f} " + " ".join(f"{c:>{width}}" for c in cells))
    lines.append(WHOLE_SEGMENT.footnote)
    lines.append(f"saving of adaptive over the best fixed gait ({comparison.best_fixed.table}): {comparison.saving:.1%}")
    return "\n".join(lines)


def register(subparsers: argparse._SubParsersAction) -> None:
    from hil.paths import DATA_ENV, DEFAULT_RUNS

    p = subparsers.add_parser("compare", help="energy per metre: the adaptive stack against each fixed gait")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario TOML (hil/scenarios/*.toml)")
    p.add_argument("--model", type=Path, help="terrain model (as for amos-hil run)")
    p.add_argument("--data", type=Path, help=f"terrain image folder (as for amos-hil run; default ${DATA_ENV})")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="folder for the runs (default runs/)")
    p.add_argument("--plot", type=Path, metavar="FILE.png",
                   help="bar chart (default: compare.png in the comparison's run folder)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    comparison = compare(args.scenario, runs_dir=args.runs, model=args.model, data=args.data)
    chart = plot(comparison, args.plot or comparison.folder / "compare.png")
    if args.json:
        print(json.dumps(comparison.to_dict(), indent=2))
        print(f"amos-hil: chart {chart}", file=sys.stderr)
    else:
        print(format_table(comparison))
        print(f"chart  {chart}")
    return 0
