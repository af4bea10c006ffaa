"""Check a run against its scenario: gait per segment, transitions, energy, loop timing, outcome.

Inputs are what the stack received and decided (``Observation``: decoded foot
contacts and current per step, its gait decisions, its run summary) plus
where the body was: the emulator's ground truth of its position, or on the
robot the steps at which it crossed each boundary (``marks``: the operator,
a light barrier, a motion-capture log). Boundaries never come from the
stack's own decisions; with neither truth nor marks the segment and
transition checks are "not checked" (``Check.passed`` None), never a pass or
a fail. ``evaluate`` returns every check with its reason.

Definitions:

- a segment's span: the steps while the body is over it (truth x, or from
  its start mark to the next mark);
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
- energy per metre (paper eq. 1): Σ I·5 V·Δt / distance, with I the stack's
  decoded current. With the emulator's truth it is ``emulator.energy.measure``,
  as the sweep and calibrate measure it: over whole gait cycles of the
  segment's steady stretch (after the start-up transient of the walk or of the
  gait switch before it, up to the next switch or the segment's end), while all
  six feet stand on the segment's ground (FEET_REACH_M inside its boundaries).
  With marks, over the marked span, the distance is the segment's length, so
  the last segment needs a mark at its end (a mark after the last boundary).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from amos.control import CONTROL_PERIOD_S
from emulator.energy import FEET_REACH_M, SUPPLY_V, measure, steady_from
from hil.analysis import (
    LEG_NAMES,
    UNKNOWN,
    Cycle,
    GaitAnalysis,
    GaitRule,
    analyze,
    lift_offs,
    settled_cycle,
)
from hil.scenario import Scenario



@dataclass(frozen=True)
class Observation:
    """What a run produced, per stack step.

    foot: float (T, 6) decoded contacts (1 = ground); current_A: float (T,);
    x_m: float (T,) body position from the truth, or None on the robot.
    marks: on the robot, the step at which the body crossed each boundary in
    order (one more: the end of the last segment), or None without marks.
    decisions: (step, gait, c) of every /gait/decision, the start included.
    summary: the stack's RunSummary dict.
    """

    foot: np.ndarray
    current_A: np.ndarray
    decisions: tuple[tuple[int, str, float], ...]
    summary: dict[str, Any]
    x_m: np.ndarray | None = None
    period_s: float = CONTROL_PERIOD_S
    marks: tuple[int, ...] | None = None


#: Why segment and transition checks are not checked on a run without truth or marks.
NO_BOUNDARIES = "not checked: no boundaries (no truth and no marks: give --marks FILE or mark at each boundary)"


@dataclass(frozen=True)
class Check:
    """One check's result; ``passed`` None: not checked (``detail`` says why)."""

    name: str
    passed: bool | None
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
        return all(c.passed is not False for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if c.passed is False]

    @property
    def not_checked(self) -> list[Check]:
        return [c for c in self.checks if c.passed is None]


def _round(v: Any) -> Any:
    if isinstance(v, float):
        return None if not math.isfinite(v) else round(v, 4)
    return v


def outcome_of(summary: dict[str, Any]) -> str:
    """The scenario outcome name (see hil.scenario.EXITS) of a run summary (its ``stop``).

    A summary without ``stop`` (recorded before it existed) goes by its exit code alone.
    """
    from amos.capture import StopReason

    try:
        stop = StopReason(summary.get("stop"))
    except ValueError:
        return {0: "ok", 130: "interrupted"}.get(summary.get("exit_code"), "error")
    return {
        StopReason.COMPLETED: "ok",
        StopReason.LINK_CLOSED: "link-lost",
        StopReason.LINK_FAILURES: "link-failures",
        StopReason.INTERRUPTED: "interrupted",
        StopReason.SIGNAL: "interrupted",
    }.get(stop, "error")


def crossing_steps(x_m: np.ndarray, boundaries_m: Sequence[float]) -> list[int | None]:
    """First step at which x reaches each boundary (None: never)."""
    out: list[int | None] = []
    for b in boundaries_m:
        hit = np.flatnonzero(x_m >= b)
        out.append(int(hit[0]) if hit.size else None)
    return out


def _energy(obs: Observation, a: int, b: int, marked_m: float | None, switch_steps: Sequence[int],
            cycles: Sequence[Any]) -> tuple[float | None, float | None]:
    """(distance m, J/m) of segment steps [a, b): the truth's steady stretch, else the marked span."""
    if obs.x_m is None:
        return _marked_energy(obs, a, b, marked_m)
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


def _marked_energy(obs: Observation, a: int, b: int, marked_m: float | None) -> tuple[float | None, float | None]:
    """(distance, J/m) over the marked span [a, b) of a segment ``marked_m`` long (None: not marked at its end)."""
    if b - a < 2 or marked_m is None:
        return None, None
    joules = float(np.sum(obs.current_A[a:b]) * SUPPLY_V * obs.period_s)
    return marked_m, (joules / marked_m if marked_m > 0.01 else None)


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


def gait_switches(decisions: Sequence[tuple[int, str, float]]) -> list[tuple[int, str, str]]:
    """(step, old gait, new gait) of every decision that changed c."""
    switches = []
    prev_c = decisions[0][2] if decisions else None
    prev_gait = decisions[0][1] if decisions else UNKNOWN
    for step, gait, c in decisions[1:]:
        if c != prev_c:
            switches.append((step, prev_gait, gait))
        prev_c, prev_gait = c, gait
    return switches


def segment_starts(scenario: Scenario, obs: Observation) -> list[int | None] | None:
    """The step each segment starts at (the first: 0; None: never reached), from the truth or the
    marks; then one more, the step the last segment ends at (None: the run ended on it).
    None without truth or marks."""
    boundaries = scenario.boundaries_m()
    if obs.x_m is not None:
        return [0, *crossing_steps(obs.x_m, boundaries), None]
    if obs.marks is None:
        return None
    marks = list(obs.marks[: len(boundaries) + 1])
    return [0, *marks, *[None] * (len(boundaries) + 1 - len(marks))]


@dataclass(frozen=True)
class _Context:
    """What every check reads: the scenario, the observation, its analysis and segment starts."""

    scenario: Scenario
    obs: Observation
    analysis: GaitAnalysis
    #: segment starts and the last segment's end (see segment_starts); None: no boundaries
    seg_start: list[int | None] | None
    switches: list[tuple[int, str, str]]

    @property
    def starts_m(self) -> list[float]:
        return [0.0, *self.scenario.boundaries_m()]


def check_exit(ctx: _Context, outcome: str) -> Check:
    exp = ctx.scenario.expect
    return Check("exit", outcome == exp.exit,
                 f"expected {exp.exit}, got {outcome} ({ctx.obs.summary.get('stop_reason', '?')})")


def _boundary_of(ctx: _Context, step: int, new: str) -> int | None:
    """The segment a switch into `new` belongs to: the nearest crossing into a segment expecting it."""
    segs = ctx.scenario.segments
    if ctx.seg_start is None:
        return None
    cand = [i for i in range(len(segs)) if segs[i].gait == new and ctx.seg_start[i] is not None]
    return min(cand, key=lambda i: abs(ctx.seg_start[i] - step), default=None)


def transition_of(ctx: _Context, step: int, old: str, new: str) -> tuple[Transition, int | None, Cycle | None]:
    """One gait switch measured: (the transition, its segment, the cycle the new gait settled at)."""
    cycles = ctx.analysis.cycles
    settled = settled_cycle(cycles, step, new)
    settle = settle_old = None
    if settled is not None:
        settle = (settled.start - step) / settled.period_steps
        before = [c.period_steps for c in cycles if c.stop <= step][-3:]
        settle_old = (settled.start - step) / float(np.median(before)) if before else None
    seg = _boundary_of(ctx, step, new)
    latency = None
    if seg is not None and settled is not None:
        latency = (settled.start - ctx.seg_start[seg]) / settled.period_steps
    period = ctx.obs.period_s
    return Transition(
        at_s=step * period, from_gait=old, to_gait=new, latency_cycles=latency, settle_cycles=settle,
        boundary_m=ctx.starts_m[seg] if seg is not None else None, settle_cycles_old=settle_old,
    ), seg, settled


def check_transition(ctx: _Context, t: Transition, seg: int) -> Check:
    """A switch at a boundary settles within max_transition_cycles of the body crossing it."""
    limit = ctx.scenario.expect.max_transition_cycles
    ok = t.latency_cycles is not None and t.latency_cycles <= limit
    return Check(
        f"transition {t.from_gait}→{t.to_gait} at {ctx.starts_m[seg]:g} m", ok,
        f"settled {t.latency_cycles:.2f} cycles after the body crossed (limit {limit:g})"
        if t.latency_cycles is not None else f"{t.to_gait} never settled after the switch at {t.at_s:.1f} s",
    )


def check_switches(ctx: _Context) -> Check | None:
    expected = ctx.scenario.expect.switches
    if expected is None:
        return None
    got = len(ctx.switches)
    return Check("switches", got == expected, f"expected {expected} gait switch(es), got {got}")


def _transitions(ctx: _Context) -> tuple[list[Transition], dict[int, int], list[Check]]:
    """Every switch measured, the step each segment's gait settled at, and the boundary checks."""
    transitions: list[Transition] = []
    settle_step: dict[int, int] = {}  # segment index → step its gait settled
    checks: list[Check] = []
    for step, old, new in ctx.switches:
        t, seg, settled = transition_of(ctx, step, old, new)
        transitions.append(t)
        if seg is not None and settled is not None:
            settle_step.setdefault(seg, settled.start)
        if seg is not None and seg > 0:  # the first segment has no boundary: the start is checked by its gait
            checks.append(check_transition(ctx, t, seg))
    if ctx.seg_start is None:
        checks += [Check(f"transition at {b:g} m", None, NO_BOUNDARIES) for b in ctx.scenario.boundaries_m()]
    return transitions, settle_step, checks


def _span(ctx: _Context, i: int) -> tuple[int, int, bool] | None:
    """Segment i's steps [a, b) and whether b is where the body left it (not the end of the run);
    None when the robot never reached it."""
    a = ctx.seg_start[i]
    if a is None:
        return None
    b = next((s for s in ctx.seg_start[i + 1:] if s is not None), None)
    n = len(ctx.obs.foot)
    b, left = (b, True) if b is not None and b <= n else (n, False)
    return (a, b, left) if b > a else None


def _start_settle(ctx: _Context, gait: str) -> int | None:
    # the start is a transition too: the delay lines fill (82 steps) before the gait shows
    settled = settled_cycle(ctx.analysis.cycles, 0, gait)
    return None if settled is None else settled.start


def measure_segment(ctx: _Context, i: int, span: tuple[int, int, bool], settled_at: int | None
                    ) -> tuple[SegmentResult, Counter]:
    """Segment i's observed gait (over its settled cycles), duty factor and energy."""
    seg = ctx.scenario.segments[i]
    a, b, left = span
    lo = max(a, settled_at if settled_at is not None else a)
    hi = min([b, *[s for s, _, _ in ctx.switches if s > lo]])
    inside = [c for c in ctx.analysis.cycles if lo <= c.start and c.stop <= hi]
    counts = Counter(c.gait for c in inside)
    observed = counts.most_common(1)[0][0] if inside else UNKNOWN
    steps = np.concatenate([np.arange(c.start, c.stop) for c in inside]) if inside else np.arange(0)
    duty = float(ctx.analysis.contact[steps].mean()) if steps.size else None
    dist, e_per_m = _energy(ctx.obs, a, b, seg.length_m if left else None, [s for s, _, _ in ctx.switches],
                            ctx.analysis.cycles)
    period = ctx.obs.period_s
    return SegmentResult(seg.terrain, seg.gait, observed, duty, e_per_m, a * period, b * period, dist,
                         len(inside)), counts


def check_segment_gait(ctx: _Context, i: int, result: SegmentResult, counts: Counter) -> Check:
    need = ctx.scenario.expect.min_cycles
    ok = result.observed_gait == result.expected_gait and result.settled_cycles >= need
    return Check(
        f"segment {i} {result.terrain} gait", ok,
        f"expected {result.expected_gait}, observed {result.observed_gait} over {result.settled_cycles} "
        f"settled cycle(s) ({dict(counts)}; need ≥ {need})",
    )


def check_segment_energy(ctx: _Context, i: int, result: SegmentResult) -> Check:
    lo_e, hi_e = ctx.scenario.segments[i].energy_J_per_m
    e = result.energy_J_per_m
    name = f"segment {i} {result.terrain} energy"
    if e is None and ctx.obs.x_m is None and result.distance_m is None:
        return Check(name, None, "not checked: the run ended on this segment (no mark where the body left it)")
    if ctx.obs.x_m is None:
        return Check(name, None, f"not checked: {e:.1f} J/m over the marked span, transients included; the "
                                 "bounds are steady-stretch values, which need the body's position at every step")
    return Check(
        name, e is not None and lo_e <= e <= hi_e,
        f"{e:.1f} J/m, bounds [{lo_e:g}, {hi_e:g}]" if e is not None else "no distance walked to divide by",
    )


def _unbounded_segments(ctx: _Context) -> tuple[list[SegmentResult], list[Check]]:
    """Without boundaries: every segment, and each of its checks, not checked."""
    results, checks = [], []
    for i, seg in enumerate(ctx.scenario.segments):
        results.append(SegmentResult(seg.terrain, seg.gait, "not checked", None, None, None, None, None, 0))
        if seg.gait is not None:
            checks.append(Check(f"segment {i} {seg.terrain} gait", None, NO_BOUNDARIES))
        if seg.energy_J_per_m is not None:
            checks.append(Check(f"segment {i} {seg.terrain} energy", None, NO_BOUNDARIES))
    return results, checks


def _segments(ctx: _Context, settle_step: dict[int, int]) -> tuple[list[SegmentResult], list[Check]]:
    if ctx.seg_start is None:
        return _unbounded_segments(ctx)
    results: list[SegmentResult] = []
    checks: list[Check] = []
    for i, seg in enumerate(ctx.scenario.segments):
        span = _span(ctx, i)
        if span is None:
            results.append(SegmentResult(seg.terrain, seg.gait, "not reached", None, None, None, None, None, 0))
            if seg.gait is not None:
                checks.append(Check(f"segment {i} {seg.terrain}", False, "the robot never reached it"))
            continue
        settled_at = settle_step.get(i)
        if i == 0 and settled_at is None and seg.gait is not None:
            settled_at = _start_settle(ctx, seg.gait)
        result, counts = measure_segment(ctx, i, span, settled_at)
        results.append(result)
        if seg.gait is not None:
            checks.append(check_segment_gait(ctx, i, result, counts))
        if seg.energy_J_per_m is not None:
            checks.append(check_segment_energy(ctx, i, result))
    return results, checks


def check_distance(ctx: _Context) -> Check | None:
    need = ctx.scenario.expect.min_distance_m
    if need is None:
        return None
    x = ctx.obs.x_m
    walked = float(x[-1] - x[0]) if x is not None and len(x) else None
    return Check("distance", walked is not None and walked >= need,
                 f"walked {walked if walked is None else round(walked, 3)} m, need ≥ {need:g}")


def check_link_failures(ctx: _Context) -> Check | None:
    bounds = ctx.scenario.expect.link_failures
    if bounds is None:
        return None
    lo_f, hi_f = bounds
    got = int(ctx.obs.summary.get("link_failures", 0))
    return Check("link failures", lo_f <= got <= hi_f, f"{got} failed exchange(s), bounds [{lo_f:g}, {hi_f:g}]")


def check_stuck_legs(ctx: _Context) -> Check | None:
    expected = ctx.scenario.expect.stuck_legs
    if expected is None:
        return None
    from_step = int(math.ceil(_fault_start_s(ctx.scenario) / ctx.obs.period_s)) + 90  # the delay line's worth
    got = _stuck_legs(ctx.analysis, from_step)
    return Check("stuck legs", got == expected, f"expected {list(expected)} to stop stepping, got {list(got)}")


def loop_timing(summary: dict[str, Any]) -> dict[str, float | None]:
    """The loop's median period and p99 jitter (ms) from the run summary."""
    timing = summary.get("timing") or {}
    return {"period_ms": timing.get("period_median_ms"), "jitter_p99_ms": timing.get("period_p99_abs_jitter_ms")}


def check_loop_period(ctx: _Context, loop: dict[str, float | None]) -> Check | None:
    bounds = ctx.scenario.expect.loop_period_ms
    if bounds is None:
        return None
    lo_p, hi_p = bounds
    got = loop["period_ms"]
    shown = "none" if got is None else f"{got:.2f}"
    return Check("loop period", got is not None and lo_p <= got <= hi_p, f"median {shown} ms, bounds [{lo_p:g}, {hi_p:g}]")


def check_loop_jitter(ctx: _Context, loop: dict[str, float | None]) -> Check | None:
    limit = ctx.scenario.expect.loop_jitter_p99_ms
    if limit is None:
        return None
    got = loop["jitter_p99_ms"]
    return Check("loop jitter", got is not None and got <= limit, f"p99 {got} ms, limit {limit:g}")


def evaluate(scenario: Scenario, obs: Observation, rule: GaitRule | None = None) -> Evaluation:
    """Every check of the scenario's expectations against the observation."""
    ctx = _Context(scenario, obs, analyze(obs.foot, rule or GaitRule()), segment_starts(scenario, obs),
                   gait_switches(obs.decisions))
    outcome = outcome_of(obs.summary)
    transitions, settle_step, transition_checks = _transitions(ctx)
    segments, segment_checks = _segments(ctx, settle_step)
    loop = loop_timing(obs.summary)
    checks = [
        check_exit(ctx, outcome), *transition_checks, check_switches(ctx), *segment_checks,
        check_distance(ctx), check_link_failures(ctx), check_stuck_legs(ctx),
        check_loop_period(ctx, loop), check_loop_jitter(ctx, loop),
    ]
    crossings = tuple(ctx.seg_start[1:-1]) if ctx.seg_start is not None else ()
    return Evaluation(tuple(c for c in checks if c is not None), tuple(segments), tuple(transitions), loop,
                      outcome, ctx.analysis, crossings)


def saving_check(comparison: Any, saving_min: float) -> Check:
    """``[expect] adaptive_saving_min``: adaptive's energy per metre over the course (a hil.compare.Comparison)
    at least saving_min below the best fixed gait's."""
    adaptive, best = comparison.adaptive, comparison.best_fixed
    return Check("adaptive saving", comparison.saving >= saving_min,
                 f"adaptive {adaptive.energy_J_per_m:.1f} J/m, best fixed ({best.table}) {best.energy_J_per_m:.1f} J/m "
                 f"over {adaptive.distance_m:.2f} m: saving {comparison.saving:.1%}, need ≥ {saving_min:.1%}")
