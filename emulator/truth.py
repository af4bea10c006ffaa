"""Ground truth for the bench, on a side channel the production stack never reads.

`--truth FILE.jsonl`: the file is truncated at start, then one JSON object per
control step is appended and flushed after the step. Fields (lists of six in
LEG_NAMES order R0 R1 R2 L0 L1 L2; lists of 19 in MOTOR_NAMES order; x is
the distance from the course start, z the height, in the sagittal plane):

- step (int): steps taken so far, 1 for the first step;
- t_s: simulated time after the step (step · 0.0372 s);
- x_m, z_m: torso centre (forward distance from the start, height);
- pitch_deg: torso pitch, nose up positive (the torso is a box of
  emulator.body.TORSO_LENGTH_M × TORSO_HEIGHT_M around x_m, z_m);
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
- rx_dropped_bytes (int): bytes lost because the board's receive buffer
  was full (emulator.serve.RX_BUFFER_BYTES; only with wire time);
- stuck (list of str): servos stuck by fault injection so far;
- legs_xz (6 × 4 × [x, z]): each leg's joints, for drawing it: the TC joint
  on the torso, the CTr joint (coxa end), the FTi joint (knee), the foot
  centre (a circle of emulator.body.FOOT_RADIUS_M);
- ground_xz (list of [x, z]): the undisturbed ground line under the robot,
  emulator.body.DRAWN_GROUND_HALF_WIDTH_M either side of x_m, as corner
  points (straight between them).

Floats carry 6 decimals. A line is formatted from one precompiled template
(no per-value rounding or dict building), since it is written every step.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from emulator.errors import EmulatorError

_F = "%.6f"


def _list(n: int, item: str = _F) -> str:
    return "[" + ",".join([item] * n) + "]"


#: Every numeric and boolean field, in the order of the line; strings go in by name.
_TEMPLATE = (
    '{"step":%d,"t_s":' + _F + ',"x_m":' + _F + ',"z_m":' + _F + ',"pitch_deg":' + _F
    + ',"speed_m_s":' + _F + ',"foot_force_N":' + _list(6) + ',"foot_on_ground":' + _list(6, "%s")
    + ',"terrain":%(terrain)s,"group":%(group)s,"camera_terrain":%(camera_terrain)s'
    + ',"current_A":' + _F + ',"energy_J":' + _F + ',"joint_deg":' + _list(19) + ',"command_deg":' + _list(19)
    + ',"frames":%d,"garbage_bytes":%d,"rx_dropped_bytes":%d,"stuck":%(stuck)s'
    + ',"legs_xz":' + _list(6, _list(4, "[" + _F + "," + _F + "]")) + ',"ground_xz":%(ground)s}\n'
)
#: The template with its named (string) fields escaped, for the first, positional pass.
_NUMBERS = _TEMPLATE.replace("%(", "%%(")
_POINT = "[" + _F + "," + _F + "]"
_NON_FINITE = re.compile(r"\b(nan|inf)\b")


def truth_line(step: int, state: Any, camera_terrain: str, command_deg: np.ndarray | Sequence[float], frames: int,
               garbage_bytes: int, rx_dropped_bytes: int, stuck: list[str],
               legs_xz: Sequence[Sequence[tuple[float, float]]], ground_xz: Sequence[tuple[float, float]]) -> str:
    """One truth line (JSON, newline-terminated) from a body state (emulator.body.BodyState).

    legs_xz: 6 × 4 (x, z) (emulator.body.leg_points_world); ground_xz:
    emulator.body.Robot.ground_profile.
    """
    scalars = [state.t_s, state.x_m, state.z_m, state.pitch_deg, state.speed_m_s, state.current_A, state.energy_J]
    force, joints = state.foot_force_N.tolist(), state.joint_deg.tolist()
    command = command_deg.tolist() if isinstance(command_deg, np.ndarray) else list(command_deg)
    legs = [v for leg in legs_xz for point in leg for v in point]
    values = (step, *scalars[:5], *force, *("true" if v else "false" for v in state.foot_on_ground.tolist()),
              *scalars[5:], *joints, *command, frames, garbage_bytes, rx_dropped_bytes, *legs)
    numbers = _NUMBERS % values
    if not math.isfinite(sum(scalars) + sum(force) + sum(joints) + sum(command) + sum(legs)):
        # nan or inf (no key is one of these words): written as Python's json module writes them
        numbers = _NON_FINITE.sub(lambda m: "NaN" if m.group(1) == "nan" else "Infinity", numbers)
    return numbers % {
        "terrain": _json_text(state.terrain), "group": _json_text(state.group),
        "camera_terrain": _json_text(camera_terrain), "stuck": _json_list(tuple(stuck)),
        "ground": _ground_text(tuple(ground_xz)),
    }


@functools.lru_cache(maxsize=256)
def _json_text(text: str) -> str:
    """A string as JSON (a course has a few terrain names, each line three of them)."""
    return json.dumps(text)


@functools.lru_cache(maxsize=64)
def _json_list(texts: tuple[str, ...]) -> str:
    """A list of strings as JSON (the stuck servos change a few times a run)."""
    return json.dumps(list(texts))


@functools.lru_cache(maxsize=64)
def _ground_text(points: tuple[tuple[float, float], ...]) -> str:
    """The ground line's points (the same for the dozen steps the robot takes over a cell)."""
    return "[" + ",".join([_POINT % p for p in points]) + "]"


class TruthWriter:
    """Appends one JSON line per step to a file and flushes it."""

    def __init__(self, path: Path) -> None:
        try:
            self._file: IO[str] = path.open("w", encoding="utf-8")
        except OSError as exc:
            raise EmulatorError(f"cannot write the truth file {path}: {exc}") from None
        self.path = path

    def write(self, line: str) -> None:
        self._file.write(line)
        self._file.flush()

    def close(self) -> None:
        self._file.close()
