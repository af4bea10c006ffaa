"""The robot's joints as the board side sees them: names, command ↔ angle, limits.

Written from the reference (amos2.md, section 2) independently of `amos`, so
the production side's joint map and this one check each other.
"""

from __future__ import annotations

import numpy as np

#: The 19 servos in the order used everywhere in the project.
MOTOR_NAMES: tuple[str, ...] = (
    "TR0", "TR1", "TR2", "TL0", "TL1", "TL2",
    "CR0", "CR1", "CR2", "CL0", "CL1", "CL2",
    "FR0", "FR1", "FR2", "FL0", "FL1", "FL2",
    "BJ",
)
#: The six legs: right front, middle, hind; left front, middle, hind.
LEG_NAMES: tuple[str, ...] = ("R0", "R1", "R2", "L0", "L1", "L2")


def leg_motor_indices(leg: str) -> tuple[int, int, int]:
    """Indices into MOTOR_NAMES of a leg's (TC, CTr, FTi) servos."""
    side, pos = leg[0], leg[1]
    return (
        MOTOR_NAMES.index(f"T{side}{pos}"),
        MOTOR_NAMES.index(f"C{side}{pos}"),
        MOTOR_NAMES.index(f"F{side}{pos}"),
    )


def _kind(name: str) -> str:
    if name == "BJ":
        return "BJ"
    if name[0] == "C":
        return "CTr"
    if name[0] == "F":
        return "FTi"
    return {"0": "TC front", "1": "TC middle", "2": "TC hind"}[name[2]]


#: Joint kind of each servo ("TC front", "TC middle", "TC hind", "CTr", "FTi", "BJ").
MOTOR_KINDS: tuple[str, ...] = tuple(_kind(n) for n in MOTOR_NAMES)

# deg = scale * m + offset (reference table "command ↔ angle").
_SCALE = {"TC front": 70.0, "TC middle": 60.0, "TC hind": 70.0, "CTr": 75.0, "FTi": 55.0, "BJ": 45.0}
_OFFSET = {"TC front": 0.0, "TC middle": 0.0, "TC hind": 0.0, "CTr": 0.0, "FTi": -75.0, "BJ": 0.0}
#: Simulator joint limits in degrees, (low, high). FTi uses the sign of
#: deg = 55·m − 75 (the reference's 20°..130° flexion, negated).
_LIMITS = {
    "TC front": (-70.0, 70.0), "TC middle": (-60.0, 60.0), "TC hind": (-70.0, 70.0),
    "CTr": (-75.0, 75.0), "FTi": (-130.0, -20.0), "BJ": (-45.0, 45.0),
}

SCALE_DEG = np.array([_SCALE[k] for k in MOTOR_KINDS])
OFFSET_DEG = np.array([_OFFSET[k] for k in MOTOR_KINDS])
#: shape (19, 2): low and high joint limit of each servo, degrees.
LIMITS_DEG = np.array([_LIMITS[k] for k in MOTOR_KINDS])


def command_to_degrees(commands: np.ndarray) -> np.ndarray:
    """Joint angles (19,) float64 in degrees from motor commands (19,) in [-1, 1]."""
    return SCALE_DEG * np.asarray(commands, dtype=np.float64) + OFFSET_DEG


def degrees_to_command(degrees: np.ndarray) -> np.ndarray:
    """Motor commands (19,) float64 from joint angles (19,) in degrees (not clipped)."""
    return (np.asarray(degrees, dtype=np.float64) - OFFSET_DEG) / SCALE_DEG
