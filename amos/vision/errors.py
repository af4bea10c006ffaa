"""The vision layer's exceptions."""

from __future__ import annotations

from amos.errors import AmosError


class VisionError(AmosError):
    """Terrain classification failed: bad image, bad data folder or bad model file."""


class ModelFormatError(VisionError):
    """A model file is truncated, foreign or tampered with; retrain or re-copy it."""
