"""Gait table loading and the selector's threshold and hysteresis."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.gait import GaitSelector, GaitTableError, load_gait_table


@dataclass(frozen=True)
class Frame:
    """A classification as the selector reads it (terrain, group, confidence)."""

    terrain: str
    group: str
    confidence: float


GRASS = Frame("grass", "vegetated", 0.9)
GRAVEL = Frame("gravel", "rough", 0.9)
SAND = Frame("sand", "loose", 0.9)
FLOOR = Frame("floor", "stiff", 0.9)


def test_default_table_is_the_papers():
    table = load_gait_table()
    assert dict(table.groups) == {"stiff": 0.19, "vegetated": 0.19, "rough": 0.06, "loose": 0.04}
    assert table.default_group == "stiff" and table.default_c == 0.19
    assert [table.gait_name(c) for c in (0.19, 0.06, 0.04, 0.05)] == [
        "tripod", "tetrapod", "wave", "tetrapod"
    ]


def test_single_wrong_frame_does_not_switch():
    selector = GaitSelector(load_gait_table(), confidence_threshold=0.6, hysteresis_frames=3)
    for frame in (FLOOR, GRAVEL, FLOOR, GRAVEL, GRAVEL, FLOOR, SAND, FLOOR):
        assert selector.update(frame) is None
    assert selector.group == "stiff" and selector.c == 0.19


def test_sustained_change_switches_with_reason():
    selector = GaitSelector(load_gait_table(), confidence_threshold=0.6, hysteresis_frames=3)
    assert selector.update(GRAVEL) is None
    assert selector.update(GRAVEL) is None
    decision = selector.update(GRAVEL)
    assert decision is not None
    assert (decision.previous_group, decision.group) == ("stiff", "rough")
    assert (decision.previous_c, decision.c, decision.gait) == (0.19, 0.06, "tetrapod")
    assert decision.c_changed
    assert "3 consecutive" in decision.reason and "rough" in decision.reason
    assert selector.c == 0.06 and selector.gait == "tetrapod"
    # Staying on the same group produces no further decisions.
    assert all(selector.update(GRAVEL) is None for _ in range(5))


def test_low_confidence_frames_break_the_streak():
    selector = GaitSelector(load_gait_table(), confidence_threshold=0.6, hysteresis_frames=2)
    weak = Frame("sand", "loose", 0.59)
    for frame in (SAND, weak, SAND, weak, weak, SAND):
        assert selector.update(frame) is None
    assert selector.update(SAND) is not None
    assert selector.c == 0.04


def test_unknown_group_is_ignored():
    selector = GaitSelector(load_gait_table(), hysteresis_frames=1)
    assert selector.update(Frame("blank", "unknown", 1.0)) is None
    assert selector.group == "stiff"


def test_same_c_group_switch_is_reported_without_c_change():
    selector = GaitSelector(load_gait_table(), hysteresis_frames=1)
    decision = selector.update(GRASS)
    assert decision is not None and decision.group == "vegetated" and not decision.c_changed


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.sampled_from([FLOOR, GRASS, GRAVEL, SAND, Frame("sand", "loose", 0.1)]), max_size=40),
    st.integers(min_value=1, max_value=5),
)
def test_switch_needs_n_consecutive_frames(frames, n):
    selector = GaitSelector(load_gait_table(), confidence_threshold=0.5, hysteresis_frames=n)
    for i, frame in enumerate(frames):
        before = selector.group
        decision = selector.update(frame)
        if decision is not None:
            tail = frames[i - n + 1 : i + 1]
            assert len(tail) == n and all(f == frame for f in tail)
            assert decision.previous_group == before != decision.group == frame.group
        else:
            assert selector.group == before


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("default_group = 'stiff'\n[groups\nstiff = 0.19", "not valid TOML"),
        ("default_group = 'stiff'\n[gaits]\ntripod = 0.19", "[groups]"),
        ("default_group = 'ice'\n[groups]\nstiff = 0.19\n[gaits]\ntripod = 0.19", "default_group"),
        ("default_group = 'stiff'\n[groups]\nstiff = 'fast'\n[gaits]\ntripod = 0.19", "number"),
        ("default_group = 'stiff'\n[groups]\nstiff = 3.0\n[gaits]\ntripod = 0.19", "outside"),
        ("default_group = 'stiff'\n[groups]\nstiff = 0.19\n[gaits]\ntripod = 0.19\nc = 1", "gaits.c"),
        ("default_group = 'stiff'\nspeed = 1\n[groups]\nstiff = 0.19\n[gaits]\nt = 0.19", "unknown key"),
    ],
)
def test_malformed_gait_table_is_a_clear_error(tmp_path, text, message):
    path = tmp_path / "gaits.toml"
    path.write_text(text)
    with pytest.raises(GaitTableError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_gait_table(path)


def test_custom_table_and_missing_file(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text("default_group = 'rough'\n[groups]\nrough = 0.05\nstiff = 0.16\n[gaits]\nx = 0.05\ny = 0.16\n")
    table = load_gait_table(path)
    assert table.default_c == 0.05 and table.gait_name(0.16) == "y"
    with pytest.raises(GaitTableError, match="cannot read"):
        load_gait_table(tmp_path / "absent.toml")
