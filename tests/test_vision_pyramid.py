"""Spatial pyramid word histograms and dense SIFT: layout a plain bag of words cannot see, model files."""

from __future__ import annotations

import io
import json

import cv2
import numpy as np
import pytest
import skimage.data

from amos.vision import ModelFormatError, TerrainClassifier, VisionError, build_pipeline, load_model
from amos.vision.encoding import pyramid_size, word_histogram
from amos.vision.features import DENSE_BIN_WIDTHS, SiftFeatures, SurfFeatures
from amos.vision.modelfile import _digest


def _texture(rng, sigma: float, size: int = 64) -> np.ndarray:
    """Isotropic noise smoothed over ``sigma`` px, uint8 (size, size): the same statistics mirrored or turned."""
    noise = cv2.GaussianBlur(rng.standard_normal((size, size)).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _quadrants(n: int, seed: int) -> tuple[list[np.ndarray], list[str]]:
    """128x128 frames of fine (F) and coarse (C) noise in quadrants, [F C; C F] ("fine-first")
    or [C F; F C] ("coarse-first"): one is the other turned by 90 degrees, so both have the same
    textures and the same seams, and a rotation-invariant bag of words sees the same distribution."""
    rng = np.random.default_rng(seed)
    images, labels = [], []
    for i in range(n):
        fine, coarse = _texture(rng, 1.5), _texture(rng, 4.0)
        fine2, coarse2 = _texture(rng, 1.5), _texture(rng, 4.0)
        if i % 2 == 0:
            images.append(np.block([[fine, coarse], [coarse2, fine2]]))
            labels.append("fine-first")
        else:
            images.append(np.block([[coarse, fine], [fine2, coarse2]]))
            labels.append("coarse-first")
    return images, labels


@pytest.fixture(scope="module")
def quadrants():
    return _quadrants(40, seed=1), _quadrants(40, seed=2)


SMALL = {"vocabulary_size": 16, "blur_augment": 0}


@pytest.fixture(scope="module")
def pyramid_model(quadrants):
    (images, labels), _ = quadrants
    return TerrainClassifier(pyramid_levels=1, **SMALL).fit(images, labels)


@pytest.fixture(scope="module")
def dense_model(quadrants):
    (images, labels), _ = quadrants
    return TerrainClassifier(pyramid_levels=1, dense_step=12, **SMALL).fit(images[:16], labels[:16])


def test_pyramid_tells_swapped_halves_apart_and_a_plain_histogram_cannot(quadrants, pyramid_model):
    (images, labels), (test_images, test_labels) = quadrants
    plain = TerrainClassifier(pyramid_levels=0, **SMALL).fit(images, labels)
    assert np.mean(pyramid_model.predict(test_images) == np.array(test_labels)) >= 0.9
    assert np.mean(plain.predict(test_images) == np.array(test_labels)) <= 0.75


def test_word_histogram_levels_and_weights():
    words = np.array([0, 1, 0, 1])
    left_right = np.array([[0.1, 0.5], [0.9, 0.5], [0.2, 0.5], [0.8, 0.5]])  # word 0 left, word 1 right
    swapped = left_right[[1, 0, 3, 2]]
    assert np.array_equal(word_histogram(words, left_right, 2), word_histogram(words, swapped, 2))
    a, b = word_histogram(words, left_right, 2, levels=1), word_histogram(words, swapped, 2, levels=1)
    assert a.shape == (pyramid_size(2, 1),) == (10,) and not np.allclose(a, b)
    assert np.isclose(a.sum(), 1.0) and np.allclose(a[:2], [0.25, 0.25])  # level 0 weighs 1/2
    # level 1, row-major cells (top-left, top-right, bottom-left, bottom-right); y = 0.5 is the bottom row
    assert np.allclose(a[2:], [0, 0, 0, 0, 0.25, 0, 0, 0.25])
    deep = word_histogram(words, left_right, 2, levels=2)
    assert deep.shape == (42,) and np.isclose(deep.sum(), 1.0)
    assert np.isclose(deep[:2].sum(), 0.25) and np.isclose(deep[2:10].sum(), 0.25) and np.isclose(deep[10:].sum(), 0.5)


def test_dense_sift_grid_and_positions():
    frame = skimage.data.brick()[:96, :160]
    plain = SiftFeatures(dense_step=16).extract(frame)
    located = SiftFeatures(dense_step=16, positions=True).extract(frame)
    expected = sum(len(range(2 * w, 96 - 2 * w + 1, 16)) * len(range(2 * w, 160 - 2 * w + 1, 16)) for w in DENSE_BIN_WIDTHS)
    assert plain.shape == (expected, 128) and located.shape == (expected, 130)
    assert np.array_equal(located[:, :128], plain)
    assert located[:, 128:].min() > 0.0 and located[:, 128:].max() < 1.0
    surf = SurfFeatures(positions=True).extract(frame)
    assert surf.shape[1] == 66 and surf[:, 64:].min() >= 0.0 and surf[:, 64:].max() < 1.0


@pytest.mark.parametrize(
    "params",
    [{"pyramid_levels": -1}, {"pyramid_levels": 4}, {"pyramid_levels": 1.5}, {"dense_step": 0}, {"features": "surf", "dense_step": 8}],
)
def test_bad_pyramid_or_dense_settings_are_vision_errors(params):
    with pytest.raises(VisionError):
        build_pipeline(**params)


def test_pyramid_model_round_trip(dense_model, quadrants, tmp_path):
    _, (test_images, _) = quadrants
    path = tmp_path / "pyramid.npz"
    dense_model.save(path)
    loaded = load_model(path)
    assert loaded.pyramid_levels == 1 and loaded.dense_step == 12
    assert loaded.get_params() == dense_model.get_params()
    assert np.array_equal(loaded.predict_proba(test_images), dense_model.predict_proba(test_images))
    with np.load(path, allow_pickle=False) as archive:
        assert archive["vocabulary"].shape == (16, 128)
        assert archive["support_vectors"].shape[1] == pyramid_size(16, 1) == 80


def _rewrite_signed(path, change):
    """Edit a model's metadata and re-sign it, as a writer with a different idea of the format would."""
    with np.load(path, allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    meta = json.loads(str(arrays.pop("metadata")[()]))
    meta.pop("digest")
    change(meta)
    meta["digest"] = _digest(meta, arrays)
    buffer = io.BytesIO()
    np.savez(buffer, metadata=np.array(json.dumps(meta)), **arrays)
    path.write_bytes(buffer.getvalue())


def test_pyramid_depth_must_match_the_support_vectors(pyramid_model, tmp_path):
    path = tmp_path / "pyramid.npz"
    pyramid_model.save(path)
    _rewrite_signed(path, lambda meta: meta["params"].update(pyramid_levels=0))
    with pytest.raises(ModelFormatError, match="support vectors do not match"):
        load_model(path)


def test_unsigned_pyramid_edit_is_refused(pyramid_model, tmp_path):
    path = tmp_path / "pyramid.npz"
    pyramid_model.save(path)
    with np.load(path, allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    meta = json.loads(str(arrays["metadata"][()]))
    meta["params"]["pyramid_levels"] = 2
    arrays["metadata"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    with pytest.raises(ModelFormatError, match="integrity"):
        load_model(path)


def test_format_versions(quadrants, tmp_path):
    (images, labels), (test_images, _) = quadrants
    plain = TerrainClassifier(vocabulary_size=16, blur_augment=0).fit(images[:16], labels[:16])
    path = tmp_path / "plain.npz"
    plain.save(path)

    def as_version_1(meta):  # version 1 files knew neither parameter
        meta["version"] = 1
        del meta["params"]["pyramid_levels"], meta["params"]["dense_step"]

    _rewrite_signed(path, as_version_1)
    old = load_model(path)
    assert old.pyramid_levels == 0 and old.dense_step is None
    assert np.array_equal(old.predict_proba(test_images), plain.predict_proba(test_images))
    _rewrite_signed(path, lambda meta: meta.update(version=3))
    with pytest.raises(ModelFormatError, match="version 3"):
        load_model(path)
