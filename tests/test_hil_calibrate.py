"""Calibration arithmetic and the gait table it writes (the sweep itself runs in benchmarks)."""

from __future__ import annotations

import numpy as np
import pytest

from amos.gait import load_gait_table
from hil.calibrate import CalibrationError, Point, best, energy_point, parse_range, write_table


def test_parse_range_is_inclusive() -> None:
    assert parse_range("0.02:0.20:0.01")[0] == 0.02 and parse_range("0.02:0.20:0.01")[-1] == 0.2
    assert len(parse_range("0.02:0.20:0.01")) == 19
    assert parse_range("0.06") == [0.06]
    for bad in ("a:b:c", "0.2:0.1:0.01", "0.1:0.2:0", "1:2"):
        with pytest.raises(CalibrationError, match="--c"):
            parse_range(bad)


def test_energy_per_metre_is_paper_eq_1() -> None:
    p = energy_point(0.19, np.full(100, 2.0), 0.5)  # 2 A · 5 V · 3.72 s / 0.5 m
    assert p.energy_J_per_m == pytest.approx(2.0 * 5.0 * 3.72 / 0.5)
    assert energy_point(0.19, np.full(100, 2.0), 0.0).energy_J_per_m is None


def test_best_picks_the_least_energy_and_needs_one() -> None:
    pts = [Point(0.04, 3, 1, 10, 150.0), Point(0.06, 3, 1, 10, 120.0), Point(0.19, 3, 0, 10, None)]
    assert best(pts).c == 0.06
    with pytest.raises(CalibrationError):
        best([Point(0.1, 1, 0, 1, None)])


def test_written_table_reads_back_with_only_the_group_changed(tmp_path) -> None:
    out = write_table(tmp_path / "g.toml", "rough", 0.08, None)
    table = load_gait_table(out)
    base = load_gait_table(None)
    assert table.groups["rough"] == 0.08
    assert {k: v for k, v in table.groups.items() if k != "rough"} == {
        k: v for k, v in base.groups.items() if k != "rough"}
