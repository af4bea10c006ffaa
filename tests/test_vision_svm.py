"""The numpy SVM against libsvm, and its calibration."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.svm import SVC

from amos.vision.svm import KernelSvm, fit_sigmoid, kernel_matrix


def _histograms(n_per_class: int, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.random((n_per_class * k, 12))
    y = np.repeat([f"c{i}" for i in range(k)], n_per_class)
    for i in range(k):
        X[y == f"c{i}", i] += 2.0
    return X / X.sum(axis=1, keepdims=True), y


@pytest.mark.parametrize("kernel", ["rbf", "chi2"])
@pytest.mark.parametrize("k", [2, 4])
def test_numpy_decision_equals_libsvm(kernel, k):
    X, y = _histograms(20, k, 0)
    test, _ = _histograms(5, k, 1)
    model = KernelSvm(kernel=kernel).fit(X, y)
    svc = SVC(kernel="precomputed", C=model.C, decision_function_shape="ovo").fit(kernel_matrix(kernel, model.gamma_, X, X), y)
    expected = svc.decision_function(kernel_matrix(kernel, model.gamma_, test, X))
    expected = -expected.reshape(-1, 1) if k == 2 else expected  # libsvm's sign: positive = first class
    assert np.allclose(model.decision_function(test), expected, atol=1e-9)


def test_probabilities_are_distributions_that_follow_the_data():
    X, y = _histograms(20, 4, 2)
    test, truth = _histograms(10, 4, 3)
    model = KernelSvm().fit(X, y)
    proba = model.predict_proba(test)
    assert proba.shape == (40, 4)
    assert np.allclose(proba.sum(axis=1), 1.0) and (proba >= 0).all()
    assert np.mean(model.predict(test) == truth) > 0.9
    noise = KernelSvm().fit(X, np.random.default_rng(0).permutation(y))
    assert noise.predict_proba(test).max(axis=1).mean() < proba.max(axis=1).mean()


def test_sigmoid_fit_recovers_a_known_sigmoid():
    rng = np.random.default_rng(0)
    f = rng.normal(0, 2, 4000)
    positive = rng.random(4000) < 1 / (1 + np.exp(-1.5 * f + 0.5))
    a, b = fit_sigmoid(f, positive)
    assert a == pytest.approx(-1.5, abs=0.2) and b == pytest.approx(0.5, abs=0.2)
