"""What a walk runs on: the emulator the bench starts, or a real port (the robot, or an emulator an
operator started by hand). One interface, as python-can's BusABC hides its backends: the target
owns what differs (its processes, the stack's clock, where the boundaries come from).
"""

from __future__ import annotations

import logging
import resource
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

from amos.capture import NEURONS_TOPIC, Capture
from amos.control import CONTROL_PERIOD_S
from hil.bench.capture import BodyReached, StopPoint, check_truth_covers, read_truth
from hil.bench.errors import RunnerError, ScenarioSkipped
from hil.bench.marks import Mark, Operator, read_marks_file, run_end_s, step_times_s
from hil.bench.model import check_model, default_model, ensure_model, image_source
from hil.bench.processes import EMULATOR_RT_PRIORITY, Emulator, run_stack_process
from hil.check.assertions import outcome_of
from hil.report.result import boundary_source
from hil.scenario import Scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Walked:
    """What driving the stack against a target left: its summary, and on the emulator the truth file
    and its rows (``truth``), which are read once the emulator has stopped: it stops while the bench
    reads the stack's capture (its camera server alone takes up to half a second to stop)."""

    summary: dict[str, Any]
    truth_file: Path | None = None
    truth_rows: Future[list[dict[str, Any]]] | None = None

    @property
    def truth(self) -> list[dict[str, Any]]:
        """The emulator's truth rows, once it has stopped (TruthError if they cannot be judged); [] without one."""
        return [] if self.truth_rows is None else self.truth_rows.result()


class Target(Protocol):
    """A place to walk a scenario (EmulatorTarget, RigTarget)."""

    def clock(self, scenario: Scenario) -> str:
        """The stack's clock: "lockstep" or "realtime"."""

    def prepare(self, scenario: Scenario) -> None:
        """Refuse, before anything starts, a scenario this target cannot run (ScenarioSkipped) or options
        that do not fit it (RunnerError)."""

    def walk(self, scenario: Scenario, run_dir: Path, args: list[str], phases: dict[str, float], *,
             stop_at_m: float | StopPoint | None = None) -> Walked:
        """Run the stack (its arguments before the port and camera: ``args``) against the target."""

    def verify(self, walked: Walked, run_dir: Path) -> None:
        """Raise RunnerError where the walk's own record cannot be judged (a truth that stops short)."""

    def marks_for(self, scenario: Scenario, capture: Capture) -> list[Mark] | None:
        """The run's boundary marks, None where the bench knows the body's position instead."""

    def boundaries_from(self, walked: Walked, marks: list[Mark] | None) -> str:
        """Where the segment boundaries came from (``hil.report.result.boundary_source``)."""

    @property
    def compare_on(self) -> EmulatorTarget | None:
        """Where fixed-gait walks of the same course can be made (the adaptive saving); None: nowhere."""


def _budget_s(scenario: Scenario, clock: str, args: list[str]) -> float:
    """Seconds the stack may take: its walk (real time, or lockstep slowed by ``--pace``), any
    ``--live-wait``, and 300 s for starting and stopping."""
    walk = scenario.duration_s * (1.5 if clock == "realtime" else 1.0)
    if "--pace" in args:
        walk = max(walk, scenario.duration_s * 1.5 / float(args[args.index("--pace") + 1]))
    wait = float(args[args.index("--live-wait") + 1]) if "--live-wait" in args else 0.0
    return walk + wait + 300


def run_stack(scenario: Scenario, args: list[str], clock: str, phases: dict[str, float],
              until: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Run the stack process (stopped early once ``until()``); its summary, with its wall and CPU seconds in phases."""
    budget = _budget_s(scenario, clock, args)
    t = time.perf_counter()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary = run_stack_process(args, timeout=budget, until=until)
    phases["stack_process_s"] = time.perf_counter() - t
    phases["stack_run_s"] = float(summary.get("wall_s") or 0.0)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the stack and its classifier process
    phases["stack_cpu_s"] = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    for warning in summary.get("warnings", ()):
        if "real-time priority" in warning:
            log.warning("%s", warning)
    return summary


def _note_cpu(emulator: Emulator, phases: dict[str, float]) -> None:
    cpu = emulator.cpu_s()
    if cpu is not None:
        phases["emulator_cpu_s"] = cpu


def _truth_once_stopped(emulator: Emulator) -> Future[list[dict[str, Any]]]:
    """The emulator stopped in a thread of its own, then its truth read (``read_truth``)."""

    def stop_and_read() -> list[dict[str, Any]]:
        emulator.stop()
        return read_truth(emulator.truth)

    pool = ThreadPoolExecutor(1, thread_name_prefix="emulator-stop")
    try:
        return pool.submit(stop_and_read)
    finally:
        pool.shutdown(wait=False)


@dataclass(frozen=True)
class EmulatorTarget:
    """The emulator the bench starts on a pty with the scenario's course, faults and camera images; its
    ground truth gives the boundaries. model: the terrain model (default: the bench's own, trained
    where missing); data: the terrain image folder for ``images = "auto"``; rt_priority: the
    emulator's SCHED_FIFO priority in real-time runs (0: normal scheduling)."""

    model: Path | None = None
    data: Path | None = None
    rt_priority: int = EMULATOR_RT_PRIORITY

    def clock(self, scenario: Scenario) -> str:
        return scenario.mode

    def prepare(self, scenario: Scenario) -> None:
        return None  # the emulator runs every scenario

    def walk(self, scenario: Scenario, run_dir: Path, args: list[str], phases: dict[str, float], *,
             stop_at_m: float | StopPoint | None = None) -> Walked:
        """Start the emulator, run the stack against it (until the body reaches stop_at_m), stop it."""
        emulator = None
        try:
            emulator, link_args = self._start(scenario, run_dir, phases)
            until = BodyReached(emulator.truth, stop_at_m) if stop_at_m is not None else None
            summary = run_stack(scenario, args + link_args, scenario.mode, phases, until)
        except BaseException:
            if emulator is not None:
                _note_cpu(emulator, phases)
                emulator.stop()
            raise
        _note_cpu(emulator, phases)
        return Walked(summary, emulator.truth, _truth_once_stopped(emulator))

    def _start(self, scenario: Scenario, run_dir: Path, phases: dict[str, float]) -> tuple[Emulator, list[str]]:
        """Start the emulator (training the model first if needed); returns it and the stack's port/camera args."""
        images = image_source(scenario, data=self.data)
        model = self.model
        if images is not None:
            t = time.perf_counter()
            if model is not None and model.is_file():
                check_model(model, scenario)  # a model given is checked like on the rig; the bench's own is its own
            model = ensure_model(model or default_model(images, scenario.camera.image_range), images,
                                 scenario.camera.image_range)
            phases["model_s"] = time.perf_counter() - t
        t = time.perf_counter()
        emulator = Emulator(scenario, run_dir, images, rt_priority=self.rt_priority)
        info = emulator.start()
        phases["emulator_start_s"] = time.perf_counter() - t
        args = ["--port", info.get("link", str(emulator.link))]
        if images is not None:
            # Lockstep: a snapshot of the state the emulator waits in (the same frame on every run);
            # real time: the MJPEG stream at its frame rate, as a real camera delivers frames.
            source = info.get("snapshot") if scenario.mode == "lockstep" else None
            args += ["--camera", source or info["camera"], "--model", str(model)]
        return emulator, args

    def verify(self, walked: Walked, run_dir: Path) -> None:
        if outcome_of(walked.summary) == "ok":  # a run cut short by a fault ends before its truth does
            check_truth_covers(walked.truth, int(walked.summary.get("steps") or 0), run_dir / "truth.jsonl")

    def marks_for(self, scenario: Scenario, capture: Capture) -> list[Mark] | None:
        return None

    def boundaries_from(self, walked: Walked, marks: list[Mark] | None) -> str:
        return boundary_source(bool(walked.truth), None)

    @property
    def compare_on(self) -> EmulatorTarget | None:
        return self


@dataclass(frozen=True)
class RigTarget:
    """A real port: the robot, or an emulator an operator started by hand as a stand-in; no truth.

    clock: the stack's clock ("realtime" for a real robot; "lockstep" against
    an emulator started with --mode lockstep). marks: a marks file (checked
    before the walk if it is there, read when the stack has finished, so a
    light-barrier log written during the run works). operator: prompts and
    Enter presses (place the robot; without a marks file, one Enter per
    boundary).
    """

    port: str
    camera: str | None = None
    model: Path | None = None
    clock_name: str = "realtime"
    marks: Path | None = None
    operator: Operator | None = None

    def clock(self, scenario: Scenario) -> str:
        return self.clock_name

    def prepare(self, scenario: Scenario) -> None:
        if scenario.needs_emulator:
            raise ScenarioSkipped(scenario.name, scenario.requires_reason)
        if self.clock_name == "lockstep" and self.operator is not None and self.marks is None:
            raise RunnerError("Enter presses are wall-clock times: with --clock lockstep give --marks FILE")
        if self.camera is not None:
            check_model(self.model, scenario)  # before anything starts
        if self.marks is not None and self.marks.is_file():  # a file there now is checked before the walk, again after it
            read_marks_file(self.marks, scenario, scenario.duration_s)

    def walk(self, scenario: Scenario, run_dir: Path, args: list[str], phases: dict[str, float], *,
             stop_at_m: float | StopPoint | None = None) -> Walked:
        """Drive the stack against the port: prompt the operator, run (stop_at_m is for the emulator)."""
        link_args = ["--port", self.port]
        if self.camera is not None:
            link_args += ["--camera", self.camera, "--model", str(self.model)]
        if self.operator is not None:
            self.operator.place(scenario)
            if self.marks is None:
                self.operator.start_marking(scenario)
        summary = run_stack(scenario, args + link_args, self.clock_name, phases)
        if self.operator is not None:
            self.operator.say(f"{scenario.name}: {summary.get('stop_reason', 'stopped')}; the robot stands")
        return Walked(summary)

    def verify(self, walked: Walked, run_dir: Path) -> None:
        return None  # no truth: the marks are checked as they are read

    def marks_for(self, scenario: Scenario, capture: Capture) -> list[Mark] | None:
        """The run's marks; a mark after the run's end is refused (file) or not used (operator)."""
        end_s = run_end_s(step_times_s(capture), CONTROL_PERIOD_S)
        if self.marks is not None:
            if not self.marks.is_file():
                raise RunnerError(f"no marks file at {self.marks} when the run ended")
            return read_marks_file(self.marks, scenario, end_s)
        if self.operator is not None:
            steps = capture.topic(NEURONS_TOPIC)
            return self.operator.marks(steps[0].log_time_ns if steps else 0, end_s)
        return None

    def boundaries_from(self, walked: Walked, marks: list[Mark] | None) -> str:
        return boundary_source(bool(walked.truth), None if marks is None else "file" if self.marks else "operator")

    @property
    def compare_on(self) -> EmulatorTarget | None:
        return None


#: The emulator with the bench's own model and the default terrain images.
EMULATOR = EmulatorTarget()


def target_for(*, port: str | None = None, camera: str | None = None, model: Path | None = None,
               data: Path | None = None, clock: str = "realtime", marks: Path | None = None,
               operator: Operator | None = None) -> EmulatorTarget | RigTarget:
    """The target the command line's options name: a port is a RigTarget, else the emulator."""
    if port is not None:
        return RigTarget(port, camera, model, clock, marks, operator)
    if marks is not None:
        raise RunnerError("--marks is for --port runs: on the emulator the bench knows where the body is")
    return EmulatorTarget(model, data)
