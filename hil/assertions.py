"""Check a run against its scenario: gait per segment, transitions, energy, loop timing, outcome.

Inputs are what the stack received and decided (``Observation``: decoded foot
contacts and current per step, its gait decisions, its run summary) plus,
where there is one, the emulator's ground truth of the body position (on the
robot: none; segments then follow the stack's own switches and the
scenario's lengths). ``evaluate`` returns every check with its reason.

Definitions:

- a segment's span: the steps while the body is over it (truth x);
- a transition: a gait switch of the stack (``/gait/decision`` with a new
  c). Its ``settle_cycles`` count from the switch (the classification that
  triggered it) to the first of two consecutive cycles of the new gait, in
  cycles of the new gait (``settle_cycles_old``: in cycles of the old gait,
  its median period over the last three cycles before the switch);
  ``latency_cycles`` count from the body crossing the boundary it belongs to
  (negative: settled before the body got there — the camera looks ahead),
  checked against ``max_transition_cycles`` at every boundary; the switch out
  of the start gait into the first segment's gait crosses no boundary (and
  includes the delay lines filling from zero), so it is only reported: the
  first segment's gait check covers it;
- a segment's observed gait: the majority label of its cycles once settled,
  i.e. after the transition into it settled and before the next switch;
- energy per metre (paper eq. 1, ``emulator.energy.measure``, as the sweep and
  calibrate measure it): Σ I·5 V·Δt / distance walked, with I the stack's
  decoded current, over whole gait cycles of the segment's steady stretch
  (after the start-up transient of the walk or of the gait switch before it,
  up to the next switch or the segment's end), while all six feet stand on
  the segment's ground (FEET_REACH_M inside its boundaries).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from emulator.energy import FEET_REACH_M, measure, steady_from
from hil.analysis import (
    LEG_NAMES,
    UNKNOWN,
    GaitAnalysis,
    GaitRule,
    analyze,
    lift_offs,
    settle_latency,
)
from hil.scenario import Scenario

CONTROL_PERIOD_S = 0.0372


@dataclass(frozen=True)
class Observation:
    """What a run produced, per stack step.

    foot: float (T, 6) decoded contacts (1 = ground); current_A: float (T,);
    x_m: float (T,) body position from the truth, or None on the robot.
    decisions: (step, gait, c) of every /gait/decision, the start included.
    summary: the stack's RunSummary dict.
    """

    foot: np.ndarray
    current_A: np.ndarray
    decisions: tuple[tuple[int, str, float], ...]
    summary: dict[str, Any]
    x_m: np.ndarray | None = None
    period_s: float = CONTROL_PERIOD_S


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    detail: str


@dataclass(frozen=True)
class SegmentResult:
    terrain: str
    expected_gait: str | None
    observed_gait: str
    duty_factor: float | None
    energy_J_per_m: float | None
    start_s: float | None
    stop_s: float | None
    distance_m: float | None
    settled_cycles: int

    def to_dict(self) -> dict[str, Any]:
        return {k: _round(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Transition:
    at_s: float
    from_gait: str
    to_gait: str
    latency_cycles: float | None
    settle_cycles: float | None
    boundary_m: float | None
    #: The same settling time in cycles of the old gait (its period before the switch).
    settle_cycles_old: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "at_s": _round(self.at_s),
            "from": self.from_gait,
            "to": self.to_gait,
            "latency_cycles": _round(self.latency_cycles),
            "settle_cycles": _round(self.settle_cycles),
            "settle_cycles_old": _round(self.settle_cycles_old),
            "boundary_m": _round(self.boundary_m),
        }


@dataclass(frozen=True)
class Evaluation:
    checks: tuple[Check, ...]
    segments: tuple[SegmentResult, ...]
    transitions: tuple[Transition, ...]
    loop: dict[str, float | None]
    outcome: str
    analysis: GaitAnalysis
    boundary_steps: tuple[int | None, ...] = field(default=())

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]


def _round(v: Any) -> Any:
    if isinstance(v, float):
        return None if not math.isfinite(v) else round(v, 4)
    return v


def outcome_of(summary: dict[str, Any]) -> str:
    """The scenario outcome name (see hil.scenario.EXITS) of a run summary."""
    code = summary.get("exit_code")
    reason = str(summary.get("stop_reason", ""))
    if code == 0:
        return "ok"
    if code == 2:
        return "link-lost" if "link closed" in reason else "link-failures"
    if code == 130:
        return "interrupted"
    return "error"


def crossing_steps(x_m: np.ndarray, boundaries_m: Sequence[float]) -> list[int | None]:
    """First step at which x reaches each boundary (None: never)."""
    out: list[int | None] = []
    for b in boundaries_m:
        hit = np.flatnonzero(x_m >= b)
        out.append(int(hit[0]) if hit.size else None)
    return out


def _energy(obs: Observation, a: int, b: int, switch_steps: Sequence[int],
            cycles: Sequence[Any]) -> tuple[float | None, float | None]:
    """(distance m, J/m) of a segment's steady stretch (``emulator.energy.measure``; None on the robot).

    Steps [a, b) are the body's span over the segment, narrowed to where all feet stand on it;
    the stretches between the stack's c changes (the start counts as one), each after its
    start-up transient; the segment's is the longest part of one inside [a, b).
    """
    if obs.x_m is None:
        return None, None
    x = np.concatenate([[0.0], obs.x_m])
    n = len(obs.current_A)
    if a > 0:  # all six feet on the segment's ground: FEET_REACH_M inside each boundary the body crossed
        a = int(np.argmax(x >= x[a] + FEET_REACH_M)) if x[-1] >= x[a] + FEET_REACH_M else n
    if b < n:
        b = int(np.argmax(x >= x[b] - FEET_REACH_M))
    changes = [0, *sorted(switch_steps), n]
    stretches = [(max(a, steady_from(lo, period_s=obs.period_s)), min(b, hi)) for lo, hi in zip(changes, changes[1:])]
    lo, hi = max(stretches, key=lambda s: s[1] - s[0])
    m = measure(obs.current_A, x, [c.start for c in cycles], lo, hi, obs.period_s)
    return (m.distance_m if m.cycles else None), m.energy_J_per_m


def _stuck_legs(analysis: GaitAnalysis, from_step: int) -> tuple[str, ...]:
    """Legs that stopped stepping regularly after from_step.

    A leg counts when it lifts less than a quarter as often as the typical leg,
    or when it does not lift exactly once in at least half of the cycles.
    """
    lifts = [l[l >= from_step] for l in lift_offs(analysis.contact, GaitRule().min_swing_fraction, GaitRule().near_swing_fraction)]
    counts = np.array([len(l) for l in lifts])
    typical = np.median(counts)
    stuck = {LEG_NAMES[j] for j in range(6) if typical == 0 or counts[j] < 0.25 * typical}
    after = [c for c in analysis.cycles if c.start >= from_step]
    if after:
        irregular = np.mean([~np.isfinite(c.lift_phase) for c in after], axis=0)
        stuck |= {LEG_NAMES[j] for j in np.flatnonzero(irregular >= 0.5)}
    return tuple(sorted(stuck))


def _fault_start_s(scenario: Scenario) -> float:
    items = scenario.faults.get("stuck_servo", ())
    items = [items] if isinstance(items, str) else list(items)
    times = [float(s.partition("@")[2] or 0.0) for s in items]
    return min(times) if times else 0.0


def evaluate(scenario: Scenario, obs: Observation, rule: GaitRule | None = None) -> Evaluation:
    """Every check of the scenario's expectations against the observation."""
    rule = rule or GaitRule()
    exp = scenario.expect
    analysis = analyze(obs.foot, rule)
    cycles = analysis.cycles
    n = len(obs.foot)
    checks: list[Check] = []
    period = obs.period_s

    # -- outcome -------------------------------------------------------------------------
    outcome = outcome_of(obs.summary)
    checks.append(Check("exit", outcome == exp.exit,
                        f"expected {exp.exit}, got {outcome} ({obs.summary.get('stop_reason', '?')})"))

    # -- segment spans -------------------------------------------------------------------
    boundaries = scenario.boundaries_m()
    starts_m = [0.0, *boundaries]
    if obs.x_m is not None:
        cross = crossing_steps(obs.x_m, boundaries)
    else:  # the robot: segments follow the stack's switches
        switch_steps = [s for s, _, _ in obs.decisions[1:]]
        cross = [switch_steps[i] if i < len(switch_steps) else None for i in range(len(boundaries))]
    seg_start: list[int | None] = [0, *cross]

    # -- transitions ---------------------------------------------------------------------
    transitions: list[Transition] = []
    settle_step: dict[int, int] = {}  # segment index → step its gait settled
    switches = []
    prev_c = obs.decisions[0][2] if obs.decisions else None
    prev_gait = obs.decisions[0][1] if obs.decisions else UNKNOWN
    for step, gait, c in obs.decisions[1:]:
        if c != prev_c:
            switches.append((step, prev_gait, gait))
        prev_c, prev_gait = c, gait
    for step, old, new in switches:
        settle = settle_latency(cycles, step, new)
        settled_at = settle_old = None
        if settle is not None:
            first = next(c for c in cycles if c.start >= step and c.start - step == round(settle * c.period_steps))
            settled_at = first.start
            before = [c.period_steps for c in cycles if c.stop <= step][-3:]
            settle_old = (settled_at - step) / float(np.median(before)) if before else None
        # the boundary this switch belongs to: the nearest crossing into a segment expecting `new`
        cand = [
            i for i in range(len(scenario.segments))
            if scenario.segments[i].gait == new and seg_start[i] is not None
        ]
        seg = min(cand, key=lambda i: abs(seg_start[i] - step), default=None)
        latency = None
        if seg is not None and settled_at is not None:
            p_new = next(c.period_steps for c in cycles if c.start == settled_at)
            latency = (settled_at - seg_start[seg]) / p_new
            settle_step.setdefault(seg, settled_at)
        transitions.append(Transition(
            at_s=step * period, from_gait=old, to_gait=new, latency_cycles=latency,
            settle_cycles=settle, boundary_m=starts_m[seg] if seg is not None else None,
            settle_cycles_old=settle_old,
        ))
        if seg:  # the first segment has no boundary: the start-up is checked by its gait alone
            ok = latency is not None and latency <= exp.max_transition_cycles
            checks.append(Check(
                f"transition {old}→{new} at {starts_m[seg]:g} m", ok,
                f"settled {latency:.2f} cycles after the body crossed (limit {exp.max_transition_cycles:g})"
                if latency is not None else f"{new} never settled after the switch at {step * period:.1f} s",
            ))
    if exp.switches is not None:
        checks.append(Check("switches", len(switches) == exp.switches,
                            f"expected {exp.switches} gait switch(es), got {len(switches)}"))

    # -- segments ------------------------------------------------------------------------
    segments: list[SegmentResult] = []
    switch_steps = [s for s, _, _ in switches]
    for i, seg in enumerate(scenario.segments):
        a = seg_start[i]
        b = next((s for s in seg_start[i + 1:] if s is not None), n) if a is not None else None
        if a is None or b is None or b <= a:
            segments.append(SegmentResult(seg.terrain, seg.gait, "not reached", None, None, None, None, None, 0))
            if seg.gait is not None:
                checks.append(Check(f"segment {i} {seg.terrain}", False, "the robot never reached it"))
            continue
        if i == 0 and i not in settle_step and seg.gait is not None:
            # the start is a transition too: the delay lines fill (82 steps) before the gait shows
            start_settle = settle_latency(cycles, 0, seg.gait)
            if start_settle is not None:
                settle_step[0] = next(c.start for c in cycles if c.start == round(start_settle * c.period_steps))
        lo = max(a, settle_step.get(i, a))
        hi = min([b, *[s for s in switch_steps if s > lo]])
        inside = [c for c in cycles if lo <= c.start and c.stop <= hi]
        counts = Counter(c.gait for c in inside)
        observed = counts.most_common(1)[0][0] if inside else UNKNOWN
        span = np.concatenate([np.arange(c.start, c.stop) for c in inside]) if inside else np.arange(0)
        duty = float(analysis.contact[span].mean()) if span.size else None
        dist, e_per_m = _energy(obs, a, b, switch_steps, cycles)
        segments.append(SegmentResult(
            seg.terrain, seg.gait, observed, duty, e_per_m, a * period, b * period, dist, len(inside)))
        if seg.gait is not None:
            ok = observed == seg.gait and len(inside) >= exp.min_cycles
            checks.append(Check(
                f"segment {i} {seg.terrain} gait", ok,
                f"expected {seg.gait}, observed {observed} over {len(inside)} settled cycle(s) "
                f"({dict(counts)}; need ≥ {exp.min_cycles})",
            ))
        if seg.energy_J_per_m is not None:
            lo_e, hi_e = seg.energy_J_per_m
            ok = e_per_m is not None and lo_e <= e_per_m <= hi_e
            checks.append(Check(
                f"segment {i} {seg.terrain} energy", ok,
                f"{e_per_m:.1f} J/m, bounds [{lo_e:g}, {hi_e:g}]" if e_per_m is not None
                else "no distance walked to divide by",
            ))

    # -- distance, link, stuck legs, loop ---------------------------------------------------
    if exp.min_distance_m is not None:
        walked = float(obs.x_m[-1] - obs.x_m[0]) if obs.x_m is not None and len(obs.x_m) else None
        checks.append(Check("distance", walked is not None and walked >= exp.min_distance_m,
                            f"walked {walked if walked is None else round(walked, 3)} m, need ≥ {exp.min_distance_m:g}"))
    if exp.link_failures is not None:
        lo_f, hi_f = exp.link_failures
        got = int(obs.summary.get("link_failures", 0))
        checks.append(Check("link failures", lo_f <= got <= hi_f, f"{got} failed exchange(s), bounds [{lo_f:g}, {hi_f:g}]"))
    if exp.stuck_legs is not None:
        from_step = int(math.ceil(_fault_start_s(scenario) / period)) + 90  # the delay line's worth
        got_legs = _stuck_legs(analysis, from_step)
        checks.append(Check("stuck legs", got_legs == exp.stuck_legs,
                            f"expected {list(exp.stuck_legs)} to stop stepping, got {list(got_legs)}"))
    timing = obs.summary.get("timing") or {}
    loop = {"period_ms": timing.get("period_median_ms"), "jitter_p99_ms": timing.get("period_p99_abs_jitter_ms")}
    if exp.loop_period_ms is not None:
        lo_p, hi_p = exp.loop_period_ms
        got = loop["period_ms"]
        checks.append(Check("loop period", got is not None and lo_p <= got <= hi_p,
                            f"median {got} ms, bounds [{lo_p:g}, {hi_p:g}]"))
    if exp.loop_jitter_p99_ms is not None:
        got = loop["jitter_p99_ms"]
        checks.append(Check("loop jitter", got is not None and got <= exp.loop_jitter_p99_ms,
                            f"p99 {got} ms, limit {exp.loop_jitter_p99_ms:g}"))
    return Evaluation(tuple(checks), tuple(segments), tuple(transitions), loop, outcome, analysis, tuple(cross))


def saving_check(comparison: Any, saving_min: float) -> Check:
    """``[expect] adaptive_saving_min``: adaptive's energy per metre over the course (a hil.compare.Comparison)
    at least saving_min below the best fixed gait's."""
    adaptive, best = comparison.adaptive, comparison.best_fixed
    return Check("adaptive saving", comparison.saving >= saving_min,
                 f"adaptive {adaptive.energy_J_per_m:.1f} J/m, best fixed ({best.table}) {best.energy_J_per_m:.1f} J/m "
                 f"over {adaptive.distance_m:.2f} m: saving {comparison.saving:.1%}, need ≥ {saving_min:.1%}")
