"""Shrinking: the steps from a failing course to smaller ones, and what "fails the same check" means.

A failing run's target is the signature of its most specific failed check
(TARGET_ORDER: a segment's gait first, the exit last): the check's kind and where (``("gait", "gravel")`` for "segment 1 gravel gait", the segment
index left out, since removing a segment before it renumbers it). A candidate
still fails when one of its failed checks has that signature. Candidates, in
the order tried (the first that still fails wins, then its own candidates):
drop one segment; make one terrain simpler (SIMPLER: the stiff floor first,
loose sand last); halve one segment. The seed and the fault stay. Each step
makes the course strictly smaller (segments, then rank of the terrains, then
length), so shrinking ends.
"""

from __future__ import annotations

import re
from typing import Any, Iterator

from hil.campaign.generate import LENGTH_STEP_M, Course

#: Terrains from simplest to hardest: stiff ground first (the start gait), then vegetated, rough, loose.
SIMPLER = ("floor", "asphalt", "pavement", "brick", "grass", "gravel", "sand")
#: Which failed check a shrink keeps, most specific first (the rest after these, in the checks' order).
TARGET_ORDER = ("gait", "transition", "energy", "reached", "switches", "stuck legs", "link failures", "exit")
_SEGMENT_CHECK = re.compile(r"^segment \d+ (\w+)(?: (gait|energy))?$")
_TRANSITION = re.compile(r"^transition (\S+) at ")


def signature(check_name: str) -> tuple[str, str]:
    """(kind, where) of a check's name: gait/energy/reached + terrain, transition + gaits, or the name."""
    m = _SEGMENT_CHECK.match(check_name)
    if m:
        return (m.group(2) or "reached", m.group(1))
    m = _TRANSITION.match(check_name)
    if m:
        return ("transition", m.group(1))
    return (check_name, "")


def failed_signatures(result: dict[str, Any]) -> list[tuple[str, str]]:
    """The signatures of a run's failed checks (an error: ("error", "")), in the checks' order."""
    if "error" in result:
        return [("error", "")]
    return [signature(c["name"]) for c in result.get("checks", ()) if c.get("passed") is False]


def target(result: dict[str, Any]) -> tuple[str, str]:
    """The failed check a shrink of this run keeps failing (see TARGET_ORDER)."""
    sigs = failed_signatures(result)
    rank = {kind: i for i, kind in enumerate(TARGET_ORDER)}
    return min(sigs, key=lambda s: rank.get(s[0], len(rank)))


def failure_text(result: dict[str, Any], sig: tuple[str, str]) -> str:
    """"name: detail" of the run's first failed check with signature ``sig``."""
    if "error" in result:
        return f"error: {result['error']}"
    return next((f"{c['name']}: {c.get('detail', '')}" for c in result.get("checks", ())
                 if c.get("passed") is False and signature(c["name"]) == sig), "?")


def _merged(segments: list[tuple[str, float]]) -> tuple[tuple[str, float], ...]:
    out: list[tuple[str, float]] = []
    for terrain, length in segments:
        if out and out[-1][0] == terrain:
            out[-1] = (terrain, round(out[-1][1] + length, 2))
        else:
            out.append((terrain, length))
    return tuple(out)


def _child(course: Course, segments: list[tuple[str, float]], step: str, n: int) -> Course:
    return Course(f"{course.id}.{n}", _merged(segments), course.seeds, course.fault, (*course.history, step))


def candidates(course: Course) -> Iterator[Course]:
    """The smaller courses to try next, in order (see the module docstring)."""
    segs = list(course.segments)
    n = 0
    if len(segs) > 1:
        for i, (terrain, length) in enumerate(segs):
            n += 1
            yield _child(course, segs[:i] + segs[i + 1:], f"dropped segment {i} ({terrain} {length:g} m)", n)
    for i, (terrain, length) in enumerate(segs):
        for simpler in SIMPLER[:SIMPLER.index(terrain)][:2]:
            n += 1
            yield _child(course, segs[:i] + [(simpler, length)] + segs[i + 1:],
                         f"segment {i}: {terrain} → {simpler}", n)
    for i, (terrain, length) in enumerate(segs):
        half = round(length / 2 / LENGTH_STEP_M) * LENGTH_STEP_M
        if half >= LENGTH_STEP_M:
            n += 1
            yield _child(course, segs[:i] + [(terrain, round(half, 2))] + segs[i + 1:],
                         f"segment {i} {terrain}: {length:g} → {half:g} m", n)
