"""Gait analysis: labels for ideal, noisy, controller-made and gait-less contact sequences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.control import Controller, stance_mask
from hil.report.gait_diagram import plot_gait_diagram
from hil.gaits import GAITS
from hil.check.analysis import (
    LEG_NAMES,
    UNKNOWN,
    AnalysisError,
    GaitRule,
    analyze,
    contacts_from_feet,
    controller_phases,
    debounce,
    lift_offs,
    rotation_distance,
    settle_latency,
    synthesize,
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


def test_gait_diagram_title_counts_cycles_in_words() -> None:
    """Issue 23: the title showed a Python dict ({'tripod': 7})."""
    from hil.report.gait_diagram import cycle_counts

    tripod = analyze(synthesize(controller_phases(29.3), 29.3, 8, 4)).cycles
    wave = analyze(synthesize(controller_phases(75.3), 75.3, 5, 10)).cycles
    text = cycle_counts(list(tripod) + list(wave))
    assert text == f"{len(tripod) + len(wave)} cycles: {len(tripod)} tripod, {len(wave)} wave" and len(tripod) > len(wave) > 0
    assert "{" not in text and cycle_counts([]) == "0 cycles"


def test_gaits_are_the_three_labels() -> None:
    assert GAITS == ("tripod", "tetrapod", "wave")


def test_contact_hysteresis_keeps_a_partly_loaded_foot_down() -> None:
    col = np.array([1.0, 0.9, 0.3, 0.2, 0.8, 0.05, 0.3, 0.4, 0.6, 1.0])
    foot = np.repeat(col[:, None], 6, axis=1)
    on = contacts_from_feet(foot, 0.5, 0.1)[:, 0]
    # 0.3/0.2 is a foot carrying less (still down); below 0.1 it is off and must reach 0.5 to land again
    assert on.tolist() == [1, 1, 1, 1, 1, 0, 0, 0, 1, 1]
    assert contacts_from_feet(foot, 0.5)[:, 0].tolist() == [1, 1, 0, 0, 1, 0, 0, 0, 1, 1]


@pytest.mark.parametrize("gait,period,swing", NOMINAL)
def test_analog_contacts_with_partial_load_and_a_dragging_foot_keep_their_gait(gait, period, swing) -> None:
    rng = np.random.default_rng(3)
    mask = synthesize(controller_phases(period), period, 16, swing)
    # A foot lands with its share of the body (0.6..1 of full scale for 2 steps), then carries
    # 0.15..1 as the body shifts; a swinging foot reads < 0.08, brushing the ground (0.1..0.45)
    # in a fifth of its samples.
    swing_values = np.where(rng.random(mask.shape) < 0.2, rng.uniform(0.1, 0.45, mask.shape),
                            rng.uniform(0.0, 0.08, mask.shape))
    foot = np.where(mask, rng.uniform(0.15, 1.0, mask.shape), swing_values)
    landing = mask & ~np.roll(mask, 1, axis=0)
    landing |= np.roll(landing, 1, axis=0) & mask
    foot[landing] = rng.uniform(0.6, 1.0, landing.sum())
    foot[0] = 1.0
    a = analyze(foot)
    assert a.gait == gait
    assert a.labels.count(gait) >= 0.8 * len(a.cycles)
    # the same signal through a single 0.5 threshold loses stance all the time
    assert analyze(foot, GaitRule(contact_off=0.5)).gait == UNKNOWN


def _with_unloading(mask: np.ndarray, period: float, swing: int, lead: int, length: int) -> np.ndarray:
    """Each leg also loses contact for `length` steps, `lead` steps before each of its swings."""
    out = mask.copy()
    for j in range(6):
        col = mask[:, j]
        for t in np.flatnonzero(col[:-1] & ~col[1:]) + 1:
            a = t - lead - length
            if a > 0:
                out[a : a + length, j] = False
    return out


@pytest.mark.parametrize("gait,period,swing", NOMINAL[1:])
def test_a_foot_unloading_just_before_its_step_is_not_a_step(gait, period, swing) -> None:
    mask = synthesize(controller_phases(period), period, 14, swing)
    noisy = _with_unloading(mask, period, swing, lead=4, length=int(0.6 * swing))
    assert analyze(noisy).gait == gait
    # without the near-swing rule the unloading counts as a second lift and no cycle is a gait
    assert analyze(noisy, GaitRule(near_swing_fraction=0.0)).gait == UNKNOWN


@pytest.mark.parametrize("gait,period,swing", NOMINAL)
def test_a_leg_stepping_twice_a_cycle_is_not_a_gait(gait, period, swing) -> None:
    mask = synthesize(controller_phases(period), period, 12, swing)
    j = LEG_NAMES.index("L1")
    double = mask.copy()
    for t in np.flatnonzero(mask[:-1, j] & ~mask[1:, j]) + 1:  # a full second swing half a cycle later
        a = int(t + period / 2)
        double[a : a + swing, j] = False
    a = analyze(double)
    assert a.gait == UNKNOWN
    assert "L1" in next(c.reason for c in a.cycles if c.reason)


def test_near_swing_rule_keeps_regular_short_steps() -> None:
    col = np.ones(60, dtype=bool)
    col[[5, 6, 7, 8, 30, 31, 32, 50, 51, 52, 53]] = False  # swings of 4, 3, 4 steps a stance apart
    lifts = lift_offs(np.repeat(col[:, None], 6, axis=1), 0.5, 0.8)[0]
    assert lifts.tolist() == [5, 30, 50]
    col[12:14] = False  # 2 steps off, 3 steps after a 4-step swing: the foot slipping as it lands
    lifts = lift_offs(np.repeat(col[:, None], 6, axis=1), 0.0, 0.8)[0]
    assert lifts.tolist() == [5, 30, 50]


# The README's gait table, written down as numbers (R2 R1 R0 L2 L1 L0), not computed from the delays.
README_PHASES = {
    "tripod": (29.3, [0.00, 0.58, 0.16, 0.64, 0.22, 0.80]),
    "tetrapod": (60.2, [0.00, 0.28, 0.57, 0.80, 0.08, 0.36]),
    "wave": (75.3, [0.00, 0.23, 0.45, 0.64, 0.86, 0.09]),
}
README_ORDER = ("R2", "R1", "R0", "L2", "L1", "L0")


def _by_readme_order(phases: list[float]) -> np.ndarray:
    return _legs(dict(zip(README_ORDER, phases)))


@pytest.mark.parametrize("gait", GAITS)
def test_the_templates_are_the_documented_patterns(gait: str) -> None:
    period, phases = README_PHASES[gait]
    np.testing.assert_allclose(controller_phases(period), _by_readme_order(phases), atol=0.006)
    swing = dict((g, s) for g, _, s in NOMINAL)[gait]
    assert analyze(synthesize(_by_readme_order(phases), period, 12, swing)).gait == gait


def test_the_textbook_wave_is_a_wave_one_leg_at_a_time() -> None:
    # one leg at a time, back to front, right side then left, 1/6 cycle apart
    textbook = _legs({"R2": 0 / 6, "R1": 1 / 6, "R0": 2 / 6, "L2": 3 / 6, "L1": 4 / 6, "L0": 5 / 6})
    a = analyze(synthesize(textbook, 100, 12, 13))
    assert a.gait == "wave"
    assert a.min_feet_down == 5 and all(len(s) == 1 for s in a.swing_sets)


def test_the_tetrapod_template_has_the_textbook_diagonal_pairs() -> None:
    # textbook tetrapod: diagonal pairs {R2, L1}, {R1, L0}, {R0, L2} in turn, four feet always down
    period, phases = README_PHASES["tetrapod"]
    ph = dict(zip(README_ORDER, phases))
    for a, b in (("R2", "L1"), ("R1", "L0")):
        assert abs((ph[a] - ph[b] + 0.5) % 1.0 - 0.5) <= 0.1, (a, b)
    # the third pair splits on AMOS II (R0 0.57, L2 0.80): the delays are fixed in steps
    assert abs(ph["R0"] - ph["L2"]) > 0.2
    a = analyze(synthesize(_by_readme_order(phases), period, 12, 10))
    assert a.gait == "tetrapod" and a.min_feet_down == 4
    assert {frozenset({"R2", "L1"}), frozenset({"R1", "L0"})} <= set(a.swing_sets)


def test_the_textbook_tetrapod_is_nearer_the_amos_wave() -> None:
    # Pinned, as analysis.py documents: three pairs a third apart is a pattern AMOS II's delays do
    # not make, and the labeller finds it 0.097 cycle from the wave band, not a tetrapod.
    textbook = _legs({"R2": 0, "L1": 0, "R1": 1 / 3, "L0": 1 / 3, "R0": 2 / 3, "L2": 2 / 3})
    gait, distance = GaitRule().label(textbook)
    assert gait == "wave" and distance == pytest.approx(0.097, abs=0.001)
