"""Ground models of the four terrain groups, and the pymunk ground they build.

The ground is static pymunk segments along x (forward), built in 1 m chunks
as the robot walks. What a foot feels beyond rigid contact is applied in the
foot–ground collision handler of emulator.body, from the GroundModel of the
segment it touches:

- stiff: rigid, high friction.
- loose: the soil under a loaded, pushing foot yields: it flows backwards
  at a slip fraction of the foot's stroke speed, and the fraction grows with
  stroke speed and load.
- rough: rigid blocks of random height (seeded), so feet land high or low
  and swinging feet catch on edges.
- vegetated: rigid, a little softer, and stems drag on feet below their
  height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from emulator.course import Course, group_of

#: Collision type of ground shapes.
GROUND_TYPE = 2
#: Width of the ground's cells (blocks on rough ground).
CELL_M = 0.05
_CELLS_PER_CHUNK = 20  # 1 m chunks
#: Friction of block sides: stones are rounded, so a foot pushed against one slides up it.
SIDE_FRICTION = 0.2


@dataclass(frozen=True)
class GroundModel:
    """How one terrain group's ground behaves under a foot."""

    group: str
    friction: float
    #: Rough ground: cell heights are uniform in [0, block_height_m].
    block_height_m: float = 0.0
    #: Loose ground: slip fraction = slip_per_speed · stroke speed (m/s)
    #: + slip_per_load · (foot load / body weight), at most slip_max.
    slip_per_speed_s_m: float = 0.0
    slip_per_load: float = 0.0
    slip_max: float = 0.0
    #: Vegetated ground: drag (N per m/s) on a foot lower than stem_height_m.
    drag_N_s_m: float = 0.0
    stem_height_m: float = 0.0


#: The ground model of each terrain group (calibrated: benchmarks/RESULTS-emulator-energy.md).
GROUND_MODELS: dict[str, GroundModel] = {
    "stiff": GroundModel("stiff", friction=1.0),
    "loose": GroundModel(
        "loose", friction=0.7, slip_per_speed_s_m=3.0, slip_per_load=0.3, slip_max=0.9,
    ),
    "rough": GroundModel("rough", friction=0.9, block_height_m=0.01),
    "vegetated": GroundModel("vegetated", friction=1.0, drag_N_s_m=2.0, stem_height_m=0.05),
}


class Ground:
    """The pymunk ground for a course, built chunk by chunk; deterministic for a seed."""

    def __init__(self, space: pymunk.Space, course: Course, seed: int = 0) -> None:
        self._space = space
        self._course = course
        self._seed = seed
        self._chunks: set[int] = set()
        self._heights: dict[int, np.ndarray] = {}
        #: The GroundModel of each ground shape.
        self.models: dict[pymunk.Shape, GroundModel] = {}

    def model_at(self, x_m: float) -> GroundModel:
        return GROUND_MODELS[self._course.terrain_at(x_m).group]

    def _cell_heights(self, chunk: int) -> np.ndarray:
        """Heights (20,) float64 m of the cells of a chunk."""
        if chunk not in self._heights:
            self._heights[chunk] = self._make_heights(chunk)
        return self._heights[chunk]

    def _make_heights(self, chunk: int) -> np.ndarray:
        rng = np.random.default_rng([self._seed & 0xFFFFFFFF, chunk & 0xFFFFFFFF])
        unit = rng.random(_CELLS_PER_CHUNK)
        xs = (chunk * _CELLS_PER_CHUNK + np.arange(_CELLS_PER_CHUNK) + 0.5) * CELL_M
        return np.array([u * self.model_at(x).block_height_m for u, x in zip(unit, xs)])

    def height_at(self, x_m: float) -> float:
        """Ground height (m) at x_m."""
        cell = math.floor(x_m / CELL_M)
        chunk, i = divmod(cell, _CELLS_PER_CHUNK)
        return float(self._cell_heights(chunk)[i])

    def ensure(self, x_min: float, x_max: float) -> None:
        """Build every chunk overlapping [x_min, x_max]."""
        for chunk in range(math.floor(x_min), math.floor(x_max) + 1):
            if chunk not in self._chunks:
                self._build(chunk)
                self._chunks.add(chunk)

    def _build(self, chunk: int) -> None:
        heights = self._cell_heights(chunk)
        before = self._cell_heights(chunk - 1)[-1]
        x0 = chunk * _CELLS_PER_CHUNK * CELL_M
        models = [self.model_at(x0 + (i + 0.5) * CELL_M) for i in range(_CELLS_PER_CHUNK)]
        body = self._space.static_body
        shapes = []
        start = 0
        for i in range(1, _CELLS_PER_CHUNK + 1):
            if i < _CELLS_PER_CHUNK and heights[i] == heights[start] and models[i] is models[start]:
                continue
            z = float(heights[start])
            top = pymunk.Segment(body, (x0 + start * CELL_M, z), (x0 + i * CELL_M, z), 0.002)
            self.models[top] = models[start]
            shapes.append(top)
            start = i
        faces = 0
        for i in range(_CELLS_PER_CHUNK):
            left = before if i == 0 else heights[i - 1]
            if left != heights[i]:
                x = x0 + i * CELL_M
                face = pymunk.Segment(body, (x, float(left)), (x, float(heights[i])), 0.002)
                self.models[face] = models[i] if heights[i] > left else models[i - 1] if i else self.model_at(x - 1e-6)
                shapes.append(face)
                faces += 1
        for shape in shapes:
            shape.collision_type = GROUND_TYPE
            shape.friction = self.models[shape].friction
        for shape in shapes[len(shapes) - faces:]:
            shape.friction = SIDE_FRICTION
        self._space.add(*shapes)
