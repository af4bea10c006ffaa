"""Local features and the colour baseline, as scikit-learn transformers over lists of frames.

``transform(X)`` takes a list of frames (arrays in any layout
:func:`amos.vision.images.as_uint8` accepts, or image paths) and returns one
float32 (N_i, D) descriptor array per frame (N_i may be 0); with
``positions`` a local extractor appends each keypoint's x / width and
y / height (in [0, 1)) as two more columns, (N_i, D + 2), for the spatial
pyramid of :class:`amos.vision.encoding.BagOfWords`. The colour baseline
returns a float64 (n_frames, bins + 1) matrix instead.
"""

from __future__ import annotations

import cv2
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from tqdm.auto import tqdm

from amos.vision.images import load_frame, shrink, to_gray
from amos.vision.options import DEFAULT_MAX_SIDE
from amos.vision.surf import DEFAULT_HESSIAN_THRESHOLD, Surf


class _Extractor(TransformerMixin, BaseEstimator):
    """Stateless: ``fit`` learns nothing; subclasses define ``extract(frame)``."""

    def fit(self, X, y=None):
        return self

    def __sklearn_is_fitted__(self) -> bool:
        return True  # nothing to learn

    def transform(self, X) -> list[np.ndarray]:
        cv2.setNumThreads(self.cv_threads)
        items = tqdm(X, desc=f"{type(self).__name__} features", unit="img", disable=not self.progress, leave=False)
        return [self.extract(load_frame(item)) for item in items]


#: Dense SIFT: descriptor bin widths in pixels (four scales; a descriptor spans 4 bins).
DENSE_BIN_WIDTHS = (4, 6, 8, 10)


def with_positions(points: np.ndarray, descriptors: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """float32 (N, D + 2): descriptors, then x / width and y / height of the (N, 2) pixel ``points``, clipped to [0, 1)."""
    height, width = shape[:2]
    xy = np.asarray(points, np.float32).reshape(-1, 2) / np.array([width, height], np.float32)
    return np.hstack([descriptors, np.clip(xy, 0.0, np.nextafter(np.float32(1), np.float32(0)))]).astype(np.float32)


def dense_keypoints(shape: tuple[int, ...], step: int) -> list:
    """cv2.KeyPoint grid every ``step`` px at each of :data:`DENSE_BIN_WIDTHS`, patches inside the frame."""
    height, width = shape[:2]
    points = []
    for bin_width in DENSE_BIN_WIDTHS:
        size = bin_width / 1.5  # OpenCV: bin width = 3 * size / 2
        half = 2 * bin_width
        for y in range(half, height - half + 1, step):
            for x in range(half, width - half + 1, step):
                points.append(cv2.KeyPoint(float(x), float(y), size))
    return points


class SiftFeatures(_Extractor):
    """OpenCV SIFT descriptors, float32 (N, 128); RootSIFT (L1, sqrt) when ``root``.

    Frames are shrunk so the longer side is at most ``max_side``;
    ``max_keypoints`` keeps the strongest (None: all). ``dense_step``: instead
    of detected keypoints, descriptors on a grid every ``dense_step`` pixels at
    the four scales of :data:`DENSE_BIN_WIDTHS` (None: detect). ``positions``:
    append keypoint positions (see the module docstring).
    """

    def __init__(
        self,
        max_side: int | None = DEFAULT_MAX_SIDE,
        max_keypoints: int | None = None,
        contrast_threshold: float = 0.01,
        root: bool = False,
        dense_step: int | None = None,
        positions: bool = False,
        cv_threads: int = 1,
        progress: bool = False,
    ):
        self.max_side = max_side
        self.max_keypoints = max_keypoints
        self.contrast_threshold = contrast_threshold
        self.root = root
        self.dense_step = dense_step
        self.positions = positions
        self.cv_threads = cv_threads
        self.progress = progress

    def extract(self, frame: np.ndarray) -> np.ndarray:
        gray = to_gray(shrink(frame, self.max_side))
        sift = cv2.SIFT_create(nfeatures=self.max_keypoints or 0, contrastThreshold=self.contrast_threshold)
        if self.dense_step is None:
            keypoints, desc = sift.detectAndCompute(gray, None)
        else:
            grid = dense_keypoints(gray.shape, int(self.dense_step))
            keypoints, desc = sift.compute(gray, grid) if grid else ((), None)
        width = 130 if self.positions else 128
        if desc is None or not len(keypoints):
            return np.zeros((0, width), np.float32)
        desc = desc.astype(np.float32, copy=False)
        if self.max_keypoints and len(desc) > self.max_keypoints:
            desc, keypoints = desc[: self.max_keypoints], keypoints[: self.max_keypoints]
        if self.root:
            desc = np.sqrt(desc / np.maximum(desc.sum(axis=1, keepdims=True), 1e-12))
        if not self.positions:
            return desc
        return with_positions(np.array([kp.pt for kp in keypoints]), desc, gray.shape)


class SurfFeatures(_Extractor):
    """SURF descriptors (amos.vision.surf), float32 (N, 64); ``positions`` as for SIFT."""

    def __init__(
        self,
        max_side: int | None = DEFAULT_MAX_SIDE,
        max_keypoints: int | None = None,
        hessian_threshold: float = DEFAULT_HESSIAN_THRESHOLD,
        upright: bool = False,
        positions: bool = False,
        cv_threads: int = 1,
        progress: bool = False,
    ):
        self.max_side = max_side
        self.max_keypoints = max_keypoints
        self.hessian_threshold = hessian_threshold
        self.upright = upright
        self.positions = positions
        self.cv_threads = cv_threads
        self.progress = progress

    def extract(self, frame: np.ndarray) -> np.ndarray:
        surf = Surf(hessian_threshold=self.hessian_threshold, upright=self.upright, max_keypoints=self.max_keypoints)
        gray = to_gray(shrink(frame, self.max_side))
        keypoints, desc = surf.detect_and_compute(gray)
        desc = np.asarray(desc, np.float32).reshape(-1, 64)
        if not self.positions:
            return desc
        return with_positions(np.asarray(keypoints).reshape(-1, 5)[:, :2], desc, gray.shape)


class HueHistogram(_Extractor):
    """The paper's colour baseline: an L1-normalised hue histogram, float64 (n, bins + 1).

    Pixels with saturation or value below ``min_saturation`` count in a last
    "achromatic" bin, since their hue is noise. Grey frames have only that bin.
    """

    def __init__(
        self,
        bins: int = 32,
        min_saturation: int = 25,
        max_side: int | None = 160,
        cv_threads: int = 1,
        progress: bool = False,
    ):
        self.bins = bins
        self.min_saturation = min_saturation
        self.max_side = max_side
        self.cv_threads = cv_threads
        self.progress = progress

    def extract(self, frame: np.ndarray) -> np.ndarray:
        frame = shrink(frame, self.max_side)
        if frame.ndim == 2:
            hist = np.zeros(self.bins + 1)
            hist[-1] = 1.0
            return hist
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        chromatic = (hsv[:, :, 1] >= self.min_saturation) & (hsv[:, :, 2] >= self.min_saturation)
        hues = hsv[:, :, 0][chromatic].astype(np.int64) * self.bins // 180
        hist = np.bincount(hues, minlength=self.bins).astype(np.float64)
        hist = np.append(hist, float(chromatic.size - chromatic.sum()))
        return hist / hist.sum()

    def transform(self, X) -> np.ndarray:
        return np.vstack(super().transform(X)) if len(X) else np.zeros((0, self.bins + 1))
