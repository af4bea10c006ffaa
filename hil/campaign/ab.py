"""A/B between two stacks: paired differences over courses, with bootstrap 95 % intervals.

Every course is walked by A (the spec's stack) and B (``--against-gaits`` or
``--against-model``) with the same seeds. Per course (mean over its seeds):
energy per metre over the course (Σ segment J/m × metres / Σ metres over the
segments the run measured) and switch settling (mean ``settle_cycles`` of
its switches). The paired difference B − A of each has a percentile bootstrap
95 % interval over courses (RESAMPLES resamples, a fixed generator seed, so
a report reads the same twice); the saving is 1 − mean B / mean A, with its
interval from the same resamples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Interval:
    """A statistic over courses and its bootstrap 95 % interval (None: fewer than 2 courses)."""

    value: float | None
    low: float | None
    high: float | None
    n: int

    def to_dict(self) -> dict[str, Any]:
        r = (lambda v: None if v is None else round(v, 4))
        return {"value": r(self.value), "ci95": [r(self.low), r(self.high)], "courses": self.n}


def course_energy(result: dict[str, Any]) -> float | None:
    """Energy per metre over the segments a run measured (None: none measured)."""
    pairs = [(s["energy_J_per_m"], s["distance_m"]) for s in result.get("segments", ())
             if s.get("energy_J_per_m") is not None and s.get("distance_m")]
    total = sum(d for _, d in pairs)
    return sum(e * d for e, d in pairs) / total if total > 0 else None


def course_settling(result: dict[str, Any]) -> float | None:
    """Mean settle_cycles of a run's switches (None: no switch settled)."""
    values = [t["settle_cycles"] for t in result.get("transitions", ()) if t.get("settle_cycles") is not None]
    return float(np.mean(values)) if values else None


def bootstrap_mean(values: Sequence[float]) -> Interval:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return Interval(None, None, None, 0)
    if x.size < 2:
        return Interval(float(x.mean()), None, None, 1)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = x[rng.integers(0, x.size, size=(RESAMPLES, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return Interval(float(x.mean()), float(lo), float(hi), int(x.size))


def bootstrap_saving(a: Sequence[float], b: Sequence[float]) -> Interval:
    """1 − mean(b)/mean(a) over paired courses, with its interval."""
    xa, xb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if xa.size == 0:
        return Interval(None, None, None, 0)
    value = float(1 - xb.mean() / xa.mean())
    if xa.size < 2:
        return Interval(value, None, None, 1)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    idx = rng.integers(0, xa.size, size=(RESAMPLES, xa.size))
    savings = 1 - xb[idx].mean(axis=1) / xa[idx].mean(axis=1)
    lo, hi = np.percentile(savings, [2.5, 97.5])
    return Interval(value, float(lo), float(hi), int(xa.size))


def _per_course(rows: Sequence[dict[str, Any]], measure: Any) -> dict[str, float]:
    by: dict[str, list[float]] = {}
    for row in rows:
        v = measure(row["result"])
        if v is not None:
            by.setdefault(row["course"], []).append(v)
    return {c: float(np.mean(v)) for c, v in by.items()}


def compare(a_rows: Sequence[dict[str, Any]], b_rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The A/B report: verdict changes per run, paired J/m and settling differences, the saving."""
    b_by = {(r["course"], r["seed"]): r for r in b_rows}
    changes = []
    for r in a_rows:
        other = b_by.get((r["course"], r["seed"]))
        if other is not None and other["verdict"] != r["verdict"]:
            changes.append({"course": r["course"], "seed": r["seed"], "a": r["verdict"], "b": other["verdict"]})
    out: dict[str, Any] = {"verdict_changes": changes,
                           "pass_to_fail": sum(1 for c in changes if c["a"] == "passed"),
                           "fail_to_pass": sum(1 for c in changes if c["b"] == "passed")}
    for name, measure in (("energy_J_per_m", course_energy), ("settle_cycles", course_settling)):
        ea, eb = _per_course(a_rows, measure), _per_course(b_rows, measure)
        paired = sorted(set(ea) & set(eb))
        diffs = [eb[c] - ea[c] for c in paired]
        out[f"{name}_difference"] = bootstrap_mean(diffs).to_dict()
        out[f"{name}_per_course"] = {c: {"a": round(ea[c], 3), "b": round(eb[c], 3)} for c in paired}
        if name == "energy_J_per_m":
            out["saving"] = bootstrap_saving([ea[c] for c in paired], [eb[c] for c in paired]).to_dict()
    return out
