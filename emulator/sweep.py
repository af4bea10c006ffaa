"""Energy per metre against the gait input c on each terrain group (paper, fig. 11).

For each c, the production controller's motor commands come from its CLI
(``python -m amos control trace``, run as a subprocess: the emulator never
imports amos), drive the body on a uniform course of the group (with the sender's CTr trim,
as the board receives them), and the
energy per metre is paper eq. 1, E = I·V·t per metre: the mean simulated
current times 5 V times the time, over the distance walked, measured by
``emulator.energy.measure`` (the bench's measurement too): after the body's
warm-up, over whole CPG cycles (from the trace's own cpg0 column), so a
partial step does not bias the distance.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from dataclasses import asdict, dataclass

import numpy as np

from emulator import energy
from emulator.body import CONTROL_PERIOD_S, SUPPLY_V, Robot
from emulator.course import GROUPS, Course
from emulator.energy import WARMUP_S, steady_from
from emulator.errors import EmulatorError
from emulator.joints import MOTOR_KINDS, MOTOR_NAMES, command_to_degrees
from emulator.progress import progress

TRACE_COLUMNS = ("step", "cpg0", "cpg1", "pcpg0", "pcpg1", *MOTOR_NAMES)
DEFAULT_C = "0.02:0.20:0.01"
#: Steps the controller runs before its commands are used (its start-up transient).
SETTLE_STEPS = 200
#: The sender adds this to every CTr command before clipping (reference §3), so
#: the board (and this sweep) sees the servos where the robot's bytes put them.
CTR_TRIM = -0.1
_CTR = np.array([k == "CTr" for k in MOTOR_KINDS])


class SweepError(EmulatorError):
    """The sweep could not get a gait or measure a point."""


@dataclass(frozen=True)
class Point:
    c: float
    energy_J_per_m: float | None  # None when the robot did not move forward
    speed_m_s: float


@dataclass(frozen=True)
class Trace:
    """A controller trace: cpg0 (N,) float64 and commands (N, 19) float64 in [-1, 1]."""

    cpg0: np.ndarray
    commands: np.ndarray


def parse_trace(text: str) -> Trace:
    """Parse the controller's trace CSV (header step,cpg0,cpg1,pcpg0,pcpg1,TR0..BJ)."""
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines or tuple(h.strip() for h in lines[0].split(",")) != TRACE_COLUMNS:
        raise SweepError("controller trace has an unexpected header; expected " + ",".join(TRACE_COLUMNS))
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split(",")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise SweepError(f"controller trace line {number} is not numeric") from None
        if len(values) != len(TRACE_COLUMNS) or not all(math.isfinite(v) for v in values):
            raise SweepError(f"controller trace line {number} needs {len(TRACE_COLUMNS)} finite numbers")
        rows.append(values)
    if not rows:
        raise SweepError("controller trace has no rows")
    data = np.array(rows)
    commands = data[:, 5:]
    if np.any(np.abs(commands) > 1.0 + 1e-9):
        raise SweepError("controller trace has motor commands outside [-1, 1]")
    return Trace(cpg0=data[:, 1], commands=commands)


def controller_trace(c: float, steps: int, walk: str = "forward") -> Trace:
    """Run the production controller's CLI for `steps` steps at input c."""
    cmd = [sys.executable, "-m", "amos", "control", "trace", "--c", f"{c:.6g}", "--steps", str(steps), "--walk", walk]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SweepError(f"cannot run the controller ({' '.join(cmd[1:])}): {exc}") from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise SweepError(f"the controller ({' '.join(cmd[1:])}) failed: {last}")
    return parse_trace(done.stdout)


def board_degrees(commands: np.ndarray) -> np.ndarray:
    """Servo angles (N, 19) the board gets for commands (N, 19): CTr trimmed, clipped, mapped."""
    trimmed = np.clip(np.asarray(commands, dtype=np.float64) + np.where(_CTR, CTR_TRIM, 0.0), -1.0, 1.0)
    return command_to_degrees(trimmed)


def cycle_starts(cpg0: np.ndarray) -> np.ndarray:
    """Indices (K,) int where cpg0 crosses zero upwards: the starts of CPG cycles."""
    return np.flatnonzero((cpg0[:-1] < 0.0) & (cpg0[1:] >= 0.0)) + 1


def walk(trace: Trace, course: Course, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Drive the body with the trace: per-step current (N,) A and position (N + 1,) m at each step's start."""
    robot = Robot(course, seed=seed)
    angles = board_degrees(trace.commands)
    energy = np.empty(len(angles) + 1)
    x = np.empty(len(angles) + 1)
    energy[0], x[0] = robot.state.energy_J, robot.state.x_m
    for i in range(len(angles)):
        robot.set_targets(angles[i])
        robot.step(CONTROL_PERIOD_S)
        state = robot.state
        energy[i + 1], x[i + 1] = state.energy_J, state.x_m
    return np.diff(energy) / (SUPPLY_V * CONTROL_PERIOD_S), x


def measure(trace: Trace, course: Course, seed: int = 0) -> tuple[float | None, float]:
    """(energy J/m or None, speed m/s) of walking the trace on a course (emulator.energy.measure).

    The trace's controller has already run (SETTLE_STEPS), so only the body's warm-up is skipped.
    """
    starts = cycle_starts(trace.cpg0)
    first = steady_from(0, commands_settled=True)
    stop = int(starts[-1]) if len(starts) else 0
    current, x = walk(Trace(trace.cpg0[:stop], trace.commands[:stop]), course, seed)
    m = energy.measure(current, x, starts, first, stop)
    if m.energy_J_per_m is None and m.cycles < energy.MIN_CYCLES:
        raise SweepError(f"the trace is too short to measure: {m.reason}; use more seconds")
    return m.energy_J_per_m, (m.distance_m / m.seconds if m.seconds > 0 else 0.0)


def parse_c_range(text: str) -> list[float]:
    """c values from "START:STOP:STEP" (inclusive), "A,B,C" or one number."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            count = int(math.floor((stop - start) / step + 1e-6)) + 1
            values = [round(start + i * step, 6) for i in range(count)]
        else:
            values = [float(p) for p in text.split(",")]
    except ValueError:
        raise SweepError(f"--c must be START:STOP:STEP, a comma list or a number, got {text!r}") from None
    if not values or not all(math.isfinite(v) and 0.0 < v < 1.0 for v in values):
        raise SweepError(f"--c values must lie in (0, 1), got {text!r}")
    return values


def sweep(group: str, cs: list[float], seconds: float = 24.0, seed: int = 0) -> dict:
    """The sweep result: {"group", "points": [{"c", "energy_J_per_m", "speed_m_s"}], "best_c"}."""
    if group not in GROUPS:
        raise SweepError(f"unknown terrain group {group!r}; valid groups: {', '.join(GROUPS)}")
    course = Course.uniform(group)
    steps = SETTLE_STEPS + int(math.ceil((WARMUP_S + seconds) / CONTROL_PERIOD_S))
    points = []
    for c in progress(cs, f"sweep {group}"):
        trace = controller_trace(c, steps)
        settled = Trace(trace.cpg0[SETTLE_STEPS:], trace.commands[SETTLE_STEPS:])
        energy, speed = measure(settled, course, seed)
        points.append(Point(c, None if energy is None else round(energy, 3), round(speed, 5)))
    scored = [p for p in points if p.energy_J_per_m is not None]
    best = min(scored, key=lambda p: p.energy_J_per_m).c if scored else None
    return {"group": group, "points": [asdict(p) for p in points], "best_c": best}


def plot(results: list[dict], path: str) -> None:
    """Energy per metre against c, one line per group, saved as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for result in results:
        cs = [p["c"] for p in result["points"] if p["energy_J_per_m"] is not None]
        es = [p["energy_J_per_m"] for p in result["points"] if p["energy_J_per_m"] is not None]
        (line,) = ax.plot(cs, es, marker="o", label=f"{result['group']} (best c = {result['best_c']})")
        if result["best_c"] is not None:
            best = next(p for p in result["points"] if p["c"] == result["best_c"])
            ax.plot([best["c"]], [best["energy_J_per_m"]], marker="*", markersize=14, color=line.get_color())
    ax.set_xlabel("control input c")
    ax.set_ylabel("energy per metre (J/m)")
    ax.set_yscale("log")
    ax.set_title("Emulator: energy per metre vs gait (cf. paper fig. 11)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise SweepError(f"--seconds must be positive, got {args.seconds}")
    result = sweep(args.group, parse_c_range(args.c), args.seconds, args.seed)
    if args.plot:
        plot([result], args.plot)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"group {result['group']}: best c = {result['best_c']}")
        for p in result["points"]:
            energy = "   n/a" if p["energy_J_per_m"] is None else f"{p['energy_J_per_m']:8.1f}"
            print(f"  c={p['c']:.2f}  {energy} J/m  {p['speed_m_s']:.4f} m/s")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sweep", help="energy per metre against c on a terrain group")
    parser.add_argument("--group", required=True, choices=tuple(GROUPS), help="terrain group")
    parser.add_argument("--c", default=DEFAULT_C, help=f"c values, START:STOP:STEP or a list (default {DEFAULT_C})")
    parser.add_argument("--seconds", type=float, default=24.0, help="simulated seconds per point after warm-up")
    parser.add_argument("--seed", type=int, default=0, help="ground seed (rough ground)")
    parser.add_argument("--plot", metavar="FILE.png", help="also plot energy per metre against c")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=_run)
