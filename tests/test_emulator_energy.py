"""The one energy measurement (emulator.energy) and the progress line (emulator.progress)."""

from __future__ import annotations

import io
import os
import select

import numpy as np
import pytest

from emulator import energy
from emulator.progress import progress


def _walk(steps: int = 400, speed_m_per_step: float = 0.004, current_A: float = 2.0):
    return np.full(steps, current_A), np.arange(steps + 1) * speed_m_per_step


def test_span_energy_is_paper_eq_1_over_the_same_steps() -> None:
    current, x = _walk()
    joules, metres = energy.span_energy(current, x, 100, 200)
    assert joules == pytest.approx(2.0 * 5.0 * 100 * 0.0372)
    assert metres == pytest.approx(100 * 0.004)  # the distance those 100 steps walked, not 99
    with pytest.raises(ValueError, match="one more entry"):
        energy.span_energy(current, x[:-1], 0, 10)


def test_measure_spans_whole_cycles_after_the_transient() -> None:
    current, x = _walk()
    current[:150] = 9.0  # a costly start that the transient must exclude
    first = energy.steady_from(0)
    assert first == 82 + 108  # delay lines from rest, then the body's 4 s
    assert energy.steady_from(0, commands_settled=True) == 108
    starts = np.arange(5, 400, 30)
    m = energy.measure(current, x, starts, first, 400)
    assert (m.first, m.stop) == (215, 395) and m.cycles == 6
    assert m.energy_J_per_m == pytest.approx(2.0 * 5.0 * 0.0372 / 0.004)
    assert m.mean_current_A == pytest.approx(2.0)


def test_too_short_walks_say_why() -> None:
    current, x = _walk(steps=260)
    few = energy.measure(current, x, np.arange(0, 260, 30), energy.steady_from(0), 260)
    assert few.energy_J_per_m is None and "1 whole cycle(s)" in few.reason and "needs 2" in few.reason
    standing = energy.measure(current, np.zeros(261), np.arange(0, 260, 20), 0, 260)
    assert standing.energy_J_per_m is None and "cm" in standing.reason


def test_the_delay_line_is_the_controllers() -> None:
    from amos.control import CONTROL_PERIOD_S, controller

    assert energy.DELAY_STEPS == max(controller.CTR_DELAY_STEPS + controller._TC_DELAY + controller._FTI_DELAY)
    assert energy.CONTROL_PERIOD_S == pytest.approx(CONTROL_PERIOD_S)


def test_progress_is_silent_when_piped_and_shown_on_a_terminal() -> None:
    piped = io.StringIO()
    assert list(progress([1, 2, 3], "sweep stiff", piped)) == [1, 2, 3]
    assert piped.getvalue() == ""
    leader, follower = os.openpty()
    try:
        with os.fdopen(follower, "w", closefd=False) as tty:
            assert list(progress(["a", "b"], "sweep stiff", tty)) == ["a", "b"]
            tty.flush()
        shown = ""  # a pty hands the bar over in pieces: read all of it (until quiet for 1 s)
        while select.select([leader], [], [], 1.0)[0]:
            shown += os.read(leader, 4096).decode()
    finally:
        os.close(leader)
        os.close(follower)
    assert "sweep stiff: point 2 of 2" in shown and "elapsed" in shown
