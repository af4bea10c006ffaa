"""Motor frames and the sensor request: commands ↔ bytes, no I/O (reference §3).

Motor frame (34 bytes): ``0x01``, one position byte for each servo port 1..32,
``0x00``. A motor's byte is ``int(((m + 1)/2)·(max − min) + min)`` with its
calibrated bytes ``min`` (m = −1) and ``max`` (m = +1); CTr commands get −0.1
first, then every command is clipped to [−1, 1]. The arithmetic is float64 in
exactly that order, so a command whose exact byte value is an integer can land
one byte lower (0.6 on a CTr gives 0.49999999999999994): the same truncation a
C driver with doubles makes. Calibrated bytes are ≥ 1, so 0x00 only ends a frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amos.mboard.errors import ProtocolError
from amos.mboard.ports import CTR_OFFSET, MOTOR_PORTS, N_MOTORS, N_PORTS, UNUSED_PORT_BYTE

MOTOR_FRAME_START = 0x01
SENSOR_REQUEST_START = 0x02
#: Last byte of every frame and reply.
SYNC = 0x00
#: Start byte, 32 port bytes, sync.
MOTOR_FRAME_LEN = 1 + N_PORTS + 1
#: Asks the board for one sensor reply.
SENSOR_REQUEST = bytes((SENSOR_REQUEST_START, SYNC))

_MIN = np.array([p.byte_at_minus1 for p in MOTOR_PORTS], dtype=np.float64)
_SPAN = np.array([p.byte_at_plus1 - p.byte_at_minus1 for p in MOTOR_PORTS], dtype=np.float64)
_OFFSET = np.array([CTR_OFFSET if p.ctr else 0.0 for p in MOTOR_PORTS], dtype=np.float64)
#: Index of each motor's byte inside the 34-byte frame (port k sits at index k).
_FRAME_INDEX = np.array([p.port for p in MOTOR_PORTS], dtype=np.intp)
_TEMPLATE = np.full(MOTOR_FRAME_LEN, UNUSED_PORT_BYTE, dtype=np.uint8)
_TEMPLATE[0] = MOTOR_FRAME_START
_TEMPLATE[-1] = SYNC


@dataclass(frozen=True, slots=True)
class MotorFrame:
    """A decoded motor frame.

    positions: (32,) uint8, the byte for servo port k at index k − 1.
    commands: (19,) float64 in motor order, the commands that give these bytes:
    within one byte step (2/|max − min|) of the sent command after clipping,
    CTr with the −0.1 offset added back (a CTr command above 1.1 or below −0.9
    comes back as 1.1 or −0.9).
    """

    positions: np.ndarray
    commands: np.ndarray


def encode_motors(commands: np.ndarray) -> bytes:
    """34-byte motor frame for 19 commands (motor order, float64 (19,)).

    Out-of-range and infinite commands are clipped to [−1, 1]; NaN raises
    ProtocolError, since no byte means "unknown".
    """
    m = np.asarray(commands, dtype=np.float64)
    if m.shape != (N_MOTORS,):
        raise ProtocolError(f"expected {N_MOTORS} motor commands, got shape {m.shape}")
    if np.isnan(m).any():
        bad = [MOTOR_PORTS[i].name for i in np.flatnonzero(np.isnan(m))]
        raise ProtocolError(f"motor command is NaN for {', '.join(bad)}")
    m = np.clip(m + _OFFSET, -1.0, 1.0)
    frame = _TEMPLATE.copy()
    frame[_FRAME_INDEX] = np.trunc(((m + 1.0) / 2.0) * _SPAN + _MIN)
    return frame.tobytes()


def decode_motor_frame(frame: bytes) -> MotorFrame:
    """Port bytes and approximate commands of a 34-byte motor frame."""
    if len(frame) != MOTOR_FRAME_LEN:
        raise ProtocolError(f"motor frame must be {MOTOR_FRAME_LEN} bytes, got {len(frame)}")
    data = np.frombuffer(bytes(frame), dtype=np.uint8)
    if data[0] != MOTOR_FRAME_START:
        raise ProtocolError(f"motor frame starts with 0x{data[0]:02x}, expected 0x01")
    if data[-1] != SYNC:
        raise ProtocolError(f"motor frame ends with 0x{data[-1]:02x}, expected 0x00")
    positions = data[1:-1].copy()
    if not positions.all():
        port = int(np.flatnonzero(positions == 0)[0]) + 1
        raise ProtocolError(f"motor frame has 0x00 on port {port}; position bytes are ≥ 1")
    m = 2.0 * (positions[_FRAME_INDEX - 1] - _MIN) / _SPAN - 1.0
    commands = np.clip(m, -1.0, 1.0) - _OFFSET
    positions.flags.writeable = False
    commands.flags.writeable = False
    return MotorFrame(positions=positions, commands=commands)
