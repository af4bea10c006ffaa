"""The emulator's plain-Python forms give numpy's numbers bit for bit (speed work must not change a byte).

The reference stream (tests/test_emulator_reference.py) checks a whole run;
these check the pieces over many more inputs than one run reaches.
"""

from __future__ import annotations

import numpy as np
import pytest

from emulator.stepnoise import StepNoise
from emulator.wiring import bytes_to_degrees, degrees_of_ports

SEEDS = [0, 1, 5, 2**31, 2**32 - 1, 2**32, 2**40]
STEPS = [0, 1, 2, 399, 2**31, 2**32 - 1, 2**32, 2**45, *range(3, 300, 7)]


@pytest.mark.parametrize("seed", SEEDS)
def test_step_noise_is_the_generator_seeded_with_seed_and_step(seed):
    noise = StepNoise(seed)
    for step in STEPS + np.random.default_rng(seed % 97).integers(0, 2**32, 200).tolist():
        assert noise.integers(step, 32) == np.random.default_rng([seed, step]).integers(-1, 2, 32).tolist(), step


def test_step_noise_tells_seeds_and_steps_apart():
    noise = StepNoise(5)
    assert noise.integers(7, 32) != np.random.default_rng([6, 7]).integers(-1, 2, 32).tolist()
    assert noise.integers(7, 32) != noise.integers(8, 32)


def test_a_negative_seed_is_refused_as_numpy_refuses_it():
    with pytest.raises(ValueError):
        StepNoise(-1).integers(0, 32)


def test_a_frame_s_angles_from_the_table_are_bytes_to_degrees_bit_for_bit():
    rng = np.random.default_rng(2)
    for _ in range(3000):
        ports = rng.integers(0, 256, 32, dtype=np.uint8).tobytes()
        table = np.array(degrees_of_ports(ports))
        assert np.array_equal(table.view(np.uint64), bytes_to_degrees(ports).view(np.uint64))
    ports = bytes(range(1, 33))
    shifted = bytes([ports[0] + 1]) + ports[1:]
    assert degrees_of_ports(shifted) != bytes_to_degrees(ports).tolist()


def test_a_short_frame_is_refused():
    with pytest.raises(ValueError, match="32 port bytes"):
        degrees_of_ports(bytes(31))


def test_a_reply_is_the_same_prepared_or_not_and_each_step_s_noise_is_drawn_once(monkeypatch):
    from emulator.sensors import SensorEncoder, SensorReply

    def reading(step):
        return SensorReply(step, np.array([0.5, 3.0, 0.0, 1.2, 2.9, 0.1]), 2.5, 1.7)

    plain = [SensorEncoder(5).channel_bytes(reading(step)) for step in range(1, 6)]
    encoder, drawn = SensorEncoder(5), []
    integers = StepNoise.integers
    monkeypatch.setattr(StepNoise, "integers", lambda self, step, n: drawn.append(step) or integers(self, step, n))
    encoder.prepare(1)
    replies = []
    for step in range(1, 6):  # as the lockstep board calls it: after the frame, the reply, after the request
        encoder.prepare(step + 1)
        replies.append(encoder.channel_bytes(reading(step)))
        encoder.prepare(step + 1)
    assert replies == plain
    assert drawn == list(range(1, 7))
