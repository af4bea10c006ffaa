"""The controller's neural modules against the reference figures (amos2.md, section 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.control import Controller, oscillation_period
from amos.control.network import (
    SO2CPG,
    DelayLine,
    PhaseSwitchingNetwork,
    PostProcessor,
    VelocityRegulatingNetwork,
)


def _cpg_trace(c: float, steps: int) -> np.ndarray:
    cpg = SO2CPG()
    return np.array([cpg.step(c) for _ in range(steps)])


@pytest.mark.parametrize(
    ("c", "period"), [(0.02, 106.6), (0.04, 75.3), (0.06, 60.2), (0.16, 32.9), (0.19, 29.3)]
)
def test_cpg_period_matches_reference(c: float, period: float) -> None:
    trace = _cpg_trace(c, 2000)[200:]
    assert abs(oscillation_period(trace[:, 0]) - period) < 1.0
    assert abs(oscillation_period(trace[:, 1]) - period) < 1.0
    assert 0.87 <= np.abs(trace).max() <= 0.90


def test_controller_cpg_period_and_initial_state() -> None:
    ctl = Controller(c=0.06)
    first = ctl.step()
    # One update from the reference's initial 0.1, 0.1.
    assert first.cpg[0] == pytest.approx(math.tanh(1.4 * 0.1 + 0.24 * 0.1))
    assert first.cpg[1] == pytest.approx(math.tanh(1.4 * 0.1 - 0.24 * 0.1))
    cpg0 = np.array([ctl.step().cpg[0] for _ in range(1500)])[200:]
    assert abs(oscillation_period(cpg0) - 60.2) < 1.0


def test_cpg_period_is_not_c_independent() -> None:
    """The period measurement can fail: a different c gives a clearly different period."""
    assert abs(oscillation_period(_cpg_trace(0.06, 2000)[200:, 0]) - 75.3) > 10


def _pcpg_run(c: float, steps: int = 3000) -> tuple[PostProcessor, list[tuple[int, int]], np.ndarray]:
    cpg, pcpg = SO2CPG(), PostProcessor()
    deltas, outs = [], []
    for _ in range(steps):
        outs.append(pcpg.step(cpg.step(c)[0]))
        deltas.append((pcpg.delta_up, pcpg.delta_down))
    return pcpg, deltas, np.array(outs)


@pytest.mark.parametrize(("c", "rise", "fall"), [(0.04, 13, 63), (0.06, 10, 50), (0.19, 4, 25)])
def test_pcpg_rise_fall_counts(c: float, rise: int, fall: int) -> None:
    _, deltas, out = _pcpg_run(c)
    ups = {d[0] for d in deltas[500:]}
    downs = {d[1] for d in deltas[500:]}
    assert ups and all(abs(u - rise) <= 1 for u in ups)
    assert downs and all(abs(d - fall) <= 1 for d in downs)
    # The output is the triangle: steps rising and falling in about that ratio.
    d = np.diff(out[500:])
    n_rise, n_fall = int((d > 0).sum()), int((d < 0).sum())
    assert abs(n_rise / n_fall - rise / fall) < 0.05
    assert out.min() == -1.0 and out.max() == 1.0


def test_pcpg_first_cycle_is_guarded() -> None:
    pcpg, deltas, out = _pcpg_run(0.19, 200)
    assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)
    first_up = next(i for i, (up, _) in enumerate(deltas) if up)
    # Until the first up phase has finished, the output is the step neuron itself.
    assert set(out[:first_up].tolist()) == {-1.0, 1.0}
    assert pcpg.delta_up > 0 and pcpg.delta_down > 0
    # Afterwards it ramps through intermediate values.
    assert np.any(np.abs(out[first_up:]) < 0.9)


def test_pcpg_output_formula() -> None:
    pcpg = PostProcessor()
    pcpg.delta_up, pcpg.delta_down, pcpg.state = 4, 8, -1
    ups = [pcpg.step(0.9) for _ in range(4)]
    assert ups == pytest.approx([-0.5, 0.0, 0.5, 1.0])
    assert pcpg.delta_down == 0  # the down phase before had 0 counted steps
    pcpg.delta_down = 8
    down = pcpg.step(0.1)
    assert pcpg.delta_up == 4 and down == pytest.approx(1 - 2 / 8)


def _psn_run(i: float, steps: int = 600) -> tuple[np.ndarray, np.ndarray]:
    cpg, pc0, pc1, psn = SO2CPG(), PostProcessor(), PostProcessor(), PhaseSwitchingNetwork()
    p, o = [], []
    for _ in range(steps):
        a, b = cpg.step(0.06)
        p.append((pc0.step(a), pc1.step(b)))
        o.append(psn.step(i, *p[-1]))
    return np.array(p)[200:], np.array(o)[200:]


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a, b)[0, 1])


def test_psn_follows_and_swaps() -> None:
    p, o = _psn_run(1.0)
    lag = 2  # n2..n5 see p at t, n6..n9 at t + 1, n10, n11 at t + 2
    assert _corr(o[lag:, 0], p[:-lag, 0]) > 0.95
    assert _corr(o[lag:, 1], p[:-lag, 1]) > 0.95
    assert _corr(o[lag:, 0], p[:-lag, 1]) < 0.8
    p, o = _psn_run(0.0)
    assert _corr(o[lag:, 0], p[:-lag, 1]) > 0.95
    assert _corr(o[lag:, 1], p[:-lag, 0]) > 0.95
    assert _corr(o[lag:, 0], p[:-lag, 0]) < 0.8


def _vrn_steady(x: float, i_side: float) -> float:
    vrn = VelocityRegulatingNetwork()
    o11 = math.atanh(x) / 1.75
    for _ in range(3):
        out = vrn.step(o11, i_side)
    return out


@pytest.mark.parametrize("x", [-0.8, -0.3, 0.3, 0.8])
def test_vrn_multiplies(x: float) -> None:
    assert np.sign(_vrn_steady(x, 1.0)) == np.sign(x)
    assert np.sign(_vrn_steady(x, -1.0)) == -np.sign(x)
    assert _vrn_steady(x, 1.0) == pytest.approx(-_vrn_steady(-x, 1.0))
    assert _vrn_steady(x, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert abs(_vrn_steady(x, 1.0)) <= abs(x)
    assert abs(_vrn_steady(0.8, 1.0)) > abs(_vrn_steady(0.3, 1.0))


def test_vrn_lag_is_two_steps() -> None:
    vrn = VelocityRegulatingNetwork()
    outs = [vrn.step(0.5, 1.0) for _ in range(3)]
    assert outs[0] == 0.0 and outs[1] == 0.0 and outs[2] > 0.1


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=1, max_size=200), st.integers(0, 99))
def test_delay_line(values: list[float], delay: int) -> None:
    line = DelayLine(100)
    for v in values:
        line.push(v)
    expected = values[-1 - delay] if delay < len(values) else 0.0
    assert line.get(delay) == expected
