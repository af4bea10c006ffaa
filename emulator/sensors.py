"""Sensor channels as the real board sends them: physical values → raw bytes.

Each channel inverts the reference's scaling (amos2.md, section 3, "Sensor
channels and scaling"), so the production side's decoding turns the bytes
back into the simulated values. Values the body model does not simulate
(ultrasonic, IR, LDR, free inputs) get plausible constants for an open
course. A ±1-byte noise, seeded per (seed, step), makes the channels look
like ADC readings while keeping every reply a pure function of the step.
Channel bytes are kept in 1..255 so only the sync byte is 0x00.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from emulator.joints import LEG_NAMES
from emulator.stepnoise import StepNoise

N_CHANNELS = 32

#: Force on a foot that reads as a full contact (f = 1): the foot's contact
#: plunger is fully pressed (emulator.body.PLUNGER_N). The controller calls a
#: foot down from f ≥ 0.05, the bench from f ≥ 0.5. Inferred, not from the robot.
FOOT_FULL_SCALE_N = 3.0
#: Foot channel (1-based) and its scaling f = (x − offset)/span, per leg.
FOOT_CHANNELS: dict[str, tuple[int, float, float]] = {
    "R2": (9, 30.0, 80.0), "L2": (10, 40.0, 70.0), "R1": (11, 60.0, 60.0),
    "L1": (12, 30.0, 100.0), "R0": (13, 15.0, 75.0), "L0": (14, 40.0, 60.0),
}
#: Current (Zap 25): I = (x·5/256 − 2.5)/0.037.
CURRENT_CHANNEL = 29
CURRENT_A_PER_V = 1 / 0.037
#: Inclinometer y (pitch) and x (roll); raw on the robot, so the scale is ours.
INCLINE_Y_CHANNEL, INCLINE_X_CHANNEL = 7, 8
INCLINE_BYTES_PER_DEG = 2.0
#: Ultrasonic front right, left: ≥ 132 means nothing in range.
ULTRASONIC_CHANNELS = (1, 2)
ULTRASONIC_CLEAR = 200
#: IR channel and its resting byte (a little above the scaling's zero: the ground).
IR_CHANNELS: dict[str, tuple[int, int]] = {
    "L2": (18, 3), "L0": (25, 3), "L1": (26, 3), "R0": (27, 3), "R1": (28, 8), "R2": (30, 3),
}
#: LDR right, middle, left: daylight.
LDR_CHANNELS = (15, 23, 32)
LDR_DAYLIGHT = 180
#: Free 5 V input: tied high.
FREE_5V_CHANNEL = 24
#: Channels wired to nothing read the bottom of the scale.
UNCONNECTED_BYTE = 1


@dataclass(frozen=True)
class SensorReply:
    """The physical values the board measures (what `SensorEncoder` encodes)."""

    step: int
    foot_force_N: np.ndarray  # (6,) float64, LEG_NAMES order
    current_A: float
    pitch_deg: float


def current_to_byte(current_a: float) -> int:
    """Raw current byte for a current in amperes (the Zap 25 scaling inverted)."""
    volts = float(current_a) / CURRENT_A_PER_V + 2.5
    return min(max(round(volts * 256 / 5), 1), 255)


class SensorEncoder:
    """Turns a `SensorReply` into the 32 channel bytes of a reply.

    On plain floats (on 32 values numpy's per-call cost was most of the work):
    the same IEEE operations, so the same bytes; Python's round() is
    np.rint's round half to even. A non-finite value goes through numpy as
    before.
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        base = [float(UNCONNECTED_BYTE)] * N_CHANNELS
        noisy = [False] * N_CHANNELS
        for ch in ULTRASONIC_CHANNELS:
            base[ch - 1], noisy[ch - 1] = float(ULTRASONIC_CLEAR), True
        for ch, rest in IR_CHANNELS.values():
            base[ch - 1], noisy[ch - 1] = float(rest), True
        for ch in LDR_CHANNELS:
            base[ch - 1], noisy[ch - 1] = float(LDR_DAYLIGHT), True
        base[FREE_5V_CHANNEL - 1] = 255.0
        for ch in (INCLINE_X_CHANNEL, INCLINE_Y_CHANNEL, CURRENT_CHANNEL):
            noisy[ch - 1] = True
        for ch, _, _ in FOOT_CHANNELS.values():
            noisy[ch - 1] = True
        self._base = base
        self._noisy = noisy
        self._foot_scaling = tuple((FOOT_CHANNELS[leg][0] - 1, *FOOT_CHANNELS[leg][1:]) for leg in LEG_NAMES)
        self._step_noise = StepNoise(seed)
        #: The noise of the last two steps drawn, oldest first.
        self._drawn: dict[int, list[int]] = {}

    def prepare(self, step: int) -> None:
        """Draw the noise of `step`'s reply now (e.g. while the host is busy); encode uses it then.
        A step's noise is drawn once, however often it is prepared or encoded."""
        self._noise_of(step)

    def _noise_of(self, step: int) -> list[int]:
        noise = self._drawn.get(step)
        if noise is None:
            noise = self._drawn[step] = self._noise(step)
            if len(self._drawn) > 2:
                del self._drawn[next(iter(self._drawn))]
        return noise

    def _noise(self, step: int) -> list[int]:
        """-1, 0 or +1 per channel: np.random.default_rng([seed, step]).integers(-1, 2, 32) on the noisy ones."""
        draws = self._step_noise.integers(step, N_CHANNELS)
        return [d if noisy else 0 for d, noisy in zip(draws, self._noisy)]

    def encode(self, reading: SensorReply) -> np.ndarray:
        """Channel bytes, shape (32,) uint8, channel k at index k − 1."""
        return np.frombuffer(self.channel_bytes(reading), dtype=np.uint8).copy()

    def channel_bytes(self, reading: SensorReply) -> bytes:
        """The 32 channel bytes (encode's, as bytes)."""
        raw = self._base.copy()
        force = np.asarray(reading.foot_force_N, dtype=np.float64).tolist()
        for (index, offset, span), f_n in zip(self._foot_scaling, force, strict=True):
            f = f_n / FOOT_FULL_SCALE_N
            f = 0.0 if 0.0 > f else f  # max(f, 0.0) and then min(f, 1.0), as the builtins decide (NaN stays)
            raw[index] = offset + span * (1.0 if 1.0 < f else f)
        raw[INCLINE_Y_CHANNEL - 1] = 128 + INCLINE_BYTES_PER_DEG * float(reading.pitch_deg)
        raw[INCLINE_X_CHANNEL - 1] = 128.0
        raw[CURRENT_CHANNEL - 1] = float(current_to_byte(reading.current_A))
        values = [r + n for r, n in zip(raw, self._noise_of(reading.step))]
        if not math.isfinite(sum(values)):
            return np.minimum(np.maximum(np.rint(np.array(values)), 1.0), 255.0).astype(np.uint8).tobytes()
        return bytes([v if v < 255 else 255 for v in [v if v > 1 else 1 for v in map(round, values)]])
