"""The controller's reference figures measured from a run: period, PCPG counts, TR range, phases."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amos.control.controller import Controller, Walk
from amos.control.network import PCPG_THRESHOLD
from amos.control.phases import (
    lift_onsets,
    lift_phases,
    oscillation_period,
    stance_mask,
)


@dataclass(frozen=True)
class GaitStats:
    """Figures of one constant-c run, measured after a start-up transient.

    Periods and counts are in steps. rise_steps/fall_steps: the mean number
    of steps CPG output 0 stays ≥ 0.85 / below (the PCPG Δup, Δdown; each
    cycle's count is one of the two integers around it).
    duty_factor: fraction of steps a leg's CTr command is at its stance value,
    averaged over the legs. lift_phases: relative to R2, in [0, 1).
    """

    c: float
    cpg_period: float
    cpg_amplitude: float
    rise_steps: float
    fall_steps: float
    tr_range: tuple[float, float]
    duty_factor: float
    lift_phases: dict[str, float]


def _run_lengths(mask: np.ndarray) -> tuple[list[int], list[int]]:
    """Lengths of the complete True runs and False runs of a bool array."""
    change = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    lengths = np.diff(change)
    values = mask[change[:-1]]
    return lengths[values].tolist(), lengths[~values].tolist()


def measure(c: float, walk: Walk = Walk.FORWARD, steps: int = 3000, warmup: int = 300) -> GaitStats:
    """Run a fresh controller for ``warmup + steps`` steps and measure the last ``steps``."""
    ctl = Controller(c=c, walk=walk)
    outs = [ctl.step() for _ in range(warmup + steps)][warmup:]
    cpg0 = np.array([o.cpg[0] for o in outs])
    tr = np.array([o.premotor.TR for o in outs])
    commands = np.array([o.commands for o in outs])
    ups, downs = _run_lengths(cpg0 >= PCPG_THRESHOLD)
    return GaitStats(
        c=c,
        cpg_period=oscillation_period(cpg0),
        cpg_amplitude=float(np.abs(cpg0).max()),
        rise_steps=float(np.mean(ups)),
        fall_steps=float(np.mean(downs)),
        tr_range=(float(tr.min()), float(tr.max())),
        duty_factor=float(stance_mask(commands).mean()),
        lift_phases=lift_phases(lift_onsets(commands)),
    )
