"""MBoard (Multi-Servo IOBoard) v2: the byte protocol (no I/O) and the serial link."""

from amos.mboard.codec import (
    MOTOR_FRAME_LEN,
    SENSOR_REQUEST,
    MotorFrame,
    decode_motor_frame,
    encode_motors,
)
from amos.mboard.errors import (
    LinkClosed,
    LinkError,
    LinkSyncError,
    LinkTimeout,
    MBoardError,
    PortOpenError,
    ProtocolError,
)
from amos.mboard.link import LinkCounters, MBoardLink
from amos.mboard.ports import MOTOR_NAMES, MOTOR_PORTS, N_PORTS, UNUSED_PORT_BYTE, MotorPort
from amos.mboard.sensors import REPLY_LEN, SensorReading, decode_reply
from amos.mboard.stream import DecoderCounters, ReplyDecoder

__all__ = [
    "MOTOR_FRAME_LEN",
    "MOTOR_NAMES",
    "MOTOR_PORTS",
    "N_PORTS",
    "REPLY_LEN",
    "SENSOR_REQUEST",
    "UNUSED_PORT_BYTE",
    "DecoderCounters",
    "LinkClosed",
    "LinkCounters",
    "LinkError",
    "LinkSyncError",
    "LinkTimeout",
    "MBoardError",
    "MBoardLink",
    "MotorFrame",
    "MotorPort",
    "PortOpenError",
    "ProtocolError",
    "ReplyDecoder",
    "SensorReading",
    "decode_motor_frame",
    "decode_reply",
    "encode_motors",
]
