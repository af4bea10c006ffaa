"""Bench tests: the shipped scenarios on the emulator (or, with --hil-port, the robot)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from hil.scenario import load_scenario

pytestmark = pytest.mark.hil
SCENARIOS = Path(__file__).resolve().parents[1] / "hil" / "scenarios"
FAULTS = ["fault-corrupt", "fault-drop", "fault-late", "fault-stuck", "fault-disconnect"]


def _check(result) -> None:
    # hil_run (the plugin) and course_walk (conftest) fail an incomplete run (a demanded check that
    # could not run) before this
    assert not result.evaluation.failures, (f"capture {result.capture}: "
                                            + "; ".join(f"{c.name}: {c.detail}" for c in result.evaluation.failures))


#: The courses whose emulator walk test_hil_rehearsal compares with the rig's: one walk for both.
SHARED = ("fig12a", "fig12b")
#: Courses whose demanded saving (``adaptive_saving_min``: three fixed-gait walks of the whole course beside
#: the adaptive one) is a benchmark, not a suite test (issue 22): ``amos-hil run hil/scenarios/mixed.toml``
#: or ``amos-hil compare`` (benchmarks/RESULTS-emulator-energy.md). The suite judges their adaptive walk's
#: every other check; fig12a and fig12b keep the saving check, the same code.
SAVING_IN_BENCHMARKS = ("mixed",)


@pytest.mark.usefixtures("bench_model")  # made once, not by two pytest-xdist workers at a time
@pytest.mark.timeout(1800)  # with adaptive_saving_min a course walks three fixed gaits too
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(f"walk-{n}")) if n in SHARED else n
                                  for n in ("fig12a", "fig12b", "mixed", "misclassification")])
def test_course(hil_run, hil_port, course_walk, name: str) -> None:
    # On the emulator the session's walk of the course (conftest course_walk); on a robot its own.
    if hil_port is None and name in SHARED:
        result = course_walk(name)
    elif hil_port is None and name in SAVING_IN_BENCHMARKS:
        result = hil_run(SCENARIOS / f"{name}.toml", amendments=())
    else:
        result = hil_run(SCENARIOS / f"{name}.toml")
    _check(result)
    if name == "misclassification":  # not vacuous: the stack did classify the patch, and held the gait
        from amos.capture import read_capture

        groups = [m.message["group"] for m in read_capture(result.capture).topic("/vision/classification")]
        assert "rough" in groups


@pytest.mark.parametrize("name", FAULTS)
def test_fault_ends_in_the_documented_outcome(hil_run, name: str) -> None:
    result = hil_run(SCENARIOS / f"{name}.toml")
    _check(result)
    assert result.capture.is_file() and result.diagram.is_file()


@pytest.mark.realtime
@pytest.mark.usefixtures("bench_model")
def test_realtime_loop_keeps_its_period_and_jitter(hil_run) -> None:
    result = hil_run(SCENARIOS / "realtime-floor.toml")
    _check(result)
    loop = result.evaluation.loop
    assert loop["period_ms"] is not None and loop["jitter_p99_ms"] is not None
    assert {c.name for c in result.evaluation.checks} >= {"loop period", "loop jitter"}
    from amos.capture import read_capture

    capture = read_capture(result.capture)  # the truth is on the stack's wall clock, not at 1970
    steps = capture.topic("/control/neurons")
    truth = capture.topic("/emulator/truth")
    assert abs(truth[-1].log_time_ns - steps[-1].log_time_ns) < 5e9


@pytest.mark.realtime  # wall clock: a loaded host cannot promise it (pyproject: left out by default)
def test_a_loop_bound_the_run_cannot_meet_fails_with_the_reason(hil_run) -> None:
    scenario = load_scenario(SCENARIOS / "realtime-floor.toml")
    strict = dataclasses.replace(
        scenario, name="realtime-impossible", duration_s=4.0,
        segments=tuple(dataclasses.replace(s, gait=None) for s in scenario.segments),
        expect=dataclasses.replace(scenario.expect, loop_period_ms=(30.0, 31.0)))
    result = hil_run(strict)
    failed = {c.name: c.detail for c in result.evaluation.failures}
    assert "loop period" in failed and "exit" not in failed, failed
    assert "bounds [30, 31]" in failed["loop period"]


def test_wrong_expectations_fail_with_the_reason(hil_run, hil_port) -> None:
    if hil_port is not None:
        pytest.skip("needs the emulator's disconnect fault")
    scenario = load_scenario(SCENARIOS / "fault-disconnect.toml")
    wrong = dataclasses.replace(
        scenario, name="wrong-expectations", expect=dataclasses.replace(scenario.expect, exit="ok"))
    result = hil_run(wrong)
    assert not result.passed
    failed = {c.name: c.detail for c in result.evaluation.failures}
    assert "exit" in failed and "expected ok, got link-lost" in failed["exit"]


@pytest.mark.usefixtures("bench_model")
def test_a_switch_made_late_by_the_hysteresis_fails_fig12a_transition_check(hil_port, hil_run) -> None:
    if hil_port is not None:
        pytest.skip("judged against the emulator's truth")
    scenario = load_scenario(SCENARIOS / "fig12a.toml")
    late = dataclasses.replace(scenario, name="fig12a-late", hysteresis_frames=8)  # the stack's default: 3
    failed = {c.name: c.detail for c in hil_run(late, amendments=()).evaluation.failures}
    assert "cycles after the body crossed (limit 3)" in failed.get("transition tetrapod→tripod at 2 m", ""), failed


@pytest.mark.usefixtures("bench_model")
def test_a_hysteresis_of_one_frame_fails_the_misclassification_switch_check(hil_port, hil_run) -> None:
    if hil_port is not None:
        pytest.skip("judged against the emulator's truth")
    scenario = load_scenario(SCENARIOS / "misclassification.toml")
    failed = {c.name: c.detail for c in hil_run(dataclasses.replace(scenario, hysteresis_frames=1)).evaluation.failures}
    assert failed.get("switches", "").startswith("expected 0 gait switch(es), got "), failed
