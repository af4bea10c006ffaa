"""Courses: a sequence of terrain segments along the walking direction.

A course file is TOML with ``[[segment]]`` tables::

    [[segment]]
    terrain = "sand"      # a terrain class (or a group name)
    length_m = 2.0

Other tables (``[faults]`` and the like) belong to other readers and are
ignored here.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from emulator.errors import EmulatorError

#: The terrain classes of the classifier, mapped to their terrain group.
TERRAIN_CLASSES: dict[str, str] = {
    "asphalt": "stiff",
    "brick": "stiff",
    "floor": "stiff",
    "pavement": "stiff",
    "gravel": "rough",
    "sand": "loose",
    "grass": "vegetated",
}
#: The four terrain groups, each with the class used for it when a group is named.
GROUPS: dict[str, str] = {"stiff": "floor", "loose": "sand", "rough": "gravel", "vegetated": "grass"}


class CourseError(EmulatorError):
    """A course file or terrain name that cannot be used."""


def _valid_names() -> str:
    return ", ".join(sorted(TERRAIN_CLASSES))


def group_of(terrain: str) -> str:
    """The terrain group ("stiff", "loose", "rough", "vegetated") of a terrain class."""
    try:
        return TERRAIN_CLASSES[terrain]
    except KeyError:
        raise CourseError(f"unknown terrain {terrain!r}; valid terrains: {_valid_names()}") from None


#: The longest segment: far above any real course, low enough that a typo (1e300) is refused
#: here rather than served (hil.scenario takes its bound from here).
MAX_SEGMENT_M = 10_000.0


@dataclass(frozen=True)
class Segment:
    """A stretch of one terrain class, `length_m` long."""

    terrain: str
    length_m: float

    def __post_init__(self) -> None:
        group_of(self.terrain)
        if not (isinstance(self.length_m, (int, float)) and math.isfinite(self.length_m) and self.length_m > 0):
            raise CourseError(f"segment length must be a positive number of metres, got {self.length_m!r}")
        if self.length_m > MAX_SEGMENT_M:
            raise CourseError(f"segment length {self.length_m:g} m is above {MAX_SEGMENT_M:g} m: a typo?")

    @property
    def group(self) -> str:
        return group_of(self.terrain)


@dataclass(frozen=True)
class Course:
    """Terrain segments in walking order, starting at x = 0."""

    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise CourseError("a course needs at least one segment")

    @classmethod
    def uniform(cls, terrain_or_group: str, length_m: float = 100.0) -> Course:
        """One segment of a terrain class, or of a group's representative class."""
        terrain = GROUPS.get(terrain_or_group, terrain_or_group)
        if terrain not in TERRAIN_CLASSES:
            raise CourseError(
                f"unknown terrain or group {terrain_or_group!r}; valid terrains: {_valid_names()};"
                f" valid groups: {', '.join(GROUPS)}"
            )
        return cls((Segment(terrain, float(length_m)),))

    @property
    def length_m(self) -> float:
        return sum(s.length_m for s in self.segments)

    def start_of(self, index: int) -> float:
        """Distance (m) from the course start to the start of segment `index`."""
        return sum(s.length_m for s in self.segments[:index])

    def index_at(self, x_m: float) -> int:
        """Index of the segment under x_m (before the start: the first; beyond the end: the last)."""
        end = 0.0
        for i, segment in enumerate(self.segments):
            end += segment.length_m
            if x_m < end:
                return i
        return len(self.segments) - 1

    def terrain_at(self, x_m: float) -> Segment:
        """The segment under x_m (beyond the end: the last segment)."""
        return self.segments[self.index_at(x_m)]


#: Largest course text parsed: a course of every terrain is a few hundred bytes.
MAX_COURSE_CHARS = 1024 * 1024
#: Deepest nesting of arrays and inline tables parsed (``[[segment]]`` is two); tomllib recurses on each level.
MAX_COURSE_DEPTH = 32
#: Strings and comments, whose brackets nest nothing.
_NOT_STRUCTURE = re.compile(r'"""(?:\\.|[^\\])*?"""' r"|'''.*?'''" r'|"(?:\\.|[^"\\\n])*"' r"|'[^'\n]*'" r"|#[^\n]*",
                            re.DOTALL)


def check_course_bounds(text: str, source: str) -> None:
    """CourseError, one line naming ``source``, when the text is too long or nests too deep to parse."""
    if len(text) > MAX_COURSE_CHARS:
        raise CourseError(f"{source}: larger than {MAX_COURSE_CHARS} characters: not a course file")
    depth = deepest = 0
    for char in re.findall(r"[\[\]{}]", _NOT_STRUCTURE.sub("", text)):
        depth += 1 if char in "[{" else -1
        deepest = max(deepest, depth)
    if deepest > MAX_COURSE_DEPTH:
        raise CourseError(f"{source}: nests {deepest} levels deep, more than the {MAX_COURSE_DEPTH} a course needs")


def parse_course(text: str, source: str = "<course>") -> Course:
    """A Course from TOML text, its size and nesting bounded first; `source` names it in error messages."""
    check_course_bounds(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CourseError(f"{source}: not valid TOML: {exc}") from None
    tables = data.get("segment")
    if not isinstance(tables, list) or not tables:
        raise CourseError(f"{source}: needs at least one [[segment]] table with terrain and length_m")
    segments = []
    for i, table in enumerate(tables, start=1):
        if not isinstance(table, dict):
            raise CourseError(f"{source}: segment {i} must be a [[segment]] table")
        terrain = table.get("terrain")
        length = table.get("length_m")
        if not isinstance(terrain, str):
            raise CourseError(f"{source}: segment {i} needs terrain = \"<name>\" (one of {_valid_names()})")
        if isinstance(length, bool) or not isinstance(length, (int, float)):
            raise CourseError(f"{source}: segment {i} needs length_m = <metres>")
        try:
            segments.append(Segment(terrain, float(length)))
        except CourseError as exc:
            raise CourseError(f"{source}: segment {i}: {exc}") from None
    return Course(tuple(segments))


def load_course(path: str | Path) -> Course:
    """Read a course TOML file (see the module docstring for the format)."""
    path = Path(path)
    try:
        with path.open("rb") as stream:
            text = stream.read(MAX_COURSE_CHARS * 4 + 1).decode("utf-8")  # UTF-8: at most 4 bytes a character
    except (OSError, UnicodeDecodeError) as exc:
        raise CourseError(f"cannot read course file {path}: {exc}") from None
    return parse_course(text, str(path))
