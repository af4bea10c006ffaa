"""Train and evaluate on labelled image folders; the building blocks of experiments."""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from amos.vision.classifier import TerrainClassifier
from amos.vision.data import ImageFolder, Split, block_folds, block_split, load_image_folder
from amos.vision.errors import VisionError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Evaluation:
    """Accuracy on labelled frames. ``confusion[i][j]``: true ``classes[i]`` predicted ``classes[j]``
    (frames answered "unknown" count as wrong and appear in no column); ``skipped``: files of
    the folder that were not images, unreadable, too small or too large."""

    accuracy: float
    n: int
    per_class: dict[str, dict[str, float]]
    confusion: list[list[int]]
    classes: list[str]
    skipped: int = 0
    #: What was scored (:data:`SCOPES`): "all" images given, or the model's "held-out" block of a folder.
    scope: str = "all"
    #: Readable images in the folder the frames came from (None when not from a folder).
    folder_images: int | None = None

    def to_dict(self) -> dict:
        return {
            "accuracy": self.accuracy,
            "n": self.n,
            "per_class": self.per_class,
            "confusion": self.confusion,
            "classes": self.classes,
            "skipped": self.skipped,
            "scope": self.scope,
            "folder_images": self.folder_images,
        }


def score(classes: list[str], truth, predicted) -> Evaluation:
    """Accuracy, per-class recall/precision and the confusion matrix of predictions."""
    truth = np.asarray(truth, dtype=str)
    predicted = np.asarray(predicted, dtype=str)
    classes = [str(c) for c in classes]
    index = {c: i for i, c in enumerate(classes)}
    confusion = np.zeros((len(classes), len(classes)), dtype=int)
    for t, p in zip(truth, predicted):
        if t in index and p in index:
            confusion[index[t], index[p]] += 1
    per_class = {}
    for c, i in index.items():
        n_true = int(np.sum(truth == c))
        n_pred = int(np.sum(predicted == c))
        per_class[c] = {
            "n": n_true,
            "recall": float(confusion[i, i] / n_true) if n_true else 0.0,
            "precision": float(confusion[i, i] / n_pred) if n_pred else 0.0,
        }
    n = len(truth)
    accuracy = float(np.mean(truth == predicted)) if n else 0.0
    return Evaluation(accuracy, n, per_class, confusion.tolist(), classes)


def evaluate(classifier: TerrainClassifier, images, labels, progress: bool = False) -> Evaluation:
    """Score ``classifier`` on frames (arrays or paths) with known class names."""
    return score(list(classifier.classes_), labels, classifier.predict(list(images), progress=progress))


def run_config(params: dict, train_images, train_labels, test_images, test_labels, progress: bool = False) -> Evaluation:
    """Fit ``TerrainClassifier(**params)`` on one list of frames, score it on another."""
    model = TerrainClassifier(**params).fit(list(train_images), list(train_labels), progress=progress)
    return evaluate(model, test_images, test_labels, progress=progress)


@dataclass(frozen=True)
class CrossValidation:
    """Stratified k-fold score of a training recipe: every image predicted once, by the fold
    model that did not train on it (``pooled``), and each fold's accuracy."""

    folds: int
    fold_accuracy: tuple[float, ...]
    pooled: Evaluation

    @property
    def accuracy(self) -> float:
        return self.pooled.accuracy

    @property
    def std(self) -> float:
        """Standard deviation of the fold accuracies."""
        return float(np.std(self.fold_accuracy))

    def to_dict(self) -> dict:
        return {"folds": self.folds, "fold_accuracy": list(self.fold_accuracy), "std": self.std, **self.pooled.to_dict()}


@dataclass(frozen=True)
class TrainingReport:
    """What :func:`train_classifier` did; ``test`` is the held-out block's score (None if no test
    block), ``cross_validation`` the k-fold score when asked for."""

    n_train: int
    n_test: int
    skipped: int
    seconds: float
    test: Evaluation | None
    cross_validation: CrossValidation | None = None

    def to_dict(self) -> dict:
        return {
            "n_train": self.n_train,
            "n_test": self.n_test,
            "skipped": self.skipped,
            "seconds": self.seconds,
            "test": None if self.test is None else self.test.to_dict(),
            "cross_validation": None if self.cross_validation is None else self.cross_validation.to_dict(),
        }


def train_classifier(
    data_dir: str | Path,
    features: str = "sift",
    train_per_class: int | None = None,
    seed: int = 0,
    n_blocks: int = 5,
    test_blocks: int = 1,
    gap: int = 5,
    evaluate_test: bool = True,
    progress: bool = False,
    folds: int = 0,
    **params,
) -> tuple[TerrainClassifier, TrainingReport]:
    """Train on ``data_dir/<class>/<image>`` less ``test_blocks`` held-out blocks per class (see :func:`block_split`).

    The model records the split (parameters and held-out file names), so
    ``evaluate_folder(..., scope="held-out")`` later scores the same held-out block. With
    ``test_blocks=0`` it trains on every image; ``folds`` (with
    ``test_blocks=0`` only) first cross-validates the same recipe over that
    many blocks per class (:func:`block_folds`). ``params`` go to
    :class:`TerrainClassifier`.
    """
    if folds and test_blocks:
        raise VisionError("cross-validation is for a model trained on every image: use test_blocks=0 with folds")
    start = time.perf_counter()
    folder = load_image_folder(data_dir)
    _check_folds(folder, folds)
    recipe = {"features": features, "seed": seed, **params}
    if not test_blocks:  # nothing held out: every image trains, however few a class has
        n_blocks = 1
    split = block_split(folder.labels, n_blocks, test_blocks, train_per_class, gap, seed)
    cross = cross_validate(folder, block_folds(folder.labels, folds, train_per_class, gap), recipe, progress) if folds else None
    model = _fit(folder, split.train, recipe, progress)
    model.training_ = {
        "data_dir": str(Path(data_dir).resolve()),
        "split": {"n_blocks": n_blocks, "test_blocks": test_blocks, "train_per_class": train_per_class, "gap": gap, "seed": seed},
        "n_train": int(len(split.train)),
        "test_files": [folder.relative(i) for i in split.test],
    }
    if cross is not None:
        model.training_["cross_validation"] = {"folds": folds, "accuracy": cross.accuracy, "fold_accuracy": list(cross.fold_accuracy)}
    test = None
    if evaluate_test and len(split.test):
        test = _score(model, folder, split.test, progress)
    seconds = time.perf_counter() - start
    return model, TrainingReport(len(split.train), len(split.test), folder.skipped, seconds, test, cross)


def _check_folds(folder: ImageFolder, folds: int) -> None:
    """Cross-validation over ``folds`` blocks needs that many images in every class."""
    small = {name: n for name, n in sorted(Counter(folder.labels).items()) if folds and n < folds}
    if small:
        have = ", ".join(f"{name} has {n}" for name, n in small.items())
        raise VisionError(f"{folds}-fold cross-validation needs {folds} images per class ({have}): "
                          "use fewer folds, or none (--folds 0 trains on every image without it)")


def _fit(folder: ImageFolder, indices: np.ndarray, recipe: dict, progress: bool) -> TerrainClassifier:
    model = TerrainClassifier(**recipe)
    return model.fit([folder.paths[i] for i in indices], [folder.labels[i] for i in indices], progress=progress)


def _score(model: TerrainClassifier, folder: ImageFolder, indices: np.ndarray, progress: bool) -> Evaluation:
    return evaluate(model, [folder.paths[i] for i in indices], [folder.labels[i] for i in indices], progress)


def cross_validate(folder: ImageFolder, folds: list[Split], recipe: dict, progress: bool = False) -> CrossValidation:
    """Fit ``TerrainClassifier(**recipe)`` on each fold's training images, predict its test images."""
    predicted = np.full(len(folder.paths), "", dtype=object)
    accuracy = []
    for number, fold in enumerate(folds, 1):
        model = _fit(folder, fold.train, recipe, progress)
        predicted[fold.test] = model.predict([folder.paths[i] for i in fold.test], progress=progress)
        truth = [folder.labels[i] for i in fold.test]
        accuracy.append(float(np.mean(np.asarray(truth) == predicted[fold.test].astype(str))))
        log.info("fold %d of %d: accuracy %.3f on %d images", number, len(folds), accuracy[-1], len(fold.test))
    tested = np.sort(np.concatenate([fold.test for fold in folds]))
    pooled = score(list(folder.classes), [folder.labels[i] for i in tested], predicted[tested].astype(str))
    return CrossValidation(len(folds), tuple(accuracy), replace(pooled, skipped=folder.skipped))


def held_out(model: TerrainClassifier, folder: ImageFolder) -> list[int]:
    """Indices of ``folder`` the model recorded as its held-out block (empty when none is there)."""
    recorded = set(model.training_.get("test_files") or ())
    return [i for i in range(len(folder.paths)) if folder.relative(i) in recorded]


#: What :func:`evaluate_folder` scored: every image of the folder, or the model's recorded held-out block.
SCOPES = ("all", "held-out")


def evaluate_folder(
    model: TerrainClassifier, data_dir: str | Path, progress: bool = False, scope: str = "all"
) -> Evaluation:
    """Score a model on a labelled folder: every image (``scope="all"``), or only the held-out
    block the model recorded at training (``scope="held-out"``, for the folder it trained on).

    The result's ``scope`` says which; a folder the model never saw is always scored whole.
    """
    if scope not in SCOPES:
        raise VisionError(f"scope must be one of {', '.join(SCOPES)}, got {scope!r}")
    folder = load_image_folder(data_dir)
    recorded = model.training_.get("test_files") or []
    own_folder = model.training_.get("data_dir") == str(Path(data_dir).resolve())
    if scope == "held-out":
        if not recorded:
            raise VisionError("the model recorded no held-out block (it trained on every image): evaluate the whole folder instead")
        indices = held_out(model, folder)
        if not indices:
            raise VisionError(f"none of the model's {len(recorded)} held-out files is in {data_dir}: "
                              "--held-out is for the folder the model trained on")
        if len(indices) < len(recorded):
            log.warning("%d of the model's %d held-out files are missing from %s", len(recorded) - len(indices), len(recorded), data_dir)
    else:
        indices = list(range(len(folder.paths)))
        if own_folder:
            held = "--held-out scores only its held-out block" if recorded else "it held out no images"
            log.warning("%s is the folder the model trained on: this score includes its training images (%s)", data_dir, held)
    unknown = sorted(set(folder.labels[i] for i in indices) - set(model.classes_))
    if unknown:
        log.warning("classes the model does not know count as wrong: %s", ", ".join(unknown))
    result = evaluate(model, [folder.paths[i] for i in indices], [folder.labels[i] for i in indices], progress)
    return replace(result, skipped=folder.skipped, scope=scope, folder_images=len(folder.paths))
