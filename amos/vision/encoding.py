"""Bag of visual words: a k-means vocabulary and normalised word histograms, optionally
over a spatial pyramid (Lazebnik, Schmid, Ponce 2006)."""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from tqdm.auto import tqdm

from amos.vision.errors import VisionError


def nearest_word(descriptors: np.ndarray, vocabulary: np.ndarray) -> np.ndarray:
    """Index (int64 (N,)) of the nearest word (float32 (K, D)) of each float32 (N, D) descriptor."""
    d2 = np.einsum("kd,kd->k", vocabulary, vocabulary)[None, :] - 2.0 * (descriptors @ vocabulary.T)
    return np.argmin(d2, axis=1)


def pyramid_size(vocabulary_size: int, levels: int) -> int:
    """Row length of a pyramid of ``levels`` above the whole frame: K (1 + 4 + ... + 4^levels)."""
    return vocabulary_size * sum(4**level for level in range(levels + 1))


def word_histogram(words: np.ndarray, xy: np.ndarray | None, vocabulary_size: int, levels: int = 0, power: float = 1.0) -> np.ndarray:
    """float64 (pyramid_size(K, levels),) histogram of int (N,) ``words``, N ≥ 1.

    Level l cuts the frame into 2^l x 2^l cells (row-major, ``xy`` float (N, 2)
    in [0, 1), needed when ``levels`` > 0) with one K-word histogram per cell;
    each level is normalised by N and weighted as in Lazebnik et al. (1/2^L for
    levels 0 and 1, doubling up to 1/2 at level L), and the row sums to 1.
    ``power`` < 1 is applied to the row before renormalising.
    """
    parts = []
    for level in range(levels + 1):
        cells = 2**level
        cell = 0 if level == 0 else (xy[:, 1] * cells).astype(np.int64) * cells + (xy[:, 0] * cells).astype(np.int64)
        counts = np.bincount(cell * vocabulary_size + words, minlength=cells * cells * vocabulary_size)
        weight = 1.0 / 2 ** (levels - max(level, 1) + 1) if levels else 1.0
        parts.append(weight * counts / len(words))
    hist = np.concatenate(parts)
    hist /= hist.sum()
    if power != 1.0:
        hist = hist**power
        hist /= hist.sum()
    return hist


class BagOfWords(TransformerMixin, BaseEstimator):
    """Descriptor lists → float64 (n_frames, vocabulary_size) word histograms.

    ``fit`` clusters at most ``max_descriptors`` training descriptors
    (sampled with ``seed``) into ``vocabulary_size`` words with
    MiniBatchKMeans. Histograms are L1-normalised; ``power`` < 1 applies a
    power (e.g. 0.5 Hellinger) before renormalising. A frame with no
    descriptors gives an all-zero row. ``pyramid_levels`` > 0: the
    descriptors carry their positions in two last columns (extractors with
    ``positions=True``) and each frame gives the spatial pyramid of
    :func:`word_histogram`, ``pyramid_size(vocabulary_size, pyramid_levels)`` values.

    Learned: ``vocabulary_`` float32 (K, D) (D without the position columns).
    """

    def __init__(
        self,
        vocabulary_size: int = 400,
        max_descriptors: int = 100_000,
        power: float = 1.0,
        pyramid_levels: int = 0,
        seed: int = 0,
        progress: bool = False,
    ):
        self.vocabulary_size = vocabulary_size
        self.max_descriptors = max_descriptors
        self.power = power
        self.pyramid_levels = pyramid_levels
        self.seed = seed
        self.progress = progress

    def _split(self, desc) -> tuple[np.ndarray, np.ndarray | None]:
        """Descriptors float32 (N, D) and positions (N, 2) (None without a pyramid)."""
        desc = np.asarray(desc, np.float32)
        if not self.pyramid_levels:
            return desc, None
        if desc.ndim != 2 or desc.shape[1] < 3:
            raise VisionError("a spatial pyramid needs keypoint positions: use an extractor with positions=True")
        return desc[:, :-2], desc[:, -2:]

    def fit(self, X, y=None):
        if int(self.pyramid_levels) < 0:
            raise VisionError(f"pyramid_levels must be 0 or more, got {self.pyramid_levels}")
        stacked = np.vstack([self._split(d)[0] for d in X if len(d)]) if any(len(d) for d in X) else None
        if stacked is None or len(stacked) < self.vocabulary_size:
            n = 0 if stacked is None else len(stacked)
            raise VisionError(
                f"{n} training descriptors cannot make {self.vocabulary_size} visual words: "
                "use more or more textured images, or a smaller vocabulary"
            )
        rng = np.random.default_rng(self.seed)
        if len(stacked) > self.max_descriptors:
            stacked = stacked[rng.choice(len(stacked), self.max_descriptors, replace=False)]
        from sklearn.cluster import MiniBatchKMeans  # training only: the stack's classifier process goes without (0.1 s)

        kmeans = MiniBatchKMeans(
            n_clusters=self.vocabulary_size, batch_size=max(1024, 3 * self.vocabulary_size), n_init=1, random_state=self.seed
        )
        with tqdm(total=1, desc=f"vocabulary of {self.vocabulary_size} words", disable=not self.progress, leave=False) as bar:
            kmeans.fit(stacked)
            bar.update()
        self.vocabulary_ = kmeans.cluster_centers_.astype(np.float32)
        return self

    def transform(self, X) -> np.ndarray:
        vocabulary = self.vocabulary_
        out = np.zeros((len(X), pyramid_size(len(vocabulary), self.pyramid_levels)))
        for row, raw in enumerate(X):
            if len(raw):
                desc, xy = self._split(raw)
                if desc.shape[1] != vocabulary.shape[1]:
                    raise VisionError(f"descriptors have {desc.shape[1]} values, the vocabulary {vocabulary.shape[1]}")
                words = nearest_word(desc, vocabulary)
                out[row] = word_histogram(words, xy, len(vocabulary), self.pyramid_levels, self.power)
        return out
