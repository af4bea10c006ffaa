"""Safety: the standing posture, and when link failures must stop the legs."""

from __future__ import annotations

import numpy as np

from amos.capture import StopReason
from amos.control.joints import JOINT_MAPS, MOTOR_KINDS
from amos.mboard import LinkClosed, MBoardError


def standing_posture() -> np.ndarray:
    """Commands float64 (19,): all feet down and still, legs mid-range, backbone straight.

    TC and FTi sit at the middle of their walking ranges, CTr at 45° (the
    bottom of its walking range, where the stance puts it), BJ at 0°.
    """
    commands = []
    for kind in MOTOR_KINDS:
        joint = JOINT_MAPS[kind]
        lo, hi = joint.premotor
        commands.append(joint.command(lo if kind == "CTr" else (lo + hi) / 2))
    return np.array(commands, dtype=np.float64)


class LinkWatchdog:
    """Counts consecutive failed exchanges; says when the legs must stop.

    A closed port stops at once; timeouts and corrupt replies stop after
    ``max_failures`` in a row. A good exchange resets the count. ``stop`` is
    the StopReason of the last stop ``failed`` asked for.
    """

    def __init__(self, max_failures: int = 3) -> None:
        if max_failures < 1:
            raise ValueError(f"max_failures must be ≥ 1, got {max_failures}")
        self.max_failures = max_failures
        self.consecutive = 0
        self.total = 0
        self.stop: StopReason | None = None

    def ok(self) -> None:
        self.consecutive = 0

    def failed(self, error: MBoardError) -> str | None:
        """Record a failure; the reason to stop, or None to keep going."""
        self.consecutive += 1
        self.total += 1
        kind = type(error).__name__
        if isinstance(error, LinkClosed):
            self.stop = StopReason.LINK_CLOSED
            return f"link closed ({kind}): {error}"
        if self.consecutive >= self.max_failures:
            self.stop = StopReason.LINK_FAILURES
            return f"{self.consecutive} consecutive link failures, last {kind}: {error}"
        return None
