"""Frames per second of TerrainClassifier.classify on whole 640x360 BGR frames, one core.

Usage: .venv/bin/python benchmarks/vision_speed.py [--data ../shared/data] [--frames 40] [--repeat 3] [--only NAME ...]
Models are trained on 39 terrain images per class; the frames are terrain images
resized to 640x360. Everything runs on one thread (OpenCV, BLAS, OpenMP).
Prints JSON lines and a Markdown table (medians over frames of each frame's fastest run).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from amos.vision import OBJECTS_CONFIG, PAPER_CONFIG, train_classifier
from amos.vision.data import load_image_folder
from amos.vision.images import read_image

CONFIGS = {
    "sift (default)": {"features": "sift"},
    "sift (paper: full frame, contrast 0.04, rbf)": {k: v for k, v in PAPER_CONFIG.items() if k != "features"} | {"features": "sift"},
    "sift, no shrink": {"features": "sift", "max_side": None},
    "surf": {"features": "surf"},
    "hue": {"features": "hue"},
    "sift+hue": {"features": "sift+hue"},
    "sift (objects: dense 8 px; 1000 words; pyramid 2)": dict(OBJECTS_CONFIG),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", action="append", default=[], help="a configuration name; repeat for more (default: all)")
    args = parser.parse_args()
    only = set(args.only)
    folder = load_image_folder(args.data / "terrain", verify=False)
    picks = np.linspace(0, len(folder.paths) - 1, args.frames).astype(int)
    frames = [cv2.resize(read_image(folder.paths[i]), (640, 360), interpolation=cv2.INTER_LINEAR) for i in picks]
    rows = []
    with threadpool_limits(1):
        cv2.setNumThreads(1)
        models = {}
        for name, params in CONFIGS.items():
            if only and name not in only:
                continue
            models[name], _ = train_classifier(args.data / "terrain", train_per_class=39, evaluate_test=False, **params)
            models[name].classify(frames[0])  # warm-up
        # configurations take turns on each frame, so machine load hits them alike;
        # a frame's time is its fastest of --repeat runs, and medians are over frames
        best = {name: [] for name in models}
        for frame in frames:
            for name, model in models.items():
                runs = []
                for _ in range(args.repeat):
                    start = time.perf_counter()
                    model.classify(frame)
                    runs.append((time.perf_counter() - start) * 1000.0)
                best[name].append(min(runs))
        for name, latencies in best.items():
            median = float(np.median(latencies))
            row = {"config": name, "median_ms": median, "fps": 1000.0 / median, "p90_ms": float(np.percentile(latencies, 90))}
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("\n| configuration | median ms / frame | frames/s | p90 ms |\n| --- | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['config']} | {row['median_ms']:.1f} | {row['fps']:.1f} | {row['p90_ms']:.1f} |")


if __name__ == "__main__":
    main()
