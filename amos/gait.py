"""Gait selection: terrain class → terrain group → CPG control input c.

The table (TOML, ``amos/gaits.toml`` by default) maps each terrain group to a
c and names the gaits by c. ``GaitSelector`` turns a stream of
classifications into gait switches: a frame counts only if its confidence is
at least the threshold and its group is in the table, and the gait switches
only after ``hysteresis_frames`` consecutive counted frames of the same new
group, so one wrong frame never switches the gait.
"""

from __future__ import annotations

import logging
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Protocol

from amos.errors import AmosError
from amos.toml_bounds import TomlBoundsError, check_toml, read_toml_text

log = logging.getLogger(__name__)

#: Largest c the table accepts; the SO(2) CPG stops oscillating well before.
MAX_C = 0.5
_TABLE_KEYS = {"default_group", "groups", "gaits"}


class GaitTableError(AmosError):
    """A gait table file is missing, not TOML, or does not have the expected shape."""


class ClassificationLike(Protocol):
    """What the selector reads from a classification (``amos.vision.Classification``)."""

    terrain: str
    group: str
    confidence: float


@dataclass(frozen=True)
class GaitTable:
    """Terrain group → c, and gait name → c.

    ``groups`` and ``gaits`` are read-only mappings; ``default_group`` is a key of ``groups``.
    """

    groups: Mapping[str, float]
    gaits: Mapping[str, float]
    default_group: str
    source: str = "<builtin>"

    @property
    def default_c(self) -> float:
        """c of the default group: the gait used before any classification."""
        return self.groups[self.default_group]

    def c_for(self, group: str) -> float | None:
        """c for ``group``, or None when the table has no such group."""
        return self.groups.get(group)

    def gait_name(self, c: float) -> str:
        """Name of the gait whose c is nearest to ``c``."""
        return min(self.gaits, key=lambda name: (abs(self.gaits[name] - c), name))


def _c_value(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GaitTableError(f"{where} must be a number, got {value!r}")
    c = float(value)
    if not math.isfinite(c) or not 0.0 <= c <= MAX_C:
        raise GaitTableError(f"{where} = {c} is outside [0, {MAX_C}]")
    return c


def _c_section(data: dict[str, Any], key: str, source: str) -> Mapping[str, float]:
    section = data.get(key)
    if not isinstance(section, dict) or not section:
        raise GaitTableError(f"{source}: needs a non-empty [{key}] table of name = c")
    return MappingProxyType(
        {str(name): _c_value(f"{source}: {key}.{name}", value) for name, value in section.items()}
    )


def parse_gait_table(data: dict[str, Any], source: str = "<dict>") -> GaitTable:
    """Validate a decoded TOML document and build the table; raises GaitTableError."""
    unknown = set(data) - _TABLE_KEYS
    if unknown:
        raise GaitTableError(
            f"{source}: unknown key(s) {sorted(unknown)}; expected {sorted(_TABLE_KEYS)}"
        )
    groups = _c_section(data, "groups", source)
    gaits = _c_section(data, "gaits", source)
    default = data.get("default_group")
    if not isinstance(default, str) or default not in groups:
        raise GaitTableError(
            f"{source}: default_group must name one of {sorted(groups)}, got {default!r}"
        )
    return GaitTable(groups=groups, gaits=gaits, default_group=default, source=source)


def load_gait_table(path: str | Path | None = None) -> GaitTable:
    """Read a gait table; ``None`` reads the packaged paper table (amos/gaits.toml)."""
    if path is None:
        text = resources.files("amos").joinpath("gaits.toml").read_text(encoding="utf-8")
        source = "amos/gaits.toml"
    else:
        source = str(path)
        try:
            text = read_toml_text(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise GaitTableError(f"cannot read gait table {source}: {exc}") from exc
        except TomlBoundsError as exc:
            raise GaitTableError(f"gait table {source}: {exc}") from None
    try:
        check_toml(text)
        data = tomllib.loads(text)
    except TomlBoundsError as exc:
        raise GaitTableError(f"gait table {source}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise GaitTableError(f"gait table {source} is not valid TOML: {exc}") from exc
    return parse_gait_table(data, source)


@dataclass(frozen=True)
class GaitDecision:
    """One gait switch and why it happened."""

    previous_group: str
    group: str
    previous_c: float
    c: float
    gait: str
    terrain: str
    confidence: float
    frames: int
    reason: str

    @property
    def c_changed(self) -> bool:
        """False when the new group walks with the same c (e.g. stiff ↔ vegetated)."""
        return self.c != self.previous_c

    def to_dict(self) -> dict[str, Any]:
        return {
            "previous_group": self.previous_group,
            "group": self.group,
            "previous_c": self.previous_c,
            "c": self.c,
            "gait": self.gait,
            "terrain": self.terrain,
            "confidence": self.confidence,
            "frames": self.frames,
            "reason": self.reason,
        }


class GaitSelector:
    """Classifications in, gait switches out, with a confidence threshold and hysteresis.

    ``update`` returns a ``GaitDecision`` on the frame that completes
    ``hysteresis_frames`` consecutive confident frames of a new group, else
    None. A frame below the threshold, of a group the table lacks, or of the
    current group breaks the streak.
    """

    def __init__(
        self,
        table: GaitTable,
        confidence_threshold: float = 0.5,
        hysteresis_frames: int = 3,
    ) -> None:
        if not 0.0 <= confidence_threshold <= 1.0:
            raise GaitTableError(f"confidence threshold {confidence_threshold} is outside [0, 1]")
        if hysteresis_frames < 1:
            raise GaitTableError(f"hysteresis needs at least 1 frame, got {hysteresis_frames}")
        self.table = table
        self.confidence_threshold = confidence_threshold
        self.hysteresis_frames = hysteresis_frames
        self._group = table.default_group
        self._candidate: str | None = None
        self._streak = 0

    @property
    def group(self) -> str:
        """The terrain group the current gait was chosen for."""
        return self._group

    @property
    def c(self) -> float:
        """The control input c of the current gait."""
        return self.table.groups[self._group]

    @property
    def gait(self) -> str:
        """Name of the current gait."""
        return self.table.gait_name(self.c)

    def update(self, classification: ClassificationLike) -> GaitDecision | None:
        """Feed one classification; a GaitDecision when the gait switches."""
        group = classification.group
        confidence = float(classification.confidence)
        if (
            confidence < self.confidence_threshold
            or group not in self.table.groups
            or group == self._group
        ):
            self._candidate, self._streak = None, 0
            return None
        if group == self._candidate:
            self._streak += 1
        else:
            self._candidate, self._streak = group, 1
        if self._streak < self.hysteresis_frames:
            return None
        previous_group, previous_c = self._group, self.c
        self._group, self._candidate, self._streak = group, None, 0
        decision = GaitDecision(
            previous_group=previous_group,
            group=group,
            previous_c=previous_c,
            c=self.c,
            gait=self.gait,
            terrain=classification.terrain,
            confidence=confidence,
            frames=self.hysteresis_frames,
            reason=(
                f"{self.hysteresis_frames} consecutive frame(s) of {group} with confidence "
                f"≥ {self.confidence_threshold:g} (last: {classification.terrain} "
                f"{confidence:.2f}): {previous_group} c={previous_c:g} → {group} c={self.c:g}"
            ),
        )
        log.info("gait switch: %s", decision.reason)
        return decision
