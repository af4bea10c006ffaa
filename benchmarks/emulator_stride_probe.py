"""Where the body's stride comes from: per-leg duty, stroke and foot slip on one ground.

For one c and terrain group this walks the controller's trace (as
``amos-emulator sweep`` does) and reports, per leg and per CPG cycle, from
the body's public state every control period: the fraction of the cycle the
foot carries load (ground force above the contact plunger's PLUNGER_N), the
foot's stroke relative to the torso while loaded, how far the loaded foot
slides over the ground, and how far the torso moves while that foot is
loaded. Run: ``.venv/bin/python benchmarks/emulator_stride_probe.py 0.17 stiff``.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from emulator.body import CONTROL_PERIOD_S, PLUNGER_N, Robot, leg_kinematics
from emulator.course import Course
from emulator.joints import LEG_NAMES
from emulator.sweep import SETTLE_STEPS, WARMUP_S, board_degrees, controller_trace, cycle_starts


def probe(c: float, group: str, seconds: float = 12.0) -> dict:
    """Per-leg duty, loaded stroke (m/cycle), loaded slip (m/cycle) and torso travel while loaded."""
    steps = SETTLE_STEPS + int(math.ceil((WARMUP_S + seconds) / CONTROL_PERIOD_S))
    trace = controller_trace(c, steps)
    cpg0, angles = trace.cpg0[SETTLE_STEPS:], board_degrees(trace.commands[SETTLE_STEPS:])
    starts = cycle_starts(cpg0)
    starts = starts[starts * CONTROL_PERIOD_S >= WARMUP_S]
    if len(starts) < 2:
        raise SystemExit("the run is too short for two CPG cycles after the warm-up; use more --seconds")
    first, last = int(starts[0]), int(starts[-1])
    robot = Robot(Course.uniform(group))
    duty, stroke, slip, travel = (np.zeros(6) for _ in range(4))
    prev = None
    x_first = 0.0
    for i in range(last):
        robot.set_targets(angles[i])
        robot.step(CONTROL_PERIOD_S)
        state = robot.state
        feet, _ = leg_kinematics(state.joint_deg)
        pitch = math.radians(state.pitch_deg)
        rel = feet[:, 0] * math.cos(pitch) - feet[:, 1] * math.sin(pitch)  # foot x from the torso, world frame
        loaded = state.foot_force_N > PLUNGER_N
        if i >= first and prev is not None:
            both = loaded & prev[2]
            duty += loaded
            stroke[both] -= (rel - prev[1])[both]
            slip[both] += ((state.x_m + rel) - (prev[0] + prev[1]))[both]
            travel[both] += state.x_m - prev[0]
        prev = (state.x_m, rel, loaded)
        if i == first:
            x_first = state.x_m
    cycles = len(starts) - 1
    return {
        "c": c, "group": group, "cycles": cycles,
        "stride_m": round((robot.state.x_m - x_first) / cycles, 4),
        "legs": LEG_NAMES,
        "duty": np.round(duty / (last - first), 3).tolist(),
        "loaded_stroke_m": np.round(stroke / cycles, 4).tolist(),
        "loaded_slip_m": np.round(slip / cycles, 4).tolist(),
        "torso_travel_while_loaded_m": np.round(travel / cycles, 4).tolist(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("c", type=float)
    parser.add_argument("group")
    parser.add_argument("--seconds", type=float, default=12.0)
    args = parser.parse_args()
    print(json.dumps(probe(args.c, args.group, args.seconds)))


if __name__ == "__main__":
    main()
