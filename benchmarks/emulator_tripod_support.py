"""How the controller's fast gaits stand on their feet, from its commands alone (no physics).

For each c this runs the production controller (`python -m amos control
trace`), puts its servo angles through the emulator's leg kinematics and, per
control step over whole CPG cycles, counts the feet that are down (within 4 mm
of their lowest point) and how the weight would be shared among them on a
rigid torso in 3-D: loads a + b·x + d·y, balanced in pitch and roll, with the
feet FOOT_Y_M left and right of the long axis (negative loads dropped). It
reports the fewest feet down, the fraction of steps with only three, the
fraction in which one foot carries at least 45 % of the weight (the lone middle
leg of a tripod: about 22 N, which the CTr servo holds at about 0.12 m, close
to its 2.9 N·m stall torque) and the stance feet's mean and median stroke
speeds: the body's speed if it moved at the mean of their strokes (legs
compliant along the stroke) or at their median (stiff legs, equal loads:
as many feet slip forward as backward).

    .venv/bin/python benchmarks/emulator_tripod_support.py [--c 0.15,0.16,...]
"""

from __future__ import annotations

import argparse

import numpy as np

from emulator.body import CONTROL_PERIOD_S, leg_kinematics
from emulator.sweep import SETTLE_STEPS, board_degrees, controller_trace, cycle_starts, parse_c_range

FOOT_Y_M = 0.2 * np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])  # LEG_NAMES order: right legs at −y
DOWN_M = 0.004
LONE_SHARE = 0.45


def shares(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Weight shares (N,) of feet at x, y on a rigid torso, balanced in pitch and roll."""
    active = np.ones(len(x), dtype=bool)
    while active.sum() >= 3:
        design = np.stack([np.ones(active.sum()), x[active], y[active]], axis=1)
        coef = np.linalg.lstsq(design.T @ design, [1.0, 0.0, 0.0], rcond=None)[0]
        share = design @ coef
        if np.all(share >= 0):
            out = np.zeros(len(x))
            out[active] = share
            return out
        active[np.flatnonzero(active)[share < 0]] = False
    return np.where(active, 1.0 / max(active.sum(), 1), 0.0)


def support(c: float, cycles: int = 8) -> dict:
    trace = controller_trace(c, SETTLE_STEPS + 200 + int(cycles * 110))
    angles = board_degrees(trace.commands[SETTLE_STEPS:])
    starts = cycle_starts(trace.cpg0[SETTLE_STEPS:])
    starts = starts[starts >= 100][: cycles + 1]
    first, last = int(starts[0]), int(starts[-1])
    feet = np.array([leg_kinematics(a)[0] for a in angles])
    x, z = feet[:, :, 0], feet[:, :, 1]
    down = z - z.min(axis=0) < DOWN_M
    stroke = -np.diff(x, axis=0) / CONTROL_PERIOD_S
    counts, lone, speeds, medians = [], [], [], []
    for i in range(first, last):
        d = down[i]
        counts.append(int(d.sum()))
        lone.append(d.sum() >= 3 and shares(x[i][d], FOOT_Y_M[d]).max() >= LONE_SHARE)
        both = d & down[i + 1]
        if both.any():
            stance = stroke[i][both]
            speeds.append(float(stance.mean()))
            medians.append(float(np.median(stance)))
    counts = np.array(counts)
    return {
        "c": c, "period_steps": round((last - first) / (len(starts) - 1), 2),
        "fewest_feet_down": int(counts.min()), "three_feet_fraction": round(float(np.mean(counts <= 3)), 3),
        "lone_leg_fraction": round(float(np.mean(lone)), 3), "mean_stroke_speed_m_s": round(float(np.mean(speeds)), 4),
        "median_stroke_speed_m_s": round(float(np.mean(medians)), 4),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--c", default="0.04,0.06,0.10,0.14,0.15,0.16,0.17,0.18,0.19,0.20")
    args = parser.parse_args()
    print("| c | period (steps) | fewest feet down | steps on 3 feet | steps with one foot ≥ 45 % of the weight "
          "| mean stroke speed (m/s) | median stroke speed (m/s) |")
    print("|---|---|---|---|---|---|---|")
    for c in parse_c_range(args.c):
        r = support(c)
        print(f"| {c:.2f} | {r['period_steps']} | {r['fewest_feet_down']} | {r['three_feet_fraction']:.0%} "
              f"| {r['lone_leg_fraction']:.0%} | {r['mean_stroke_speed_m_s']:.3f} | {r['median_stroke_speed_m_s']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
