"""`amos-hil run SCENARIO...`: walk scenarios on the emulator or a real robot, check and report each.

One scenario is one walk (hil.bench.walk.run_scenario: the emulator, or the port
with ``--port``, the unchanged stack, the checks, the capture under
``runs/<scenario>-<time>/``); several run one after another, or ``--jobs N``
at once on the emulator (hil.campaign.batch). A check one walk cannot make
alone is added here: ``[expect] adaptive_saving_min`` walks the course again
with each fixed gait (hil.campaign.compare) and its result joins the run's checks
before the capture is written. The verdict is the exit code: 0 passed,
1 failed, 5 skipped, 6 incomplete, 130 interrupted. A scenario is a file or a
packaged scenario's name (hil.catalog). Each run of the command line gets its
HTML report and a place in ``runs/index.html`` (hil.report.html), and
``--keep failed`` drops a passed run's captures.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any, Sequence

from amos.exit_codes import EXIT_INTERRUPTED, EXIT_SKIPPED
from amos.runtime.cli import add_live_options
from hil.catalog import resolve
from hil.campaign.compare import SavingCheck
from hil.paths import DATA_ENV, DEFAULT_RUNS
from hil.offline.triage import report_pictures
from hil.report.html import KEEP, publish_run
from hil.bench.errors import RunnerError, ScenarioSkipped
from hil.bench.target import EMULATOR, Target, target_for
from hil.bench.walk import Amendment, run_scenario
from hil.bench.marks import Operator
from hil.report.result import BenchResult, format_table, verdict_exit
from hil.scenario import Scenario, load_scenario
from hil.report.templating import ReportError

log = logging.getLogger(__name__)


def amendments_for(scenario: Scenario, target: Target = EMULATOR) -> tuple[Amendment, ...]:
    """The checks a walk of this scenario needs beyond its own: the adaptive saving, if demanded (its
    fixed-gait walks go on beside the walk)."""
    if scenario.expect.adaptive_saving_min is None:
        return ()
    return (SavingCheck(target.compare_on),)


def run_checked(scenario: Scenario | str | Path, *, report: bool = False, keep: str = "all",
                runs_dir: Path = DEFAULT_RUNS, live: str | None = None, live_wait_s: float | None = None,
                pace: float | None = None, amendments: Sequence[Amendment] | None = None,
                **options: Any) -> BenchResult:
    """run_scenario on the target the options name (``hil.bench.target.target_for``: port, camera, model,
    data, clock, marks, operator) with the scenario's amendments (see amendments_for), unless
    ``amendments`` is given.

    report: write the run's HTML report and update the runs index (hil.report.html; the command line
    always does); keep="failed" then removes a passed run's captures.
    """
    if keep not in KEEP:
        raise RunnerError(f"--keep must be one of {', '.join(KEEP)}, got {keep!r}")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    target = target_for(**options)
    if amendments is None:
        amendments = amendments_for(scenario, target)
    result = run_scenario(scenario, target, runs_dir=runs_dir, live=live, live_wait_s=live_wait_s, pace=pace,
                          amendments=amendments)
    if report:
        try:
            publish_run(result, report_pictures(Path(result.capture), Path(result.run_dir)), keep)
        except (ReportError, OSError) as exc:  # the run, its capture and its verdict stand without the pages
            log.error("no HTML report for %s: %s", result.run_dir, exc)
    return result


def live_hint(text: str) -> str:
    """The live view's URL line, printed before the stack starts (it serves once the emulator is up)."""
    from amos.capture.live import open_hint, parse_live_address

    address = parse_live_address(text)
    if address.port == 0:
        raise RunnerError("amos-hil run --live needs a port number: the stack's free port would not be shown")
    return f"{open_hint(address)}, once the stack starts"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("run", help="run a scenario against the emulator or a real robot",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="+", metavar="SCENARIO",
                   help="scenario TOML file, or a packaged scenario's name (amos-hil list: fig12a, ...); "
                        "several run one by one, or --jobs at once")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="with several scenarios: run N at once on the emulator, each with its own emulator "
                        "and stack (default 1)")
    p.add_argument("--port", help="the robot's serial port (or a hand-started emulator's link); "
                                  "default: start the emulator")
    p.add_argument("--camera", help="with --port: the robot's camera source for the stack (needs --model)")
    p.add_argument("--model", type=Path,
                   help="terrain model; with --port required with --camera; without: default "
                        "models/bench-<image source>.npz, trained if missing")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="with --port: the stack's clock (lockstep: against an emulator started with "
                        "--mode lockstep; marks are then simulated seconds); default realtime")
    p.add_argument("--marks", type=Path, metavar="FILE",
                   help="with --port: boundary crossing times, one per line in seconds from the run's start")
    p.add_argument("--operator", action=argparse.BooleanOptionalAction, default=None,
                   help="with --port: prompt the operator (place the robot; Enter at each boundary without "
                        "--marks); default: when stdin is a terminal")
    p.add_argument("--data", type=Path,
                   help=f"terrain image folder <class>/<image> (default ${DATA_ENV}, else ../shared/data/terrain; "
                        "missing: generated textures)")
    p.add_argument("--runs", type=Path, default=DEFAULT_RUNS,
                   help="folder for run folders, index.html and the latest link (default runs/)")
    p.add_argument("--keep", choices=KEEP, default="all",
                   help="which runs keep their captures: all (default), or failed (a passed run keeps its "
                        "report, table and pictures, not its captures)")
    p.add_argument("--live", metavar="[HOST:]PORT",
                   help="serve the stack's topics to Foxglove over WebSocket while it runs (host default "
                        "127.0.0.1; 0.0.0.0:PORT serves other machines); the URL is printed on stderr")
    add_live_options(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise RunnerError(f"--jobs must be at least 1, got {args.jobs}")
    args.scenario = [resolve(s) for s in args.scenario]  # a name: the packaged scenario
    if len(args.scenario) > 1:
        from hil.campaign.batch import run_batch

        return run_batch(args)
    if args.live is not None:
        from amos.runtime.cli import live_exposure_warning

        if (warning := live_exposure_warning(args.live)) is not None:
            print(f"amos-hil: warning: {warning}", file=sys.stderr)
        print(f"amos-hil: {live_hint(args.live)}", file=sys.stderr, flush=True)
    interactive = args.operator if args.operator is not None else sys.stdin.isatty()
    operator = Operator(sys.stdin, sys.stderr) if args.port is not None and interactive else None
    try:
        result = run_checked(args.scenario[0], port=args.port, runs_dir=args.runs, model=args.model,
                             camera=args.camera, data=args.data, clock=args.clock, marks=args.marks,
                             operator=operator, live=args.live, live_wait_s=args.live_wait, pace=args.pace,
                             report=True, keep=args.keep)
    except ScenarioSkipped as exc:
        if args.json:
            print(json.dumps({"scenario": exc.scenario, "skipped": exc.reason}, indent=2))
        print(f"amos-hil: {exc}", file=sys.stderr)
        return EXIT_SKIPPED
    print(json.dumps(result.to_dict(), indent=2) if args.json else format_table(result))
    if result.interrupted:
        print(f"amos-hil: {result.scenario.name} interrupted: the robot stopped and stands", file=sys.stderr)
        return EXIT_INTERRUPTED
    return verdict_exit(result)
