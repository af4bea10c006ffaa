"""Issue 23, friction 7: one definition per energy figure (hil.check.energy_figures), named in every table
that shows it, and the same number wherever the same definition is used, on a real lockstep bench
run of two grounds (emulator + stack processes + camera and classifier); triage's walk duration and
its gait of a course of several gaits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from markupsafe import escape

from amos.capture import TOPICS, Recorder, read_run
from amos.control import CONTROL_PERIOD_S
from hil.campaign.compare import Comparison, RunEnergy, course_energy, format_table as compare_table
from hil.check.energy_figures import MARKED_SPAN, STEADY_STRETCH, WHOLE_SEGMENT, marked_span, used, whole_segments
from hil.report.html import publish_run
from hil.bench.walk import run_scenario
from hil.report.result import format_table
from hil.offline.summary import gait_text
from hil.offline.triage import report_pictures, triage
from hil.offline.triage_text import text_report

# one worker for the module under --dist loadgroup (pyproject): its walk is made once, not once per worker
pytestmark = [pytest.mark.hil, pytest.mark.xdist_group(__name__)]

#: Gravel then floor with the camera (fig12b's gravel): the stack walks tetrapod on the gravel (most of its
#: cycles; a shorter one is mostly start-up and switch), then switches to the tripod.
COURSE = """\
name = "energy-figures"
duration_s = 45.0
mode = "lockstep"
seed = 4
frame_every = 9

[camera]
images = "auto"
image_range = "0.8:1.0"

[[segment]]
terrain = "gravel"
length_m = 1.5
gait = "tetrapod"

[[segment]]
terrain = "floor"
length_m = 10.0
gait = "tripod"
"""


@pytest.fixture(scope="module")
def walk(tmp_path_factory, bench_model):
    base = tmp_path_factory.mktemp("energy")
    path = base / "energy-figures.toml"
    path.write_text(COURSE, encoding="utf-8")
    result = run_scenario(path, runs_dir=base / "runs")
    return result, triage(result.capture, base / "triage"), base


def _whole(result) -> RunEnergy:
    obs = result.observation
    return course_energy("adaptive", result.scenario, obs, float(np.max(obs.x_m)))


def test_whole_segment_is_the_same_number_in_compare_and_triage(walk) -> None:
    result, summary, base = walk
    compared = _whole(result)
    assert len(compared.segments) == len(summary["segments"]) == 2
    for c, t in zip(compared.segments, summary["segments"]):
        assert t["terrain"] == c.terrain
        assert t["energy_J_per_m"] == pytest.approx(c.energy_J_per_m, abs=0.05)
        assert t["distance_m"] == pytest.approx(c.distance_m, abs=5e-4)
    assert summary["energy_figure"] == {WHOLE_SEGMENT.name: WHOLE_SEGMENT.text}


def test_the_truths_energy_is_another_number_so_the_equality_above_can_fail(walk) -> None:
    """Triage used to divide the truth's energy_J (the current integrated inside each step) by the
    distance: on the gravel that differs from the decoded current's whole-segment figure by more than
    the 0.05 J/m the test above allows."""
    result, _, _ = walk
    run = read_run(result.capture)
    gravel = _whole(result).segments[0]
    spans = whole_segments(run.current_A, np.concatenate([[0.0], run.x_m]), [0.0, 1.5, np.inf], None,
                           CONTROL_PERIOD_S)
    a, b = spans[0].first, spans[0].stop
    truth_joules = run.truth[b - 1]["energy_J"] - (run.truth[a - 1]["energy_J"] if a else 0.0)
    assert abs(truth_joules / gravel.distance_m - gravel.energy_J_per_m) > 1.0


def test_the_steady_stretch_is_a_part_of_the_whole_segment(walk) -> None:
    """The checked figure keeps out the transients: a shorter distance than the whole segment's."""
    result, _, _ = walk
    whole = _whole(result).segments
    for seg, w in zip(result.evaluation.segments, whole):
        assert seg.energy_figure == STEADY_STRETCH.name
        assert seg.distance_m is not None and 0 < seg.distance_m < w.distance_m


def test_each_table_names_its_energy_figure(walk) -> None:
    result, summary, base = walk
    table = format_table(result)
    assert STEADY_STRETCH.footnote in table and WHOLE_SEGMENT.name not in table
    data = result.to_dict()
    assert data["energy_figures"] == {STEADY_STRETCH.name: STEADY_STRETCH.text}
    assert {s["energy_figure"] for s in data["segments"]} == {STEADY_STRETCH.name}
    compared = _whole(result)
    assert WHOLE_SEGMENT.footnote in compare_table(Comparison("x", (compared, RunEnergy("tripod", compared.segments))))
    text = text_report(summary, None)
    assert WHOLE_SEGMENT.footnote in text
    md = (base / "triage" / "summary.md").read_text(encoding="utf-8")
    assert f"| {WHOLE_SEGMENT.label} |" in md and WHOLE_SEGMENT.text in md
    assert f"J/m ({STEADY_STRETCH.name}), {STEADY_STRETCH.text}" in md  # the bench's segments, from /hil/assertions
    report = publish_run(result, report_pictures(Path(result.capture), Path(result.run_dir))).read_text(encoding="utf-8")
    assert str(escape(f"J/m ({STEADY_STRETCH.name}): {STEADY_STRETCH.text}")) in report  # as HTML shows it


def test_triage_reports_the_walk_and_its_gait_per_ground(walk) -> None:
    result, summary, base = walk
    steps = result.summary["steps"]
    assert summary["steps"] == steps
    assert summary["duration_s"] == pytest.approx(steps * CONTROL_PERIOD_S, abs=1e-3)
    assert summary["duration_s"] == pytest.approx(result.scenario.duration_s, abs=0.1)
    gaits = [g["gait"] for g in summary["segments"]]
    assert gaits == ["tetrapod", "tripod"], summary["segments"]
    assert summary["gait_text"] == "mixed: tetrapod on gravel, tripod on floor"
    assert "gait: mixed: tetrapod on gravel, tripod on floor" in text_report(summary, None)


def test_a_message_long_before_the_walk_is_not_its_duration(tmp_path: Path) -> None:
    """The bench logs (training a model, starting up) before the walk: the capture's log times then
    span more than the walk, which is its steps × the control period."""
    path, steps, before_ns = tmp_path / "late.mcap", 50, 30 * 10**9
    period_ns = int(CONTROL_PERIOD_S * 1e9)
    with Recorder(path, {"scenario": "late"}) as rec:
        rec.register_all(TOPICS)
        rec.write("/run/events", {"step": 0, "source": "bench", "level": "info", "message": "training"}, 0)
        for step in range(steps):
            t = before_ns + step * period_ns
            rec.write("/control/commands", {"step": step, "c": 0.19, "commands": {}}, t)
            rec.write("/mboard/sensors", {"step": step, "foot": [1.0] * 6, "ir": [], "ultrasonic": [], "ldr": [],
                                          "inclinometer": [0.0, 0.0], "current_A": 2.0}, t)
    s = triage(path, None)
    assert s["duration_s"] == pytest.approx(steps * CONTROL_PERIOD_S, abs=1e-3)
    assert s["log_span_s"] == pytest.approx(30 + (steps - 1) * CONTROL_PERIOD_S, abs=1e-3)
    assert "energy_J_per_m" not in s["segments"][0]  # no truth: no distance, no J/m


def test_gait_text_is_the_one_gait_or_each_grounds() -> None:
    assert gait_text("wave", []) == "wave"
    assert gait_text("tripod", [{"gait": "tripod", "terrain": "floor"}, {"gait": "tripod", "terrain": "grass"}]) \
        == "tripod"
    assert gait_text("tripod", [{"gait": "wave", "terrain": "sand"}, {"gait": "tripod", "terrain": "floor"}]) \
        == "mixed: wave on sand, tripod on floor"


def test_whole_segments_split_a_walk_at_the_body_crossings() -> None:
    """Steps from the crossing into a segment to the crossing out; the last to the farthest point."""
    current = np.array([1.0, 1.0, 3.0, 3.0, 3.0, 1.0])
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.45])  # slides back in the last step
    spans = whole_segments(current, x, [0.0, 0.2, np.inf], None, 0.1)
    assert [(s.first, s.stop) for s in spans] == [(0, 2), (2, 5)]
    assert spans[0].energy_J_per_m == pytest.approx(2 * 1.0 * 5 * 0.1 / 0.2)
    assert spans[1].energy_J_per_m == pytest.approx(3 * 3.0 * 5 * 0.1 / 0.3)
    assert whole_segments(current, x, [0.0, 0.2, 0.6, np.inf], 0.15, 0.1)[0].stop == 2  # x_end cuts it
    assert len(whole_segments(current, x, [0.0, 0.2, 0.6, np.inf], 0.15, 0.1)) == 1


def test_marked_span_is_over_the_segments_length_and_needs_its_end_mark() -> None:
    current = np.full(10, 2.0)
    assert marked_span(current, 0, 10, 1.0, 0.1) == (1.0, pytest.approx(10 * 2.0 * 5 * 0.1))
    assert marked_span(current, 0, 10, None, 0.1) == (None, None)


def test_used_names_each_figure_once_and_skips_foreign_names() -> None:
    assert used([STEADY_STRETCH.name, None, STEADY_STRETCH.name, MARKED_SPAN.name, "joules", ["x"]]) == {
        STEADY_STRETCH.name: STEADY_STRETCH.text, MARKED_SPAN.name: MARKED_SPAN.text}
