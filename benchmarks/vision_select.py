"""Choose the vocabulary size by block cross-validation on the terrain training blocks only.

Usage: .venv/bin/python benchmarks/vision_select.py [--data ../shared/data] [--sizes 100,200,400,800]

The held-out test block of the benchmark split (block_split seed 0) is never
read. The training blocks of each class are cut, in file order, into 4
contiguous folds; each fold in turn validates (every 3rd file, clean and
with 10 px horizontal motion blur) a model trained on 39 images per class
evenly spaced over the other 3 folds (plus their blurred copies, as
TerrainClassifier.fit does). Features are extracted once and reused.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from amos.vision import augment_blurred, block_split, build_pipeline, load_image_folder
from amos.vision.features import SiftFeatures
from amos.vision.images import Blurred


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    parser.add_argument("--sizes", default="100,200,400,800")
    parser.add_argument("--per-class", type=int, default=39)
    args = parser.parse_args()
    folder = load_image_folder(args.data / "terrain", verify=False)
    labels = np.asarray(folder.labels)
    pool = block_split(folder.labels, seed=0).train
    fold = np.zeros(len(folder.paths), int) - 1
    for c in folder.classes:
        members = pool[labels[pool] == c]
        for f, chunk in enumerate(np.array_split(members, 4)):
            fold[chunk] = f
    plans = []
    for f in range(4):
        train = []
        for c in folder.classes:
            candidates = np.flatnonzero((fold >= 0) & (fold != f) & (labels == c))
            train.extend(candidates[np.round(np.linspace(0, len(candidates) - 1, args.per_class)).astype(int)])
        val = np.flatnonzero(fold == f)[::3]
        plans.append((np.array(train), val))
    sift = SiftFeatures()
    cache: dict = {}

    def descriptors(key, item):
        if key not in cache:
            cache[key] = sift.transform([item])[0]
        return cache[key]

    results = {}
    with threadpool_limits(1):
        cv2.setNumThreads(1)
        for size in map(int, args.sizes.split(",")):
            clean, blurred = [], []
            for f, (train, val) in enumerate(plans):
                items, ys = augment_blurred([folder.paths[i] for i in train], labels[train], 15, seed=0)
                x = [descriptors((str(it.source), it.length, it.angle) if isinstance(it, Blurred) else str(it), it) for it in items]
                pipeline = build_pipeline(vocabulary_size=size).set_params(features="passthrough").fit(x, ys)
                xv = [descriptors(str(folder.paths[i]), folder.paths[i]) for i in val]
                xb = [descriptors(("h10", str(folder.paths[i])), Blurred(folder.paths[i], 10, 0.0)) for i in val]
                clean.append(float(np.mean(pipeline.predict(xv) == labels[val])))
                blurred.append(float(np.mean(pipeline.predict(xb) == labels[val])))
            results[size] = {"clean": float(np.mean(clean)), "blur10": float(np.mean(blurred)), "folds_clean": clean, "folds_blur10": blurred}
            print(json.dumps({"vocabulary_size": size, **results[size]}), flush=True)
    print("\n| words | CV clean | CV blur 10 px |\n| ---: | ---: | ---: |")
    for size, r in results.items():
        print(f"| {size} | {100 * r['clean']:.1f} % | {100 * r['blur10']:.1f} % |")


if __name__ == "__main__":
    main()
