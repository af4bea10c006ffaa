"""Servo and leg names, and the control period, as used everywhere in the project."""

from __future__ import annotations

from amos.control.errors import ControlError

#: The 19 servos, in the order of every command array and CSV column.
MOTOR_NAMES: tuple[str, ...] = (
    "TR0", "TR1", "TR2", "TL0", "TL1", "TL2",
    "CR0", "CR1", "CR2", "CL0", "CL1", "CL2",
    "FR0", "FR1", "FR2", "FL0", "FL1", "FL2",
    "BJ",
)
#: The six legs: right front, middle, hind; left front, middle, hind.
LEG_NAMES: tuple[str, ...] = ("R0", "R1", "R2", "L0", "L1", "L2")
#: One controller step, seconds (about 26.8 Hz).
CONTROL_PERIOD_S: float = 0.0372
#: The same step in nanoseconds, the lockstep log-time unit (exact, unlike float seconds).
CONTROL_PERIOD_NS: int = 37_200_000


def leg_motor_indices(leg: str) -> tuple[int, int, int]:
    """Indices into MOTOR_NAMES of a leg's (TC, CTr, FTi) servos, e.g. "L1" → (4, 10, 16)."""
    if leg not in LEG_NAMES:
        raise ControlError(f"unknown leg {leg!r}; expected one of {', '.join(LEG_NAMES)}")
    side, pos = leg[0], leg[1]
    return (
        MOTOR_NAMES.index(f"T{side}{pos}"),
        MOTOR_NAMES.index(f"C{side}{pos}"),
        MOTOR_NAMES.index(f"F{side}{pos}"),
    )
