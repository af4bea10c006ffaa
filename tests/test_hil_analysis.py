"""Gait analysis: labels for ideal, noisy, controller-made and gait-less contact sequences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.control import Controller, stance_mask
from hil.analysis import (
    GAITS,
    LEG_NAMES,
    UNKNOWN,
    AnalysisError,
    GaitRule,
    analyze,
    controller_phases,
    debounce,
    rotation_distance,
    settle_latency,
    synthesize,
    plot_gait_diagram,
)

# (gait, CPG period in steps at the paper's c, swing steps = the PCPG rise)
NOMINAL = [("tripod", 29.3, 4), ("tetrapod", 60.2, 10), ("wave", 75.3, 13)]
TEXTBOOK = {
    "tripod": [0, 0.5, 0, 0.5, 0, 0.5],  # R0 R1 R2 L0 L1 L2
}


def _legs(phases_by_leg: dict[str, float]) -> np.ndarray:
    return np.array([phases_by_leg[leg] for leg in LEG_NAMES])


def test_controller_phases_follow_the_delays() -> None:
    ph = controller_phases(60.2)
    # R2 0, R1 17, R0 34, L2 48, L1 65 − 60.2, L0 82 − 60.2 steps
    expected = _legs({"R2": 0, "R1": 17, "R0": 34, "L2": 48, "L1": 4.8, "L0": 21.8}) / 60.2
    np.testing.assert_allclose(ph, expected, atol=1e-9)


def test_rotation_distance_ignores_a_common_shift() -> None:
    tpl = controller_phases(29.3)
    assert rotation_distance((tpl + 0.37) % 1.0, tpl) == pytest.approx(0.0, abs=1e-9)
    moved = tpl.copy()
    moved[0] = (moved[0] + 0.2) % 1.0
    assert rotation_distance(moved, tpl) == pytest.approx(0.1, abs=1e-9)


@pytest.mark.parametrize("gait,period,swing", NOMINAL)
def test_ideal_sequences_get_their_gait(gait: str, period: float, swing: int) -> None:
    a = analyze(synthesize(controller_phases(period), period, 12, swing))
    assert a.gait == gait
    assert set(a.labels) == {gait}
    assert len(a.cycles) >= 10
    assert np.all(a.duty_factor > 0.8)  # the PCPG shape: a short swing, a long stance
    assert a.min_feet_down == 4


@pytest.mark.parametrize("gait,period,swing", NOMINAL)
def test_noisy_sequences_keep_their_gait(gait: str, period: float, swing: int) -> None:
    rng = np.random.default_rng(7)
    contact = synthesize(controller_phases(period), period, 20, swing, jitter_steps=1.0, flicker_rate=0.01, rng=rng)
    a = analyze(contact)
    assert a.gait == gait
    assert a.labels.count(gait) >= 0.8 * len(a.cycles)


def test_textbook_tripod_is_a_tripod_with_its_groups_swinging_together() -> None:
    a = analyze(synthesize(TEXTBOOK["tripod"], 40, 10, 20))  # duty 1/2
    assert a.gait == "tripod"
    assert a.min_feet_down == 3
    assert set(a.swing_sets) == {frozenset({"R0", "R2", "L1"}), frozenset({"R1", "L0", "L2"})}
    np.testing.assert_allclose(a.duty_factor, 0.5, atol=0.03)


def test_pronking_is_unknown() -> None:
    a = analyze(synthesize(np.zeros(6), 40, 10, 10))
    assert a.gait == UNKNOWN
    assert a.labels and set(a.labels) == {UNKNOWN}
    assert a.min_feet_down == 0


@pytest.mark.parametrize("seed", range(5))
def test_random_contacts_are_unknown(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = analyze(rng.random((600, 6)) < 0.7)
    assert a.gait == UNKNOWN


@pytest.mark.parametrize("seed", range(5))
def test_random_phase_patterns_are_unknown(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    phases = rng.random(6)
    phases[LEG_NAMES.index("R2")] = 0.0
    label, dist = GaitRule().label(phases)
    # 1 % of random patterns match a gait band; these seeds are not among them
    assert label == UNKNOWN and dist > 0.1


def test_a_leg_that_stops_stepping_makes_the_cycles_unknown() -> None:
    contact = synthesize(controller_phases(29.3), 29.3, 12, 4)
    contact[:, LEG_NAMES.index("L1")] = True
    a = analyze(contact)
    assert a.gait == UNKNOWN
    assert "L1" in a.cycles[0].reason


@pytest.mark.parametrize("c,gait", [(0.19, "tripod"), (0.16, "tripod"), (0.06, "tetrapod"), (0.05, "tetrapod"), (0.04, "wave"), (0.02, "wave")])
def test_the_real_controllers_ctr_commands_get_the_paper_gait(c: float, gait: str) -> None:
    ctl = Controller(c=c)
    commands = np.array([ctl.step().commands for _ in range(900)])
    a = analyze(stance_mask(commands)[200:], GaitRule(min_run=1))
    assert a.gait == gait
    assert set(a.labels) == {gait}


def test_intermediate_c_is_not_a_paper_gait() -> None:
    ctl = Controller(c=0.12)
    commands = np.array([ctl.step().commands for _ in range(900)])
    assert analyze(stance_mask(commands)[200:], GaitRule(min_run=1)).gait == UNKNOWN


def test_controller_gait_switch_settles_and_is_counted_in_cycles() -> None:
    ctl = Controller(c=0.04)
    rows = []
    for step in range(1200):
        if step == 600:
            ctl.c = 0.19
        rows.append(ctl.step().commands)
    a = analyze(stance_mask(np.array(rows)), GaitRule(min_run=1))
    before = [c.gait for c in a.cycles if 200 <= c.start < 600 and c.stop <= 600]
    assert set(before) == {"wave"}
    latency = settle_latency(a.cycles, 600, "tripod")
    assert latency is not None and 0 <= latency < 5
    assert settle_latency(a.cycles, 600, "tetrapod") is None


def test_debounce_removes_single_step_flicker_only() -> None:
    col = np.array([1, 1, 1, 0, 1, 1, 1, 0, 0, 0, 1, 1], dtype=bool)
    out = debounce(np.repeat(col[:, None], 6, axis=1), 2)[:, 0]
    assert out.tolist() == [1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 1, 1]


def test_bad_shapes_are_rejected() -> None:
    with pytest.raises(AnalysisError, match=r"\(T, 6\)"):
        analyze(np.ones((10, 5)))
    with pytest.raises(AnalysisError, match="nan"):
        analyze(np.full((10, 6), np.nan))


@settings(max_examples=30, deadline=None)
@given(
    gait=st.sampled_from(NOMINAL),
    shift=st.floats(0.0, 1.0),
    offset=st.integers(0, 40),
)
def test_label_does_not_depend_on_where_the_recording_starts(gait, shift, offset) -> None:
    name, period, swing = gait
    phases = (controller_phases(period) + shift) % 1.0
    contact = synthesize(phases, period, 10, swing)[offset:]
    assert analyze(contact).gait == name


def test_gait_diagram_png(tmp_path) -> None:
    a = analyze(synthesize(controller_phases(29.3), 29.3, 8, 4))
    out = plot_gait_diagram(a.contact, tmp_path / "g.png", cycles=a.cycles, segments=[(0.0, "floor")], title="t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gaits_are_the_three_labels() -> None:
    assert GAITS == ("tripod", "tetrapod", "wave")
