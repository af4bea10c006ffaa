"""The energy sweep: trace parsing, c ranges, the CLI and the gait ordering it finds."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from emulator.course import Course
from emulator.sweep import (
    SweepError, Trace, controller_trace, cycle_starts, measure, parse_c_range, parse_trace, sweep,
)

HEADER = "step,cpg0,cpg1,pcpg0,pcpg1," + ",".join(
    "TR0 TR1 TR2 TL0 TL1 TL2 CR0 CR1 CR2 CL0 CL1 CL2 FR0 FR1 FR2 FL0 FL1 FL2 BJ".split()
)


def test_c_ranges():
    assert parse_c_range("0.02:0.20:0.01") == pytest.approx([0.02 + 0.01 * i for i in range(19)])
    assert parse_c_range("0.04,0.19") == [0.04, 0.19]
    assert parse_c_range("0.06") == [0.06]
    for bad in ("0.2:0.02:0.01", "a:b:c", "0.02:0.2:0", "1.5", ""):
        with pytest.raises(SweepError):
            parse_c_range(bad)


def test_trace_parsing_and_its_errors():
    row = "0,0.1,0.1,0,0," + ",".join(["0.5"] * 19)
    trace = parse_trace(HEADER + "\n" + row + "\n")
    assert trace.commands.shape == (1, 19) and trace.cpg0[0] == pytest.approx(0.1)
    for text, message in [
        ("a,b\n" + row, "header"),
        (HEADER + "\n" + row.replace("0.5", "x", 1), "numeric"),
        (HEADER + "\n" + row + ",1", "finite numbers"),
        (HEADER + "\n" + row.replace("0.5", "nan", 1), "finite"),
        (HEADER + "\n" + row.replace("0.5", "1.5", 1), "outside"),
        (HEADER + "\n", "no rows"),
    ]:
        with pytest.raises(SweepError, match=message):
            parse_trace(text)


def test_cycle_starts_are_upward_zero_crossings():
    cpg = np.sin(np.linspace(0, 6 * np.pi, 300) - 0.1)
    starts = cycle_starts(cpg)
    assert len(starts) == 3
    assert np.all(cpg[starts] >= 0) and np.all(cpg[starts - 1] < 0)


def test_a_standing_robot_has_no_energy_per_metre():
    steps = 400
    cpg = np.sin(np.arange(steps) * 2 * np.pi / 30)
    standing = np.tile(np.array([25 / 70, -5 / 60, -35 / 70] * 2 + [0.6] * 6 + [-0.909] * 6 + [0.0]), (steps, 1))
    energy, speed = measure(Trace(cpg, standing), Course.uniform("stiff"))
    assert energy is None and abs(speed) < 0.005


def test_sweep_cli_json():
    done = subprocess.run(
        [sys.executable, "-m", "emulator", "sweep", "--group", "stiff", "--c", "0.10,0.19", "--seconds", "6", "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["group"] == "stiff"
    assert [p["c"] for p in result["points"]] == [0.10, 0.19]
    assert set(result["points"][0]) == {"c", "energy_J_per_m", "speed_m_s"}
    assert result["best_c"] in (0.10, 0.19)
    assert all(p["speed_m_s"] > 0 for p in result["points"])


def test_sweep_cli_errors_are_one_line():
    done = subprocess.run(
        [sys.executable, "-m", "emulator", "sweep", "--group", "stiff", "--c", "5:1:1"],
        capture_output=True, text=True, timeout=60,
    )
    assert done.returncode != 0
    assert done.stderr.strip().count("\n") == 0 and "--c" in done.stderr


#: The paper's three gaits, and the order each ground ranks them in (paper, section IV).
PAPER_GAITS = {"wave": 0.04, "tetrapod": 0.06, "tripod": 0.19}
PAPER_ORDER = {
    "stiff": ("tripod", "tetrapod", "wave"),
    "vegetated": ("tripod", "tetrapod", "wave"),
    "rough": ("tetrapod", "wave", "tripod"),
    "loose": ("wave", "tetrapod", "tripod"),
}


@pytest.mark.parametrize("group", sorted(PAPER_ORDER))
def test_each_ground_ranks_the_papers_three_gaits_as_the_paper(group):
    """Decided (issue 13): stiff and vegetated peak at c = 0.17, not 0.19, over the whole sweep (the
    controller's delay lines are fixed in steps, RESULTS-emulator-energy.md); among the three gaits
    the order is the paper's on every ground."""
    energy = {}
    for gait, c in PAPER_GAITS.items():
        trace = controller_trace(c, 200 + int(12.0 / 0.0372))
        energy[gait], _ = measure(Trace(trace.cpg0[200:], trace.commands[200:]), Course.uniform(group))
    ranked = sorted(energy, key=lambda g: math.inf if energy[g] is None else energy[g])
    assert tuple(ranked) == PAPER_ORDER[group], energy


#: Each ground's closest rivals to the paper's c over the whole sweep (0.02:0.20:0.01, 24 s points;
#: benchmarks/emulator_energy_sweep.json): its two neighbours and the bottom of the second valley.
RIVALS = {"loose": (0.04, [0.03, 0.04, 0.05, 0.16]), "rough": (0.06, [0.05, 0.06, 0.07, 0.16])}


@pytest.mark.parametrize("group", sorted(RIVALS))
def test_loose_and_rough_pick_the_papers_c_over_its_closest_rivals(group):
    """The whole 19-point sweep that finds these rivals is a benchmark (benchmarks/emulator_energy_sweep.py,
    which says whether loose and rough still pick the paper's c); here the same sweep code on the four
    points that decide it."""
    best, points = RIVALS[group]
    result = sweep(group, points, seconds=24.0)
    assert result["best_c"] == best, result["points"]


def test_the_tetrapod_wins_on_gravel_with_other_stones():
    """Other ground seeds lay other stones; the sweep's 24 s points still put c = 0.06 first."""
    for seed in (1, 2, 3):
        result = sweep("rough", [0.05, 0.06, 0.16], seconds=24.0, seed=seed)
        assert result["best_c"] == 0.06, (seed, result["points"])
