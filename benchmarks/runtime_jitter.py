"""Real-time loop jitter under normal scheduling while the classifier runs: each LoopTuning measure on and off.

Per case: a real-time run against the emulator (``--mode realtime``) with the
emulator camera's MJPEG stream classified by a SURF model file in the
classifier child process, the realtime-floor scenario's setting (the floor,
images 0.8:1.0). Cases: every measure off, all on, and all on but one.
Cases are interleaved and repeated, since the machine is shared; the output
is one JSON line per run and, at the end, the medians per case.

    PYTHONPATH=. .venv/bin/python benchmarks/runtime_jitter.py --duration 20 --repeat 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from amos.runtime import RunConfig, run_stack
from amos.runtime.sched import LoopTuning
from amos.vision import TerrainClassifier

ROOT = Path(__file__).resolve().parents[1]
TERRAIN = ROOT.parent / "shared" / "data" / "terrain"

CASES = {
    "none": LoopTuning(gc=False, classifier_nice=0, split_cores=False),
    "all": LoopTuning(),
    "all but gc": LoopTuning(gc=False),
    "all but nice": LoopTuning(classifier_nice=0),
    "all but split cores": LoopTuning(split_cores=False),
}


def train(per_class: int) -> TerrainClassifier:
    paths, labels = [], []
    for name in ("floor", "gravel", "grass", "sand"):
        files = sorted((TERRAIN / name).glob("*.jpg"))
        paths += files[:per_class]
        labels += [name] * per_class
    return TerrainClassifier(features="surf", vocabulary_size=50).fit(paths, labels)


def load_average() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


def start_emulator(tmp: Path) -> tuple[subprocess.Popen, dict[str, str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator", "--link", str(tmp / "tty"), "--mode", "realtime", "--terrain", "floor",
         "--seed", "4", "--camera-port", "0", "--images", str(TERRAIN), "--image-range", "0.8:1"],
        stdout=subprocess.PIPE, text=True,
    )
    lines = {}
    for line in proc.stdout:
        key, _, value = line.strip().partition(" ")
        if key == "ready":
            return proc, lines
        lines[key] = value
    raise RuntimeError("emulator did not start")


def run_case(tmp: Path, model: Path, duration_s: float, tuning: LoopTuning) -> dict:
    proc, lines = start_emulator(tmp)
    try:
        config = RunConfig(port=lines["link"], camera=lines["camera"], model=model, clock="realtime",
                           duration_s=duration_s)
        load = load_average()
        summary = run_stack(config, tuning=tuning)
    finally:
        proc.terminate()
        proc.wait(10)
    t = summary.timing or {}
    return {
        "period_median_ms": t.get("period_median_ms"),
        "jitter_p99_ms": t.get("period_p99_abs_jitter_ms"),
        "jitter_max_ms": t.get("period_max_abs_jitter_ms"),
        "lateness_median_ms": t.get("lateness_median_ms"),
        "lateness_p99_ms": t.get("lateness_p99_ms"),
        "overruns": t.get("overruns"),
        "classifier_hz": summary.classifications / summary.log_duration_s,
        "loadavg_before": load,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--train-per-class", type=int, default=20)
    parser.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {name: [] for name in args.cases}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        model = tmp / "surf.model"
        train(args.train_per_class).save(model)
        for i in range(args.repeat):
            for name in args.cases:
                result = run_case(tmp, model, args.duration, CASES[name])
                runs[name].append(result)
                print(json.dumps({"case": name, "repeat": i} | result), flush=True)
    print("| case | period median ms | jitter p99 ms | jitter max ms | lateness p99 ms | overruns | classifier Hz "
          "| load avg |")
    print("|---|---|---|---|---|---|---|---|")
    for name, results in runs.items():
        med = {k: statistics.median(r[k] for r in results) for k in results[0]}
        print(f"| {name} | {med['period_median_ms']:.2f} | {med['jitter_p99_ms']:.2f} | {med['jitter_max_ms']:.1f} "
              f"| {med['lateness_p99_ms']:.2f} | {med['overruns']:g} | {med['classifier_hz']:.1f} "
              f"| {med['loadavg_before']:.1f} |")


if __name__ == "__main__":
    main()
