"""amos-hil compare: the course's energy per metre per table, the saving, its scenario key and check."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amos.gait import load_gait_table
from hil.check.assertions import Observation, saving_check
from hil.campaign.compare import (
    FIXED_DURATION_FACTOR, CompareError, Comparison, RunEnergy, SegmentEnergy, course_energy, fixed_scenario,
)
from hil.check.energy_figures import WHOLE_SEGMENT
from hil.scenario import ScenarioError, parse_scenario

COURSE = {"duration_s": 10.0, "camera": {"images": "none"},
          "segment": [{"terrain": "sand", "length_m": 0.4, "gait": "wave"},
                      {"terrain": "floor", "length_m": 10.0, "gait": "tripod"}]}


def test_adaptive_saving_min_is_a_fraction() -> None:
    doc = dict(COURSE, expect={"adaptive_saving_min": 0.05})
    assert parse_scenario(doc).expect.adaptive_saving_min == 0.05
    assert parse_scenario(COURSE).expect.adaptive_saving_min is None
    for bad in (1.5, "5 %", True):
        with pytest.raises(ScenarioError, match="expect.adaptive_saving_min"):
            parse_scenario(dict(COURSE, expect={"adaptive_saving_min": bad}), "bad.toml")


def _obs(x_after: np.ndarray, current: np.ndarray, decisions) -> Observation:
    return Observation(foot=np.ones((len(current), 6)), current_A=current, decisions=tuple(decisions),
                       summary={}, x_m=x_after)


def test_course_energy_is_sum_of_energy_over_sum_of_distance_on_the_same_stretch() -> None:
    scenario = parse_scenario(COURSE)
    steps = 300
    x_after = np.arange(1, steps + 1) * 0.004  # 0.4 m after 100 steps
    current = np.where(np.arange(steps) < 100, 4.0, 1.0)
    run = course_energy("adaptive", scenario, _obs(x_after, current, [(0, "tripod", 0.19), (40, "wave", 0.04)]),
                        x_end_m=0.8)
    sand, floor = run.segments
    assert (sand.terrain, sand.gait, floor.gait) == ("sand", "wave", "wave")
    assert sand.distance_m == pytest.approx(0.4) and floor.distance_m == pytest.approx(0.4)
    assert sand.energy_J_per_m == pytest.approx(4.0 * 5 * 0.0372 / 0.004)
    assert run.energy_J_per_m == pytest.approx((4.0 + 1.0) * 5 * 0.0372 * 100 / 0.8)  # not the mean of the two
    with pytest.raises(CompareError, match="short of the 2.00 m"):
        course_energy("wave", scenario, _obs(x_after, current, []), x_end_m=2.0)


def test_fixed_runs_map_every_group_to_one_gait(tmp_path: Path) -> None:
    scenario = parse_scenario(dict(COURSE, expect={"adaptive_saving_min": 0.05}))
    fixed = fixed_scenario(scenario, "tetrapod", tmp_path)
    table = load_gait_table(fixed.gait_table_path())
    base = load_gait_table(None)
    assert set(table.groups) == set(base.groups) and set(table.groups.values()) == {base.gaits["tetrapod"]}
    assert fixed.camera.images == "none" and fixed.seed == scenario.seed and fixed.segments == scenario.segments
    assert fixed.duration_s == scenario.duration_s * FIXED_DURATION_FACTOR
    assert fixed.expect == scenario.expect  # a plain walk never walks again: nothing to strip


def _run(table: str, joules: float) -> RunEnergy:
    return RunEnergy(table, (SegmentEnergy("floor", table, joules / 2, 2.0, joules),))


def test_the_saving_is_against_the_best_fixed_gait_and_its_check_can_fail() -> None:
    comparison = Comparison("c", (_run("adaptive", 170), _run("tripod", 200), _run("tetrapod", 400), _run("wave", 300)))
    assert comparison.best_fixed.table == "tripod" and comparison.saving == pytest.approx(0.15)
    assert saving_check(comparison, 0.10).passed
    failed = saving_check(comparison, 0.20)
    assert not failed.passed and "saving 15.0%, need ≥ 20.0%" in failed.detail


def test_the_table_names_each_gait_whole_in_aligned_columns() -> None:
    """Issue 23: the compare table cut "tetrapod" to "tetrap"."""
    from hil.campaign.compare import format_table

    def run(table: str, gait: str, joules: float) -> RunEnergy:
        return RunEnergy(table, (SegmentEnergy("gravel", gait, joules / 2, 2.0, joules), SegmentEnergy("grass", "tripod", 150.0, 1.0, 150.0)))

    comparison = Comparison("fig12b", (run("adaptive", "tetrapod", 500), run("tripod", "tripod", 560),
                                       run("tetrapod", "tetrapod", 520), run("wave", "wave", 600)))
    lines = format_table(comparison).splitlines()
    assert "tetrap " not in "\n".join(lines) and "250.0 tetrapod" in lines[2]
    header, *rows = lines[1:6]
    assert {len(row) for row in rows} == {len(header)}  # every column aligned under its terrain


def test_compare_cli_json_without_a_camera_adaptive_is_the_tripod(tmp_path: Path) -> None:
    """No camera: the adaptive stack never leaves the table's default (tripod), so it must equal the
    fixed tripod over the same stretch, and the wave and tetrapod cost more on sand's neighbour floor."""
    course = tmp_path / "short.toml"
    course.write_text('duration_s = 9.0\nseed = 3\n[camera]\nimages = "none"\n'
                      '[[segment]]\nterrain = "floor"\nlength_m = 0.3\ngait = "tripod"\n'
                      '[[segment]]\nterrain = "sand"\nlength_m = 10.0\ngait = "wave"\n', encoding="utf-8")
    chart = tmp_path / "chart.png"
    done = subprocess.run(
        [sys.executable, "-c", "import sys; from hil.cli import main; sys.exit(main())", "compare", str(course),
         "--json", "--runs", str(tmp_path / "runs"), "--plot", str(chart)],
        capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert set(result) == {"scenario", "energy_figure", "runs", "saving"} and result["scenario"] == "short"
    assert result["energy_figure"] == {WHOLE_SEGMENT.name: WHOLE_SEGMENT.text}  # which J/m these are
    assert [r["table"] for r in result["runs"]] == ["adaptive", "tripod", "tetrapod", "wave"]
    for run in result["runs"]:
        assert set(run) == {"table", "energy_J_per_m", "distance_m", "segments"}
        assert [set(s) for s in run["segments"]] == [{"terrain", "gait", "energy_J_per_m", "distance_m"}] * 2
        assert run["distance_m"] == pytest.approx(result["runs"][0]["distance_m"], abs=0.01)
    energy = {r["table"]: r["energy_J_per_m"] for r in result["runs"]}
    assert energy["adaptive"] == pytest.approx(energy["tripod"], rel=0.01)
    assert result["saving"] == pytest.approx(0.0, abs=0.01)
    assert [s["gait"] for s in result["runs"][3]["segments"]] == ["wave", "wave"]
    assert chart.is_file() and chart.stat().st_size > 10_000


def test_the_figures_and_the_mixed_course_demand_a_saving() -> None:
    from amos.vision.groups import TERRAIN_GROUPS
    from hil.scenario import load_scenario

    scenarios = Path(__file__).resolve().parents[1] / "hil" / "scenarios"
    for name in ("fig12a", "fig12b", "mixed"):
        saving = load_scenario(scenarios / f"{name}.toml").expect.adaptive_saving_min
        assert saving is not None and 0 < saving < 1, name
    mixed = load_scenario(scenarios / "mixed.toml")
    assert {s.group for s in mixed.segments} == set(TERRAIN_GROUPS.values())


@pytest.mark.hil
def test_a_walk_stopped_at_a_reach_is_the_longer_walk_up_to_there(tmp_path: Path) -> None:
    """How compare ends a fixed walk early: stopped once past the reach, every step before is the same.
    A plain walk of a scenario demanding a saving does not walk again (only a session adds it)."""
    from amos.capture import read_run
    from hil.bench.walk import run_scenario
    from hil.campaign.session import amendments_for

    # 40 s: the walk must still be going when the bench sees the body past 0.4 m (a look every 0.1 s of
    # wall time; a 12 s walk at 13x real time could end before the look on a loaded host)
    scenario = parse_scenario({"name": "reach", "duration_s": 40.0, "mode": "lockstep", "camera": {"images": "none"},
                               "segment": [{"terrain": "floor", "length_m": 10.0}],
                               "expect": {"adaptive_saving_min": 0.05}})
    full = run_scenario(scenario, runs_dir=tmp_path / "full")
    short = run_scenario(scenario, runs_dir=tmp_path / "short", stop_at_m=0.4)
    assert len(amendments_for(scenario)) == 1
    assert "adaptive saving" not in {c.name for c in (*full.evaluation.checks, *short.evaluation.checks)}
    assert (full.evaluation.outcome, short.evaluation.outcome) == ("ok", "interrupted")
    a, b = read_run(full.capture), read_run(short.capture)
    np.testing.assert_array_equal(full.observation.x_m, a.x_m)  # the walk returns what its capture holds
    assert b.x_m.max() >= 0.4 and b.steps < a.steps * 0.8, (b.x_m.max(), b.steps, a.steps)
    n = b.steps
    for field in ("x_m", "current_A", "foot", "measured"):
        np.testing.assert_array_equal(getattr(b, field)[:n], getattr(a, field)[:n], err_msg=field)


def test_the_reach_watcher_reads_the_truth_as_it_grows(tmp_path: Path) -> None:
    from hil.bench.capture import BodyReached

    truth = tmp_path / "truth.jsonl"
    reached = BodyReached(truth, 1.0)
    assert not reached()  # no file yet
    truth.write_text('{"x_m": 0.2}\n{"x_m": 0.9', encoding="utf-8")  # the last line cut off
    assert not reached()
    with truth.open("a", encoding="utf-8") as f:
        f.write('9}\n')  # x_m 0.99
    assert not reached()
    with truth.open("a", encoding="utf-8") as f:
        f.write('{"x_m": 1.02}\n')
    assert reached()


def test_the_reach_watcher_waits_for_a_stop_point_told_later(tmp_path: Path) -> None:
    """The fixed walks start before the adaptive run's reach is known: past it already, they stop once told."""
    from hil.bench.capture import BodyReached, StopPoint

    truth, point = tmp_path / "truth.jsonl", StopPoint()
    reached = BodyReached(truth, point)
    truth.write_text('{"x_m": 0.5}\n{"x_m": 1.5}\n{"x_m": 1.2}\n', encoding="utf-8")
    assert not reached()  # not told: walks on
    point.set(2.0)
    assert not reached()
    point.set(1.4)  # told later: the furthest row read before counts
    assert reached() and point.wait() == 1.4


@pytest.mark.hil
def test_fixed_walks_abandoned_with_their_adaptive_walk_stop_and_stand(tmp_path: Path) -> None:
    """When the adaptive walk fails, the fixed walks begun beside it stop where they are; none is left running."""
    from amos.capture import read_run
    from hil.campaign.compare import FixedWalks
    from hil.campaign.session import amendments_for

    scenario = parse_scenario({"name": "gone", "duration_s": 60.0, "mode": "lockstep", "camera": {"images": "none"},
                               "segment": [{"terrain": "floor", "length_m": 10.0}],
                               "expect": {"adaptive_saving_min": 0.05}})
    (saving,) = amendments_for(scenario)
    saving.begin(scenario, tmp_path)
    walks = saving._walks
    assert isinstance(walks, FixedWalks)
    saving.abandon()
    assert all(w.done() and w.exception() is None for w in walks._walks.values())
    for capture in walks.work.glob("*/capture.mcap"):
        run = read_run(capture)
        assert run.summary["stop_reason"] == "interrupted" and run.steps * 0.0372 < 30.0, (capture, run.steps)
    assert len(list(walks.work.glob("*/capture.mcap"))) == 3


def test_a_walk_that_fails_abandons_what_its_amendments_began(tmp_path: Path) -> None:
    """run_scenario begins each amendment before the walk and abandons it when the walk raises."""
    from hil.bench.errors import RunnerError
    from hil.bench.target import EmulatorTarget
    from hil.bench.walk import run_scenario

    calls: list[str] = []

    class Recording:
        def begin(self, scenario, run_dir: Path) -> None:
            calls.append(f"begin {run_dir.is_dir()}")

        def abandon(self) -> None:
            calls.append("abandon")

        def __call__(self, evaluation, scenario, obs, run_dir):
            calls.append("call")
            return evaluation

    class Broken(EmulatorTarget):
        def walk(self, *args, **kwargs):
            raise RunnerError("the emulator did not start")

    scenario = parse_scenario(dict(COURSE, name="broken", mode="lockstep"))
    with pytest.raises(RunnerError, match="did not start"):
        run_scenario(scenario, Broken(), runs_dir=tmp_path, amendments=(Recording(),))
    assert calls == ["begin True", "abandon"]
