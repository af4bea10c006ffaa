"""A walk's truth is read once the emulator has stopped (which it does in a thread of its own, while the
bench reads the stack's capture): a real emulator process, its truth file as it leaves it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.bench.capture import TruthError
from hil.bench.processes import Emulator
from hil.bench.target import Walked, _truth_once_stopped
from hil.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "hil" / "scenarios"


def _emulator(tmp_path: Path) -> Emulator:
    emulator = Emulator(load_scenario(SCENARIOS / "fig12a.toml"), tmp_path, images=None)
    emulator.start()
    return emulator


def test_the_truth_is_read_after_the_emulator_stopped(tmp_path):
    emulator = _emulator(tmp_path)
    walked = Walked({"steps": 0}, emulator.truth, _truth_once_stopped(emulator))
    with pytest.raises(TruthError, match="is empty: the run is not judged"):  # no stack drove a step
        walked.truth  # noqa: B018
    assert emulator.proc.poll() is not None  # stopped before its truth was read
    with pytest.raises(TruthError, match="is empty"):  # asked again, the same answer
        walked.truth  # noqa: B018


def test_rows_the_emulator_left_are_the_truth(tmp_path):
    emulator = _emulator(tmp_path)
    row = {"step": 1, "t_s": 0.0372, "x_m": 0.0001, "frames": 1}
    with emulator.truth.open("a", encoding="utf-8") as f:  # as if the emulator had stepped once
        f.write(json.dumps(row) + "\n")
    walked = Walked({"steps": 1}, emulator.truth, _truth_once_stopped(emulator))
    assert walked.truth == [row]
    assert emulator.proc.poll() is not None


def test_without_an_emulator_there_is_no_truth():
    assert Walked({"steps": 3}).truth == []
