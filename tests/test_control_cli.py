"""`amos control trace|stats` through the real `amos` entry point."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from amos.cli import main
from amos.control import MOTOR_NAMES, Controller, Walk

HEADER = (
    "step,cpg0,cpg1,pcpg0,pcpg1,TR0,TR1,TR2,TL0,TL1,TL2,CR0,CR1,CR2,CL0,CL1,CL2,"
    "FR0,FR1,FR2,FL0,FL1,FL2,BJ"
)


def _trace(capsys: pytest.CaptureFixture[str], *args: str) -> list[dict[str, str]]:
    assert main(["control", "trace", *args]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0] == HEADER
    return list(csv.DictReader(io.StringIO(text)))


def test_trace_csv(capsys: pytest.CaptureFixture[str]) -> None:
    rows = _trace(capsys, "--c", "0.06", "--steps", "50")
    assert [int(r["step"]) for r in rows] == list(range(50))
    commands = np.array([[float(r[m]) for m in MOTOR_NAMES] for r in rows])
    assert np.all(np.abs(commands) <= 1.0)
    ctl = Controller(c=0.06)
    expected = np.array([ctl.step().commands for _ in range(50)])
    assert np.allclose(commands, expected, atol=1e-6)


def test_trace_walk_and_turn(capsys: pytest.CaptureFixture[str]) -> None:
    turn = _trace(capsys, "--turn", "left", "--steps", "120")
    walk = _trace(capsys, "--walk", "left", "--steps", "120")
    back = _trace(capsys, "--walk", "backward", "--steps", "120")
    assert turn == walk
    assert turn != back
    ctl = Controller(walk=Walk.BACKWARD)
    tr0 = [ctl.step().commands[0] for _ in range(120)]
    assert np.allclose([float(r["TR0"]) for r in back], tr0, atol=1e-6)


def test_trace_switch(capsys: pytest.CaptureFixture[str]) -> None:
    rows = _trace(capsys, "--c", "0.04", "--steps", "100", "--switch", "50:0.19")
    ctl = Controller(c=0.04)
    expected = []
    for step in range(100):
        if step == 50:
            ctl.c = 0.19
        expected.append(ctl.step().cpg[0])
    assert np.allclose([float(r["cpg0"]) for r in rows], expected, atol=1e-6)


def test_trace_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "joints.png"
    _trace(capsys, "--steps", "100", "--plot", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args",
    [
        ["--steps", "0"],
        ["--walk", "forward", "--turn", "left"],
        ["--switch", "fifty"],
        ["--c", "nan"],
        ["--switch", "10:inf"],
    ],
)
def test_trace_bad_arguments(capsys: pytest.CaptureFixture[str], args: list[str]) -> None:
    assert main(["control", "trace", *args]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("amos: error: ") and len(captured.err.splitlines()) == 1


def test_stats_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["control", "stats", "--c", "0.19", "--json"]) == 0
    (stats,) = json.loads(capsys.readouterr().out)
    assert abs(stats["cpg_period"] - 29.3) < 1.0
    assert abs(stats["rise_steps"] - 4) <= 1 and abs(stats["fall_steps"] - 25) <= 1
    assert set(stats["lift_phases"]) == {"R0", "R1", "R2", "L0", "L1", "L2"}
