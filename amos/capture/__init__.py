"""MCAP capture of the online stack: recorder, topic schemas, tolerant reader."""

from amos.capture.errors import CaptureError
from amos.capture.reader import Capture, CaptureMessage, read_capture
from amos.capture.recorder import METADATA_NAME, Recorder, RecorderStats, encode_message
from amos.capture.schemas import COMPRESSED_IMAGE, TOPICS, TopicSpec

__all__ = [
    "COMPRESSED_IMAGE",
    "METADATA_NAME",
    "TOPICS",
    "Capture",
    "CaptureError",
    "CaptureMessage",
    "Recorder",
    "RecorderStats",
    "TopicSpec",
    "encode_message",
    "read_capture",
]
