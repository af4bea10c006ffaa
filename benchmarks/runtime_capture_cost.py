"""What MCAP recording costs the control loop.

1. Lockstep against the emulator (no wire time, no camera): wall time per
   control step with and without ``--record``, alternating, several repeats.
2. The loop's own recording calls (neurons, commands, tx, rx, sensors: the
   records built from real controller outputs and a decoded sensor reply,
   encoded, written to MCAP with zstd): the process's CPU time per step
   (caller and writer thread) with a capture minus without, and the file bytes
   per step. ``--direct-only`` skips part 1; with ``--tree DIR`` (repeatable)
   each repeat measures every tree's recorder in turn, in a child process with
   that tree's code.

    .venv/bin/python benchmarks/runtime_capture_cost.py --seconds 60 --repeats 3
    .venv/bin/python benchmarks/runtime_capture_cost.py --direct-only --tree /tmp/main --tree .
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from amos.capture import CommandsRecord, NeuronsRecord, Recorder, SensorsRecord
from amos.runtime import RunConfig, run_stack
from amos.runtime.recording import RunRecorder

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "mboard"


def emulator(tmp: Path) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator", "--link", str(tmp / "tty"), "--mode", "lockstep", "--no-wire-time"],
        stdout=subprocess.PIPE, text=True,
    )
    for line in proc.stdout:
        if line.startswith("ready"):
            return proc, str(tmp / "tty")
    raise RuntimeError("emulator did not start")


def lockstep_cost(seconds: float, repeats: int) -> dict:
    per_step: dict[str, list[float]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for i in range(repeats):
            for mode in ("off", "on"):
                proc, link = emulator(tmp)
                try:
                    record = tmp / f"c{i}.mcap" if mode == "on" else None
                    s = run_stack(RunConfig(port=link, clock="lockstep", duration_s=seconds, record=record))
                    per_step[mode].append(s.wall_s / s.steps * 1e3)
                finally:
                    proc.terminate()
                    proc.wait(10)
    off, on = statistics.median(per_step["off"]), statistics.median(per_step["on"])
    return {"sim_seconds": seconds, "repeats": repeats, "ms_per_step_off": off, "ms_per_step_on": on,
            "overhead_ms_per_step": on - off, "all": per_step}


def _loop_steps(steps: int) -> list[tuple]:
    """What the loop records on ``steps`` steps: real controller outputs and a real decoded sensor reply."""
    from amos.control import Controller
    from amos.mboard.codec import SENSOR_REQUEST, encode_motors
    from amos.mboard.sensors import decode_reply

    reply = bytes.fromhex(json.loads((FIXTURES / "sensor_replies.json").read_text())["vectors"][0]["reply_hex"])
    reading = decode_reply(reply)
    controller = Controller(c=0.19)
    out = []
    for _ in range(steps):
        o = controller.step()
        out.append((o, encode_motors(o.commands) + SENSOR_REQUEST, reply, reading))
    return out


def _record_steps(rec: RunRecorder, steps: list[tuple], t0: int) -> None:
    """The loop's recording calls (amos.runtime.loop.control_step) for each step, nothing else."""
    for step, (o, tx, rx, reading) in enumerate(steps):
        rec.at(step, t0 + step * 37_200_000)
        if rec.recording:
            rec.write("/control/neurons", NeuronsRecord.of(step, o))
            rec.write("/control/commands", CommandsRecord.of(step, o))
        rec.on_bytes("tx", tx)
        rec.on_bytes("rx", rx)
        rec.flush_bytes()
        if rec.recording:
            rec.write("/mboard/sensors", SensorsRecord.of(step, reading))


def direct_cost(steps: int, repeats: int) -> dict:
    """CPU of the process (caller and writer thread: records, encoding, MCAP, zstd) per step, capture on − off."""
    loop = _loop_steps(steps)
    cpu: dict[str, list[float]] = {"off": [], "on": []}
    sizes = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for mode in ("off", "on"):
                rec = RunRecorder()
                start = time.process_time()
                if mode == "on":
                    recorder = Recorder(Path(tmp) / f"cost{i}.mcap", {"scenario": "bench"})
                    rec.attach(recorder)
                _record_steps(rec, loop, 1_700_000_000_000_000_000)
                if mode == "on":
                    recorder.close()
                    sizes.append((Path(tmp) / f"cost{i}.mcap").stat().st_size)
                cpu[mode].append((time.process_time() - start) / steps * 1e6)
    off, on = statistics.median(cpu["off"]), statistics.median(cpu["on"])
    return {"steps": steps, "repeats": repeats, "cpu_us_per_step_off": off, "cpu_us_per_step_on": on,
            "recording_cpu_us_per_step": on - off, "bytes_per_step": statistics.median(sizes) / steps, "all": cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per lockstep run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=3000, help="steps of the direct measurement")
    parser.add_argument("--direct-only", action="store_true", help="only the direct measurement (part 2)")
    parser.add_argument("--tree", type=Path, action="append", default=[],
                        help="a source tree whose recorder the direct part measures, repeat by repeat (repeatable)")
    parser.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:  # a child of --tree: one repeat with the tree's code
        print(json.dumps(direct_cost(args.steps, 1)))
        return
    if not args.direct_only:
        print(json.dumps({"lockstep": lockstep_cost(args.seconds, args.repeats)}), flush=True)
    if not args.tree:
        print(json.dumps({"direct": direct_cost(args.steps, args.repeats)}), flush=True)
        return
    runs: dict[Path, list[float]] = {tree: [] for tree in args.tree}
    for _ in range(args.repeats):
        for tree in args.tree:
            done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--one", "--steps", str(args.steps)],
                                  capture_output=True, text=True, check=True, cwd=tree,
                                  env=dict(os.environ, PYTHONPATH=str(tree)))
            runs[tree].append(json.loads(done.stdout)["recording_cpu_us_per_step"])
    for tree, values in runs.items():
        print(json.dumps({"tree": str(tree), "recording_cpu_us_per_step": statistics.median(values), "runs": values,
                          "load": os.getloadavg()[0]}), flush=True)


if __name__ == "__main__":
    main()
