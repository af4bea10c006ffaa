"""Benchmark the online stack in real time against the emulator (realtime mode).

Measures, per configuration (no camera / camera + SURF classifier / + MCAP
recording): the 26.8 Hz loop's period jitter and lateness, the classifier's
rate, and how many control cycles pass between a classification that
triggers a gait switch and the first step that walks with the new c. Then the
recorder's cost per control step (the loop's own writes, timed directly).

    .venv/bin/python benchmarks/runtime_loop.py --duration 30
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amos.capture import TOPICS, Recorder
from amos.runtime import RunConfig, run_stack
from amos.vision import TerrainClassifier

ROOT = Path(__file__).resolve().parents[1]
TERRAIN = ROOT.parent / "shared" / "data" / "terrain"
PERIOD_MS = 37.2


def train(per_class: int) -> TerrainClassifier:
    paths, labels = [], []
    for name in ("floor", "gravel", "grass", "sand"):
        files = sorted((TERRAIN / name).glob("*.jpg"))
        paths += files[:per_class]
        labels += [name] * per_class
    return TerrainClassifier(features="surf", vocabulary_size=50).fit(paths, labels)


def load_average() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def start_emulator(tmp: Path, course: Path) -> tuple[subprocess.Popen, dict[str, str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator", "--link", str(tmp / "tty"), "--mode", "realtime",
         "--course", str(course), "--camera-port", "0", "--images", str(TERRAIN), "--image-range", "0.5:1"],
        stdout=subprocess.PIPE, text=True,
    )
    lines = {}
    for line in proc.stdout:
        key, _, value = line.strip().partition(" ")
        if key == "ready":
            return proc, lines
        lines[key] = value
    raise RuntimeError("emulator did not start")


def run_case(name: str, config: RunConfig) -> dict:
    summary = run_stack(config)
    settle = [math.ceil(s["result_age_ms"] / PERIOD_MS) for s in summary.gait_switches if "result_age_ms" in s]
    return {
        "case": name,
        "steps": summary.steps,
        "timing": summary.timing,
        "classifications": summary.classifications,
        "classifier_hz": summary.classifications / summary.wall_s,
        "switches": [f"{s['previous_group']}->{s['group']}" for s in summary.gait_switches],
        "settle_cycles": settle,
        "link_failures": summary.link_failures,
    }


def recorder_cost(steps: int) -> dict:
    """µs per control step spent in Recorder.write for one step's messages."""
    neurons = {"step": 0, "c": 0.19, "walk": "forward", "cpg": [0.1, 0.2], "pcpg": [0.3, 0.4],
               "psn": [0.5, 0.6], "premotor": {k: 0.1 for k in ("TR", "TL", "CR", "FTi_middle", "FTi_front_hind", "BJ")}}
    commands = {"step": 0, "c": 0.19, "commands": {f"M{i}": 0.123456789 for i in range(19)}}
    tx = {"step": 0, "length": 36, "hex": "ab" * 36}
    rx = {"step": 0, "length": 33, "hex": "cd" * 33}
    sensors = {"step": 0, "foot": [1.0] * 6, "ir": [0.1] * 6, "ultrasonic": [0.0, 0.0], "ldr": [0.7] * 3,
               "inclinometer": [128.0, 127.0], "current_A": 1.5}
    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(Path(tmp) / "cost.mcap", {"scenario": "bench"})
        rec.register_all(TOPICS)
        per_step = []
        for step in range(steps):
            t = step * 37_200_000
            start = time.perf_counter()
            for topic, msg in (("/control/neurons", neurons), ("/control/commands", commands),
                               ("/mboard/tx", tx), ("/mboard/rx", rx), ("/mboard/sensors", sensors)):
                rec.write(topic, msg, t)
            per_step.append((time.perf_counter() - start) * 1e6)
            if step % 27 == 26:
                time.sleep(0.001)  # let the writer thread run, as the loop's sleep does
        start = time.perf_counter()
        rec.close()
        close_ms = (time.perf_counter() - start) * 1e3
        size = (Path(tmp) / "cost.mcap").stat().st_size
    return {"steps": steps, "median_us": statistics.median(per_step), "p99_us": float(np.percentile(per_step, 99)),
            "max_us": max(per_step), "close_ms": close_ms, "bytes_per_step": size / steps, "chunks": rec.stats.chunks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--train-per-class", type=int, default=20)
    args = parser.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        model = tmp / "surf.model"
        train(args.train_per_class).save(model)
        course = tmp / "course.toml"
        course.write_text(
            "[[segment]]\nterrain = 'floor'\nlength_m = 0.3\n"
            "[[segment]]\nterrain = 'gravel'\nlength_m = 0.4\n"
            "[[segment]]\nterrain = 'grass'\nlength_m = 0.4\n"
            "[[segment]]\nterrain = 'sand'\nlength_m = 20\n"
        )
        cases = []
        for rt in (0, 50):
            cases += [
                (f"no camera, rt-priority {rt}", dict(rt_priority=rt)),
                (f"camera stream + SURF, rt-priority {rt}", dict(camera="stream", model=model, rt_priority=rt)),
                (f"camera stream + SURF + record, rt-priority {rt}",
                 dict(camera="stream", model=model, record=tmp / f"rt{rt}.mcap", rt_priority=rt)),
            ]
        for name, extra in cases:
            proc, lines = start_emulator(tmp, course)
            try:
                if extra.get("camera"):
                    extra = extra | {"camera": lines["camera"]}
                config = RunConfig(port=lines["link"], clock="realtime", duration_s=args.duration,
                                   hysteresis_frames=2, confidence_threshold=0.4, **extra)
                results.append(run_case(name, config))
            finally:
                proc.terminate()
                proc.wait(10)
            results[-1]["loadavg_after"] = load_average()
            print(json.dumps(results[-1]), flush=True)
    print(json.dumps({"recorder": recorder_cost(2000)}), flush=True)


if __name__ == "__main__":
    main()
