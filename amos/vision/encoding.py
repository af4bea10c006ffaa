"""Bag of visual words: a k-means vocabulary and normalised word histograms."""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.cluster import MiniBatchKMeans
from tqdm.auto import tqdm

from amos.vision.errors import VisionError


def nearest_word(descriptors: np.ndarray, vocabulary: np.ndarray) -> np.ndarray:
    """Index (int64 (N,)) of the nearest word (float32 (K, D)) of each float32 (N, D) descriptor."""
    d2 = np.einsum("kd,kd->k", vocabulary, vocabulary)[None, :] - 2.0 * (descriptors @ vocabulary.T)
    return np.argmin(d2, axis=1)


class BagOfWords(TransformerMixin, BaseEstimator):
    """Descriptor lists → float64 (n_frames, vocabulary_size) word histograms.

    ``fit`` clusters at most ``max_descriptors`` training descriptors
    (sampled with ``seed``) into ``vocabulary_size`` words with
    MiniBatchKMeans. Histograms are L1-normalised; ``power`` < 1 applies a
    power (e.g. 0.5 Hellinger) before renormalising. A frame with no
    descriptors gives an all-zero row.

    Learned: ``vocabulary_`` float32 (K, D).
    """

    def __init__(
        self,
        vocabulary_size: int = 400,
        max_descriptors: int = 100_000,
        power: float = 1.0,
        seed: int = 0,
        progress: bool = False,
    ):
        self.vocabulary_size = vocabulary_size
        self.max_descriptors = max_descriptors
        self.power = power
        self.seed = seed
        self.progress = progress

    def fit(self, X, y=None):
        stacked = np.vstack([np.asarray(d, np.float32) for d in X if len(d)]) if any(len(d) for d in X) else None
        if stacked is None or len(stacked) < self.vocabulary_size:
            n = 0 if stacked is None else len(stacked)
            raise VisionError(
                f"{n} training descriptors cannot make {self.vocabulary_size} visual words: "
                "use more or more textured images, or a smaller vocabulary"
            )
        rng = np.random.default_rng(self.seed)
        if len(stacked) > self.max_descriptors:
            stacked = stacked[rng.choice(len(stacked), self.max_descriptors, replace=False)]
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
        out = np.zeros((len(X), len(vocabulary)))
        for row, desc in enumerate(X):
            if len(desc):
                if desc.shape[1] != vocabulary.shape[1]:
                    raise VisionError(f"descriptors have {desc.shape[1]} values, the vocabulary {vocabulary.shape[1]}")
                counts = np.bincount(nearest_word(np.asarray(desc, np.float32), vocabulary), minlength=len(vocabulary))
                hist = counts / counts.sum()
                if self.power != 1.0:
                    hist = hist**self.power
                    hist /= hist.sum()
                out[row] = hist
        return out
