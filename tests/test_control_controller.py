"""Controller: pre-motor ranges, delay lines, CTr rule, joint map, inputs that change mid-walk."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.control import (
    CONTROL_PERIOD_S,
    LEG_NAMES,
    MOTOR_NAMES,
    ControlError,
    Controller,
    ControlOutput,
    Walk,
    commands_to_degrees,
    leg_motor_indices,
    oscillation_period,
)
from amos.control.joints import JOINT_MAPS, MOTOR_KINDS


def _run(ctl: Controller, steps: int) -> list[ControlOutput]:
    return [ctl.step() for _ in range(steps)]


def test_public_constants() -> None:
    assert CONTROL_PERIOD_S == 0.0372
    assert len(MOTOR_NAMES) == 19 and MOTOR_NAMES[0] == "TR0" and MOTOR_NAMES[-1] == "BJ"
    assert LEG_NAMES == ("R0", "R1", "R2", "L0", "L1", "L2")
    assert leg_motor_indices("L1") == (4, 10, 16)
    assert Walk.LEFT.i_left == 1.0 and Walk.LEFT.i_right == -1.0
    assert Walk.STOP.value == (0.0, 0.0)


@pytest.mark.parametrize("c", [0.04, 0.19])
def test_premotor_ranges(c: float) -> None:
    outs = _run(Controller(c=c), 1500)[200:]
    tr = np.array([o.premotor.TR for o in outs])
    tl = np.array([o.premotor.TL for o in outs])
    cr = np.array([o.premotor.CR for o in outs])
    for signal in (tr, tl):
        assert signal.min() == pytest.approx(-0.906, abs=0.0015)
        assert signal.max() == pytest.approx(0.900, abs=0.0015)
    assert cr.min() == pytest.approx(-0.996, abs=0.0015)
    assert cr.max() == pytest.approx(0.956, abs=0.0015)
    assert {o.premotor.BJ for o in outs} == {-0.05}


def _degrees_from_premotor(kind: str, x: float) -> float:
    return JOINT_MAPS[kind].degrees(x)


def test_delay_lines_gains_and_ctr_rule() -> None:
    walk = Walk.RIGHT  # different I_left, I_right, so the FTi gains differ by side
    outs = _run(Controller(c=0.06, walk=walk), 400)
    tr = [o.premotor.TR for o in outs]
    tl = [o.premotor.TL for o in outs]
    cr = [o.premotor.CR for o in outs]
    fm = [o.premotor.FTi_middle for o in outs]
    ffh = [o.premotor.FTi_front_hind for o in outs]
    deg = commands_to_degrees(np.array([o.commands for o in outs]))
    g_r, g_l = 1.5 * -walk.i_right, 1.5 * -walk.i_left
    table = {  # leg: (TC source, delay), CTr delay, (FTi source, gain, delay)
        "R2": ((tr, 0), 0, (ffh, g_r, 0)),
        "R1": ((tr, 16), 17, (fm, -1.2, 15)),
        "R0": ((tr, 32), 34, (ffh, -g_r, 32)),
        "L2": ((tl, 48), 48, (ffh, g_l, 48)),
        "L1": ((tl, 64), 65, (fm, -1.2, 63)),
        "L0": ((tl, 80), 82, (ffh, -g_l, 80)),
    }
    for leg, ((tc_src, tc_d), ctr_d, (f_src, f_gain, f_d)) in table.items():
        i_tc, i_ctr, i_fti = leg_motor_indices(leg)
        for t in range(90, 400):
            assert deg[t, i_tc] == pytest.approx(_degrees_from_premotor(MOTOR_KINDS[i_tc], tc_src[t - tc_d]))
            now, before = cr[t - ctr_d], cr[t - ctr_d - 1]
            ctr = -1.0 if now < before else now
            assert deg[t, i_ctr] == pytest.approx(_degrees_from_premotor("CTr", ctr))
            assert deg[t, i_fti] == pytest.approx(_degrees_from_premotor("FTi", f_gain * f_src[t - f_d]))
    # Buffers start with zeros: L0's TC reads 0 for its first 80 steps.
    assert np.allclose(deg[:80, leg_motor_indices("L0")[0]], _degrees_from_premotor("TC front", 0.0))


def test_joint_map_follows_reference_table() -> None:
    expected = {  # kind: (pre-motor range → walking range in degrees)
        "TC front": ((-0.91, 0.91), (0.0, 50.0)),
        "TC middle": ((-0.91, 0.91), (-30.0, 20.0)),
        "TC hind": ((-0.91, 0.91), (-60.0, -10.0)),
        "CTr": ((-1.0, 0.96), (45.0, 75.0)),
        "FTi": ((-1.0, 1.0), (-130.0, -120.0)),
        "BJ": ((-1.0, 1.0), (-45.0, 45.0)),
    }
    for kind, ((x0, x1), (y0, y1)) in expected.items():
        jm = JOINT_MAPS[kind]
        assert jm.degrees(x0) == pytest.approx(y0) and jm.degrees(x1) == pytest.approx(y1)
        assert jm.degrees(x1 + 0.5) == pytest.approx(y1)  # clipped to the walking range
    # command ↔ angle: TC front deg/70, middle deg/60, hind deg/70, CTr deg/75, FTi 55m − 75, BJ deg/45.
    commands = np.zeros(19)
    commands[[0, 1, 2, 6, 12, 18]] = [0.5, 0.5, 0.5, 0.6, -1.0, -0.05]
    deg = commands_to_degrees(commands)
    assert deg[[0, 1, 2, 6, 12, 18]] == pytest.approx([35.0, 30.0, 35.0, 45.0, -130.0, -2.25])
    assert deg[MOTOR_NAMES.index("FL2")] == pytest.approx(-75.0)  # FTi at command 0
    with pytest.raises(ControlError):
        commands_to_degrees(np.zeros(18))


def _trace(ctl: Controller, steps: int) -> np.ndarray:
    return np.array([o.commands for o in _run(ctl, steps)])


@pytest.mark.parametrize("walk", list(Walk))
def test_commands_stay_in_walking_ranges(walk: Walk) -> None:
    cmd = _trace(Controller(c=0.19, walk=walk), 600)
    assert cmd.dtype == np.float64 and cmd.shape == (600, 19)
    assert np.all(np.abs(cmd) <= 1.0)
    deg = commands_to_degrees(cmd)
    for j, kind in enumerate(MOTOR_KINDS):
        lo, hi = (JOINT_MAPS[kind].degrees(x) for x in JOINT_MAPS[kind].premotor)
        assert lo - 1e-9 <= deg[:, j].min() and deg[:, j].max() <= hi + 1e-9


def _tc_travel_while_lifted(cmd: np.ndarray, leg: str) -> float:
    """Share of a leg's net TC travel made while its CTr command is above stance (≈ ±1)."""
    i_tc, i_ctr, _ = leg_motor_indices(leg)
    lifted = cmd[1:, i_ctr] > JOINT_MAPS["CTr"].command(-1.0) + 1e-9
    d = np.diff(cmd[:, i_tc])
    return float(d[lifted].sum() / (np.abs(d).sum() / 2))


def test_ctr_sign_lift_is_the_swing() -> None:
    """Forced −1 → 45° while TC sweeps back (stance); the lift carries TC forward (swing)."""
    ctl = Controller(c=0.04)
    cmd = _trace(ctl, 1200)[300:]
    ctr = cmd[:, [leg_motor_indices(leg)[1] for leg in LEG_NAMES]]
    stance = JOINT_MAPS["CTr"].command(-1.0)
    assert stance == pytest.approx(0.6)
    assert ctr.min() == pytest.approx(stance)
    assert ctr.max() == pytest.approx(JOINT_MAPS["CTr"].command(0.956), abs=1e-3)
    assert 0.7 < np.mean(ctr <= stance + 1e-9) < 0.95  # the long fall of the PCPG is stance
    for leg in LEG_NAMES:
        assert _tc_travel_while_lifted(cmd, leg) > 0.9
    ctl.walk = Walk.BACKWARD
    cmd = _trace(ctl, 1200)[300:]
    for leg in LEG_NAMES:
        assert _tc_travel_while_lifted(cmd, leg) < -0.9


def test_turning_reverses_one_side() -> None:
    cmd = _trace(Controller(c=0.06, walk=Walk.LEFT), 1200)[300:]
    for leg in ("R0", "R1", "R2"):
        assert _tc_travel_while_lifted(cmd, leg) > 0.9
    for leg in ("L0", "L1", "L2"):
        assert _tc_travel_while_lifted(cmd, leg) < -0.9


def test_stop_holds_tc_and_fti_front_hind() -> None:
    cmd = _trace(Controller(c=0.19, walk=Walk.STOP), 600)[200:]
    deg = commands_to_degrees(cmd)
    for leg in LEG_NAMES:
        i_tc, i_ctr, i_fti = leg_motor_indices(leg)
        assert np.ptp(deg[:, i_tc]) < 0.5
        assert np.ptp(deg[:, i_ctr]) > 20  # still stepping in place
        if leg[1] != "1":
            assert np.ptp(deg[:, i_fti]) == pytest.approx(0.0)


def test_c_switch_mid_walk_without_reset() -> None:
    ctl = Controller(c=0.04)
    outs = _run(ctl, 400)
    ctl.c = 0.19
    outs += _run(ctl, 800)
    cpg = np.array([o.cpg for o in outs])
    assert np.max(np.abs(np.diff(cpg[395:405], axis=0))) < 0.5  # continuous, no reset
    assert [o.step for o in outs] == list(range(1200))
    assert abs(oscillation_period(cpg[500:, 0]) - 29.3) < 1.0
    assert abs(oscillation_period(cpg[100:400, 0]) - 75.3) < 1.0
    assert outs[-1].c == 0.19 and outs[0].c == 0.04


def test_deterministic_and_reset() -> None:
    a, b = Controller(c=0.06), Controller(c=0.06)
    ta, tb = _trace(a, 300), _trace(b, 300)
    assert np.array_equal(ta, tb)
    a.reset()
    assert np.array_equal(_trace(a, 300), ta)
    assert a.c == 0.06 and not np.array_equal(_trace(Controller(c=0.19), 300), ta)


def test_output_is_frozen() -> None:
    out = Controller().step()
    assert out.commands.shape == (19,) and out.psn.shape == (2,)
    with pytest.raises(ValueError):
        out.commands[0] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.step = 3  # type: ignore[misc]


def test_psn_input_zero_swaps_outputs() -> None:
    ctl = Controller(c=0.06, psn_input=0.0)
    outs = _run(ctl, 600)[200:]
    psn = np.array([o.psn for o in outs])
    pcpg = np.array([o.pcpg for o in outs])
    assert np.corrcoef(psn[2:, 1], pcpg[:-2, 0])[0, 1] > 0.95


@pytest.mark.parametrize(
    ("attr", "value"), [("c", float("nan")), ("c", "fast"), ("psn_input", float("inf")), ("walk", "forward")]
)
def test_invalid_inputs(attr: str, value: object) -> None:
    ctl = Controller()
    with pytest.raises(ControlError):
        setattr(ctl, attr, value)
    with pytest.raises(ControlError):
        Controller(**{attr: value})


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.0, 0.3), st.sampled_from(list(Walk)), st.floats(0.0, 1.0), st.integers(1, 40)),
        min_size=1,
        max_size=8,
    )
)
def test_any_input_schedule_gives_bounded_commands(schedule: list[tuple[float, Walk, float, int]]) -> None:
    ctl = Controller()
    for c, walk, i, n in schedule:
        ctl.c, ctl.walk, ctl.psn_input = c, walk, i
        for _ in range(n):
            cmd = ctl.step().commands
            assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= 1.0)


def test_joint_map_agrees_with_the_board_side() -> None:
    """amos and emulator implement the command ↔ angle table independently; they must agree."""
    from emulator import joints as board

    assert board.MOTOR_NAMES == MOTOR_NAMES and board.LEG_NAMES == LEG_NAMES
    cmd = _trace(Controller(c=0.06, walk=Walk.LEFT), 300)
    assert np.allclose(commands_to_degrees(cmd), [board.command_to_degrees(row) for row in cmd])
