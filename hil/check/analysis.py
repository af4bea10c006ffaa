"""Gait analysis from foot contacts: gait diagram, duty factors, lift phases, gait labels.

Input is what the stack received from the board — the decoded foot-contact
channels (``SensorReading.foot``, 1 = on the ground, LEG_NAMES order) — never
the emulator's ground truth.

How AMOS II walks (derived from the controller, ``amos.control``)
-----------------------------------------------------------------
Every leg's CTr joint replays the same pre-motor signal CR through a fixed
delay line: R2 0, R1 17, R0 34, L2 48, L1 65, L0 82 steps (tau = 16,
tauL = 48). With a CPG period of P steps, leg i therefore lifts at the phase

    phi_i(P) = (d_i mod P) / P        (cycle starts at R2's lift-off)

The delays are fixed in steps, not fractions of the period, so the phase
pattern is a function of P alone (i.e. of c). At the paper's gaits:

====  =====  ====================================================  =========
c     P      phi (R2 R1 R0 L2 L1 L0)                                 gait
====  =====  ====================================================  =========
0.19  29.3   0.00 0.58 0.16 0.64 0.22 0.80                           tripod
0.16  32.9   0.00 0.52 0.03 0.46 0.98 0.49                           tripod
0.06  60.2   0.00 0.28 0.57 0.80 0.08 0.36                           tetrapod
0.05  66.7   0.00 0.26 0.51 0.72 0.98 0.23                           tetrapod
0.04  75.3   0.00 0.23 0.45 0.64 0.86 0.09                           wave
0.02  106.6  0.00 0.16 0.32 0.45 0.61 0.77                           wave
====  =====  ====================================================  =========

- tripod: {R0, R2, L1} lift within about 0.2 cycle of each other and
  {R1, L0, L2} half a cycle later (at P = 2·16.4 the two groups are exactly
  in anti-phase, the textbook tripod);
- tetrapod: the diagonal pairs {R2, L1} and {R1, L0} lift together (their
  delays differ by P + 5 steps), R0 and L2 lift alone between them — four
  lift events per cycle instead of the textbook's three pairs;
- wave: one leg after the other, back to front, right side then left
  (R2 R1 R0 L2 L1 L0), 17 steps apart; at c = 0.02 exactly the textbook
  1/6 spacing, at 0.04 spaced 0.23 cycle so that L0 follows R2 at 0.09.

The textbook templates (tripod 0/½, tetrapod pairs at ⅓, wave at ⅙) do not
work on AMOS II: its c = 0.04 wave is nearer the textbook tetrapod than the
textbook wave. Duty factors cannot tell the gaits apart either: the CTr rule
holds a foot down for the whole long fall of the PCPG triangle, and lifts it
only during the short rise (13/76 steps at c = 0.04, 10/60 at 0.06, 4/29 at
0.19), so every gait has a duty factor of about 0.83-0.9 (textbook: ½, ⅔, ⅚)
and at most two feet are off the ground at a time.

Contacts
--------
A foot is on the ground from when its decoded contact reaches 0.5 until it
falls below 0.1 (a Schmitt trigger: a foot that carries less of the body for
a moment, on sand or a stone, is still down; the reference controller itself
counts a foot as swinging only below 0.05). Runs shorter than 2 steps are
flicker and removed. A swing counts as a step unless it is a foot unloading:
shorter than half of the leg's neighbouring swings, or shorter than 0.8 of a
neighbouring swing less than that swing's time of contact away
(``lift_offs``).

Label rule
----------
Per cycle (from one R2 lift-off to the next), each leg's lift-off phase is
measured; the cycle is labelled g when the phases match the controller's
pattern phi(P) for some P in g's band (``GAIT_BANDS``: tripod 27.5-36
steps, c ≈ 0.14-0.205; tetrapod 48-67, c ≈ 0.05-0.085; wave 70-110,
c ≈ 0.015-0.046) within ``tolerance`` (default 0.1 cycle): the largest
circular difference of any leg, after the best common rotation, is at most
the tolerance. The nearest band wins. The cycle's own period is not used,
only the pattern. A cycle is ``unknown`` when no band matches, when a leg
does not lift exactly once, or when a leg's duty factor is outside
``duty_range``. Pronking (all legs together) is 0.26 cycle from the nearest
band; random phases match one with probability about 1 % at 0.1.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping, Sequence

import numpy as np

from amos.control import CTR_DELAY_STEPS, LEG_NAMES
from hil.check.numbers import rounded
from hil.errors import HilError
from hil.gaits import UNKNOWN

#: The leg with delay 0: its lift-offs start the cycles.
REFERENCE_LEG = "R2"
#: CPG period bands (steps) whose controller phase patterns count as each gait.
GAIT_BANDS: Mapping[str, tuple[float, float]] = {
    "tripod": (27.5, 36.0),
    "tetrapod": (48.0, 67.0),
    "wave": (70.0, 110.0),
}
_REF = LEG_NAMES.index(REFERENCE_LEG)


class AnalysisError(HilError):
    """A contact sequence that cannot be analysed (wrong shape, values)."""


def controller_phases(period_steps: float) -> np.ndarray:
    """Lift phase of each leg the controller produces at CPG period P: float64 (6,), LEG order."""
    if not period_steps > 0:
        raise AnalysisError(f"period must be positive, got {period_steps}")
    d = np.asarray(CTR_DELAY_STEPS, dtype=np.float64)
    return (d % period_steps) / period_steps


def rotation_distance(phases: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Largest circular difference after the best common rotation, in cycles.

    phases: float (6,); template: float (6,) or (K, 6). Returns float (K,) or
    a scalar: half the shortest arc that holds all six differences.
    """
    r = (np.asarray(phases, dtype=np.float64) - np.atleast_2d(template)) % 1.0
    r.sort(axis=1)
    gaps = np.diff(np.concatenate([r, r[:, :1] + 1.0], axis=1), axis=1)
    dist = (1.0 - gaps.max(axis=1)) / 2.0
    return dist if np.ndim(template) == 2 else dist[0]


@dataclass(frozen=True)
class GaitRule:
    """The label rule's parameters (see the module docstring)."""

    tolerance: float = 0.1
    #: A foot lands when its decoded contact reaches contact_on and lifts when it falls below
    #: contact_off (the reference controller treats a foot as swinging only below 0.05).
    contact_on: float = 0.5
    contact_off: float = 0.1
    bands: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(GAIT_BANDS))
    duty_range: tuple[float, float] = (0.3, 0.98)
    #: Contact or swing runs shorter than this (steps) are sensor flicker and removed.
    min_run: int = 2
    #: A lift-off this close (cycles) to a cycle boundary may fall in either cycle.
    boundary: float = 0.15
    #: Swings shorter than this fraction of a leg's neighbouring swings are unloading, not steps.
    min_swing_fraction: float = 0.5
    #: ... and shorter than this fraction when less than a swing's time of contact away (see lift_offs).
    near_swing_fraction: float = 0.8
    band_step: float = 0.1

    @cached_property
    def templates(self) -> dict[str, np.ndarray]:
        """Per gait, the controller patterns over its band: float (K, 6)."""
        d = np.asarray(CTR_DELAY_STEPS, dtype=np.float64)
        out = {}
        for gait, (lo, hi) in self.bands.items():
            if not 0 < lo <= hi:
                raise AnalysisError(f"gait band {gait} = ({lo}, {hi}) must be 0 < low <= high")
            periods = np.arange(lo, hi + self.band_step / 2, self.band_step)[:, None]
            out[gait] = (d[None, :] % periods) / periods
        return out

    def label(self, phases: np.ndarray) -> tuple[str, float]:
        """(gait or "unknown", distance to the nearest gait band in cycles)."""
        phases = np.asarray(phases, dtype=np.float64)
        if phases.shape != (6,) or not np.isfinite(phases).all():
            return UNKNOWN, math.inf
        best, best_d = UNKNOWN, math.inf
        for gait, tpl in self.templates.items():
            d = float(rotation_distance(phases, tpl).min())
            if d < best_d:
                best, best_d = gait, d
        return (best if best_d <= self.tolerance else UNKNOWN), best_d


@dataclass(frozen=True)
class Cycle:
    """One gait cycle, from a lift-off of R2 to its next.

    lift_phase, duty_factor: float64 (6,), LEG order (nan where the leg did not
    lift exactly once). swing_sets: the distinct largest sets of legs off the
    ground at the same time. distance: to the nearest gait band (cycles).
    """

    start: int
    stop: int
    lift_phase: np.ndarray
    duty_factor: np.ndarray
    min_feet_down: int
    swing_sets: tuple[frozenset[str], ...]
    gait: str
    distance: float
    reason: str = ""

    @property
    def period_steps(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class GaitAnalysis:
    """A contact sequence analysed cycle by cycle.

    contact: bool (T, 6), True = on the ground, after debouncing. duty_factor,
    lift_phase: float64 (6,) over the cycles of the majority gait (circular
    mean for phases). gait: the majority label of the cycles ("unknown" when
    there are none or unknown wins).
    """

    contact: np.ndarray
    cycles: tuple[Cycle, ...]
    gait: str
    duty_factor: np.ndarray
    lift_phase: np.ndarray
    min_feet_down: int
    swing_sets: tuple[frozenset[str], ...]
    period_steps: float

    @property
    def labels(self) -> list[str]:
        return [c.gait for c in self.cycles]

    def to_dict(self) -> dict:
        """JSON-ready summary (per-leg values keyed by leg name)."""
        return {
            "gait": self.gait,
            "cycles": len(self.cycles),
            "labels": dict(Counter(self.labels)),
            "period_steps": rounded(self.period_steps),
            "duty_factor": {leg: rounded(v) for leg, v in zip(LEG_NAMES, self.duty_factor)},
            "lift_phase": {leg: rounded(v) for leg, v in zip(LEG_NAMES, self.lift_phase)},
            "min_feet_down": self.min_feet_down,
            "swing_sets": [sorted(s) for s in self.swing_sets],
        }


def contacts_from_feet(foot: np.ndarray, threshold: float = 0.5, release: float | None = None) -> np.ndarray:
    """On-ground mask from decoded foot channels: foot float (T, 6) in [0, 1] → bool (T, 6).

    A Schmitt trigger: a foot lands when its signal reaches ``threshold`` and
    stays down until it falls below ``release`` (None: the same threshold), so
    a foot that carries less of the body for a moment (sensor noise, a stone
    under it) is not a lift. The first sample is on the ground when ≥ threshold.
    """
    foot = np.asarray(foot, dtype=np.float64)
    if foot.ndim != 2 or foot.shape[1] != 6:
        raise AnalysisError(f"foot contacts must have shape (T, 6), got {foot.shape}")
    if not np.isfinite(foot).all():
        raise AnalysisError("foot contacts contain nan or inf")
    on = foot >= threshold
    if release is None or release >= threshold or len(foot) == 0:
        return on
    off = foot < release
    out = np.empty_like(on)
    state = on[0].copy()
    for t in range(len(foot)):
        state = np.where(on[t], True, np.where(off[t], False, state))
        out[t] = state
    return out


def debounce(contact: np.ndarray, min_run: int) -> np.ndarray:
    """Remove runs (on or off) shorter than min_run steps from bool (T, 6); edges kept."""
    out = np.array(contact, dtype=bool, copy=True)
    if min_run <= 1:
        return out
    for j in range(out.shape[1]):
        col = out[:, j]
        changed = True
        while changed:
            changed = False
            edges = np.flatnonzero(np.diff(col.astype(np.int8))) + 1
            bounds = np.concatenate(([0], edges, [len(col)]))
            for a, b in zip(bounds[1:-2], bounds[2:-1]):  # interior runs only
                if b - a < min_run:
                    col[a:b] = not col[a]
                    changed = True
                    break
    return out


def lift_offs(contact: np.ndarray, min_swing_fraction: float = 0.0, near_swing_fraction: float = 0.0) -> list[np.ndarray]:
    """Per leg, the steps at which the foot leaves the ground (on at t−1, off at t).

    Only steps count, not a foot unloading (stones, sand, a slipping foot); a
    step's swing is set by the CTr command and is about as long every cycle:

    - min_swing_fraction > 0: a swing shorter than that fraction of the longer
      of its neighbouring swings (same leg, the one before and the one after)
      is dropped;
    - near_swing_fraction > 0: so is a swing shorter than that fraction of a
      neighbour when the contact between the two is shorter than that
      neighbour. A leg cannot finish a stance within one swing's time (every
      AMOS II gait holds a foot down 4-6 times as long as it swings), so a
      loss of contact that close to a longer swing is the foot slipping or
      unloading as its step begins or ends. Regular steps, however short, are
      a stance apart and stay.
    """
    c = np.asarray(contact, dtype=bool)
    out = []
    for j in range(c.shape[1]):
        col = c[:, j]
        lifts = np.flatnonzero(col[:-1] & ~col[1:]) + 1
        if (min_swing_fraction > 0 or near_swing_fraction > 0) and lifts.size:
            downs = np.flatnonzero(~col[:-1] & col[1:]) + 1
            ends = np.array([downs[downs > a][0] if (downs > a).any() else len(col) for a in lifts])
            length = ends - lifts
            prev_len = np.concatenate([[0], length[:-1]])
            next_len = np.concatenate([length[1:], [0]])
            gap_before = np.concatenate([[np.inf], lifts[1:] - ends[:-1]])  # contact since the previous swing
            gap_after = np.concatenate([gap_before[1:], [np.inf]])
            unloading = length < min_swing_fraction * np.maximum(prev_len, next_len)
            unloading |= (length < near_swing_fraction * prev_len) & (gap_before < prev_len)
            unloading |= (length < near_swing_fraction * next_len) & (gap_after < next_len)
            lifts = lifts[~unloading]
        out.append(lifts)
    return out


def _swing_sets(contact: np.ndarray) -> tuple[frozenset[str], ...]:
    sets: list[frozenset[str]] = []
    for row in ~contact:
        s = frozenset(LEG_NAMES[j] for j in np.flatnonzero(row))
        if s and s not in sets:
            sets.append(s)
    return tuple(s for s in sets if not any(s < other for other in sets))


def _leg_phase(lifts: np.ndarray, start: int, stop: int, margin: float) -> float:
    period = stop - start
    lo, hi = start - margin * period, stop + margin * period
    near = lifts[(lifts >= lo) & (lifts < hi)]
    if near.size == 0:
        return math.nan
    ph = ((near - start) / period) % 1.0
    # Lifts that are the same lift seen across a boundary merge; anything else is a second step.
    angles = np.exp(2j * np.pi * ph)
    mean = np.angle(angles.mean()) / (2 * np.pi) % 1.0
    spread = np.abs(((ph - mean) + 0.5) % 1.0 - 0.5).max()
    if spread > margin:
        return math.nan
    inside = ((near >= start) & (near < stop)).sum()
    if inside > 1 and spread > margin / 2:
        return math.nan
    return float(mean)


def analyze(foot: np.ndarray, rule: GaitRule | None = None) -> GaitAnalysis:
    """Analyse foot contacts: foot float or bool (T, 6), LEG order, 1/True = on the ground."""
    rule = rule or GaitRule()
    contact = contacts_from_feet(np.asarray(foot, dtype=np.float64), rule.contact_on, rule.contact_off)
    contact = debounce(contact, rule.min_run)
    lifts = lift_offs(contact, rule.min_swing_fraction, rule.near_swing_fraction)
    ref = lifts[_REF]
    cycles = []
    for start, stop in zip(ref[:-1], ref[1:]):
        start, stop = int(start), int(stop)
        window = contact[start:stop]
        phases = np.array([_leg_phase(lifts[j], start, stop, rule.boundary) for j in range(6)])
        phases[_REF] = 0.0
        duty = window.mean(axis=0)
        reason = ""
        if not np.isfinite(phases).all():
            legs = [LEG_NAMES[j] for j in np.flatnonzero(~np.isfinite(phases))]
            gait, dist, reason = UNKNOWN, math.inf, f"{' '.join(legs)} did not lift exactly once"
        elif not ((duty >= rule.duty_range[0]) & (duty <= rule.duty_range[1])).all():
            gait, dist = UNKNOWN, math.inf
            reason = f"duty factor outside {rule.duty_range}"
        else:
            gait, dist = rule.label(phases)
            if gait == UNKNOWN:
                reason = f"phases {dist:.2f} cycle from the nearest gait (tolerance {rule.tolerance})"
        cycles.append(
            Cycle(
                start=start,
                stop=stop,
                lift_phase=phases,
                duty_factor=duty,
                min_feet_down=int(window.sum(axis=1).min()),
                swing_sets=_swing_sets(window),
                gait=gait,
                distance=dist,
                reason=reason,
            )
        )
    return summarize(contact, tuple(cycles))


def gait_counts(counts: Mapping[str, int]) -> str:
    """"8 tripod, 3 wave" (most first, ties by name): gait counts for people, not a Python dict; "" for none."""
    return ", ".join(f"{n} {gait}" for gait, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])) if n)


def summarize(contact: np.ndarray, cycles: Sequence[Cycle]) -> GaitAnalysis:
    """A GaitAnalysis over the given cycles of a contact mask (e.g. one course segment)."""
    cycles = tuple(cycles)
    counts = Counter(c.gait for c in cycles)
    gait = counts.most_common(1)[0][0] if cycles else UNKNOWN
    chosen = [c for c in cycles if c.gait == gait] or list(cycles)
    if chosen:
        span = np.concatenate([np.arange(c.start, c.stop) for c in chosen])
        duty = contact[span].mean(axis=0)
        ph = np.array([c.lift_phase for c in chosen])
        z = np.exp(2j * np.pi * ph)
        seen = np.isfinite(ph).sum(axis=0)
        mean = np.where(seen > 0, np.nansum(z, axis=0) / np.maximum(seen, 1), np.nan)
        phase = np.angle(mean) / (2 * np.pi) % 1.0
        min_feet = min(c.min_feet_down for c in chosen)
        sets: list[frozenset[str]] = []
        for c in chosen:
            sets += [s for s in c.swing_sets if s not in sets]
        swing = tuple(s for s in sets if not any(s < o for o in sets))
        period = float(np.median([c.period_steps for c in chosen]))
    else:
        duty = np.full(6, math.nan)
        phase = np.full(6, math.nan)
        min_feet = int(contact.sum(axis=1).min()) if len(contact) else 6
        swing, period = (), math.nan
    return GaitAnalysis(
        contact=contact,
        cycles=cycles,
        gait=gait,
        duty_factor=duty,
        lift_phase=phase,
        min_feet_down=min_feet,
        swing_sets=swing,
        period_steps=period,
    )


def cycles_between(analysis: GaitAnalysis, start: int, stop: int) -> list[Cycle]:
    """Cycles that begin in [start, stop) (steps)."""
    return [c for c in analysis.cycles if start <= c.start < stop]


def settled_cycle(cycles: Sequence[Cycle], event_step: int, gait: str, run: int = 2) -> Cycle | None:
    """The cycle at which the gait is settled after event_step, or None if it never is.

    Settled: the first cycle starting at or after event_step that begins a run
    of ``run`` consecutive cycles labelled ``gait`` (or runs to the end).
    """
    after = [c for c in cycles if c.start >= event_step]
    for i, c in enumerate(after):
        window = after[i : i + run]
        if all(w.gait == gait for w in window):
            return c
    return None


def settle_latency(cycles: Sequence[Cycle], event_step: int, gait: str, run: int = 2) -> float | None:
    """Cycles from event_step until the gait is settled (see settled_cycle), or None if it never is.

    The latency is (the settled cycle's start − event_step) / its period.
    """
    c = settled_cycle(cycles, event_step, gait, run)
    return None if c is None else (c.start - event_step) / c.period_steps


def synthesize(
    phases: Sequence[float] | np.ndarray,
    period_steps: float,
    cycles: int,
    swing_steps: float,
    *,
    jitter_steps: float = 0.0,
    flicker_rate: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A contact sequence: bool (T, 6), leg i off the ground for swing_steps from each lift.

    Lifts at (k + phases[i])·period_steps, each moved by uniform ±jitter_steps;
    flicker_rate flips single samples at random (sensor noise).
    """
    rng = rng or np.random.default_rng(0)
    phases = np.asarray(phases, dtype=np.float64)
    n = int(math.ceil((cycles + 1) * period_steps))
    contact = np.ones((n, 6), dtype=bool)
    for j in range(6):
        for k in range(-1, cycles + 1):
            t = (k + phases[j]) * period_steps + rng.uniform(-jitter_steps, jitter_steps)
            a, b = int(round(t)), int(round(t + swing_steps))
            contact[max(a, 0) : max(min(b, n), 0), j] = False
    if flicker_rate:
        contact ^= rng.random(contact.shape) < flicker_rate
    return contact
