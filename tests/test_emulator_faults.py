"""Fault specs and the injector, in process."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.faults import (
    FaultError,
    FaultInjector,
    FaultSpec,
    StuckServo,
    merge,
    parse_stuck_servo,
    spec_from_table,
)


def test_parse_stuck_servo():
    assert parse_stuck_servo("FR1") == StuckServo("FR1", 0.0)
    assert parse_stuck_servo("cl2@3.5") == StuckServo("CL2", 3.5)
    assert parse_stuck_servo("BJ@0").index == 18


@pytest.mark.parametrize("text, words", [
    ("XX1", "unknown servo"),
    ("FR1@soon", "not a time"),
    ("FR1@-2", "≥ 0"),
    ("FR1@nan", "≥ 0"),
])
def test_bad_stuck_servo_is_a_clear_error(text, words):
    with pytest.raises(FaultError, match=words):
        parse_stuck_servo(text)


@pytest.mark.parametrize("kwargs, words", [
    ({"corrupt_rate": 1.5}, "corrupt_rate"),
    ({"drop_rate": -0.1}, "drop_rate"),
    ({"late_rate": float("nan")}, "late_rate"),
    ({"late_ms": -1}, "late_ms"),
    ({"disconnect_at": -3}, "disconnect_at"),
])
def test_bad_spec_values(kwargs, words):
    with pytest.raises(FaultError, match=words):
        FaultSpec(**kwargs)


def test_table_and_merge():
    spec = spec_from_table({"corrupt_rate": 0.01, "stuck_servo": ["FR1@2", "TL0"], "disconnect_at": 4})
    assert spec.stuck_servo == (StuckServo("FR1", 2.0), StuckServo("TL0", 0.0))
    assert spec.disconnect_at == 4.0
    merged = merge(spec, corrupt_rate=0.2, drop_rate=None)
    assert merged.corrupt_rate == 0.2 and merged.stuck_servo == spec.stuck_servo


@pytest.mark.parametrize("table, words", [
    ({"corupt_rate": 0.1}, "unknown key"),
    ({"drop_rate": "often"}, "must be a number"),
    ({"stuck_servo": 3}, "stuck_servo must be"),
    ({"late_rate": True}, "must be a number"),
    ("nonsense", "must be a table"),
])
def test_bad_table(table, words):
    with pytest.raises(FaultError, match=words):
        spec_from_table(table)


def test_corrupt_rate_zero_and_one():
    data = bytes(range(256)) * 4
    assert FaultInjector(FaultSpec()).corrupt(data) == data
    hit = FaultInjector(FaultSpec(corrupt_rate=1.0)).corrupt(data)
    assert all(a != b for a, b in zip(hit, data))


def test_corrupt_rate_is_roughly_the_rate_and_seeded():
    data = bytes(20000)
    out = FaultInjector(FaultSpec(corrupt_rate=0.1), seed=7).corrupt(data)
    rate = np.mean(np.frombuffer(out, np.uint8) != 0)
    assert 0.08 < rate < 0.12
    assert FaultInjector(FaultSpec(corrupt_rate=0.1), seed=7).corrupt(data) == out
    assert FaultInjector(FaultSpec(corrupt_rate=0.1), seed=8).corrupt(data) != out


def test_drop_and_late_rates():
    inj = FaultInjector(FaultSpec(drop_rate=0.3, late_rate=0.5, late_ms=40), seed=1)
    drops = sum(inj.drop_reply() for _ in range(2000))
    delays = [inj.reply_delay_s() for _ in range(2000)]
    assert 500 < drops < 700
    assert set(delays) == {0.0, 0.04} and 900 < delays.count(0.04) < 1100
    none = FaultInjector(FaultSpec())
    assert not any(none.drop_reply() for _ in range(100))
    assert not any(none.reply_delay_s() for _ in range(100))


def test_stuck_servos_fire_once_at_their_time():
    inj = FaultInjector(FaultSpec(stuck_servo=(StuckServo("FR1", 1.0), StuckServo("BJ", 0.0))))
    assert [s.motor for s in inj.servos_to_stick(0.0)] == ["BJ"]
    assert inj.servos_to_stick(0.5) == []
    assert [s.motor for s in inj.servos_to_stick(1.2)] == ["FR1"]
    assert inj.servos_to_stick(5.0) == []


def test_disconnect_due():
    inj = FaultInjector(FaultSpec(disconnect_at=2.0))
    assert not inj.disconnect_due(1.99) and inj.disconnect_due(2.0)
    assert not FaultInjector(FaultSpec()).disconnect_due(1e9)
