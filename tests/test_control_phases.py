"""Gait phase patterns derived from the commands: lift onsets, tripod at c = 0.19, wave at 0.04."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from amos.control import (
    LEG_NAMES,
    ControlError,
    Controller,
    leg_motor_indices,
    lift_onsets,
    lift_phases,
    oscillation_period,
    phase_distance,
    stance_mask,
)

TRIPOD_A = ("R0", "R2", "L1")
TRIPOD_B = ("R1", "L0", "L2")


def _commands(c: float, steps: int = 1500, warmup: int = 300) -> np.ndarray:
    ctl = Controller(c=c)
    return np.array([ctl.step().commands for _ in range(warmup + steps)])[warmup:]


def _circular_mean(phases: list[float]) -> float:
    return float(np.angle(np.mean(np.exp(2j * np.pi * np.array(phases)))) / (2 * np.pi) % 1.0)


def _is_tripod(phases: dict[str, float]) -> bool:
    """Each tripod lifts within one arc of the cycle, and the two arcs are half a cycle apart."""
    order = sorted(LEG_NAMES, key=phases.__getitem__)
    labels = [leg in TRIPOD_A for leg in order]
    changes = sum(a != b for a, b in zip(labels, labels[1:] + labels[:1]))
    a = _circular_mean([phases[leg] for leg in TRIPOD_A])
    b = _circular_mean([phases[leg] for leg in TRIPOD_B])
    return changes == 2 and abs(phase_distance(a, b) - 0.5) < 0.1


def _one_at_a_time(phases: dict[str, float], min_gap: float = 0.05) -> bool:
    pairs = itertools.combinations(LEG_NAMES, 2)
    return all(phase_distance(phases[p], phases[q]) > min_gap for p, q in pairs)


def test_tripod_at_fast_gait() -> None:
    phases = lift_phases(lift_onsets(_commands(0.19)))
    assert _is_tripod(phases)


@pytest.mark.parametrize("c", [0.04, 0.06])
def test_slower_gaits_are_not_tripods(c: float) -> None:
    assert not _is_tripod(lift_phases(lift_onsets(_commands(c))))


def test_wave_legs_lift_one_at_a_time() -> None:
    commands = _commands(0.04)
    phases = lift_phases(lift_onsets(commands))
    assert _one_at_a_time(phases)
    # The same check fails when two legs lift together: L0 copies R2's CTr command.
    copied = commands.copy()
    copied[:, leg_motor_indices("L0")[1]] = commands[:, leg_motor_indices("R2")[1]]
    assert not _one_at_a_time(lift_phases(lift_onsets(copied)))


@pytest.mark.parametrize("c", [0.04, 0.19])
def test_onsets_follow_the_ctr_delays(c: float) -> None:
    commands = _commands(c)
    onsets = lift_onsets(commands)
    period = oscillation_period(commands[:, leg_motor_indices("R2")[1]] - 0.8)
    ctr_delay = {"R2": 0, "R1": 17, "R0": 34, "L2": 48, "L1": 65, "L0": 82}
    counts = {len(v) for v in onsets.values()}
    assert max(counts) - min(counts) <= 1  # every leg lifts once per cycle
    assert abs(len(onsets["R2"]) - len(commands) / period) <= 1.5
    for leg, delay in ctr_delay.items():
        later = [t for t in onsets[leg] if t > 100]
        for t in later:  # each lift is R2's, delay steps later
            assert min(abs(t - delay - r) for r in onsets["R2"]) <= 1


def test_lift_onsets_on_synthetic_commands() -> None:
    commands = np.full((40, 19), 0.6)
    r0 = leg_motor_indices("R0")[1]
    commands[10:14, r0] = [0.7, 0.8, 0.9, 1.0]  # a lift starting at row 10
    commands[14:, r0] = 0.6
    commands[25, r0] = 0.6008  # the tiny step from forced −1 to saturated CR: not a lift
    commands[30:33, r0] = [0.62, 0.64, 0.66]  # rises 0.06: a (small) lift
    onsets = lift_onsets(commands)
    assert onsets["R0"] == [10, 30]
    assert all(onsets[leg] == [] for leg in LEG_NAMES if leg != "R0")
    assert lift_onsets(commands, min_rise=0.1)["R0"] == [10]
    with pytest.raises(ControlError):
        lift_onsets(np.zeros((10, 18)))


def test_lift_phases_and_period_helpers() -> None:
    onsets = {leg: [k + 30 * n for n in range(5)] for k, leg in enumerate(LEG_NAMES)}
    phases = lift_phases(onsets)
    assert phases["R2"] == 0.0
    assert phases["R0"] == pytest.approx((0 - 2) / 30 % 1.0)
    assert phases["L2"] == pytest.approx(3 / 30)
    with pytest.raises(ControlError):
        lift_phases({**onsets, "L1": [3]})
    t = np.arange(1000)
    assert oscillation_period(np.sin(2 * np.pi * t / 37.5)) == pytest.approx(37.5, abs=1e-3)
    with pytest.raises(ControlError):
        oscillation_period(np.ones(100))
    assert phase_distance(0.95, 0.05) == pytest.approx(0.1)


def test_stance_mask_duty() -> None:
    mask = stance_mask(_commands(0.19))
    assert mask.shape == (1500, 6)
    duty = mask.mean(axis=0)
    assert np.all((duty > 0.75) & (duty < 0.9))
    assert not stance_mask(np.ones((5, 19))).any()
