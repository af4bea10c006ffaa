"""The board's wiring: which servo port drives which joint, and byte ↔ command.

Written from the reference table "Motor → port, calibration bytes" (amos2.md,
section 3) independently of the production side, so a mismatch between the
two shows up as a wrong posture rather than as two identical bugs.

The sender encodes position = int(((m + 1)/2)·(max − min) + min) (truncated
toward zero); the board inverts that. A servo goes where its byte says: the
sender's −0.1 CTr trim is already inside the byte, so the board does not undo
it.
"""

from __future__ import annotations

import numpy as np

from emulator.joints import MOTOR_NAMES, command_to_degrees

#: Servo ports of the board (1..32); a motor frame carries one byte per port.
N_PORTS = 32
#: Byte the sender puts on ports no servo is wired to.
UNUSED_PORT_BYTE = 128

# motor: (port, byte at m = -1, byte at m = +1)
_TABLE: dict[str, tuple[int, int, int]] = {
    "TR0": (22, 243, 6), "TR1": (26, 243, 6), "TR2": (12, 243, 6),
    "TL0": (21, 9, 243), "TL1": (29, 9, 243), "TL2": (11, 9, 243),
    "CR0": (23, 6, 250), "CR1": (30, 250, 6), "CR2": (13, 250, 6),
    "CL0": (19, 250, 6), "CL1": (28, 6, 250), "CL2": (9, 6, 250),
    "FR0": (24, 180, 10), "FR1": (25, 61, 241), "FR2": (14, 60, 243),
    "FL0": (20, 75, 245), "FL1": (27, 186, 7), "FL2": (10, 189, 6),
    "BJ": (1, 250, 1),
}

#: shape (19,) int: servo port (1..32) of each motor, in MOTOR_NAMES order.
PORTS = np.array([_TABLE[n][0] for n in MOTOR_NAMES], dtype=np.int64)
#: shape (19,) float64: calibrated byte at m = -1.
BYTE_AT_MINUS = np.array([_TABLE[n][1] for n in MOTOR_NAMES], dtype=np.float64)
#: shape (19,) float64: calibrated byte at m = +1.
BYTE_AT_PLUS = np.array([_TABLE[n][2] for n in MOTOR_NAMES], dtype=np.float64)


def positions_of(frame_ports: bytes | np.ndarray) -> np.ndarray:
    """Position bytes (19,) int64 of the motors from the 32 port bytes of a frame."""
    ports = np.frombuffer(bytes(frame_ports), dtype=np.uint8)
    if ports.shape != (N_PORTS,):
        raise ValueError(f"a motor frame carries {N_PORTS} port bytes, got {ports.size}")
    return ports[PORTS - 1].astype(np.int64)


def bytes_to_commands(frame_ports: bytes | np.ndarray) -> np.ndarray:
    """Motor commands (19,) float64 in [-1, 1] from the 32 port bytes of a frame.

    The sender truncates, so byte p stands for the values in [p, p + 1); the
    board takes the middle, p + 0.5, and clips to the calibrated range.
    """
    return _positions_to_commands(positions_of(frame_ports))


def _positions_to_commands(positions: np.ndarray) -> np.ndarray:
    """Commands from position bytes (..., 19) int64: the middle of each byte's range, clipped."""
    p = positions.astype(np.float64) + 0.5
    m = 2.0 * (p - BYTE_AT_MINUS) / (BYTE_AT_PLUS - BYTE_AT_MINUS) - 1.0
    return np.clip(m, -1.0, 1.0)


def bytes_to_degrees(frame_ports: bytes | np.ndarray) -> np.ndarray:
    """Joint target angles (19,) float64 in degrees from the 32 port bytes of a frame."""
    return command_to_degrees(bytes_to_commands(frame_ports))


#: Per motor (MOTOR_NAMES order), its port's index in a frame and the angle of each of the 256 bytes:
#: bytes_to_degrees of every byte at once (elementwise, so the same floats).
_DEGREES_OF_BYTE: tuple[tuple[int, tuple[float, ...]], ...] = tuple(
    (int(port) - 1, tuple(column)) for port, column in zip(
        PORTS, command_to_degrees(_positions_to_commands(
            np.repeat(np.arange(256, dtype=np.int64)[:, None], len(MOTOR_NAMES), axis=1))).T.tolist()))


def degrees_of_ports(frame_ports: bytes) -> list[float]:
    """bytes_to_degrees(frame_ports) as a list, from a table: what the board does once per frame."""
    if len(frame_ports) != N_PORTS:
        raise ValueError(f"a motor frame carries {N_PORTS} port bytes, got {len(frame_ports)}")
    return [angles[frame_ports[index]] for index, angles in _DEGREES_OF_BYTE]


def commands_to_ports(commands: np.ndarray) -> bytes:
    """The 32 port bytes a sender puts in a frame for commands (19,) in [-1, 1].

    The sender side's encoding (without the CTr trim), for tests and tools
    that drive the board; unused ports get UNUSED_PORT_BYTE.
    """
    m = np.clip(np.asarray(commands, dtype=np.float64), -1.0, 1.0)
    if m.shape != (len(MOTOR_NAMES),):
        raise ValueError(f"expected {len(MOTOR_NAMES)} commands, got shape {m.shape}")
    pos = np.trunc((m + 1.0) / 2.0 * (BYTE_AT_PLUS - BYTE_AT_MINUS) + BYTE_AT_MINUS)
    ports = np.full(N_PORTS, UNUSED_PORT_BYTE, dtype=np.uint8)
    ports[PORTS - 1] = pos.astype(np.uint8)
    return ports.tobytes()
