"""`amos mboard read|encode` through the real CLI entry point."""

from __future__ import annotations

import json
import os
import threading

import pytest

from amos.cli import main

REPLY = bytes(range(1, 33)) + b"\x00"


def test_encode_prints_the_golden_frame(fixtures_dir, capsys):
    vectors = json.loads((fixtures_dir / "mboard/motor_frames.json").read_text())["vectors"]
    for vec in vectors:
        assert main(["mboard", "encode", *map(str, vec["commands"])]) == 0
        assert capsys.readouterr().out.strip() == vec["frame_hex"]
    assert main(["mboard", "encode", "-1"]) == 0
    assert capsys.readouterr().out.strip() == vectors[1]["frame_hex"]  # all_minus_one


def test_encode_wrong_count_is_one_line_error(capsys):
    assert main(["mboard", "encode", "0", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "19 commands" in err


def _read_from_a_pty_board(*flags: str) -> list[int]:
    """`amos mboard read PTY --count 3 FLAGS` against a board thread answering REPLY; the requests it saw."""
    master, slave = os.openpty()
    requests = []

    def board():
        while len(requests) < 3:
            data = os.read(master, 64)
            for _ in range(data.count(b"\x02\x00")):
                requests.append(1)
                os.write(master, REPLY)

    t = threading.Thread(target=board, daemon=True)
    t.start()
    try:
        assert main(["mboard", "read", os.ttyname(slave), "--count", "3", *flags]) == 0
    finally:
        t.join(5)
        os.close(master)
        os.close(slave)
    return requests


@pytest.mark.timeout(30)
def test_read_against_a_pty_board(capsys):
    requests = _read_from_a_pty_board("--json")
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 3 and rows[0]["raw_hex"] == REPLY[:32].hex()
    assert len(rows[0]["foot"]) == 6 and len(requests) == 3


@pytest.mark.timeout(30)
def test_read_text_shows_sensor_values_with_three_decimals(capsys):
    """Issue 23: the text lines showed 16-digit floats (0.011764705882352941)."""
    import re

    _read_from_a_pty_board()
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and lines[-1].startswith("requests=3 replies=3")
    assert not re.search(r"\d\.\d{4,}", "\n".join(lines)), lines[0]
    assert re.search(r" foot=\[(\d\.\d{3},){5}\d\.\d{3}\] ", lines[0]) and re.search(r"current_A=-?\d+\.\d{3} ", lines[0])
    assert f"raw_hex={REPLY[:32].hex()}" in lines[0]


def test_read_missing_port_is_one_line_error(capsys):
    assert main(["mboard", "read", "/dev/does-not-exist-amos"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot open" in err
