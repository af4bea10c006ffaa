"""Courses from a campaign's seed: the same spec and seed give the same courses on any machine.

Course ``i`` is drawn from its own ``random.Random``, seeded with an integer
derived from (campaign seed, i) by SHA-256, and only through
``Random.random()``: the one draw whose sequence Python documents as fixed
across versions and platforms for the same integer seed (``choice``,
``randrange`` and ``uniform`` are not promised). Course i is the same whatever
``courses`` says, so a longer campaign extends a shorter one.

Why not Hypothesis strategies, the project's property-testing package: a
strategy yields values only inside a test (``@given``), whose first example is
the minimal one and whose later examples depend on the engine's heuristics and
version; ``.example()`` is documented as non-deterministic and for the REPL
only; and drawing from a fixed byte buffer is internal API. None of these can
promise the same course on another machine next year. Hypothesis checks the
generator instead (tests/test_campaign_generate.py).
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass, field
from typing import Any, Mapping

from hil.campaign.spec import CampaignSpec

#: Fault kinds a course with ``faults = true`` may get, each the emulator's [faults] keys of a
#: shipped fault scenario (hil/scenarios/fault-*.toml), with the documented outcome oracle.py expects.
FAULT_KINDS = ("drop", "corrupt", "late", "stuck", "disconnect")
#: Legs whose CTr servo a "stuck" fault may stick (R1 as in fault-stuck.toml, or any other).
STUCK_LEGS = ("R0", "R1", "R2", "L0", "L1", "L2")
#: Segment lengths are drawn to this step (m): TOML and a reader see short numbers.
LENGTH_STEP_M = 0.01
_SEED_SPACE = 2**31


@dataclass(frozen=True)
class Fault:
    """One fault of a course: its kind, and when it strikes as a fraction of the walk (stuck, disconnect)."""

    kind: str
    at_fraction: float = 0.0
    leg: str | None = None


@dataclass(frozen=True)
class Course:
    """A generated course: (terrain, length m) segments in walking order, the emulator seeds, a fault."""

    id: str
    segments: tuple[tuple[str, float], ...]
    seeds: tuple[int, ...]
    fault: Fault | None = None
    #: What shrinking did to reach this course from its parent (empty for a generated one).
    history: tuple[str, ...] = field(default=())

    @property
    def length_m(self) -> float:
        return sum(length for _, length in self.segments)

    def describe(self) -> str:
        return " → ".join(f"{t} {length:g} m" for t, length in self.segments)

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "segments": [list(s) for s in self.segments], "seeds": list(self.seeds),
                "fault": None if self.fault is None else self.fault.__dict__, "history": list(self.history)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Course:
        fault = d.get("fault")
        return cls(str(d["id"]), tuple((str(t), float(x)) for t, x in d["segments"]),
                   tuple(int(s) for s in d["seeds"]), Fault(**fault) if fault else None,
                   tuple(d.get("history", ())))


def course_rng(seed: int, index: int) -> random.Random:
    """The generator of course ``index`` of a campaign seeded ``seed``."""
    digest = hashlib.sha256(f"amos-campaign/{seed}/{index}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


def _pick(rng: random.Random, items: tuple[Any, ...]) -> Any:
    return items[min(int(rng.random() * len(items)), len(items) - 1)]


def _between(rng: random.Random, lo: float, hi: float) -> float:
    return lo + (hi - lo) * rng.random()


def generate_course(spec: CampaignSpec, index: int) -> Course:
    """Course ``index`` of the campaign (0-based)."""
    rng = course_rng(spec.seed, index)
    lo, hi = spec.segments
    n = lo + min(int(rng.random() * (hi - lo + 1)), hi - lo)
    segments: list[tuple[str, float]] = []
    for _ in range(n):
        others = tuple(t for t in spec.terrains if not segments or t != segments[-1][0]) or spec.terrains
        length = round(_between(rng, *spec.length_m) / LENGTH_STEP_M) * LENGTH_STEP_M
        segments.append((_pick(rng, others), round(max(length, LENGTH_STEP_M), 2)))
    seeds = tuple(int(rng.random() * _SEED_SPACE) for _ in range(spec.seeds_per_course))
    fault = None
    if spec.faults:
        kind = _pick(rng, FAULT_KINDS)
        fault = Fault(kind, round(_between(rng, 0.2, 0.6), 3), _pick(rng, STUCK_LEGS) if kind == "stuck" else None)
    return Course(f"c{index:04d}", tuple(segments), seeds, fault)


def generate(spec: CampaignSpec) -> list[Course]:
    """Every course of the campaign, in order."""
    return [generate_course(spec, i) for i in range(spec.courses)]
