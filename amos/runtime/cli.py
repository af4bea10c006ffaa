"""`amos run`: the online stack against a port (real board, emulator pty or pyserial URL).

Exit codes: 0 the duration was reached; 1 something could not be opened
(one line on stderr); 2 safety stop — the link timed out, kept replying
corrupt bytes or went away (the reason is on stderr); 130 SIGINT (Ctrl-C):
the loop stops cleanly, sends the standing posture and closes the capture.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from amos.control import Walk

    p = subparsers.add_parser(
        "run",
        help="run the online stack: camera → classifier → gait → controller → MBoard",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--port", required=True, help="/dev/ttyUSB0, an emulator pty path, or a pyserial URL")
    p.add_argument("--camera", help="device index, video file, stream URL, image folder or http(s) snapshot .jpg URL")
    p.add_argument("--model", type=Path, help="terrain model file (amos vision train); needs --camera")
    p.add_argument("--gaits", type=Path, help="gait table TOML (default: the paper's table)")
    p.add_argument("--duration", type=float, metavar="S", help="seconds to run (default: until Ctrl-C)")
    p.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime",
                   help="realtime: wall-clock 26.8 Hz; lockstep: as fast as the emulator answers")
    p.add_argument("--frame-every", type=int, default=10, metavar="K",
                   help="lockstep: classify one camera frame every K control steps (default 10)")
    p.add_argument("--walk", choices=[w.name.lower() for w in Walk], default="forward")
    p.add_argument("--record", type=Path, metavar="FILE.mcap", help="record the run to MCAP")
    p.add_argument("--confidence", type=float, default=0.5, help="gait selector confidence threshold")
    p.add_argument("--hysteresis", type=int, default=3, metavar="N",
                   help="consecutive confident frames of a new terrain group before switching")
    p.add_argument("--max-link-failures", type=int, default=3, metavar="N",
                   help="consecutive failed exchanges before the safety stop")
    p.add_argument("--link-timeout", type=float, default=0.2, metavar="S")
    p.add_argument("--classifier-timeout", type=float, default=10.0, metavar="S",
                   help="report the classifier silent after this long without a result")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="realtime: run the loop thread SCHED_FIFO at priority N (needs privilege; 0 = off)")
    p.add_argument("--scenario", default="adhoc", help="scenario name stored in the capture")
    p.add_argument("--live", metavar="[HOST:]PORT",
                   help="serve the run's topics to Foxglove over WebSocket (host default 127.0.0.1; "
                        "give 0.0.0.0:PORT to serve other machines)")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from amos.control import Walk
    from amos.runtime.config import RunConfig
    from amos.runtime.loop import run_stack

    config = RunConfig(
        port=args.port,
        camera=args.camera,
        model=args.model,
        gaits=args.gaits,
        duration_s=args.duration,
        clock=args.clock,
        frame_every=args.frame_every,
        walk=Walk[args.walk.upper()],
        record=args.record,
        confidence_threshold=args.confidence,
        hysteresis_frames=args.hysteresis,
        max_link_failures=args.max_link_failures,
        link_timeout_s=args.link_timeout,
        classifier_timeout_s=args.classifier_timeout,
        rt_priority=args.rt_priority,
        scenario=args.scenario,
        live=args.live,
    )
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        summary = run_stack(config, stop=stop)
    finally:
        signal.signal(signal.SIGINT, previous)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
    else:
        print(
            f"{summary.stop_reason}: {summary.steps} steps, {summary.log_duration_s:.1f} s, "
            f"gait {summary.gait} (c={summary.c:g}, {summary.group}), "
            f"{len(summary.gait_switches)} switch(es), {summary.classifications} classification(s)"
        )
    if summary.exit_code == 2:
        print(f"amos: {summary.stop_reason}", file=sys.stderr)
    return summary.exit_code
