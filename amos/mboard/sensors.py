"""Sensor replies: 33 bytes → raw channels and named, scaled sensors (reference §3).

Reply: channels 1..32 as unsigned bytes, then 0x00 as sync. Channel bytes are
raw ADC values and may themselves be 0x00.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amos.mboard.codec import SYNC
from amos.mboard.errors import ProtocolError

N_CHANNELS = 32
#: 32 channel bytes and the sync byte.
REPLY_LEN = N_CHANNELS + 1

# Every scaled sensor is value = clip((x − offset) / scale, low, high) with
# x = channel byte (reference table); rows: (channel, offset, scale, low, high).
_INF = np.inf
_FOOT = [(13, 15, 75), (11, 60, 60), (9, 30, 80), (14, 40, 60), (12, 30, 100), (10, 40, 70)]
_IR = [(27, 1, 79), (28, 5, 50), (30, 1, 54), (25, 1, 79), (26, 1, 79), (18, 1, 54)]
# Ultrasonic: "if either < 132, both (x − 132)/(1 − 132), else both 0; clip ≥ 0".
# Without the condition the clip already gives 0 for x ≥ 132, so one rule does.
_ROWS = (
    [(ch, off, sc, 0.0, 1.0) for ch, off, sc in _FOOT]  # leg order R0 R1 R2 L0 L1 L2
    + [(ch, off, sc, 0.0, 1.0) for ch, off, sc in _IR]  # leg order
    + [(1, 132, 1 - 132, 0.0, _INF), (2, 132, 1 - 132, 0.0, _INF)]  # right, left
    + [(ch, 1, 249, -_INF, _INF) for ch in (15, 23, 32)]  # LDR right, middle, left
    + [(7, 0, 1, -_INF, _INF), (8, 0, 1, -_INF, _INF)]  # inclinometer y, x
)
_CH = np.array([r[0] - 1 for r in _ROWS], dtype=np.intp)
_OFF, _SCALE, _LOW, _HIGH = (np.array([r[k] for r in _ROWS], dtype=np.float64) for k in range(1, 5))
_CURRENT_CH = 29 - 1


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One decoded sensor reply; arrays are read-only.

    raw: (32,) uint8, channel k at index k − 1.
    foot: (6,) float64 in leg order R0 R1 R2 L0 L1 L2, [0, 1], 1 = on ground.
    ir: (6,) float64 in leg order, [0, 1].
    ultrasonic: (2,) float64 (right, left), ≥ 0 (0 = nothing near).
    ldr: (3,) float64 (right, middle, left), (x − 1)/249.
    inclinometer: (2,) float64 (y, x), raw bytes (not fitted on the robot).
    The free 5 V input (channel 24) and unmapped channels are only in raw.
    current_A: motor current in amperes (Zap 25).
    """

    raw: np.ndarray
    foot: np.ndarray
    ir: np.ndarray
    ultrasonic: np.ndarray
    ldr: np.ndarray
    inclinometer: np.ndarray
    current_A: float

    @property
    def power_W(self) -> float:
        """Electrical power at the 5 V rail, I·5 V."""
        return self.current_A * 5.0


def decode_reply(frame: bytes) -> SensorReading:
    """Decode one 33-byte reply; ProtocolError on a wrong length or sync byte."""
    if len(frame) != REPLY_LEN:
        raise ProtocolError(f"sensor reply must be {REPLY_LEN} bytes, got {len(frame)}")
    if frame[-1] != SYNC:
        raise ProtocolError(f"sensor reply ends with 0x{frame[-1]:02x}, expected sync 0x00")
    raw = np.frombuffer(bytes(frame), dtype=np.uint8, count=N_CHANNELS)
    v = (raw[_CH] - _OFF) / _SCALE
    np.minimum(np.maximum(v, _LOW, out=v), _HIGH, out=v)
    v.flags.writeable = False  # the fields below are read-only views of v
    return SensorReading(
        raw=raw,
        foot=v[0:6],
        ir=v[6:12],
        ultrasonic=v[12:14],
        ldr=v[14:17],
        inclinometer=v[17:19],
        current_A=(int(raw[_CURRENT_CH]) * 5.0 / 256.0 - 2.5) / 0.037,
    )
