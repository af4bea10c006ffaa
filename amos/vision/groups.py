"""Terrain class → terrain group (the gait selector works on groups)."""

from __future__ import annotations

from types import MappingProxyType

#: Group of every terrain class the data set knows; groups pick the gait.
TERRAIN_GROUPS: MappingProxyType[str, str] = MappingProxyType(
    {
        "asphalt": "stiff",
        "brick": "stiff",
        "floor": "stiff",
        "pavement": "stiff",
        "gravel": "rough",
        "sand": "loose",
        "grass": "vegetated",
    }
)

#: Class and group reported when nothing is known (blank frame, unknown class).
UNKNOWN = "unknown"


def terrain_group(name: str) -> str:
    """The terrain group of class ``name`` (case-insensitive), or ``"unknown"``."""
    return TERRAIN_GROUPS.get(name.strip().lower(), UNKNOWN)
