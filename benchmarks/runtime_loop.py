"""Benchmark the online stack in real time against the emulator (realtime mode).

Measures, per configuration (no camera / camera + SURF classifier / + MCAP
recording): the 26.8 Hz loop's period jitter and lateness, the classifier's
rate, and how many control cycles pass between a classification that
triggers a gait switch and the first step that walks with the new c.

    .venv/bin/python benchmarks/runtime_loop.py --duration 30
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path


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


if __name__ == "__main__":
    main()
