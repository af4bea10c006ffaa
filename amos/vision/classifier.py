"""The terrain classifier: features → visual words → kernel SVM, one scikit-learn estimator.

:class:`TerrainClassifier` is an estimator (hyperparameters in ``__init__``,
learned state in ``pipeline_``/``classes_``) whose X is a list of frames
(arrays in any layout, or image paths), so ``cross_val_score`` and
``GridSearchCV`` work on it; :func:`build_pipeline` gives the bare
:class:`sklearn.pipeline.Pipeline` for searches over step parameters.
"""

from __future__ import annotations

import copy
import numbers
import time
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.pipeline import FeatureUnion, Pipeline
from threadpoolctl import ThreadpoolController

from amos.vision.classification import Classification
from amos.vision.encoding import BagOfWords, pyramid_size
from amos.vision.errors import ModelFormatError, VisionError
from amos.vision.features import HueHistogram, SiftFeatures, SurfFeatures
from amos.vision.groups import UNKNOWN, terrain_group
from amos.vision.images import Blurred, as_uint8, is_blank
from amos.vision.modelfile import read_model, write_model
from amos.vision.options import DEFAULT_BLUR_AUGMENT, DEFAULT_MAX_SIDE, FEATURES, KERNELS
from amos.vision.surf import DEFAULT_HESSIAN_THRESHOLD
from amos.vision.svm import KernelSvm

#: Deepest spatial pyramid level (level 3 is 8 x 8 cells: 85 histograms of the vocabulary).
MAX_PYRAMID_LEVELS = 3

#: The configuration chosen for object photos (caltech20) by 3-fold cross-validation on the
#: training images only (benchmarks/vision_objects_select.py): dense SIFT, a larger
#: vocabulary, a spatial pyramid, no blur augmentation (still photos).
OBJECTS_CONFIG = {
    "features": "sift",
    "dense_step": 8,
    "vocabulary_size": 1000,
    "pyramid_levels": 2,
    "blur_augment": 0,
}

#: The paper's configuration (Zenker et al. 2013): SIFT keypoints on the whole frame,
#: k-means words, L1 histograms, RBF SVM. Kept for comparison beside the defaults.
PAPER_CONFIG = {
    "features": "sift",
    "kernel": "rbf",
    "max_side": None,
    "contrast_threshold": 0.04,
    "root_sift": False,
    "power": 1.0,
    "blur_augment": 0,
}


def build_pipeline(
    features: str = "sift",
    vocabulary_size: int = 400,
    kernel: str = "chi2",
    C: float = 10.0,
    gamma: float | None = None,
    max_side: int | None = DEFAULT_MAX_SIDE,
    max_keypoints: int | None = None,
    contrast_threshold: float = 0.01,
    root_sift: bool = False,
    hessian_threshold: float = DEFAULT_HESSIAN_THRESHOLD,
    power: float = 1.0,
    hue_bins: int = 32,
    colour_weight: float = 1.0,
    blur_augment: int = DEFAULT_BLUR_AUGMENT,
    pyramid_levels: int = 0,
    dense_step: int | None = None,
    cv_threads: int = 1,
    seed: int = 0,
) -> Pipeline:
    """The unfitted pipeline for one configuration (see :class:`TerrainClassifier`).

    ``blur_augment`` is accepted so that a classifier's ``get_params()`` build
    its pipeline, but a pipeline cannot add training samples: apply
    :func:`augment_blurred` to the training set (``TerrainClassifier.fit`` does).
    """
    if features not in FEATURES:
        raise VisionError(f"unknown features {features!r}; use one of {', '.join(FEATURES)}")
    if kernel not in KERNELS:
        raise VisionError(f"unknown kernel {kernel!r}; use one of {', '.join(KERNELS)}")
    if int(vocabulary_size) < 2:
        raise VisionError(f"vocabulary_size must be at least 2, got {vocabulary_size}")
    if not isinstance(pyramid_levels, numbers.Integral) or not 0 <= pyramid_levels <= MAX_PYRAMID_LEVELS:
        raise VisionError(f"pyramid_levels must be an integer 0..{MAX_PYRAMID_LEVELS}, got {pyramid_levels!r}")
    local_name, _, colour = features.partition("+")
    if dense_step is not None and (local_name != "sift" or not isinstance(dense_step, numbers.Integral) or dense_step < 1):
        raise VisionError(f"dense_step must be a positive integer and needs SIFT features, got {dense_step!r} with {features!r}")
    hue = HueHistogram(bins=hue_bins, cv_threads=cv_threads)
    svm = ("svm", KernelSvm(kernel=kernel, C=C, gamma=gamma, seed=seed))
    if local_name == "hue":
        return Pipeline([("features", hue), svm])
    positions = pyramid_levels > 0
    if local_name == "sift":
        local = SiftFeatures(
            max_side, max_keypoints, contrast_threshold, root_sift, dense_step=dense_step, positions=positions, cv_threads=cv_threads
        )
    else:
        local = SurfFeatures(max_side, max_keypoints, hessian_threshold, positions=positions, cv_threads=cv_threads)
    words = BagOfWords(vocabulary_size=vocabulary_size, power=power, pyramid_levels=pyramid_levels, seed=seed)
    if not colour:
        return Pipeline([("features", local), ("encode", words), svm])
    texture = Pipeline([("features", local), ("encode", words)])
    union = FeatureUnion([("texture", texture), ("colour", hue)], transformer_weights={"texture": 1.0, "colour": colour_weight})
    return Pipeline([("features", union), svm])


def augment_blurred(images: list, labels, max_length: int, seed: int = 0) -> tuple[list, np.ndarray]:
    """Training set plus one motion-blurred copy of each frame (the robot walks).

    Copies are :class:`~amos.vision.images.Blurred` items (blurred when read),
    over 4..``max_length`` pixels in a random direction; ``max_length`` ≤ 1
    returns the set unchanged.
    """
    labels = np.asarray(labels, dtype=str)
    if max_length <= 1:
        return list(images), labels
    rng = np.random.default_rng(seed)
    lengths = rng.integers(min(4, max_length), max_length + 1, len(images))
    angles = rng.uniform(0.0, np.pi, len(images))
    copies = [Blurred(im, int(n), float(a)) for im, n, a in zip(images, lengths, angles)]
    return list(images) + copies, np.concatenate([labels, labels])


def _set_progress(pipeline: Pipeline, on: bool) -> None:
    pipeline.set_params(**{k: on for k in pipeline.get_params() if k.endswith("progress")})


def _encoder(pipeline: Pipeline) -> BagOfWords | None:
    for key, value in pipeline.get_params().items():
        if isinstance(value, BagOfWords):
            return value
    return None


class TerrainClassifier(ClassifierMixin, BaseEstimator):
    """Frames → terrain class, with a probability per class.

    Parameters (all those of :func:`build_pipeline`):
    features: "sift", "surf", "hue" or "<local>+hue"; vocabulary_size: words;
    kernel: "chi2" or "rbf"; C, gamma (None: 1 / mean training distance);
    max_side: frames are shrunk so the longer side is at most this (None: never);
    max_keypoints: strongest kept (None: all); contrast_threshold: SIFT
    detector; root_sift: RootSIFT descriptors; hessian_threshold: SURF;
    power: histogram power normalisation; hue_bins, colour_weight: colour part;
    blur_augment: train also on one copy of each frame motion-blurred over
    4..blur_augment pixels in a random direction (0 or 1: off);
    pyramid_levels: spatial pyramid of word histograms over 1x1 + 2x2 + ...
    cells (0: one histogram of the whole frame); dense_step: SIFT on a grid
    every dense_step pixels at four scales instead of detected keypoints (None);
    cv_threads: OpenCV, BLAS and OpenMP threads (1 leaves the
    other core to the control loop); seed: k-means and folds.

    Learned: ``pipeline_``, ``classes_`` (str (k,)), ``training_`` (dict: how
    and on which files it was trained; empty when fitted directly).

    ``classify`` changes no state, so a worker thread may call it while others
    read the model; OpenCV releases the GIL while it extracts features.
    """

    def __init__(
        self,
        features: str = "sift",
        vocabulary_size: int = 400,
        kernel: str = "chi2",
        C: float = 10.0,
        gamma: float | None = None,
        max_side: int | None = DEFAULT_MAX_SIDE,
        max_keypoints: int | None = None,
        contrast_threshold: float = 0.01,
        root_sift: bool = False,
        hessian_threshold: float = DEFAULT_HESSIAN_THRESHOLD,
        power: float = 1.0,
        hue_bins: int = 32,
        colour_weight: float = 1.0,
        blur_augment: int = DEFAULT_BLUR_AUGMENT,
        pyramid_levels: int = 0,
        dense_step: int | None = None,
        cv_threads: int = 1,
        seed: int = 0,
    ):
        self.features = features
        self.vocabulary_size = vocabulary_size
        self.kernel = kernel
        self.C = C
        self.gamma = gamma
        self.max_side = max_side
        self.max_keypoints = max_keypoints
        self.contrast_threshold = contrast_threshold
        self.root_sift = root_sift
        self.hessian_threshold = hessian_threshold
        self.power = power
        self.hue_bins = hue_bins
        self.colour_weight = colour_weight
        self.blur_augment = blur_augment
        self.pyramid_levels = pyramid_levels
        self.dense_step = dense_step
        self.cv_threads = cv_threads
        self.seed = seed

    # -- scikit-learn -------------------------------------------------------------------

    def _threads(self):
        """Context limiting BLAS/OpenMP to ``cv_threads`` (the controller is made once: ~9 ms)."""
        controller = self.__dict__.get("_threadpools")
        if controller is None:
            controller = self.__dict__["_threadpools"] = ThreadpoolController()
        return controller.limit(limits=self.cv_threads)

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        state.pop("_threadpools", None)
        return state

    def fit(self, images, labels, progress: bool = False):
        """Learn vocabulary and SVM from a list of frames (or paths) and their class names."""
        labels = np.asarray(labels, dtype=str)
        if len(images) != len(labels):
            raise VisionError(f"{len(images)} images but {len(labels)} labels")
        images, labels = augment_blurred(list(images), labels, self.blur_augment, self.seed)
        pipeline = build_pipeline(**self.get_params())
        _set_progress(pipeline, progress)
        with self._threads():
            pipeline.fit(images, labels)
        _set_progress(pipeline, False)
        self.pipeline_ = pipeline
        self.classes_ = pipeline[-1].classes_
        self.training_ = {}
        return self

    def predict_proba(self, images, progress: bool = False) -> np.ndarray:
        """float64 (n, k) probabilities; a frame with no evidence gets 1/k everywhere."""
        rows = self._encode(list(images), progress)
        proba = np.full((len(rows), len(self.classes_)), 1.0 / len(self.classes_))
        evidence = rows.any(axis=1)
        if evidence.any():
            with self._threads():
                proba[evidence] = self.pipeline_[-1].predict_proba(rows[evidence])
        return proba

    def predict(self, images, progress: bool = False) -> np.ndarray:
        """str (n,) class per frame; ``"unknown"`` for a frame with no evidence."""
        rows = self._encode(list(images), progress)
        out = np.full(len(rows), UNKNOWN, dtype=object)
        evidence = rows.any(axis=1)
        if evidence.any():
            with self._threads():
                out[evidence] = self.pipeline_[-1].predict(rows[evidence])
        return out.astype(str)

    def _encode(self, images: list, progress: bool) -> np.ndarray:
        """Feature rows float64 (n, d); all-zero for blank frames and frames without keypoints."""
        if not images:
            return np.zeros((0, self.pipeline_[-1].support_vectors_.shape[1]))
        frames = [as_uint8(im) if isinstance(im, np.ndarray) else im for im in images]
        pipeline = self.pipeline_
        if progress:  # a private copy: classify() may run on the shared one meanwhile
            pipeline = copy.deepcopy(pipeline)
            _set_progress(pipeline, True)
        with self._threads():
            rows = np.array(pipeline[:-1].transform(frames), dtype=np.float64)
        for i, frame in enumerate(frames):
            if isinstance(frame, np.ndarray) and is_blank(frame):
                rows[i] = 0.0
        return rows

    # -- the robot's eye ----------------------------------------------------------------

    def classify(self, frame: np.ndarray) -> Classification:
        """Classify one camera frame (grey, BGR or BGRA, any size); never raises on a blank frame."""
        start = time.perf_counter()
        row = self._encode([as_uint8(frame)], progress=False)
        if row.any():
            with self._threads():
                proba = self.pipeline_[-1].predict_proba(row)[0]
            best = int(np.argmax(proba))
            terrain, confidence = str(self.classes_[best]), float(proba[best])
        else:
            proba = np.full(len(self.classes_), 1.0 / len(self.classes_))
            terrain, confidence = UNKNOWN, 0.0
        probabilities = {str(c): float(p) for c, p in zip(self.classes_, proba)}
        latency = (time.perf_counter() - start) * 1000.0
        return Classification(terrain, terrain_group(terrain), confidence, latency, probabilities)

    # -- files --------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the model as arrays + JSON (no pickle); see :mod:`amos.vision.modelfile`."""
        svm: KernelSvm = self.pipeline_[-1]
        arrays = {
            "support_vectors": svm.support_vectors_,
            "n_support": svm.n_support_,
            "dual_coef": svm.dual_coef_,
            "intercept": svm.intercept_,
            "prob_a": svm.prob_a_,
            "prob_b": svm.prob_b_,
        }
        encoder = _encoder(self.pipeline_)
        if encoder is not None:
            arrays["vocabulary"] = encoder.vocabulary_
        classes = [str(c) for c in self.classes_]
        meta = {
            "params": self.get_params(),
            "classes": classes,
            "terrain_groups": {c: terrain_group(c) for c in classes},
            "gamma": svm.gamma_,
            "training": self.training_,
        }
        write_model(path, meta, arrays)

    @classmethod
    def load(cls, path: str | Path) -> TerrainClassifier:
        """Read a model written by :meth:`save`; ModelFormatError when the file is not sound."""
        meta, arrays = read_model(path)
        try:
            model = cls(**meta["params"])
            pipeline = build_pipeline(**model.get_params())
            classes = np.asarray(meta["classes"], dtype=str)
            svm: KernelSvm = pipeline[-1]
            svm.classes_ = classes
            svm.gamma_ = float(meta["gamma"])
            svm.support_vectors_ = arrays["support_vectors"].astype(np.float64)
            svm.n_support_ = arrays["n_support"].astype(np.int64)
            svm.dual_coef_ = arrays["dual_coef"].astype(np.float64)
            svm.intercept_ = arrays["intercept"].astype(np.float64)
            svm.prob_a_ = arrays["prob_a"].astype(np.float64)
            svm.prob_b_ = arrays["prob_b"].astype(np.float64)
            encoder = _encoder(pipeline)
            if encoder is not None:
                encoder.vocabulary_ = arrays["vocabulary"].astype(np.float32)
            training = dict(meta.get("training") or {})
        except (KeyError, TypeError, ValueError, VisionError) as exc:
            raise ModelFormatError(f"{path} is not a usable amos vision model: {exc}") from exc
        _check_shapes(path, svm, encoder, model)
        model.pipeline_ = pipeline
        model.classes_ = classes
        model.training_ = training
        return model


def _check_shapes(path, svm: KernelSvm, encoder: BagOfWords | None, model: TerrainClassifier) -> None:
    k = len(svm.classes_)
    n_sv, dim = svm.support_vectors_.shape if svm.support_vectors_.ndim == 2 else (-1, -1)
    pairs = k * (k - 1) // 2
    problems = []
    if k < 2 or len(set(svm.classes_)) != k:
        problems.append("fewer than two distinct classes")
    if svm.n_support_.shape != (k,) or svm.n_support_.sum() != n_sv or (svm.n_support_ < 0).any():
        problems.append("support vector counts do not add up")
    if svm.dual_coef_.shape != (k - 1, n_sv):
        problems.append("dual coefficients have the wrong shape")
    for name in ("intercept_", "prob_a_", "prob_b_"):
        if getattr(svm, name).shape != (pairs,):
            problems.append(f"{name.rstrip('_')} has the wrong shape")
    if not all(np.isfinite(getattr(svm, n)).all() for n in ("support_vectors_", "dual_coef_", "intercept_", "prob_a_", "prob_b_")):
        problems.append("non-finite SVM values")
    if not (np.isfinite(svm.gamma_) and svm.gamma_ > 0):
        problems.append("gamma is not positive")
    if encoder is not None:
        vocab = encoder.vocabulary_
        words = model.vocabulary_size
        expected_dim = pyramid_size(words, model.pyramid_levels) + (model.hue_bins + 1 if "+" in model.features else 0)
        if vocab.ndim != 2 or vocab.shape[0] != words or not np.isfinite(vocab).all():
            problems.append("vocabulary does not match vocabulary_size")
        if dim != expected_dim:
            problems.append("support vectors do not match the vocabulary")
    elif dim != model.hue_bins + 1:
        problems.append("support vectors do not match the hue bins")
    if problems:
        raise ModelFormatError(f"{path} is not a usable amos vision model: {'; '.join(problems)}")


def load_model(path: str | Path) -> TerrainClassifier:
    """Read a saved :class:`TerrainClassifier`."""
    return TerrainClassifier.load(path)
