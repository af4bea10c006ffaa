"""`amos control trace|stats`: run the controller offline, as CSV, a plot, or figures."""

from __future__ import annotations

import argparse
import sys

from amos.control.errors import ControlError

_TRACE_COLUMNS = ("step", "cpg0", "cpg1", "pcpg0", "pcpg1")
_REFERENCE_C = (0.04, 0.06, 0.19)


def register(subparsers: argparse._SubParsersAction) -> None:
    from amos.control.controller import DEFAULT_C, DEFAULT_PSN_INPUT, Walk

    parser = subparsers.add_parser("control", help="neural locomotion controller, offline")
    sub = parser.add_subparsers(dest="control_command", required=True)

    trace = sub.add_parser(
        "trace",
        help="run the controller and write one CSV row per step to stdout",
        description="Columns: step, cpg0, cpg1, pcpg0, pcpg1, then the 19 motor commands "
        "in [-1, 1] (TR0..BJ).",
    )
    trace.add_argument("--c", type=float, default=DEFAULT_C, help="CPG control input (default %(default)s)")
    trace.add_argument("--steps", type=int, default=300, help="number of steps (default 300)")
    trace.add_argument(
        "--walk",
        choices=[w.name.lower() for w in Walk],
        help="walking direction (default forward)",
    )
    trace.add_argument("--turn", choices=("left", "right"), help="turn on the spot (= --walk left|right)")
    trace.add_argument("--psn-input", type=float, default=DEFAULT_PSN_INPUT, help="PSN input I (default %(default)s)")
    trace.add_argument(
        "--switch",
        action="append",
        default=[],
        metavar="STEP:C",
        help="set c to C from step STEP on, without a reset (repeatable)",
    )
    trace.add_argument("--plot", metavar="FILE.png", help="also draw the joint angle traces")
    trace.set_defaults(func=_trace)

    stats = sub.add_parser("stats", help="measure CPG period, PCPG counts, TR range, lift phases")
    stats.add_argument(
        "--c", type=float, action="append", help="control input (repeatable; default 0.04 0.06 0.19)"
    )
    stats.add_argument("--json", action="store_true", help="print JSON")
    stats.set_defaults(func=_stats)


def _parse_switches(items: list[str]) -> dict[int, float]:
    switches: dict[int, float] = {}
    for item in items:
        step, sep, c = item.partition(":")
        try:
            if not sep:
                raise ValueError
            switches[int(step)] = float(c)
        except ValueError:
            raise ControlError(f"--switch expects STEP:C such as 150:0.04, got {item!r}") from None
    return switches


def _trace(args: argparse.Namespace) -> int:
    from amos.control.controller import Controller, Walk
    from amos.control.names import MOTOR_NAMES

    if args.steps < 1:
        raise ControlError(f"--steps must be at least 1, got {args.steps}")
    if args.walk and args.turn:
        raise ControlError("give either --walk or --turn, not both")
    walk = Walk[(args.turn or args.walk or "forward").upper()]
    switches = _parse_switches(args.switch)
    ctl = Controller(c=args.c, walk=walk, psn_input=args.psn_input)
    for c in switches.values():
        ctl.c = c  # validate every C before writing anything
    ctl.c = args.c

    out = sys.stdout
    out.write(",".join(_TRACE_COLUMNS + MOTOR_NAMES) + "\n")
    rows = []
    for step in range(args.steps):
        if step in switches:
            ctl.c = switches[step]
        o = ctl.step()
        values = (*o.cpg, *o.pcpg, *o.commands)
        out.write(f"{o.step}," + ",".join(f"{v:.6f}" for v in values) + "\n")
        rows.append(o.commands)
    if args.plot:
        from amos.control.plot import plot_joint_traces

        plot_joint_traces(rows, args.plot, title=f"c = {args.c}, walk {walk.name.lower()}")
    return 0


def _stats(args: argparse.Namespace) -> int:
    import json
    from dataclasses import asdict

    from amos.control.stats import measure

    results = [measure(c) for c in (args.c or _REFERENCE_C)]
    if args.json:
        print(json.dumps([asdict(r) for r in results], indent=2))
        return 0
    print("c      period  amplitude  rise   fall   TR min   TR max  duty   lift phases (R0 R1 R2 L0 L1 L2)")
    for r in results:
        phases = " ".join(f"{r.lift_phases[leg]:.3f}" for leg in ("R0", "R1", "R2", "L0", "L1", "L2"))
        print(
            f"{r.c:<6.3f} {r.cpg_period:6.2f}  {r.cpg_amplitude:9.4f}  {r.rise_steps:5.2f}  "
            f"{r.fall_steps:5.2f}  {r.tr_range[0]:7.4f}  {r.tr_range[1]:6.4f}  {r.duty_factor:.3f}  {phases}"
        )
    return 0
