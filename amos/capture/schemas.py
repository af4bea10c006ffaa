"""JSON schemas of the online stack's MCAP topics (encoding "jsonschema", messages "json").

Every topic of the stack is listed in ``TOPICS`` (topic → schema name and
schema). Log times are the run's clock: wall time in real time, step × 0.0372 s
in lockstep. The camera uses Foxglove's own ``foxglove.CompressedImage`` so the
Image panel shows it.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any


@dataclass(frozen=True)
class TopicSpec:
    """A topic's schema name and JSON schema."""

    schema_name: str
    json_schema: dict[str, Any]


def _number_array(n: int, description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


def _object(title: str, description: str, **properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
    }


_STEP = {"type": "integer", "minimum": 0, "description": "control step (0.0372 s each)"}
_NUMBER = {"type": "number"}
_STRING = {"type": "string"}

#: foxglove.CompressedImage as published in foxglove/schemas (JSON schema flavour).
COMPRESSED_IMAGE = TopicSpec(
    "foxglove.CompressedImage",
    {
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "title": "time",
                "properties": {
                    "sec": {"type": "integer", "minimum": 0},
                    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
                },
                "description": "Timestamp of image",
            },
            "frame_id": {"type": "string", "description": "Frame of reference for the image."},
            "data": {
                "type": "string",
                "contentEncoding": "base64",
                "description": "Compressed image data",
            },
            "format": {"type": "string", "description": "Image format, e.g. `jpeg`"},
        },
    },
)

_BYTES = TopicSpec(
    "amos.MBoardBytes",
    _object(
        "amos.MBoardBytes",
        "Raw bytes on the serial link, as written (tx) or read (rx)",
        step=_STEP,
        length={"type": "integer", "minimum": 0},
        hex={"type": "string", "description": "bytes as lower-case hex, two digits each"},
    ),
)

#: The online stack's topics.
TOPICS: MappingProxyType[str, TopicSpec] = MappingProxyType(
    {
        "/camera/image": COMPRESSED_IMAGE,
        "/vision/classification": TopicSpec(
            "amos.Classification",
            _object(
                "amos.Classification",
                "One terrain classification of a camera frame",
                step=_STEP,
                frame=_STEP | {"description": "camera frame number"},
                terrain=_STRING,
                group=_STRING,
                confidence=_NUMBER,
                latency_ms=_NUMBER,
                probabilities={
                    "type": "object",
                    "additionalProperties": _NUMBER,
                    "description": "class → probability",
                },
            ),
        ),
        "/gait/decision": TopicSpec(
            "amos.GaitDecision",
            _object(
                "amos.GaitDecision",
                "A gait switch (or the starting gait) and its reason",
                step=_STEP,
                previous_group=_STRING,
                group=_STRING,
                previous_c=_NUMBER,
                c=_NUMBER,
                gait=_STRING,
                terrain=_STRING,
                confidence=_NUMBER,
                frames={"type": "integer"},
                reason=_STRING,
            ),
        ),
        "/control/neurons": TopicSpec(
            "amos.ControlNeurons",
            _object(
                "amos.ControlNeurons",
                "CPG, PCPG, PSN and pre-motor outputs of one control step",
                step=_STEP,
                c=_NUMBER,
                walk=_STRING,
                cpg=_number_array(2, "SO(2) CPG outputs o0, o1"),
                pcpg=_number_array(2, "post-processed CPG outputs"),
                psn=_number_array(2, "PSN outputs o10, o11"),
                premotor={
                    "type": "object",
                    "additionalProperties": _NUMBER,
                    "description": "pre-motor neuron → output",
                },
            ),
        ),
        "/control/commands": TopicSpec(
            "amos.MotorCommands",
            _object(
                "amos.MotorCommands",
                "The 19 motor commands in [-1, 1] sent this step",
                step=_STEP,
                c=_NUMBER,
                commands={
                    "type": "object",
                    "additionalProperties": _NUMBER,
                    "description": "motor (TR0 … BJ) → command",
                },
            ),
        ),
        "/mboard/tx": _BYTES,
        "/mboard/rx": _BYTES,
        "/mboard/sensors": TopicSpec(
            "amos.SensorReading",
            _object(
                "amos.SensorReading",
                "Decoded sensor reply; leg order R0 R1 R2 L0 L1 L2",
                step=_STEP,
                foot=_number_array(6, "foot contact, 1 = on ground"),
                ir=_number_array(6, "infrared, leg order"),
                ultrasonic=_number_array(2, "front right, left"),
                ldr=_number_array(3, "light: right, middle, left"),
                inclinometer=_number_array(2, "raw y, x"),
                current_A=_NUMBER,
            ),
        ),
        "/mboard/errors": TopicSpec(
            "amos.LinkError",
            _object(
                "amos.LinkError",
                "A failed exchange with the board",
                step=_STEP,
                kind={"type": "string", "description": "exception class"},
                message=_STRING,
                consecutive={"type": "integer", "description": "failures in a row so far"},
            ),
        ),
        "/run/events": TopicSpec(
            "amos.RunEvent",
            _object(
                "amos.RunEvent",
                "Something the run reports: camera end, classifier failure, safety stop",
                step=_STEP,
                source={"type": "string", "enum": ["run", "camera", "vision", "link", "safety"]},
                level={"type": "string", "enum": ["info", "warning", "error"]},
                message=_STRING,
            ),
        ),
        "/run/summary": TopicSpec(
            "amos.RunSummary",
            _object(
                "amos.RunSummary",
                "The run's summary, written once at the end",
                steps={"type": "integer"},
                exit_code={"type": "integer"},
                stop_reason=_STRING,
            )
            | {"additionalProperties": True},
        ),
    }
)
