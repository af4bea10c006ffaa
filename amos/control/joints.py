"""Pre-motor value → joint angle → motor command, per the reference's joint table.

Each joint kind has a pre-motor range [xmin, xmax] that maps linearly onto
its walking range [ymin, ymax] in degrees, m = (x − xmin)/(xmax − xmin)·(ymax −
ymin) + ymin, and a command ↔ angle map deg = scale·command + offset (AMOS II
v2). Pre-motor values are clipped to their range first, so a joint never
leaves its walking range (the FTi gains of ±1.5 would otherwise overshoot).
Left and right legs use the same map; the board's calibration bytes mirror
the sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amos.control.errors import ControlError
from amos.control.names import MOTOR_NAMES


@dataclass(frozen=True)
class JointMap:
    """One joint kind's pre-motor range, walking range (degrees) and command ↔ angle map."""

    premotor: tuple[float, float]
    walking_deg: tuple[float, float]
    scale: float
    offset: float = 0.0

    def degrees(self, x: float) -> float:
        """Joint angle in degrees for pre-motor value x (clipped to the pre-motor range)."""
        lo, hi = self.premotor
        x = lo if x < lo else hi if x > hi else x
        y0, y1 = self.walking_deg
        return (x - lo) / (hi - lo) * (y1 - y0) + y0

    def command(self, x: float) -> float:
        """Motor command in [−1, 1] for pre-motor value x."""
        return (self.degrees(x) - self.offset) / self.scale

    def linear(self) -> tuple[float, float]:
        """(gain, bias) with command = gain·x + bias for x inside the pre-motor range."""
        lo, hi = self.premotor
        y0, y1 = self.walking_deg
        slope = (y1 - y0) / (hi - lo)
        return slope / self.scale, (y0 - slope * lo - self.offset) / self.scale


#: The reference table "Joint ranges (AMOS II v2) and command ↔ angle".
JOINT_MAPS: dict[str, JointMap] = {
    "TC front": JointMap((-0.91, 0.91), (0.0, 50.0), 70.0),
    "TC middle": JointMap((-0.91, 0.91), (-30.0, 20.0), 60.0),
    "TC hind": JointMap((-0.91, 0.91), (-60.0, -10.0), 70.0),
    "CTr": JointMap((-1.0, 0.96), (45.0, 75.0), 75.0),
    "FTi": JointMap((-1.0, 1.0), (-130.0, -120.0), 55.0, -75.0),
    "BJ": JointMap((-1.0, 1.0), (-45.0, 45.0), 45.0),
}


def motor_kind(name: str) -> str:
    """Joint kind of a servo name: "TC front|middle|hind", "CTr", "FTi" or "BJ"."""
    if name == "BJ":
        return "BJ"
    if name[0] == "C":
        return "CTr"
    if name[0] == "F":
        return "FTi"
    return {"0": "TC front", "1": "TC middle", "2": "TC hind"}[name[2]]


#: Joint kind of each servo, in MOTOR_NAMES order.
MOTOR_KINDS: tuple[str, ...] = tuple(motor_kind(n) for n in MOTOR_NAMES)
_SCALE = np.array([JOINT_MAPS[k].scale for k in MOTOR_KINDS], dtype=np.float64)
_OFFSET = np.array([JOINT_MAPS[k].offset for k in MOTOR_KINDS], dtype=np.float64)


def commands_to_degrees(commands: np.ndarray) -> np.ndarray:
    """Joint angles in degrees from motor commands.

    commands: float array (..., 19) in MOTOR_NAMES order; returns float64 (..., 19).
    """
    commands = np.asarray(commands, dtype=np.float64)
    if commands.shape[-1:] != (len(MOTOR_NAMES),):
        raise ControlError(f"commands must have shape (..., 19), got {commands.shape}")
    return _SCALE * commands + _OFFSET
