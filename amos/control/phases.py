"""Gait analysis of command traces: lift onsets, leg phases, oscillation periods."""

from __future__ import annotations

import numpy as np

from amos.control.errors import ControlError
from amos.control.joints import JOINT_MAPS
from amos.control.names import LEG_NAMES, MOTOR_NAMES, leg_motor_indices

#: A rise of a CTr command smaller than this (command units) is not a lift. The
#: CTr walking range spans 0.4 in command units (45°..75°); a lift rises by
#: about that, while the step from the forced −1 to a saturated CR value at
#: the end of a stance rises by under 0.001.
MIN_LIFT_RISE = 0.05
#: The CTr command of a foot on the ground: the forced pre-motor −1, i.e. 45°.
STANCE_COMMAND = JOINT_MAPS["CTr"].command(-1.0)


def _check(commands: np.ndarray) -> np.ndarray:
    commands = np.asarray(commands, dtype=np.float64)
    if commands.ndim != 2 or commands.shape[1] != len(MOTOR_NAMES):
        raise ControlError(f"commands must have shape (T, 19), got {commands.shape}")
    return commands


def stance_mask(commands: np.ndarray) -> np.ndarray:
    """Which legs the controller holds down: bool (T, 6) in LEG_NAMES order.

    commands: float (T, 19). A leg is in stance where its CTr command is at
    the stance value (45°, the falling-edge rule's forced −1).
    """
    commands = _check(commands)
    cols = [leg_motor_indices(leg)[1] for leg in LEG_NAMES]
    return commands[:, cols] <= STANCE_COMMAND + 1e-9


def lift_onsets(commands: np.ndarray, min_rise: float = MIN_LIFT_RISE) -> dict[str, list[int]]:
    """Steps at which each leg's CTr command starts to rise (the leg starts to lift).

    commands: float array (T, 19) in MOTOR_NAMES order, one row per step. A
    lift is a run of steps each above the one before, rising by at least
    ``min_rise`` in total; its onset is the run's first step (the first row
    higher than its predecessor). Returns {leg: ascending row indices} for
    every leg in LEG_NAMES.
    """
    commands = _check(commands)
    onsets: dict[str, list[int]] = {}
    for leg in LEG_NAMES:
        x = commands[:, leg_motor_indices(leg)[1]]
        rising = np.concatenate(([False], np.diff(x) > 0.0, [False]))
        edges = np.diff(rising.astype(np.int8))
        starts = np.flatnonzero(edges == 1) + 1  # a run's first row above its predecessor
        peaks = x[np.flatnonzero(edges == -1)]  # a run's last (highest) row
        bases = x[starts - 1]
        onsets[leg] = [int(s) for s, r in zip(starts, peaks - bases) if r >= min_rise]
    return onsets


def lift_phases(
    onsets: dict[str, list[int]], period: float | None = None, reference: str = "R2"
) -> dict[str, float]:
    """Each leg's lift phase in [0, 1) relative to the reference leg's.

    onsets: from ``lift_onsets`` (pass a window after the start-up transient,
    in which every leg lifts once per cycle). period: in steps; by default
    the mean interval between consecutive onsets, averaged over the legs.
    The phase of a leg is the circular mean of onset/period, minus the
    reference leg's.
    """
    for leg in LEG_NAMES:
        if len(onsets.get(leg, ())) < 2:
            raise ControlError(f"leg {leg} needs at least 2 lift onsets to find its phase")
    if period is None:
        period = float(np.mean([(o[-1] - o[0]) / (len(o) - 1) for o in onsets.values()]))
    if not period > 0:
        raise ControlError(f"period must be positive, got {period}")
    mean_angle = {
        leg: np.angle(np.mean(np.exp(2j * np.pi * np.asarray(onsets[leg]) / period)))
        for leg in LEG_NAMES
    }
    ref = mean_angle[reference]
    return {leg: float(((a - ref) / (2 * np.pi)) % 1.0) for leg, a in mean_angle.items()}


def phase_distance(a: float, b: float) -> float:
    """Circular distance between two phases in cycles, in [0, 0.5]."""
    d = (a - b) % 1.0
    return min(d, 1.0 - d)


def oscillation_period(signal: np.ndarray) -> float:
    """Mean period in samples of an oscillating signal, from its upward zero crossings.

    signal: float array (T,); crossings are interpolated linearly between
    samples. Needs at least two upward crossings.
    """
    x = np.asarray(signal, dtype=np.float64)
    k = np.flatnonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))
    if len(k) < 2:
        raise ControlError("signal has fewer than 2 upward zero crossings; run more steps")
    t = k + x[k] / (x[k] - x[k + 1])
    return float((t[-1] - t[0]) / (len(t) - 1))
