"""Ground models of the four terrain groups, and the ground they build.

The ground is a height field of CELL_M wide cells along x (forward), built in
1 m chunks as the robot walks; each cell has a height and the GroundModel of
its terrain group, and the ground runs straight between the cells' centres.
The line is a chain of pymunk segments. pymunk finds where each round foot
touches it (`Ground.feet_under`: the foot's circle cast straight down onto
the segments), and the torso's belly collides with the same segments; the
forces at a foot's contact come from the contact model of emulator.contact.

What a foot feels, per group (the parameters are GroundModel fields):

- stiff: rigid, high friction.
- loose: the soil yields plastically under a loaded foot (sinkage = load /
  bearing modulus, plus digging: sinkage grows with the distance the foot
  slips), and under a pushing foot it flows backwards at a slip fraction of
  its stroke. A sweep faster than slip_onset loosens the footprint (slip
  grows with the excess speed, kept until the foot lifts, and the footprint
  loses that fraction of its friction); repeated fast sweeps loosen the bed
  for every foot (emulator.contact.BED_TIME_S); load adds slip too. A foot below
  the undisturbed surface ploughs: drag ∝ depth · speed when it moves forward
  or up (lift work, bulldozing).
- rough: gravel, a granular bed like the loose ground's but coarser: its
  surface is uneven (random stone heights, seeded, on a 5 cm grid; the ground
  runs straight from one stone's top to the next, so there are no faces for
  a foot to push on, since loose stones roll away), and its stones interlock,
  so it fluidises only at a faster sweep (slip_onset) than sand does.
- vegetated: rigid, and stems drag on feet below their height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from emulator.course import Course

#: Radius of the ground's segments: the surface is this far above the cells' line.
SEGMENT_RADIUS_M = 0.002
#: A foot is cast onto the ground from this far above its centre to this far below.
CAST_M = 0.25
_GROUND = pymunk.ShapeFilter(categories=0b1)
_ONLY_GROUND = pymunk.ShapeFilter(mask=0b1)
#: Filter for the robot's own shapes, so that casting a foot onto the ground never hits them.
ROBOT_FILTER = pymunk.ShapeFilter(categories=0b10)
#: Width of the ground's cells (stones on rough ground).
CELL_M = 0.05
_CELLS_PER_CHUNK = 20  # 1 m chunks


@dataclass(frozen=True)
class GroundModel:
    """How one terrain group's ground behaves under a foot."""

    group: str
    friction: float
    #: Rough ground: cell heights are uniform in [0, block_height_m].
    block_height_m: float = 0.0
    #: Slip fraction of the stroke while a loaded foot pushes: the footprint's
    #: loosening, slip_per_speed · max(0, v − slip_onset) at the highest sweep
    #: speed v (m/s, low-passed) of this stance (or the bed's), plus
    #: slip_per_load · (load / body weight), at most slip_max.
    slip_per_speed_s_m: float = 0.0
    slip_onset_m_s: float = 0.0
    slip_per_load: float = 0.0
    slip_max: float = 0.0
    #: Elastic stiffness of the ground under a foot (N/m, in series with the
    #: foot pad; inf: rigid).
    stiffness_N_m: float = math.inf
    #: Plastic sinkage: the ground under a foot yields until bearing · sinkage
    #: carries the foot's load (inf: rigid). dig: extra sinkage per metre slipped.
    bearing_N_m: float = math.inf
    dig_per_m: float = 0.0
    sink_max_m: float = 0.0
    #: Drag (N per m of depth per m/s) on a foot below the undisturbed surface
    #: moving forward or up.
    plough_N_s_m2: float = 0.0
    #: Vegetated ground: drag (N per m/s) on a foot lower than stem_height_m.
    drag_N_s_m: float = 0.0
    stem_height_m: float = 0.0


#: The ground model of each terrain group (calibrated: benchmarks/RESULTS-emulator-energy.md).
GROUND_MODELS: dict[str, GroundModel] = {
    "stiff": GroundModel("stiff", friction=1.0),
    "loose": GroundModel(
        "loose", friction=0.7, slip_per_speed_s_m=25.0, slip_onset_m_s=0.165, slip_per_load=0.3, slip_max=0.9,
        stiffness_N_m=2500.0, bearing_N_m=4000.0, dig_per_m=0.05, sink_max_m=0.03,
        plough_N_s_m2=800.0,
    ),
    "rough": GroundModel(
        "rough", friction=0.7, block_height_m=0.006, slip_per_speed_s_m=40.0, slip_onset_m_s=0.21,
        slip_per_load=0.3, slip_max=0.9, stiffness_N_m=2500.0, bearing_N_m=4000.0, dig_per_m=0.05,
        sink_max_m=0.03, plough_N_s_m2=800.0,
    ),
    "vegetated": GroundModel("vegetated", friction=1.0, drag_N_s_m=2.0, stem_height_m=0.05),
}
MODEL_ORDER: tuple[str, ...] = tuple(GROUND_MODELS)

class Ground:
    """The ground for a course, built chunk by chunk; deterministic for a seed."""

    def __init__(self, space: pymunk.Space, course: Course, seed: int = 0) -> None:
        self._space = space
        self._course = course
        self._seed = seed
        self._chunks: set[int] = set()
        #: (lo, hi) when the built chunks are exactly lo..hi.
        self._span: tuple[int, int] | None = None
        self._heights: dict[int, list[float]] = {}
        self._first_cell = 0
        self._cell_model: list[int] = []
        self._cp_space = space._space
        self._hit = pymunk.ffi.new("cpSegmentQueryInfo *")
        self._profile: tuple[tuple[int, int], list[tuple[float, float]]] | None = None
        # The filter as chipmunk's struct, made once: cffi converts a ShapeFilter tuple on every call.
        self._only_ground = pymunk.ffi.new("cpShapeFilter *", tuple(_ONLY_GROUND))[0]

    def model_at(self, x_m: float) -> GroundModel:
        return GROUND_MODELS[self._course.terrain_at(x_m).group]

    def _model_index(self, x_m: float) -> int:
        return MODEL_ORDER.index(self._course.terrain_at(x_m).group)

    def _cell_heights(self, chunk: int) -> list[float]:
        """Heights (m) of the 20 cells of a chunk."""
        if chunk not in self._heights:
            rng = np.random.default_rng([self._seed & 0xFFFFFFFF, chunk & 0xFFFFFFFF])
            unit = rng.random(_CELLS_PER_CHUNK)
            xs = (chunk * _CELLS_PER_CHUNK + np.arange(_CELLS_PER_CHUNK) + 0.5) * CELL_M
            self._heights[chunk] = [float(u * self.model_at(x).block_height_m) for u, x in zip(unit, xs)]
        return self._heights[chunk]

    def surface_under(self, x_m: np.ndarray, z_m: np.ndarray, radius_m: float) -> np.ndarray:
        """Ground height (N,) float64 m under round feet of radius_m centred at x_m, z_m (N,); see feet_under."""
        return np.array(self.feet_under(np.asarray(x_m).tolist(), np.asarray(z_m).tolist(), radius_m)[0])

    def feet_under(self, x_m: list[float], z_m: list[float], radius_m: float) -> tuple[list[float], list[int]]:
        """Ground height (m) under round feet of radius_m centred at x_m, z_m, and each one's ground model.

        pymunk casts each foot's circle straight down onto the ground's
        segments (inside the built range; −inf where the ground is more than
        CAST_M below the foot's centre); the height is where the circle's
        bottom first touches the cells' line, so a foot between two stones
        rests on the higher one's top. The line runs straight between the
        cells' centres (the stones' tops, with no faces for a foot to push on:
        loose stones roll away). The model is an index into MODEL_ORDER, of
        the cell at the foot's x (clamped to the built cells).

        The cast is chipmunk's own query through pymunk's cffi bindings
        (pymunk.cp): Space.segment_query_first's, without its per-call result
        objects, which were most of the cost.
        """
        query, space, hit, cells, first, only_ground = (pymunk.cp.cpSpaceSegmentQueryFirst, self._cp_space,
                                                        self._hit, self._cell_model, self._first_cell,
                                                        self._only_ground)
        last = len(cells) - 1
        heights, models = [], []
        for x, z in zip(x_m, z_m):
            if query(space, (x, z + CAST_M), (x, z - CAST_M), radius_m, only_ground, hit):
                heights.append(z + CAST_M * (1.0 - 2.0 * hit.alpha) - radius_m - SEGMENT_RADIUS_M)
            else:
                heights.append(-math.inf)
            u = int(x / CELL_M - first)
            u = u if u > 0 else 0
            models.append(cells[u if u < last else last])
        return heights, models

    def profile(self, x_min: float, x_max: float) -> list[tuple[float, float]]:
        """The ground line's corners (x, z) m from the last cell centre at or before x_min to the
        first at or after x_max: the centres where its slope changes (flat runs merged). The last
        answer is kept (do not change the list)."""
        first, last = math.floor(x_min / CELL_M - 0.5), math.ceil(x_max / CELL_M - 0.5)
        if self._profile is not None and self._profile[0] == (first, last):
            return self._profile[1]  # cells never change: the same corners while the window spans the same cells
        points = []
        for cell in range(first, last + 1):
            chunk, i = divmod(cell, _CELLS_PER_CHUNK)
            points.append(((cell + 0.5) * CELL_M, self._cell_heights(chunk)[i]))
        inner = [p for a, p, b in zip(points, points[1:], points[2:]) if not a[1] == p[1] == b[1]]
        corners = [points[0], *inner, points[-1]] if len(points) > 1 else points
        self._profile = ((first, last), corners)
        return corners

    def ensure(self, x_min: float, x_max: float) -> None:
        """Build every chunk overlapping [x_min, x_max]."""
        first, last = math.floor(x_min), math.floor(x_max)
        if self._span is not None and self._span[0] <= first and last <= self._span[1]:
            return  # inside the run of chunks already built (every step but one a metre)
        new = [c for c in range(first, last + 1) if c not in self._chunks]
        for chunk in new:
            self._build(chunk)
            self._chunks.add(chunk)
        if new:
            lo, hi = min(self._chunks), max(self._chunks)
            self._span = (lo, hi) if len(self._chunks) == hi - lo + 1 else None
            self._first_cell = lo * _CELLS_PER_CHUNK
            xs = (np.arange((hi - lo + 1) * _CELLS_PER_CHUNK) + self._first_cell + 0.5) * CELL_M
            self._cell_model = [self._model_index(x) for x in xs.tolist()]

    def _build(self, chunk: int) -> None:
        """The chunk's ground line: pymunk segments through the cells' centres."""
        heights = self._cell_heights(chunk)
        x0 = (chunk * _CELLS_PER_CHUNK - 0.5) * CELL_M  # the previous chunk's last centre
        points = [(x0, float(self._cell_heights(chunk - 1)[-1]))]
        points += [(x0 + (i + 1) * CELL_M, float(h)) for i, h in enumerate(heights)]
        body = self._space.static_body
        shapes = []
        start = points[0]
        for here, after in zip(points[1:], points[2:] + [None]):
            if after is not None and after[1] == here[1] == start[1]:
                continue  # flat: one segment for the whole run
            shapes.append(pymunk.Segment(body, start, here, SEGMENT_RADIUS_M))
            start = here
        for shape in shapes:
            shape.filter = _GROUND
            shape.friction = 0.5
        self._space.add(*shapes)
