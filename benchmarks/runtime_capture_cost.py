"""What MCAP recording costs the control loop.

1. Lockstep against the emulator (no wire time, no camera): wall time per
   control step with and without ``--record``, alternating, several repeats.
2. The loop's own recorder calls for one step (neurons, commands, tx, rx,
   sensors), timed directly: µs per step, and the file bytes per step.

    .venv/bin/python benchmarks/runtime_capture_cost.py --seconds 60 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amos.capture import TOPICS, Recorder
from amos.runtime import RunConfig, run_stack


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


def direct_cost(steps: int) -> dict:
    neurons = {"step": 0, "c": 0.19, "walk": "forward", "cpg": [0.1, 0.2], "pcpg": [0.3, 0.4], "psn": [0.5, 0.6],
               "premotor": {k: 0.1 for k in ("TR", "TL", "CR", "FTi_middle", "FTi_front_hind", "BJ")}}
    commands = {"step": 0, "c": 0.19, "commands": {f"M{i}": 0.123456789 for i in range(19)}}
    tx = {"step": 0, "length": 36, "hex": "ab" * 36}
    rx = {"step": 0, "length": 33, "hex": "cd" * 33}
    sensors = {"step": 0, "foot": [1.0] * 6, "ir": [0.1] * 6, "ultrasonic": [0.0, 0.0], "ldr": [0.7] * 3,
               "inclinometer": [128.0, 127.0], "current_A": 1.5}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cost.mcap"
        rec = Recorder(path, {"scenario": "bench"})
        rec.register_all(TOPICS)
        per_step = []
        for step in range(steps):
            t = step * 37_200_000
            start = time.perf_counter()
            for topic, msg in (("/control/neurons", neurons), ("/control/commands", commands),
                               ("/mboard/tx", tx), ("/mboard/rx", rx), ("/mboard/sensors", sensors)):
                rec.write(topic, msg, t)
            per_step.append((time.perf_counter() - start) * 1e6)
            time.sleep(0.0372 / 10)  # the loop idles between steps; the writer runs then
        rec.close()
        size = path.stat().st_size
    return {"steps": steps, "median_us": statistics.median(per_step), "p99_us": float(np.percentile(per_step, 99)),
            "bytes_per_step": size / steps, "chunks": rec.stats.chunks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per lockstep run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=3000, help="steps of the direct measurement")
    args = parser.parse_args()
    print(json.dumps({"lockstep": lockstep_cost(args.seconds, args.repeats)}), flush=True)
    print(json.dumps({"direct": direct_cost(args.steps)}), flush=True)


if __name__ == "__main__":
    main()
