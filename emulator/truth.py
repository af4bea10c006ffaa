"""Ground truth for the bench, on a side channel the production stack never reads.

`--truth FILE.jsonl`: the file is truncated at start, then one JSON object per
control step is appended and flushed after the step. Fields (lists of six in
LEG_NAMES order R0 R1 R2 L0 L1 L2; lists of 19 in MOTOR_NAMES order):

- step (int): steps taken so far, 1 for the first step;
- t_s: simulated time after the step (step · 0.0372 s);
- x_m, z_m: torso position (forward distance from the start, height);
- pitch_deg: torso pitch, nose up positive;
- speed_m_s: forward speed averaged over the last second;
- foot_force_N (6): contact force on each foot, averaged over the step;
- foot_on_ground (6, bool): foot touching the ground for most of the step;
- terrain, group: terrain class and group under the body;
- camera_terrain: terrain class under the camera's point (CAMERA_AHEAD_M
  ahead of the body), the class the camera's picture shows;
- current_A, energy_J: supply current now, energy drawn since the start;
- joint_deg (19): the servos' actual angles;
- command_deg (19): the angles of the last motor frame received (the
  standing pose until the first frame);
- frames (int): well-formed motor frames received so far;
- garbage_bytes (int): received bytes that started no well-formed message;
- stuck (list of str): servos stuck by fault injection so far.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any

import numpy as np

from emulator.errors import EmulatorError


def _floats(values: np.ndarray) -> list[float]:
    return [round(float(v), 6) for v in values]


def truth_record(step: int, state: Any, camera_terrain: str, command_deg: np.ndarray, frames: int,
                 garbage_bytes: int, stuck: list[str]) -> dict[str, Any]:
    """One truth line's object from a body state (emulator.body.BodyState)."""
    return {
        "step": step,
        "t_s": round(float(state.t_s), 6),
        "x_m": round(float(state.x_m), 6),
        "z_m": round(float(state.z_m), 6),
        "pitch_deg": round(float(state.pitch_deg), 6),
        "speed_m_s": round(float(state.speed_m_s), 6),
        "foot_force_N": _floats(state.foot_force_N),
        "foot_on_ground": [bool(v) for v in state.foot_on_ground],
        "terrain": state.terrain,
        "group": state.group,
        "camera_terrain": camera_terrain,
        "current_A": round(float(state.current_A), 6),
        "energy_J": round(float(state.energy_J), 6),
        "joint_deg": _floats(state.joint_deg),
        "command_deg": _floats(command_deg),
        "frames": frames,
        "garbage_bytes": garbage_bytes,
        "stuck": list(stuck),
    }


class TruthWriter:
    """Appends one JSON line per step to a file and flushes it."""

    def __init__(self, path: Path) -> None:
        try:
            self._file: IO[str] = path.open("w", encoding="utf-8")
        except OSError as exc:
            raise EmulatorError(f"cannot write the truth file {path}: {exc}") from None
        self.path = path

    def write(self, record: dict[str, Any]) -> None:
        self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()
