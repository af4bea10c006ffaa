"""Choose the object-photo (caltech20) SIFT configuration by 3-fold cross-validation on the training images only.

Usage: .venv/bin/python benchmarks/vision_objects_select.py [--data ../shared/data] [--extractors keypoints,dense8] [--cs 10,100]

The split is that of benchmarks/vision_accuracy.py (10 blocks per class, 6
test, 30 training images per class); its test blocks are never read. The 30
training images of each class are cut, in file order, into 3 contiguous
folds of 10; each fold in turn validates a model trained on the other 20 per
class. Descriptors are extracted once per image and extractor; per fold and
vocabulary size the vocabulary is fitted and words assigned once, then each
pyramid depth and C reuses them — the same computations as the pipeline of
``TerrainClassifier(features="sift", blur_augment=0, ...)``. Prints one JSON
line per configuration (mean and per-fold accuracy) and a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from amos.vision import block_split, load_image_folder
from amos.vision.encoding import BagOfWords, nearest_word, word_histogram
from amos.vision.features import SiftFeatures
from amos.vision.svm import KernelSvm

OBJECTS_SPLIT = {"n_blocks": 10, "test_blocks": 6, "gap": 0, "seed": 0, "train_per_class": 30}
EXTRACTORS = {"keypoints": None, "dense8": 8}  # name -> dense_step
VOCABULARIES = (400, 1000)
LEVELS = (0, 1, 2)
CS = (10.0, 100.0)
FOLDS = 3


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    parser.add_argument("--extractors", default=",".join(EXTRACTORS), help=f"comma-separated, of {', '.join(EXTRACTORS)}")
    parser.add_argument("--cs", default=",".join(f"{c:g}" for c in CS), help="SVM C values")
    args = parser.parse_args()
    extractors = {name: EXTRACTORS[name] for name in args.extractors.split(",")}
    cs = tuple(float(c) for c in args.cs.split(","))
    folder = load_image_folder(args.data / "caltech20")
    labels = np.asarray(folder.labels)
    train = block_split(folder.labels, **OBJECTS_SPLIT).train  # the test blocks are not touched below
    fold = np.full(len(folder.paths), -1)
    for c in folder.classes:
        for f, chunk in enumerate(np.array_split(train[labels[train] == c], FOLDS)):
            fold[chunk] = f
    rows = []
    with threadpool_limits(1):
        cv2.setNumThreads(1)
        for name, step in extractors.items():
            extractor = SiftFeatures(dense_step=step, positions=True)
            start = time.perf_counter()
            cache = {int(i): extractor.extract(cv2.imread(folder.paths[i])) for i in train}
            log(f"{name}: {len(cache)} images in {time.perf_counter() - start:.0f} s, "
                f"median {np.median([len(d) for d in cache.values()]):.0f} descriptors")
            scores: dict[tuple, list[float]] = {}
            for f in range(FOLDS):
                fit_idx, val_idx = train[fold[train] != f], train[fold[train] == f]
                for words_n in VOCABULARIES:
                    bow = BagOfWords(vocabulary_size=words_n, pyramid_levels=max(LEVELS), seed=0)
                    bow.fit([cache[int(i)] for i in fit_idx])
                    assigned = {int(i): (nearest_word(cache[int(i)][:, :-2], bow.vocabulary_), cache[int(i)][:, -2:]) for i in train}
                    for levels in LEVELS:
                        def rows_of(idx):
                            return np.array([word_histogram(*assigned[int(i)], words_n, levels) for i in idx])
                        x_fit, x_val = rows_of(fit_idx), rows_of(val_idx)
                        for c_value in cs:
                            svm = KernelSvm(kernel="chi2", C=c_value, seed=0).fit(x_fit, labels[fit_idx])
                            accuracy = float(np.mean(svm.predict(x_val) == labels[val_idx]))
                            scores.setdefault((words_n, levels, c_value), []).append(accuracy)
                            log(f"{name} fold {f} words {words_n} levels {levels} C {c_value:g}: {100 * accuracy:.1f} %")
            for (words_n, levels, c_value), folds in scores.items():
                row = {"features": name, "dense_step": step, "vocabulary_size": words_n, "pyramid_levels": levels, "C": c_value,
                       "cv_accuracy": float(np.mean(folds)), "folds": folds}
                print(json.dumps(row), flush=True)
                rows.append(row)
    print("\n| descriptors | words | pyramid levels | C | CV accuracy | folds |\n| --- | ---: | ---: | ---: | ---: | --- |")
    for r in sorted(rows, key=lambda r: -r["cv_accuracy"]):
        folds = " / ".join(f"{100 * a:.1f}" for a in r["folds"])
        print(f"| {r['features']} | {r['vocabulary_size']} | {r['pyramid_levels']} | {r['C']:g} | {100 * r['cv_accuracy']:.1f} % | {folds} |")


if __name__ == "__main__":
    main()
