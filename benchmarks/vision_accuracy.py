"""Accuracy of the terrain classifier configurations on ../shared/data (held-out blocks).

Usage: .venv/bin/python benchmarks/vision_accuracy.py [--data ../shared/data] [--only NAME,...]
Prints one JSON line per case and a Markdown table at the end (copied into RESULTS-vision.md).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from amos.vision import OBJECTS_CONFIG, PAPER_CONFIG, block_split, load_image_folder, run_config
from amos.vision.images import motion_blur, read_image

DEFAULT = {"features": "sift"}
PAPER = dict(PAPER_CONFIG)
TERRAIN_SPLIT = {"n_blocks": 5, "test_blocks": 1, "gap": 5, "seed": 0}
# Caltech images are not video frames: no gap; 30 training images, the rest (about 60 %) for testing.
OBJECTS_SPLIT = {"n_blocks": 10, "test_blocks": 6, "gap": 0, "seed": 0, "train_per_class": 30}


def blur10(image: np.ndarray) -> np.ndarray:
    """Horizontal motion blur over 10 pixels (the robot walking forward, camera sideways)."""
    return motion_blur(image, 10, 0.0)


CASES = [
    # name, set, split overrides, params, test-image transform
    ("terrain-39-sift", "terrain", {"train_per_class": 39}, DEFAULT, None),
    ("terrain-39-sift-paper", "terrain", {"train_per_class": 39}, PAPER, None),
    ("terrain-39-surf", "terrain", {"train_per_class": 39}, {"features": "surf"}, None),
    ("terrain-39-hue", "terrain", {"train_per_class": 39}, {"features": "hue"}, None),
    ("terrain-39-sift+hue", "terrain", {"train_per_class": 39}, {"features": "sift+hue"}, None),
    ("terrain-39-sift-noaug", "terrain", {"train_per_class": 39}, {"features": "sift", "blur_augment": 0}, None),
    ("terrain-39-sift-blur10", "terrain", {"train_per_class": 39}, DEFAULT, blur10),
    ("terrain-39-sift+hue-blur10", "terrain", {"train_per_class": 39}, {"features": "sift+hue"}, blur10),
    ("terrain-39-sift-noaug-blur10", "terrain", {"train_per_class": 39}, {"features": "sift", "blur_augment": 0}, blur10),
    ("terrain-39-sift-paper-blur10", "terrain", {"train_per_class": 39}, PAPER, blur10),
    ("terrain-39-surf-blur10", "terrain", {"train_per_class": 39}, {"features": "surf"}, blur10),
    ("terrain-all-sift", "terrain", {}, DEFAULT, None),
    ("terrain-all-sift+hue", "terrain", {}, {"features": "sift+hue"}, None),
    ("terrain-all-sift-paper", "terrain", {}, PAPER, None),
    ("terrain-all-sift-blur10", "terrain", {}, DEFAULT, blur10),
    ("terrain-all-sift+hue-blur10", "terrain", {}, {"features": "sift+hue"}, blur10),
    ("objects-30-sift", "caltech20", {}, DEFAULT, None),
    ("objects-30-sift-paper", "caltech20", {}, PAPER, None),
    # chosen by 3-fold CV on the training images only (benchmarks/vision_objects_select.py)
    ("objects-30-sift-objects", "caltech20", {}, dict(OBJECTS_CONFIG), None),
    ("objects-30-surf", "caltech20", {}, {"features": "surf"}, None),
    ("objects-30-hue", "caltech20", {}, {"features": "hue"}, None),
]


def run_case(data: Path, set_name: str, split_overrides: dict, params: dict, transform) -> dict:
    folder = load_image_folder(data / set_name)
    split_args = dict(TERRAIN_SPLIT if set_name == "terrain" else OBJECTS_SPLIT, **split_overrides)
    split = block_split(folder.labels, **split_args)
    train = [folder.paths[i] for i in split.train]
    test = [folder.paths[i] for i in split.test]
    if transform is not None:
        test = [transform(read_image(p)) for p in test]
    start = time.perf_counter()
    result = run_config(params, train, [folder.labels[i] for i in split.train], test, [folder.labels[i] for i in split.test])
    return {"accuracy": result.accuracy, "n_test": result.n, "n_train": len(train), "seconds": time.perf_counter() - start,
            "recall": {c: round(v["recall"], 3) for c, v in result.per_class.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    parser.add_argument("--only", default="", help="comma-separated case names")
    args = parser.parse_args()
    only = set(filter(None, args.only.split(",")))
    rows = []
    with threadpool_limits(1):
        cv2.setNumThreads(1)
        for name, set_name, split_overrides, params, transform in CASES:
            if only and name not in only:
                continue
            if not (args.data / set_name).is_dir():
                continue
            row = {"case": name, "params": params, **run_case(args.data, set_name, split_overrides, params, transform)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("\n| case | train | test | accuracy |\n| --- | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['case']} | {row['n_train']} | {row['n_test']} | {100 * row['accuracy']:.1f} % |")


if __name__ == "__main__":
    main()
