"""`amos-hil calibrate`: find the most energy-efficient c for a terrain group (paper, fig. 11).

For each c of a range the production stack walks (``python -m amos run`` with a
one-group gait table, no camera) on the terrain the robot stands on; the
energy per metre is E/d = Σ I·5 V·Δt / d over the walk after the start-up
transient, with I the stack's own decoded current channel and d the distance:
from the emulator's ground truth (``--emulator``) or, on the robot
(``--port``), a distance the operator measures and types in. The c with the
least energy per metre goes into the group's entry of a gait table TOML
(the format ``amos.gait.load_gait_table`` reads); the other entries come
from ``--base`` (default: the packaged table).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from amos.control import CONTROL_PERIOD_S
from hil.errors import HilError

SUPPLY_V = 5.0
#: Steps skipped at the start of each walk: the delay lines fill (82 steps) and the body settles.
SKIP_STEPS = 120
#: Representative terrain class of each group (the emulator's choice).
GROUP_TERRAIN = {"stiff": "floor", "loose": "sand", "rough": "gravel", "vegetated": "grass"}


class CalibrationError(HilError):
    """Calibration could not run or measure."""


@dataclass(frozen=True)
class Point:
    """One c of the sweep: mean current, distance and energy per metre over the measured walk."""

    c: float
    current_A: float
    distance_m: float
    seconds: float
    energy_J_per_m: float | None

    def to_dict(self) -> dict[str, float | None]:
        return {k: (None if v is None or not math.isfinite(v) else round(v, 4)) for k, v in self.__dict__.items()}


def parse_range(text: str) -> list[float]:
    """"LO:HI:STEP" (inclusive) → the c values; a single number is one value."""
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise CalibrationError(f"--c {text!r}: expected LO:HI:STEP, e.g. 0.02:0.20:0.01") from None
    if len(values) == 1:
        return values
    if len(values) != 3 or values[2] <= 0 or values[0] > values[1] or values[0] < 0:
        raise CalibrationError(f"--c {text!r}: expected LO:HI:STEP with 0 ≤ LO ≤ HI and STEP > 0")
    lo, hi, step = values
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return [round(lo + k * step, 6) for k in range(n)]


def energy_point(c: float, current_A: np.ndarray, distance_m: float) -> Point:
    """Energy per metre (paper eq. 1) from per-step current and the distance walked."""
    seconds = len(current_A) * CONTROL_PERIOD_S
    mean_i = float(np.mean(current_A)) if len(current_A) else math.nan
    e = mean_i * SUPPLY_V * seconds / distance_m if distance_m > 0.01 else None
    return Point(c, mean_i, distance_m, seconds, e)


def _walk(c: float, group: str, duration_s: float, port: str | None, work: Path,
          ask_distance: Callable[[float], float]) -> Point:
    from amos.capture import read_run

    from hil.runner import Emulator, read_truth, run_stack_process
    from hil.scenario import Camera, Scenario, Segment

    table = work / f"gaits-{c:g}.toml"
    table.write_text(f'default_group = "{group}"\n[groups]\n{group} = {c}\n[gaits]\ncalibration = {c}\n')
    record = work / f"walk-{c:g}.mcap"
    emulator = None
    try:
        if port is None:
            scenario = Scenario(name=f"calibrate-{group}-{c:g}", duration_s=duration_s,
                                segments=(Segment(GROUP_TERRAIN[group], 1000.0),), camera=Camera("none"))
            run_dir = work / f"emu-{c:g}"
            run_dir.mkdir()
            emulator = Emulator(scenario, run_dir, None)
            link = emulator.start().get("link", str(emulator.link))
        else:
            link = port
        clock = "lockstep" if port is None else "realtime"
        run_stack_process(["--port", link, "--gaits", table, "--duration", f"{duration_s:g}",
                           "--clock", clock, "--record", record, "--scenario", f"calibrate-{group}"],
                          timeout=duration_s * 2 + 120)
    finally:
        if emulator is not None:
            emulator.stop()
    run = read_run(record)
    steps = np.flatnonzero(run.measured)  # the steps with a sensor reading
    current = run.current_A[steps]
    keep = steps >= SKIP_STEPS
    if keep.sum() < 10:
        raise CalibrationError(f"c={c:g}: the walk is too short to measure; use a longer --duration")
    if emulator is not None:
        truth = read_truth(emulator.truth)
        xs = {t["step"]: t["x_m"] for t in truth}
        first, last = int(steps[keep][0]) + 1, int(steps[keep][-1]) + 1
        distance = xs.get(last, truth[-1]["x_m"]) - xs.get(first, truth[0]["x_m"])
    else:
        distance = ask_distance(c)
    return energy_point(c, current[keep], float(distance))


def calibrate(group: str, cs: list[float], *, duration_s: float = 20.0, port: str | None = None,
              ask_distance: Callable[[float], float] | None = None) -> list[Point]:
    """Walk at each c and measure; returns one Point per c."""
    if group not in GROUP_TERRAIN:
        raise CalibrationError(f"unknown group {group!r}; use one of {', '.join(GROUP_TERRAIN)}")
    ask = ask_distance or _ask_operator
    with tempfile.TemporaryDirectory(prefix="amos-calibrate-") as tmp:
        return [_walk(c, group, duration_s, port, Path(tmp), ask) for c in cs]


def _ask_operator(c: float) -> float:
    print(f"c={c:g}: walked after the first {SKIP_STEPS} steps — distance in metres? ", end="",
          file=sys.stderr, flush=True)
    line = sys.stdin.readline()
    try:
        return float(line)
    except ValueError:
        raise CalibrationError(f"distance {line.strip()!r} is not a number of metres") from None


def best(points: list[Point]) -> Point:
    valid = [p for p in points if p.energy_J_per_m is not None]
    if not valid:
        raise CalibrationError("no c walked far enough to measure an energy per metre")
    return min(valid, key=lambda p: p.energy_J_per_m)


def write_table(out: Path, group: str, c: float, base: Path | None) -> Path:
    """The base gait table with ``group`` set to c, written as TOML."""
    import tomli_w

    from amos.gait import load_gait_table

    table = load_gait_table(base)
    doc = {
        "default_group": table.default_group,
        "groups": {**dict(table.groups), group: c},
        "gaits": dict(table.gaits),
    }
    out.write_text(f"# Gait table calibrated by amos-hil calibrate ({group}: c = {c:g})\n"
                   + tomli_w.dumps(doc), encoding="utf-8")
    load_gait_table(out)  # what we wrote must read back
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="find the most energy-efficient c for a terrain group")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="the real robot's serial port (distances typed in on stdin)")
    where.add_argument("--emulator", action="store_true", help="walk the emulator (distance from its truth)")
    p.add_argument("--group", required=True, choices=sorted(GROUP_TERRAIN))
    p.add_argument("--c", default="0.02:0.20:0.01", metavar="LO:HI:STEP", help="c values (default 0.02:0.20:0.01)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="seconds per c (default 20)")
    p.add_argument("--base", type=Path, help="gait table to start from (default: the packaged one)")
    p.add_argument("--out", type=Path, help="write the calibrated gait table here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    points = calibrate(args.group, parse_range(args.c), duration_s=args.duration,
                       port=None if args.emulator else args.port)
    chosen = best(points)
    if args.out:
        write_table(args.out, args.group, chosen.c, args.base)
    if args.json:
        print(json.dumps({"group": args.group, "best_c": chosen.c, "points": [p.to_dict() for p in points],
                          "out": str(args.out) if args.out else None}, indent=2))
    else:
        print(f"{'c':>6} {'I (A)':>7} {'d (m)':>7} {'J/m':>9}")
        for p in points:
            e = "-" if p.energy_J_per_m is None else f"{p.energy_J_per_m:9.1f}"
            print(f"{p.c:>6g} {p.current_A:7.2f} {p.distance_m:7.3f} {e:>9}")
        print(f"most efficient for {args.group}: c = {chosen.c:g}" + (f" → {args.out}" if args.out else ""))
    return 0
