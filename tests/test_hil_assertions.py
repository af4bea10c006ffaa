"""Checks on a run without truth: boundaries from marks, never from the stack; "not checked" without them."""

from __future__ import annotations

import numpy as np
import pytest

from hil.analysis import controller_phases, synthesize
from hil.assertions import CONTROL_PERIOD_S, NO_BOUNDARIES, SUPPLY_V, Observation, evaluate
from hil.scenario import parse_scenario

SCENARIO = parse_scenario({
    "name": "marks", "duration_s": 100.0,
    "segment": [{"terrain": "sand", "length_m": 1.0, "gait": "wave", "energy_J_per_m": [0.0, 1000.0]},
                {"terrain": "gravel", "length_m": 2.0, "gait": "tetrapod", "energy_J_per_m": [0.0, 1000.0]}],
})
WAVE, TETRAPOD = (75.3, 13), (60.2, 10)


def _walk() -> tuple[np.ndarray, int]:
    """Contacts: 16 wave cycles, then 16 tetrapod cycles; (contact (T, 6) as float, step of the switch)."""
    wave = synthesize(controller_phases(WAVE[0]), WAVE[0], 16, WAVE[1])
    tetra = synthesize(controller_phases(TETRAPOD[0]), TETRAPOD[0], 16, TETRAPOD[1])
    return np.concatenate([wave, tetra]).astype(np.float64), len(wave)


def _obs(marks: tuple[int, ...] | None, current: float = 2.0) -> tuple[Observation, int]:
    foot, switch = _walk()
    decisions = ((0, "wave", 0.04), (switch - 5, "tetrapod", 0.06))  # the stack switches just before the switch
    summary = {"exit_code": 0, "stop_reason": "duration reached", "steps": len(foot)}
    return Observation(foot=foot, current_A=np.full(len(foot), current), decisions=decisions, summary=summary,
                       marks=marks), switch


def test_marks_at_the_crossings_pass_and_energy_is_per_scenario_metre() -> None:
    obs, switch = _obs(None)
    end = len(obs.foot) - 100
    ev = evaluate(SCENARIO, _obs((switch - 20, end))[0])
    assert ev.passed, [f"{c.name}: {c.detail}" for c in ev.failures]
    # J/m is reported; the bounds are steady-stretch values that a marked span cannot be held to
    assert {c.name for c in ev.not_checked} == {"segment 0 sand energy", "segment 1 gravel energy"}
    sand, gravel = ev.segments
    assert (sand.observed_gait, gravel.observed_gait) == ("wave", "tetrapod")
    joules = 2.0 * SUPPLY_V * CONTROL_PERIOD_S * (switch - 20)
    assert sand.distance_m == 1.0 and sand.energy_J_per_m == pytest.approx(joules / 1.0)
    assert gravel.distance_m == 2.0
    assert gravel.energy_J_per_m == pytest.approx(2.0 * SUPPLY_V * CONTROL_PERIOD_S * (end - switch + 20) / 2.0)
    assert any(c.name.startswith("transition wave→tetrapod at 1 m") and c.passed for c in ev.checks)


def test_the_last_segment_without_an_end_mark_is_not_checked_for_energy() -> None:
    obs, switch = _obs(None)
    ev = evaluate(SCENARIO, _obs((switch - 20,))[0])
    checks = {c.name: c for c in ev.checks}
    assert checks["segment 1 gravel energy"].passed is None
    assert "not checked" in checks["segment 1 gravel energy"].detail
    assert checks["segment 0 sand energy"].passed is None and "steady-stretch" in checks["segment 0 sand energy"].detail
    assert checks["segment 1 gravel gait"].passed is True
    assert ev.passed


def test_without_truth_or_marks_segments_are_not_checked_not_taken_from_the_stack() -> None:
    obs, _ = _obs(None)
    ev = evaluate(SCENARIO, obs)
    segment_checks = [c for c in ev.checks if c.name.startswith(("segment", "transition"))]
    assert segment_checks and all(c.passed is None and c.detail == NO_BOUNDARIES for c in segment_checks)
    assert {c.name for c in ev.checks if c.passed is not None} == {"exit"}
    assert ev.passed and not ev.failures
    assert [s.observed_gait for s in ev.segments] == ["not checked", "not checked"]
    assert all(s.energy_J_per_m is None for s in ev.segments)  # never total joules as "J/m"


def test_marks_one_segment_late_fail_naming_the_segment() -> None:
    obs, switch = _obs(None)
    late = evaluate(SCENARIO, _obs((len(obs.foot) - 30,))[0])  # the gravel mark where the run ends
    failed = {c.name: c.detail for c in late.failures}
    assert "segment 1 gravel gait" in failed, failed
    assert not late.passed


def test_a_mark_in_the_wrong_place_moves_the_verdict() -> None:
    obs, switch = _obs(None)
    right = evaluate(SCENARIO, _obs((switch - 20,))[0])
    early = evaluate(SCENARIO, _obs((switch - 600,))[0])  # eight wave cycles too early: sand is short
    assert right.passed and not early.passed
    assert "transition wave→tetrapod at 1 m" in {c.name for c in early.failures}
