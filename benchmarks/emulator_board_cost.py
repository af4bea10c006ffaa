"""CPU time of the board's handling per lockstep step, in process, for one or more source trees.

A `BoardServer` (emulator.serve) on a real pty, with its truth file, is fed
the reference stream's motor frames (fixtures/emulator/reference-stream.npz,
the course and options of tests/test_emulator_reference.py) `--cycles` times
over; the frame and the sensor request go in separate writes, as the
production driver and benchmarks/emulator_lockstep.py send them. Only the
board's handling of the bytes is timed (`time.process_time`): no process
start, no select loop, no client. The replies and the truth file are hashed,
so two trees can be checked for the same bytes at the same time. A fresh
process per run; with several --tree folders the runs alternate.

    .venv/bin/python benchmarks/emulator_board_cost.py [--repeats 3] [--cycles 2] [--tree DIR ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import hashlib, os, sys, tempfile, time
from pathlib import Path
import numpy as np
sys.path.insert(0, "tests")
from test_emulator_reference import COURSE_TOML, REQUEST, SEED, garbage_before
from emulator.body import CONTROL_PERIOD_S, Robot
from emulator.course import parse_course
from emulator.faults import FaultInjector, FaultSpec, parse_stuck_servo
from emulator.sensors import SensorEncoder
from emulator.serve import BoardServer, PtyLink
from emulator.truth import TruthWriter

frames = np.concatenate([np.load("fixtures/emulator/reference-stream.npz")["frames"]] * int(sys.argv[1]))
with tempfile.TemporaryDirectory() as tmp:
    course = parse_course(COURSE_TOML)
    link, truth = PtyLink(Path(tmp) / "tty"), TruthWriter(Path(tmp) / "truth.jsonl")
    stop_r, stop_w = os.pipe()
    spec = FaultSpec(stuck_servo=(parse_stuck_servo("FL2@11.5"),))
    server = BoardServer(link, Robot(course, seed=SEED), course, period_s=CONTROL_PERIOD_S, lockstep=True,
                         wire_time=False, faults=FaultInjector(spec, SEED), encoder=SensorEncoder(SEED),
                         truth=truth, stop_fd=stop_r)
    host = os.open(link.slave_name, os.O_RDWR | os.O_NOCTTY)
    replies, cpu = hashlib.sha256(), 0.0
    for step, frame in enumerate(frames):
        for data in (garbage_before(step) + frame.tobytes(), REQUEST):
            os.write(host, data)
            t0 = time.process_time()
            server._on_bytes(link.read(), time.monotonic())
            cpu += time.process_time() - t0
        reply = b""
        while len(reply) < 33:
            reply += os.read(host, 33 - len(reply))
        replies.update(reply)
    truth.close()
    link.close()
    os.close(host)
    print(cpu / len(frames) * 1e3, replies.hexdigest()[:16],
          hashlib.sha256((Path(tmp) / "truth.jsonl").read_bytes()).hexdigest()[:16])
"""


def run_once(tree: Path, cycles: int) -> tuple[float, str, str]:
    """CPU ms per step, replies digest and truth digest of one fresh process running tree's board."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(cycles)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    ms, replies, truth = out.stdout.split()
    return float(ms), replies, truth


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cycles", type=int, default=2, help="times the 400 reference frames are sent (default 2)")
    ap.add_argument("--tree", type=Path, action="append", help="source tree whose emulator runs (repeatable)")
    args = ap.parse_args()
    trees = [t.resolve() for t in args.tree] if args.tree else [ROOT]
    runs: dict[Path, list[tuple[float, str, str]]] = {tree: [] for tree in trees}
    load_before = os.getloadavg()[0]
    for _ in range(args.repeats):
        for tree in trees:
            runs[tree].append(run_once(tree, args.cycles))
    print("| tree | best CPU ms/step | runs | replies sha256 | truth sha256 |\n|---|---|---|---|---|")
    for tree, tree_runs in runs.items():
        digests = {(r, t) for _, r, t in tree_runs}
        replies, truth = digests.pop() if len(digests) == 1 else ("differ between runs", "")
        print(f"| {tree} | {min(ms for ms, _, _ in tree_runs):.3f} | "
              f"{', '.join(f'{ms:.3f}' for ms, _, _ in tree_runs)} | {replies} | {truth} |")
    print(f"\nload average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
