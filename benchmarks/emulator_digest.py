"""Digest of every reply and truth line of a lockstep stream, per source tree: the same bytes or not.

Sends the reference stream's motor frames (fixtures/emulator/reference-stream.npz,
the course and options of tests/test_emulator_reference.py, garbage before some
frames) through a real emulator process on its pty, `--cycles` times over
(800 steps by default), and prints a sha256 of all replies and one of the
whole truth file per tree and wire-time case. A speed change to the emulator
must leave both digests of every case as they were.

    .venv/bin/python benchmarks/emulator_digest.py [--cycles 2] [--profile FILE] [--tree DIR ...]

`--profile FILE`: run the (first tree's, no-wire-time) emulator under
cProfile and write its stats to FILE.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import serial

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "fixtures" / "emulator" / "reference-stream.npz"
sys.path.insert(0, str(ROOT / "tests"))

from test_emulator_reference import ARGS, COURSE_TOML, REQUEST, garbage_before  # noqa: E402


def digests(tree: Path, frames: np.ndarray, wire_time: bool, profile: Path | None = None) -> tuple[str, str]:
    """sha256 (hex, 16 digits) of the replies and of the truth file of one emulator run of tree."""
    with tempfile.TemporaryDirectory() as tmp:
        course, link, truth = Path(tmp) / "course.toml", Path(tmp) / "tty", Path(tmp) / "truth.jsonl"
        course.write_text(COURSE_TOML, encoding="utf-8")
        prof = ["-m", "cProfile", "-o", str(profile.absolute())] if profile else []
        cmd = [sys.executable, *prof, "-m", "emulator", "--link", str(link), "--course", str(course),
               "--truth", str(truth), *ARGS, *([] if wire_time else ["--no-wire-time"])]
        env = {**os.environ, "PYTHONPATH": str(tree)}
        proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, text=True)
        replies = hashlib.sha256()
        try:
            while (line := proc.stdout.readline().strip()) != "ready":
                if not line:
                    raise SystemExit(f"emulator of {tree} exited: {proc.wait()}")
            with serial.Serial(str(link), 57600, timeout=5) as port:
                for step, frame in enumerate(frames):
                    port.write(garbage_before(step) + frame.tobytes() + REQUEST)
                    reply = port.read(33)
                    if len(reply) != 33:
                        raise SystemExit(f"short reply at step {step}")
                    replies.update(reply)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=30)
        return replies.hexdigest()[:16], hashlib.sha256(truth.read_bytes()).hexdigest()[:16]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2, help="times the 400 reference frames are sent (default 2)")
    ap.add_argument("--tree", type=Path, action="append", help="source tree whose emulator runs (repeatable)")
    ap.add_argument("--profile", type=Path, metavar="FILE", help="cProfile stats of the first run to FILE")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.tree] if args.tree else [ROOT]
    with np.load(FIXTURE) as data:
        frames = np.concatenate([data["frames"]] * args.cycles)
    if args.profile:
        digests(trees[0], frames, False, args.profile)
        return 0
    print(f"{len(frames)} steps")
    print("| tree | case | replies sha256 | truth sha256 |\n|---|---|---|---|")
    for wire_time in (False, True):
        for tree in trees:
            r, t = digests(tree, frames, wire_time)
            print(f"| {tree} | {'wire time' if wire_time else 'no wire time'} | {r} | {t} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
