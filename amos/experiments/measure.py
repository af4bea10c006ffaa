"""Measure what the paper's vision figures show (Zenker et al. 2013, Figs. 4, 6, 7, 8, 9) and accuracy under motion blur.

Each image's features are extracted once per extractor configuration
(:class:`FeatureCache`) and reused by every experiment: a configuration's
pipeline (:func:`amos.vision.classifier.build_pipeline`) runs with its
extractors swapped for :class:`CachedExtractor`, so vocabulary, SVM and
predictions are exactly those of :class:`TerrainClassifier`. Splits follow
file order (:func:`amos.vision.data.block_split` for terrain,
:func:`object_split` for the object set) and are seeded.

:func:`run_experiments` returns the measured rows;
:func:`amos.experiments.results.write_results` writes them as CSV plus
``run.json``; :mod:`amos.experiments.plots` draws the figures and
``report.md`` from those files.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from amos.experiments.results import DEFAULT, ExperimentPlan, ExperimentResults
from amos.vision.classifier import PAPER_CONFIG, TerrainClassifier, augment_blurred, build_pipeline
from amos.vision.data import Split, block_split, load_image_folder
from amos.vision.errors import VisionError
from amos.vision.features import HueHistogram, SiftFeatures, SurfFeatures
from amos.vision.groups import UNKNOWN
from amos.vision.images import Blurred, load_frame
from amos.vision.training import evaluate

log = logging.getLogger(__name__)

#: Feature types of the paper's figures, each in the paper's configuration.
PAPER_FEATURES = ("sift", "surf", "hue")
#: Motion-blur direction of the blurred test frames (radians): the ground moves along the
#: image's vertical axis while the robot walks.
BLUR_ANGLE = np.pi / 2

_EXTRACTORS = (SiftFeatures, SurfFeatures, HueHistogram)
_LOCAL = (SiftFeatures, SurfFeatures)


#: An experiment input: an image path (str), or :class:`~amos.vision.images.Blurred` of one.
Item = str | Blurred


class FeatureCache:
    """Extractor outputs per (extractor configuration, item), each computed once, with its time in seconds."""

    def __init__(self) -> None:
        self._store: dict[tuple, tuple[np.ndarray, float]] = {}

    def __len__(self) -> int:
        return len(self._store)

    @staticmethod
    def key(extractor) -> tuple:
        params = extractor.get_params()
        return (type(extractor).__name__, tuple(sorted((k, v) for k, v in params.items() if k not in ("progress", "cv_threads"))))

    def get(self, extractor, item: Item) -> tuple[np.ndarray, float]:
        """``extractor.extract`` of the (blurred) image, and how long it took."""
        key = (self.key(extractor), item)
        if key not in self._store:
            image = load_frame(item)
            start = time.perf_counter()
            out = extractor.extract(image)
            self._store[key] = (out, time.perf_counter() - start)
        return self._store[key]


class CachedExtractor(TransformerMixin, BaseEstimator):
    """A feature step that takes items (paths, :class:`Blurred`) and answers from a :class:`FeatureCache`."""

    def __init__(self, extractor=None, cache: FeatureCache | None = None):
        self.extractor = extractor
        self.cache = cache

    def fit(self, X, y=None):
        return self

    def __sklearn_is_fitted__(self) -> bool:
        return True  # stateless, like the extractors it wraps

    def transform(self, X):
        out = [self.cache.get(self.extractor, item)[0] for item in X]
        if isinstance(self.extractor, HueHistogram):
            return np.vstack(out) if out else np.zeros((0, self.extractor.bins + 1))
        return out


def _swap(pipeline, wrap) -> None:
    """Replace every feature extractor of ``pipeline`` (nested too) with ``wrap(extractor)``."""
    found = {k: v for k, v in pipeline.get_params().items() if isinstance(v, _EXTRACTORS + (CachedExtractor,))}
    outer = {k: v for k, v in found.items() if not any(k.startswith(f"{other}__") for other in found)}
    pipeline.set_params(**{k: wrap(v) for k, v in outer.items()})


def fit_cached(params: dict, items: list[Item], labels: list[str], cache: FeatureCache) -> TerrainClassifier:
    """A :class:`TerrainClassifier` fitted as its ``fit`` does (blur augmentation included),
    with features from ``cache``.

    It predicts on item lists; :func:`uncache` turns it into an ordinary
    classifier of camera frames.
    """
    items, labels = augment_blurred(list(items), labels, params.get("blur_augment", 0), params.get("seed", 0))
    pipeline = build_pipeline(**params)
    _swap(pipeline, lambda e: CachedExtractor(e, cache))
    pipeline.fit(items, labels)
    model = TerrainClassifier(**params)
    model.pipeline_ = pipeline
    model.classes_ = pipeline[-1].classes_
    model.training_ = {}
    return model


def uncache(model: TerrainClassifier) -> TerrainClassifier:
    """Put the real extractors back into a :func:`fit_cached` model (in place), so it classifies frames."""
    _swap(model.pipeline_, lambda e: e.extractor if isinstance(e, CachedExtractor) else e)
    return model


def local_extractor(params: dict):
    """The keypoint extractor of a configuration (None for the colour baseline)."""
    pipeline = build_pipeline(**params)
    return next((v for v in pipeline.get_params().values() if isinstance(v, _LOCAL)), None)


def object_split(labels, train_per_class: int, seed: int = 0) -> Split:
    """Per class, in file order: a contiguous block of ``train_per_class`` files trains
    (its start chosen with ``seed``), every other file tests (the paper's 30-train / rest-test protocol)."""
    rng = np.random.default_rng(seed)
    labels_arr = np.asarray(labels)
    train, test = [], []
    for name in sorted(set(labels_arr.tolist())):
        members = np.flatnonzero(labels_arr == name)
        if len(members) <= train_per_class:
            raise VisionError(f"class {name!r} has {len(members)} images; {train_per_class} training images need at least one more")
        start = int(rng.integers(0, len(members) - train_per_class + 1))
        held = np.ones(len(members), bool)
        held[start : start + train_per_class] = False
        train.append(members[~held])
        test.append(members[held])
    return Split(np.sort(np.concatenate(train)), np.sort(np.concatenate(test)))


@dataclass(frozen=True)
class Dataset:
    """A labelled folder as experiment inputs, per class in file order."""

    name: str
    root: str
    frames: tuple[str, ...]  # image paths
    labels: tuple[str, ...]
    classes: tuple[str, ...]

    def subset(self, indices) -> tuple[list[str], list[str]]:
        return [self.frames[i] for i in indices], [self.labels[i] for i in indices]


def load_dataset(name: str, root: str | Path, max_per_class: int | None = None) -> Dataset:
    """Index ``root/<class>/<image>``; keep the first ``max_per_class`` images of each class (None: all)."""
    folder = load_image_folder(root)
    frames, labels, seen = [], [], {}
    for path, label in zip(folder.paths, folder.labels):
        seen[label] = seen.get(label, 0) + 1
        if max_per_class is None or seen[label] <= max_per_class:
            frames.append(str(path))
            labels.append(label)
    if len(folder.classes) < 2:
        raise VisionError(f"{root} has one class ({folder.classes[0]}); experiments need at least two")
    return Dataset(name, str(Path(root).resolve()), tuple(frames), tuple(labels), folder.classes)


def configurations(vocabulary_size: int | None = None) -> dict[str, dict]:
    """The paper's configuration for each of :data:`PAPER_FEATURES`, and the project's default."""
    configs = {f: {**TerrainClassifier().get_params(), **PAPER_CONFIG, "features": f} for f in PAPER_FEATURES}
    configs[DEFAULT] = TerrainClassifier().get_params()
    if vocabulary_size is not None:
        configs = {name: {**params, "vocabulary_size": vocabulary_size} for name, params in configs.items()}
    return configs


class _Runner:
    """Runs the experiments of one plan over one cache."""

    def __init__(self, plan: ExperimentPlan, configs: dict[str, dict], cache: FeatureCache, progress: bool):
        self.plan = plan
        self.configs = {n: {**p, "cv_threads": plan.cv_threads, "seed": plan.seed} for n, p in configs.items()}
        self.cache = cache
        self.progress = progress

    def _fit_score(self, name: str, data: Dataset, split: Split, seed: int):
        params = {**self.configs[name], "seed": seed}
        model = fit_cached(params, *data.subset(split.train), self.cache)
        return model, evaluate(model, *data.subset(split.test))

    def classes(self, objects: Dataset) -> tuple[list[dict], dict[str, TerrainClassifier], list[str]]:
        """Fig. 4: accuracy against the number of object classes (nested seeded class subsets).

        Also returns the models of the largest count (first repeat) and their test frames.
        """
        plan = self.plan
        counts = [k for k in plan.class_counts if 2 <= k <= len(objects.classes)]
        dropped = sorted(set(plan.class_counts) - set(counts))
        if dropped:
            log.warning("%s has %d classes: skipping class counts %s", objects.name, len(objects.classes), dropped)
        rows, full, full_test = [], {}, []
        jobs = [(r, k, n) for r in range(plan.class_repeats) for k in counts for n in self.configs]
        for repeat, k, name in tqdm(jobs, desc="Fig. 4 classes", disable=not self.progress):
            seed = plan.seed + repeat
            chosen = set(np.random.default_rng(seed).permutation(objects.classes)[:k].tolist())
            members = [i for i, label in enumerate(objects.labels) if label in chosen]
            local = object_split([objects.labels[i] for i in members], plan.objects_train_per_class, seed)
            split = Split(np.asarray(members)[local.train], np.asarray(members)[local.test])
            model, ev = self._fit_score(name, objects, split, seed)
            rows.append(self._row(name, n_classes=k, repeat=repeat, n_train=len(split.train), n_test=ev.n, accuracy=ev.accuracy))
            if repeat == 0 and k == counts[-1]:
                full[name] = model
                full_test = objects.subset(split.test)[0]
        return rows, full, full_test

    def training(self, terrain: Dataset) -> tuple[list[dict], list[dict], dict[tuple[str, int], tuple]]:
        """Fig. 6 (accuracy against training images per class) and Fig. 9 (confusion at the paper's 39).

        Returns the rows, the confusion rows and, per (configuration, repeat),
        the model trained on ``confusion_train_per_class`` images and its split.
        """
        plan = self.plan
        pools = {}
        for repeat in range(plan.train_repeats):
            everything = block_split(terrain.labels, plan.n_blocks, 1, None, plan.gap, plan.seed + repeat)
            counts = np.unique(np.asarray(terrain.labels)[everything.train], return_counts=True)[1]
            pools[repeat] = int(counts.min())
        largest = min(pools.values())
        sizes = sorted({n for n in (*plan.train_sizes, plan.confusion_train_per_class) if 1 <= n <= largest})
        dropped = sorted(set(plan.train_sizes) - set(sizes))
        if dropped:
            log.warning("%s has at most %d training images per class: skipping sizes %s", terrain.name, largest, dropped)
        if plan.confusion_train_per_class not in sizes:
            raise VisionError(f"{terrain.name} has fewer than {plan.confusion_train_per_class} training images per class")
        rows, confusion, kept = [], [], {}
        jobs = [(r, n, name) for r in range(plan.train_repeats) for n in sizes for name in self.configs]
        for repeat, n, name in tqdm(jobs, desc="Fig. 6 training", disable=not self.progress):
            seed = plan.seed + repeat
            split = block_split(terrain.labels, plan.n_blocks, 1, n, plan.gap, seed)
            model, ev = self._fit_score(name, terrain, split, seed)
            rows.append(self._row(name, train_per_class=n, repeat=repeat, n_train=len(split.train), n_test=ev.n, accuracy=ev.accuracy))
            if n == plan.confusion_train_per_class:
                kept[(name, repeat)] = (model, split, ev)
                if repeat == 0:
                    confusion += self._confusion_rows(name, ev)
        return rows, confusion, kept

    def blur(self, terrain: Dataset, kept: dict) -> list[dict]:
        """Accuracy of the sharp-trained models on motion-blurred held-out frames."""
        rows = []
        jobs = [(key, b) for key in kept for b in (0, *self.plan.blur_lengths)]
        for (name, repeat), length in tqdm(jobs, desc="motion blur", disable=not self.progress):
            model, split, sharp = kept[(name, repeat)]
            if length == 0:
                ev = sharp
            else:
                frames, labels = terrain.subset(split.test)
                ev = evaluate(model, [Blurred(f, length, BLUR_ANGLE) for f in frames], labels)
            rows.append(self._row(name, blur_px=length, repeat=repeat, n_test=ev.n, accuracy=ev.accuracy))
        return rows

    def keypoints(self, data: Dataset) -> list[dict]:
        """Fig. 7: keypoints per image of each class, for each keypoint feature in the paper's configuration."""
        rows = []
        for name in ("sift", "surf"):
            extractor = local_extractor(self.configs[name])
            counts = np.array([len(self.cache.get(extractor, f)[0]) for f in tqdm(data.frames, desc=f"Fig. 7 {name} {data.name}", disable=not self.progress)])
            labels = np.asarray(data.labels)
            for cls in data.classes:
                c = counts[labels == cls]
                rows.append(
                    self._row(name, dataset=data.name, cls=cls, images=len(c), mean=float(c.mean()), median=float(np.median(c)), std=float(c.std()))
                )
        return rows

    def timing(self, data: Dataset, models: dict[str, TerrainClassifier], test_frames: list[str]) -> list[dict]:
        """Fig. 8: end-to-end ``classify`` time of single frames against their keypoints."""
        chosen = [test_frames[i] for i in np.unique(np.linspace(0, len(test_frames) - 1, self.plan.timing_images).round().astype(int))]
        rows = []
        for name, model in models.items():
            extractor = local_extractor(self.configs[name])
            classifier = uncache(model)
            for frame in tqdm(chosen, desc=f"Fig. 8 {name} {data.name}", disable=not self.progress):
                image = load_frame(frame)
                keypoints = len(self.cache.get(extractor, frame)[0]) if extractor is not None else 0
                classifier.classify(image)  # warm caches of this frame size
                start = time.perf_counter()
                classifier.classify(image)
                seconds = time.perf_counter() - start
                rows.append(self._row(name, dataset=data.name, image=Path(frame).name, keypoints=keypoints, seconds=seconds))
        return rows

    def _confusion_rows(self, name: str, ev) -> list[dict]:
        """Long-format confusion counts, with the frames answered "unknown" (no keypoints) as their own column."""
        rows = []
        for i, true in enumerate(ev.classes):
            for j, predicted in enumerate(ev.classes):
                rows.append(self._row(name, true=true, predicted=predicted, count=ev.confusion[i][j]))
            rows.append(self._row(name, true=true, predicted=UNKNOWN, count=int(ev.per_class[true]["n"] - sum(ev.confusion[i]))))
        return rows

    def _row(self, name: str, **values) -> dict:
        return {"config": name, "features": self.configs[name]["features"], **values}


def run_experiments(
    terrain_dir: str | Path,
    objects_dir: str | Path,
    plan: ExperimentPlan = ExperimentPlan(),
    configs: dict[str, dict] | None = None,
    progress: bool = False,
) -> ExperimentResults:
    """Run Figs. 4, 6, 7, 8, 9 and the blur experiment; ``configs`` default to :func:`configurations`."""
    with threadpool_limits(plan.cv_threads):
        return _run(terrain_dir, objects_dir, plan, configs, progress)


def _run(terrain_dir, objects_dir, plan: ExperimentPlan, configs: dict[str, dict] | None, progress: bool) -> ExperimentResults:
    start = time.perf_counter()
    cv2.setNumThreads(plan.cv_threads)
    configs = configs if configs is not None else configurations(plan.vocabulary_size)
    terrain = load_dataset("terrain", terrain_dir, plan.max_images_per_class)
    objects = load_dataset("objects", objects_dir, plan.max_images_per_class)
    cache = FeatureCache()
    runner = _Runner(plan, configs, cache, progress)
    training, confusion, kept = runner.training(terrain)
    blur = runner.blur(terrain, kept)
    classes, object_models, object_test = runner.classes(objects)
    keypoints = runner.keypoints(terrain) + runner.keypoints(objects)
    terrain_models = {name: kept[(name, 0)][0] for name in configs}
    terrain_test = terrain.subset(kept[(next(iter(configs)), 0)][1].test)[0]
    timing = runner.timing(terrain, terrain_models, terrain_test) + runner.timing(objects, object_models, object_test)
    datasets = {
        d.name: {"root": d.root, "images": len(d.frames), "classes": list(d.classes), "per_class": {c: d.labels.count(c) for c in d.classes}}
        for d in (terrain, objects)
    }
    seconds = time.perf_counter() - start
    log.info("experiments done in %.0f s (%d cached feature sets)", seconds, len(cache))
    return ExperimentResults(plan, runner.configs, datasets, classes, training, keypoints, timing, confusion, blur, seconds)
