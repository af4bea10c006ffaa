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

# Channel numbers (1-based) in leg order R0 R1 R2 L0 L1 L2, with scaling
# value = (x − offset) / scale from the reference table.
_FOOT_CH = np.array([13, 11, 9, 14, 12, 10]) - 1
_FOOT_OFFSET = np.array([15.0, 60.0, 30.0, 40.0, 30.0, 40.0])
_FOOT_SCALE = np.array([75.0, 60.0, 80.0, 60.0, 100.0, 70.0])
_IR_CH = np.array([27, 28, 30, 25, 26, 18]) - 1
_IR_OFFSET = np.array([1.0, 5.0, 1.0, 1.0, 1.0, 1.0])
_IR_SCALE = np.array([79.0, 50.0, 54.0, 79.0, 79.0, 54.0])
_US_CH = np.array([1, 2]) - 1  # right, left
_LDR_CH = np.array([15, 23, 32]) - 1  # right, middle, left
_INCL_CH = np.array([7, 8]) - 1  # y, x
_CURRENT_CH = 29 - 1
#: Channel of the free 5 V input (raw only).
FREE_INPUT_CHANNEL = 24


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One decoded sensor reply; arrays are read-only.

    raw: (32,) uint8, channel k at index k − 1.
    foot: (6,) float64 in leg order R0 R1 R2 L0 L1 L2, [0, 1], 1 = on ground.
    ir: (6,) float64 in leg order, [0, 1].
    ultrasonic: (2,) float64 (right, left), ≥ 0 (0 = nothing near).
    ldr: (3,) float64 (right, middle, left), (x − 1)/249.
    inclinometer: (2,) float64 (y, x), raw bytes (not fitted on the robot).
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


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def decode_reply(frame: bytes) -> SensorReading:
    """Decode one 33-byte reply; ProtocolError on a wrong length or sync byte."""
    if len(frame) != REPLY_LEN:
        raise ProtocolError(f"sensor reply must be {REPLY_LEN} bytes, got {len(frame)}")
    if frame[-1] != SYNC:
        raise ProtocolError(f"sensor reply ends with 0x{frame[-1]:02x}, expected sync 0x00")
    raw = np.frombuffer(bytes(frame[:N_CHANNELS]), dtype=np.uint8)
    x = raw.astype(np.float64)
    # Reference: "if either < 132, both (x − 132)/(1 − 132), else both 0; clip ≥ 0".
    # Without the condition the clip already gives 0 for x ≥ 132, so one rule does.
    ultrasonic = np.maximum((x[_US_CH] - 132.0) / (1.0 - 132.0), 0.0)
    return SensorReading(
        raw=raw,
        foot=_frozen(np.clip((x[_FOOT_CH] - _FOOT_OFFSET) / _FOOT_SCALE, 0.0, 1.0)),
        ir=_frozen(np.clip((x[_IR_CH] - _IR_OFFSET) / _IR_SCALE, 0.0, 1.0)),
        ultrasonic=_frozen(ultrasonic),
        ldr=_frozen((x[_LDR_CH] - 1.0) / 249.0),
        inclinometer=_frozen(x[_INCL_CH]),
        current_A=(float(raw[_CURRENT_CH]) * 5.0 / 256.0 - 2.5) / 0.037,
    )


#: Preprocessed foot signal above which a leg counts as in swing.
FOOT_SWING_THRESHOLD = 0.9


def foot_contact_state(foot: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """The controller's foot-contact preprocessing for one step.

    foot: (6,) float64, scaled foot sensors (1 = on ground); previous: (6,)
    float64, this function's previous output (zeros at start).
    m = 1 − 2·foot, thresholded to +1 if m > 0.9 else −1, then
    o = tanh(5·m + 2·previous). Returns (6,) float64: ≈ −1 contact, ≈ +1 swing.
    """
    m = np.where(1.0 - 2.0 * np.asarray(foot, dtype=np.float64) > FOOT_SWING_THRESHOLD, 1.0, -1.0)
    return np.tanh(5.0 * m + 2.0 * np.asarray(previous, dtype=np.float64))
