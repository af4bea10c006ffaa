"""A kernel SVM (RBF or χ²) whose predictions are plain numpy over learned arrays.

Training uses scikit-learn's ``SVC`` (libsvm) on a precomputed kernel and
fits a Platt sigmoid per class pair on out-of-fold decision values (folds
are contiguous in file order, so neighbouring video frames do not make the
sigmoids over-confident), as libsvm's ``-b 1`` does. Afterwards only arrays
are kept — support vectors, dual coefficients, intercepts, sigmoid
parameters — and prediction is numpy: libsvm's one-vs-one decision and its
pairwise probability coupling, so a model loaded from arrays predicts
exactly what the trained one did.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from scipy.optimize import minimize
from sklearn.metrics.pairwise import chi2_kernel
from sklearn.model_selection import StratifiedKFold
from sklearn.svm import SVC
from tqdm.auto import tqdm

from amos.vision.errors import VisionError
from amos.vision.options import KERNELS


def kernel_matrix(kernel: str, gamma: float, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """float64 (n_X, n_Y): exp(-gamma·‖x-y‖²) or exp(-gamma·Σ (x-y)²/(x+y)) (0/0 terms count 0)."""
    if kernel == "rbf":
        d = np.einsum("ij,ij->i", X, X)[:, None] + np.einsum("ij,ij->i", Y, Y)[None, :] - 2.0 * (X @ Y.T)
        return np.exp(-gamma * np.maximum(d, 0.0))
    if kernel == "chi2":
        if (X < 0).any() or (Y < 0).any():
            raise VisionError("the chi2 kernel needs non-negative features (histograms)")
        return chi2_kernel(X, Y, gamma=gamma)
    raise VisionError(f"unknown kernel {kernel!r}; use one of {', '.join(KERNELS)}")


def fit_sigmoid(values: np.ndarray, positive: np.ndarray) -> tuple[float, float]:
    """Platt's (A, B) with P(positive | f) = 1 / (1 + exp(A·f + B)), float64 (n,) values, bool (n,)."""
    n_pos = int(positive.sum())
    n_neg = len(positive) - n_pos
    target = np.where(positive, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))

    def loss(ab: np.ndarray) -> tuple[float, np.ndarray]:
        z = ab[0] * values + ab[1]
        # -log-likelihood of target under p = sigmoid(-z), written stably
        nll = np.sum(np.logaddexp(0.0, z) - (1.0 - target) * z)
        dz = 0.5 * (1.0 + np.tanh(0.5 * z)) - (1.0 - target)
        return float(nll), np.array([np.sum(dz * values), np.sum(dz)])

    start = np.array([0.0, np.log((n_neg + 1.0) / (n_pos + 1.0))])
    result = minimize(loss, start, jac=True, method="L-BFGS-B")
    return float(result.x[0]), float(result.x[1])


def _pairwise_coupling(r: np.ndarray) -> np.ndarray:
    """libsvm's multiclass_probability: class probabilities (k,) from pairwise r (k, k)."""
    k = len(r)
    Q = -r.T * r
    np.fill_diagonal(Q, 0.0)
    np.fill_diagonal(Q, np.sum(r.T**2, axis=1) - np.diag(r) ** 2)
    p = np.full(k, 1.0 / k)
    eps = 0.005 / k
    for _ in range(max(100, k)):
        Qp = Q @ p
        pQp = p @ Qp
        if np.max(np.abs(Qp - pQp)) < eps:
            break
        for t in range(k):
            diff = (-Qp[t] + pQp) / Q[t, t]
            p[t] += diff
            pQp = (pQp + diff * (diff * Q[t, t] + 2 * Qp[t])) / (1 + diff) ** 2
            Qp = (Qp + diff * Q[t, :]) / (1 + diff)
            p /= 1 + diff
    return p


def _libsvm_decision(svc: SVC, K: np.ndarray) -> np.ndarray:
    """One-vs-one values (n, pairs), positive for the pair's first class (libsvm's sign)."""
    dec = svc.decision_function(K)
    return -dec.reshape(-1, 1) if dec.ndim == 1 else dec


class KernelSvm(ClassifierMixin, BaseEstimator):
    """Multi-class SVM with per-class probabilities.

    ``gamma=None`` picks 1 / mean pairwise distance of the training rows
    (squared Euclidean for rbf, χ² for chi2). Learned: ``classes_`` (k,),
    ``support_vectors_`` float64 (n_sv, d), ``n_support_`` int64 (k,),
    ``dual_coef_`` float64 (k-1, n_sv), ``intercept_`` float64 (k(k-1)/2,),
    ``prob_a_``/``prob_b_`` float64 (k(k-1)/2,), ``gamma_`` float.
    """

    def __init__(self, kernel: str = "chi2", C: float = 10.0, gamma: float | None = None, seed: int = 0, progress: bool = False):
        self.kernel = kernel
        self.C = C
        self.gamma = gamma
        self.seed = seed
        self.progress = progress

    def fit(self, X, y):
        X = np.asarray(X, np.float64)
        y = np.asarray(y)
        if len(np.unique(y)) < 2:
            raise VisionError("training needs images of at least two classes")
        if self.gamma is None:
            rows = X[np.random.default_rng(self.seed).choice(len(X), min(len(X), 500), replace=False)]
            dist = -np.log(np.maximum(kernel_matrix(self.kernel, 1.0, rows, rows), 1e-300))
            mean = dist[np.triu_indices(len(rows), 1)].mean()
            self.gamma_ = float(1.0 / mean) if mean > 0 else 1.0
        else:
            self.gamma_ = float(self.gamma)
        K = kernel_matrix(self.kernel, self.gamma_, X, X)
        svc = SVC(kernel="precomputed", C=self.C, decision_function_shape="ovo").fit(K, y)
        self.classes_ = svc.classes_
        self.support_vectors_ = X[svc.support_]
        self.n_support_ = svc.n_support_.astype(np.int64)
        # scikit-learn negates libsvm's binary coefficients; keep libsvm's sign throughout
        sign = -1.0 if len(self.classes_) == 2 else 1.0
        self.dual_coef_ = sign * svc.dual_coef_.astype(np.float64)
        self.intercept_ = sign * svc.intercept_.astype(np.float64)
        self.prob_a_, self.prob_b_ = self._calibrate(K, y)
        return self

    def _calibrate(self, K: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-pair sigmoids on out-of-fold one-vs-one decision values (contiguous folds)."""
        n_splits = min(5, int(np.min(np.unique(y, return_counts=True)[1])))
        k = len(self.classes_)
        oof = np.zeros((len(y), k * (k - 1) // 2))
        if n_splits >= 2:
            folds = StratifiedKFold(n_splits=n_splits).split(K, y)
            for train, test in tqdm(list(folds), desc="SVM calibration folds", disable=not self.progress, leave=False):
                fold = SVC(kernel="precomputed", C=self.C, decision_function_shape="ovo")
                fold.fit(K[np.ix_(train, train)], y[train])
                oof[test] = _libsvm_decision(fold, K[np.ix_(test, train)])
        else:  # one image of some class: fall back to in-sample values
            oof = _libsvm_decision(SVC(kernel="precomputed", C=self.C, decision_function_shape="ovo").fit(K, y), K)
        a = np.empty(oof.shape[1])
        b = np.empty(oof.shape[1])
        p = 0
        for i in range(k):
            for j in range(i + 1, k):
                pair = (y == self.classes_[i]) | (y == self.classes_[j])
                a[p], b[p] = fit_sigmoid(oof[pair, p], y[pair] == self.classes_[i])
                p += 1
        return a, b

    def decision_function(self, X) -> np.ndarray:
        """float64 (n, k(k-1)/2) one-vs-one values; positive favours the first class of the pair."""
        K = kernel_matrix(self.kernel, self.gamma_, np.asarray(X, np.float64), self.support_vectors_)
        k = len(self.classes_)
        start = np.concatenate([[0], np.cumsum(self.n_support_)])
        out = np.empty((len(K), k * (k - 1) // 2))
        p = 0
        for i in range(k):
            for j in range(i + 1, k):
                si, sj = slice(start[i], start[i + 1]), slice(start[j], start[j + 1])
                out[:, p] = K[:, si] @ self.dual_coef_[j - 1, si] + K[:, sj] @ self.dual_coef_[i, sj] + self.intercept_[p]
                p += 1
        return out

    def predict_proba(self, X) -> np.ndarray:
        """float64 (n, k) class probabilities, columns in ``classes_`` order."""
        dec = self.decision_function(X)
        k = len(self.classes_)
        f = dec * self.prob_a_ + self.prob_b_
        pair = np.where(f >= 0, np.exp(-np.abs(f)) / (1 + np.exp(-np.abs(f))), 1 / (1 + np.exp(-np.abs(f))))
        pair = np.clip(pair, 1e-7, 1 - 1e-7)
        iu = np.triu_indices(k, 1)
        out = np.empty((len(dec), k))
        for row in range(len(dec)):
            r = np.zeros((k, k))
            r[iu] = pair[row]
            r[iu[1], iu[0]] = 1 - pair[row]
            out[row] = _pairwise_coupling(r)
        return out

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]
