"""One walk: a scenario's course walked by the production stack on a target, and checked.

``run_scenario(scenario, target)``: the target (hil.bench.target: the emulator
the bench starts, or a real port) runs the stack as its own process,
``python -m amos run ... --record``; the walk then reads the stack's capture,
observes (the truth or the marks give the segment boundaries), evaluates
(hil.check), merges the stack's capture with the truth, the marks and the
checks into ``runs/<scenario>-<timestamp>/capture.mcap`` (hil.bench.capture)
and draws ``gait.png`` (hil.report). A walk never walks again: checks that
need more walks come in as amendments (hil.campaign.session).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Protocol, Sequence

from amos.capture import Capture, read_capture
from hil.bench.capture import StopPoint, merge_capture
from hil.catalog import SCENARIO_KEY
from hil.bench.errors import RunnerError, ScenarioSkipped
from hil.bench.logs import EMULATOR_LOG_FILE, BenchLogs, read_emulator_logs
from hil.bench.marks import mark_records, mark_steps, step_times_s
from hil.bench.processes import RT_PRIORITY
from hil.bench.target import EMULATOR, Target, Walked
from hil.check.assertions import Evaluation, Observation, evaluate
from hil.check.observation import observation_from
from hil.paths import DEFAULT_RUNS
from hil.report.result import BenchResult, checks_record, draw_diagram
from hil.scenario import Scenario, load_scenario

__all__ = ["Amendment", "BenchResult", "RunnerError", "ScenarioSkipped", "new_run_folder", "run_scenario",
           "safe_file_name", "stack_args"]

log = logging.getLogger(__name__)

#: Lockstep: seconds the loop waits for a classification (the stack's default, 10 s, is shorter than
#: the classifier process's start on a loaded host, and a late first result shifts every switch).
LOCKSTEP_CLASSIFIER_TIMEOUT_S = 120.0


def safe_file_name(name: str) -> str:
    """``name`` as one file name: letters, digits and ``-_.`` kept, the rest ``_``, no leading dots."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name).lstrip(".") or "scenario"


def new_run_folder(base: Path, name: str, what: str = "run") -> Path:
    """A new folder ``<base>/<name>-<timestamp>`` (always inside base, whatever the scenario's name);
    what: the folder's kind, for the error ("run", "batch")."""
    if base.exists() and not base.is_dir():
        raise RunnerError(f"--runs {base} is not a folder")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(100):
        path = base / (f"{safe_file_name(name)}-{stamp}" + (f"-{k}" if k else ""))
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
        except OSError as exc:  # a file in the way, a forbidden folder
            raise RunnerError(f"--runs {base}: cannot create a {what} folder: {exc.strerror or exc}") from None
    raise RunnerError(f"cannot create a {what} folder under {base}")


def stack_args(scenario: Scenario, record: Path, clock: str, live: str | None = None,
               live_wait_s: float | None = None, pace: float | None = None) -> list[str]:
    """The stack's command-line arguments for a scenario, before the port and camera
    (live, live_wait_s, pace: ``--live``, ``--live-wait``, ``--pace``)."""
    args = [
        "--duration", f"{scenario.duration_s:g}", "--clock", clock,
        "--frame-every", str(scenario.frame_every), "--record", str(record),
        "--classifier-latency-steps", str(scenario.classifier_latency_steps),
        "--scenario", scenario.name,
    ]
    if clock == "realtime":
        args += ["--rt-priority", str(RT_PRIORITY)]
    else:  # simulated time stands still while the loop waits, so a slow classifier start moves nothing
        args += ["--classifier-timeout", f"{LOCKSTEP_CLASSIFIER_TIMEOUT_S:g}"]
    if scenario.gait_table_path() is not None:
        args += ["--gaits", str(scenario.gait_table_path())]
    if scenario.hysteresis_frames is not None:
        args += ["--hysteresis", str(scenario.hysteresis_frames)]
    if live is not None:
        args += ["--live", live]
    if live_wait_s is not None:
        args += ["--live-wait", f"{live_wait_s:g}"]
    if pace is not None:
        args += ["--pace", f"{pace:g}"]
    return args


class Amendment(Protocol):
    """A check added to a walk's evaluation by whoever runs the walk (a session: hil.campaign.session).
    A walk never walks again: checks that need more walks (the adaptive saving) come in as amendments,
    and their walks may go on beside it."""

    def begin(self, scenario: Scenario, run_dir: Path) -> None:
        """Called once the run folder exists, before the walk."""

    def abandon(self) -> None:
        """Called if the walk fails before its evaluation: stop what ``begin`` started."""

    def __call__(self, evaluation: Evaluation, scenario: Scenario, obs: Observation, run_dir: Path) -> Evaluation:
        """The evaluation with the check added; called before the capture is written."""


@contextlib.contextmanager
def _amending(amendments: Sequence[Amendment], scenario: Scenario, run_dir: Path) -> Iterator[None]:
    """Begin the amendments; abandon them if the walk fails."""
    for amend in amendments:
        amend.begin(scenario, run_dir)
    try:
        yield
    except BaseException:
        for amend in amendments:
            amend.abandon()
        raise


@dataclass(frozen=True)
class _Observed:
    """The stack's capture read back: the observation (with the run's marks), the marks' /hil/marks
    records, and where the boundaries came from."""

    capture: Capture
    obs: Observation
    marks: list[dict[str, Any]]
    boundaries: str


def _observe(scenario: Scenario, target: Target, run_dir: Path, walked: Walked) -> _Observed:
    """Read the stack's capture; the observation, with the target's marks where it has them."""
    stack_mcap = run_dir / "stack.mcap"
    if not stack_mcap.is_file():
        raise RunnerError(f"the stack wrote no capture at {stack_mcap}")
    stack_capture = read_capture(stack_mcap)
    target.verify(walked, run_dir)
    obs = observation_from(stack_capture, walked.truth, walked.summary)
    try:
        marks = target.marks_for(scenario, stack_capture)
    except RunnerError as exc:
        raise RunnerError(f"{exc} (the run's capture is kept: {stack_mcap})") from None
    records: list[dict[str, Any]] = []
    if marks is not None:
        steps = mark_steps(marks, step_times_s(stack_capture))
        obs = dataclasses.replace(obs, marks=steps)
        records = mark_records(scenario, marks, steps)
    return _Observed(stack_capture, obs, records, target.boundaries_from(walked, marks))


def _write_run(scenario: Scenario, run_dir: Path, walked: Walked, observed: _Observed, evaluation: Evaluation,
               bench_logs: Sequence[tuple[int, Any]]) -> tuple[Path, Path]:
    """The merged capture (the stack's own is removed) and the gait diagram; their paths.
    bench_logs: the bench's log records (``BenchLogs.entries``) for /log."""
    capture = merge_capture(observed.capture, run_dir / "capture.mcap", walked.truth, checks_record(evaluation),
                            {"hil_scenario": scenario.name, "hil_passed": str(evaluation.passed).lower(),
                             "hil_verdict": evaluation.verdict,
                             # the scenario's text, so that `amos-hil replay` can check the capture alone
                             SCENARIO_KEY: scenario.path.read_text(encoding="utf-8") if scenario.path else ""},
                            marks=observed.marks, emulator_logs=read_emulator_logs(run_dir / EMULATOR_LOG_FILE),
                            bench_logs=bench_logs)
    (run_dir / "stack.mcap").unlink()
    return capture, draw_diagram(scenario, evaluation, run_dir / "gait.png")


def run_scenario(
    scenario: Scenario | str | Path,
    target: Target = EMULATOR,
    *,
    runs_dir: Path = DEFAULT_RUNS,
    live: str | None = None,
    live_wait_s: float | None = None,
    pace: float | None = None,
    stop_at_m: float | StopPoint | None = None,
    amendments: Sequence[Amendment] = (),
) -> BenchResult:
    """Walk one scenario on a target (default: the emulator with the bench's model) and evaluate it.

    A scenario the target cannot run raises ScenarioSkipped before anything
    starts. live: the stack serves its topics to Foxglove there while it runs
    (``amos run --live``), waiting up to live_wait_s for a client first
    (``--live-wait``); pace: a lockstep walk paced to the wall clock (``--pace``;
    the walk is the same). stop_at_m (emulator only): stop the stack, as
    Ctrl-C does, once the body has walked that far (the run then reads as
    interrupted; `amos-hil compare` walks a fixed gait only as far as the
    adaptive run went, a StopPoint told while it walks). amendments: checks
    added to the evaluation before the capture is written (see Amendment).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if live is not None:
        from amos.capture.live import parse_live_address

        parse_live_address(live)  # a bad address is an error before anything starts
    clock = target.clock(scenario)
    if pace is not None and clock != "lockstep":
        raise RunnerError(f"--pace paces a lockstep walk: {scenario.name} runs in real time already")
    if live_wait_s is not None and live is None:
        raise RunnerError("--live-wait needs --live: there is no live view to wait for")
    target.prepare(scenario)
    t0 = time.perf_counter()
    phases: dict[str, float] = {}
    run_dir = new_run_folder(Path(runs_dir), scenario.name)
    args = stack_args(scenario, run_dir / "stack.mcap", clock, live, live_wait_s, pace)
    with BenchLogs() as logs, _amending(amendments, scenario, run_dir):
        walked = target.walk(scenario, run_dir, args, phases, stop_at_m=stop_at_m)
        t = time.perf_counter()
        observed = _observe(scenario, target, run_dir, walked)
        evaluation = evaluate(scenario, observed.obs)
        for amend in amendments:
            evaluation = amend(evaluation, scenario, observed.obs, run_dir)
        capture, diagram = _write_run(scenario, run_dir, walked, observed, evaluation, logs.entries)
        phases["check_s"] = time.perf_counter() - t
    if walked.truth_file is not None and walked.truth:
        walked.truth_file.unlink(missing_ok=True)  # the capture holds it (/emulator/truth): no second copy in runs/
    return BenchResult(scenario, evaluation, summary=walked.summary, run_dir=run_dir, capture=capture,
                       diagram=diagram, wall_s=time.perf_counter() - t0,
                       phases={k: round(v, 3) for k, v in phases.items()}, boundaries=observed.boundaries,
                       observation=observed.obs)
