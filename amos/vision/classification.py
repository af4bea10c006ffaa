"""One frame's answer from the terrain classifier (no OpenCV or scikit-learn import: the loop's process uses it)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Classification:
    """One frame's answer. ``confidence`` is the probability of ``terrain`` (0 when unknown)."""

    terrain: str
    group: str
    confidence: float
    latency_ms: float
    probabilities: dict[str, float] = field(default_factory=dict)
