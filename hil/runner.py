"""`amos-hil run SCENARIO`: walk a scenario's course with the production stack and check it.

Without ``--port`` the runner starts the emulator (``python -m emulator``) on a
pty with the scenario's course, faults and camera images, and reads its
ground truth; with ``--port`` it drives the real robot (no truth: segments
follow the stack's switches). The stack always runs as its own process,
``python -m amos run ... --record``. Afterwards the runner merges the
stack's capture with the truth (``/emulator/truth``) and the checks
(``/hil/assertions``) into ``runs/<scenario>-<timestamp>/capture.mcap``,
draws ``gait.png`` and prints a table (or ``--json``).

Lockstep runs switch the emulator's wire time off (``--no-wire-time``): the
57600 baud byte times only matter against a wall clock. Real-time runs ask
the stack for SCHED_FIFO (``--rt-priority``) and start the emulator under
SCHED_FIFO at a lower priority (see hil.runner_processes).

The pieces: hil.runner_model (camera images and the terrain model),
hil.runner_processes (the emulator and stack processes), hil.runner_capture
(the merged capture and the observation), hil.runner_report (result, table,
diagram).
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import sys
import time
from pathlib import Path
from typing import Any

from hil.runner_capture import merge_capture, observation_from, read_truth
from hil.runner_model import DATA_ENV, ROOT, default_model, ensure_model, image_source, terrain_data
from hil.runner_processes import (
    EMULATOR_RT_PRIORITY,
    RT_PRIORITY,
    Emulator,
    RunnerError,
    run_stack_process,
)
from hil.runner_report import BenchResult, checks_record, draw_diagram, format_table
from hil.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

DEFAULT_RUNS = ROOT / "runs"


def _run_dir(base: Path, name: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(100):
        path = base / (f"{name}-{stamp}" + (f"-{k}" if k else ""))
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            continue
    raise RunnerError(f"cannot create a run folder under {base}")


def stack_args(scenario: Scenario, record: Path) -> list[str]:
    """The stack's command-line arguments for a scenario, before the port and camera."""
    args = [
        "--duration", f"{scenario.duration_s:g}", "--clock", scenario.mode,
        "--frame-every", str(scenario.frame_every), "--record", str(record),
        "--scenario", scenario.name,
    ]
    if scenario.mode == "realtime":
        args += ["--rt-priority", str(RT_PRIORITY)]
    if scenario.gait_table_path() is not None:
        args += ["--gaits", str(scenario.gait_table_path())]
    return args


def _start_emulator(scenario: Scenario, run_dir: Path, model: Path | None, data: Path | None,
                    phases: dict[str, float]) -> tuple[Emulator, list[str]]:
    """Start the emulator (training the model first if needed); returns it and the stack's port/camera args."""
    images = image_source(scenario, data=data)
    if images is not None:
        t = time.perf_counter()
        model = ensure_model(model or default_model(images), images, scenario.camera.image_range)
        phases["model_s"] = time.perf_counter() - t
    t = time.perf_counter()
    emulator = Emulator(scenario, run_dir, images, rt_priority=EMULATOR_RT_PRIORITY)
    info = emulator.start()
    phases["emulator_start_s"] = time.perf_counter() - t
    args = ["--port", info.get("link", str(emulator.link))]
    if images is not None:
        # Lockstep: a snapshot of the state the emulator waits in (the same frame on every run);
        # real time: the MJPEG stream at its frame rate, as a real camera delivers frames.
        source = info.get("snapshot") if scenario.mode == "lockstep" else None
        args += ["--camera", source or info["camera"], "--model", str(model)]
    return emulator, args


def _robot_args(port: str, camera: str | None, model: Path | None, data: Path | None) -> list[str]:
    args = ["--port", port]
    if camera is not None:
        model = model or default_model(terrain_data(data))
        if not Path(model).is_file():
            raise RunnerError(f"no terrain model at {model}: train one with `amos vision train` or give --model")
        args += ["--camera", camera, "--model", str(model)]
    return args


def _run_stack(scenario: Scenario, args: list[str], phases: dict[str, float]) -> dict[str, Any]:
    """Run the stack process; its summary, with its wall and CPU seconds in phases."""
    budget = scenario.duration_s * (1.5 if scenario.mode == "realtime" else 1.0) + 300
    t = time.perf_counter()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary = run_stack_process(args, timeout=budget)
    phases["stack_process_s"] = time.perf_counter() - t
    phases["stack_run_s"] = float(summary.get("wall_s") or 0.0)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the stack and its classifier process
    phases["stack_cpu_s"] = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    for warning in summary.get("warnings", ()):
        if "real-time priority" in warning:
            log.warning("%s", warning)
    return summary


def _check_run(scenario: Scenario, run_dir: Path, summary: dict[str, Any], truth: list[dict[str, Any]],
               phases: dict[str, float]) -> tuple[Any, Path, Path]:
    """Evaluate the run; (evaluation, merged capture, gait diagram)."""
    from amos.capture import read_capture

    from hil.assertions import evaluate

    t = time.perf_counter()
    stack_mcap = run_dir / "stack.mcap"
    if not stack_mcap.is_file():
        raise RunnerError(f"the stack wrote no capture at {stack_mcap}")
    stack_capture = read_capture(stack_mcap)
    evaluation = evaluate(scenario, observation_from(stack_capture, truth, summary))
    capture = merge_capture(stack_capture, run_dir / "capture.mcap", truth, checks_record(evaluation),
                            {"hil_scenario": scenario.name, "hil_passed": str(evaluation.passed).lower(),
                             # the scenario's text, so that `amos-hil replay` can check the capture alone
                             "scenario_toml": scenario.path.read_text(encoding="utf-8") if scenario.path else ""})
    stack_mcap.unlink()
    diagram = draw_diagram(scenario, evaluation, run_dir / "gait.png")
    phases["check_s"] = time.perf_counter() - t
    return evaluation, capture, diagram


def run_scenario(
    scenario: Scenario | str | Path,
    *,
    port: str | None = None,
    runs_dir: Path = DEFAULT_RUNS,
    model: Path | None = None,
    camera: str | None = None,
    data: Path | None = None,
) -> BenchResult:
    """Run one scenario end to end (see the module docstring) and evaluate it.

    data: the terrain image folder for ``images = "auto"`` (default: see terrain_data).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    t0 = time.perf_counter()
    phases: dict[str, float] = {}
    run_dir = _run_dir(Path(runs_dir), scenario.name)
    args = stack_args(scenario, run_dir / "stack.mcap")
    emulator = None
    try:
        if port is None:
            emulator, link_args = _start_emulator(scenario, run_dir, model, data, phases)
        else:
            link_args = _robot_args(port, camera, model, data)
        summary = _run_stack(scenario, args + link_args, phases)
    finally:
        if emulator is not None:
            cpu = emulator.cpu_s()
            if cpu is not None:
                phases["emulator_cpu_s"] = cpu
            emulator.stop()
    truth = read_truth(emulator.truth) if emulator is not None else []
    evaluation, capture, diagram = _check_run(scenario, run_dir, summary, truth, phases)
    return BenchResult(scenario, evaluation, summary, run_dir, capture, diagram, time.perf_counter() - t0,
                       {k: round(v, 3) for k, v in phases.items()})


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="run a scenario against the emulator or a real robot")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario TOML (hil/scenarios/*.toml)")
    p.add_argument("--port", help="real robot's serial port; default: start the emulator")
    p.add_argument("--camera", help="with --port: the robot's camera source for the stack")
    p.add_argument("--model", type=Path,
                   help="terrain model (default models/bench-<image source>.npz, trained if missing)")
    p.add_argument("--data", type=Path,
                   help=f"terrain image folder <class>/<image> (default ${DATA_ENV}, else ../shared/data/terrain; "
                        "missing: generated textures)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS, help="folder for run captures (default runs/)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    result = run_scenario(args.scenario, port=args.port, runs_dir=args.runs, model=args.model, camera=args.camera,
                          data=args.data)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(format_table(result))
    if not result.passed:
        for c in result.evaluation.failures:
            print(f"amos-hil: {result.scenario.name} failed: {c.name}: {c.detail}", file=sys.stderr)
    return 0 if result.passed else 1
