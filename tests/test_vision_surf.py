"""SURF (amos.vision.surf): what the paper promises, on scikit-image's photos and synthetic images."""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest
import skimage.data
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from amos.errors import AmosError
from amos.vision.errors import VisionError
from amos.vision.surf import Surf, SurfError, filter_size, hessian_response

THRESHOLD = 20.0  # low enough for a few hundred keypoints on every photo below


@functools.cache
def photo(name: str) -> np.ndarray:
    """A scikit-image photo as grey uint8."""
    image = getattr(skimage.data, name)()
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


@functools.cache
def warped(name: str, angle: float, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The photo rotated by ``angle`` degrees (counter-clockwise on screen) and scaled about its centre.

    Returns the warped image, the 2x3 map from original to warped pixels,
    and a mask of warped pixels that came from inside the original.
    """
    image = photo(name)
    h, w = image.shape
    size = (round(w * max(scale, 1)), round(h * max(scale, 1)))
    matrix = cv2.getRotationMatrix2D((w / 2, h / 2), angle, scale)
    matrix[:, 2] += [(size[0] - w) / 2, (size[1] - h) / 2]
    out = cv2.warpAffine(image, matrix, size, flags=cv2.INTER_LINEAR)
    valid = cv2.warpAffine(np.full((h, w), 255, np.uint8), matrix, size, flags=cv2.INTER_NEAREST)
    return out, matrix, valid


@functools.cache
def features(name: str, angle: float = 0.0, scale: float = 1.0, upright: bool = False):
    image = photo(name) if (angle, scale) == (0.0, 1.0) else warped(name, angle, scale)[0]
    return Surf(hessian_threshold=THRESHOLD, upright=upright).detect_and_compute(image)


def transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points[:, :2] @ matrix[:, :2].T + matrix[:, 2]


def well_inside(points: np.ndarray, valid: np.ndarray, margin: int = 20) -> np.ndarray:
    """Which points lie at least ``margin`` pixels inside the valid part of the warped image."""
    eroded = cv2.erode(valid, np.ones((2 * margin + 1, 2 * margin + 1), np.uint8))
    x, y = np.rint(points[:, 0]).astype(int), np.rint(points[:, 1]).astype(int)
    ok = (x >= 0) & (y >= 0) & (x < valid.shape[1]) & (y < valid.shape[0])
    ok[ok] = eroded[y[ok], x[ok]] > 0
    return ok


def repeatability(kps: np.ndarray, found: np.ndarray, matrix: np.ndarray, valid: np.ndarray, scale: float) -> float:
    """Fraction of keypoints whose mapped position has a detection within 2.5 px (x scale) and 1.5x in scale."""
    mapped = transform(kps, matrix)
    ok = well_inside(mapped, valid)
    mapped, sigma = mapped[ok], kps[ok, 2] * scale
    near = np.linalg.norm(mapped[:, None, :] - found[None, :, :2], axis=2) < 2.5 * scale
    same_scale = np.abs(np.log(found[None, :, 2] / sigma[:, None])) < np.log(1.5)
    return float((near & same_scale).any(axis=1).mean())


def ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour matches a -> b passing Lowe's ratio test: index arrays (query, train)."""
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(desc_a, desc_b, k=2)
    good = [m for m, n in pairs if m.distance < ratio * n.distance]
    return np.array([m.queryIdx for m in good], int), np.array([m.trainIdx for m in good], int)


def correct_matches(kps_a, desc_a, kps_b, desc_b, matrix, scale) -> tuple[int, int]:
    """(matches, geometrically correct matches: mapped position within 3 px x scale)."""
    query, train = ratio_matches(desc_a, desc_b)
    error = np.linalg.norm(transform(kps_a[query], matrix) - kps_b[train, :2], axis=1)
    return len(query), int((error < 3 * scale).sum())


def blob(cx: float, cy: float, sigma: float, shape=(200, 240)) -> np.ndarray:
    """Float image in [0, 1] with one bright Gaussian blob."""
    y, x = np.mgrid[: shape[0], : shape[1]]
    return 0.2 + 0.6 * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sigma**2))


def brute_force_hessian(image: np.ndarray, size: int, y: int, x: int) -> float:
    """The box-filter determinant at one pixel, from explicit +1/-2/+1 and +-1 kernels."""
    lobe, r = size // 3, (size - 1) // 2
    kxx = np.zeros((size, size))
    for dy in range(-(lobe - 1), lobe):
        for dx in range(-r, r + 1):
            kxx[dy + r, dx + r] = -2.0 if abs(dx) <= lobe // 2 else 1.0
    kxy = np.zeros((size, size))
    for dy in range(-lobe, lobe + 1):
        for dx in range(-lobe, lobe + 1):
            if dx and dy:
                kxy[dy + r, dx + r] = 1.0 if dx * dy > 0 else -1.0
    patch = image[y - r : y + r + 1, x - r : x + r + 1].astype(np.float64)
    area = size * size
    dxx, dyy, dxy = (patch * kxx).sum() / area, (patch * kxx.T).sum() / area, (patch * kxy).sum() / area
    return dxx * dyy - 0.81 * dxy**2


# --- box-filter Hessian --------------------------------------------------------------------------


@pytest.mark.parametrize(("size", "step"), [(9, 1), (15, 1), (21, 1), (27, 2), (51, 4), (99, 8)])
def test_hessian_matches_brute_force(size, step):
    image = photo("camera")
    response = hessian_response(image, size, step)
    r = (size - 1) // 2
    rng = np.random.default_rng(size)
    for _ in range(5):
        y = step * rng.integers(-(-r // step), (image.shape[0] - 1 - r) // step + 1)
        x = step * rng.integers(-(-r // step), (image.shape[1] - 1 - r) // step + 1)
        assert response[y // step, x // step] == pytest.approx(brute_force_hessian(image, size, y, x), rel=1e-4, abs=1e-4)
    assert response[0, 0] == 0.0  # the filter does not fit at the corner


def test_filter_sizes_follow_the_paper():
    assert [filter_size(0, i) for i in range(4)] == [9, 15, 21, 27]
    assert [filter_size(1, i) for i in range(4)] == [15, 27, 39, 51]
    assert [filter_size(2, i) for i in range(4)] == [27, 51, 75, 99]


@pytest.mark.parametrize(("size", "step"), [(8, 1), (10, 1), (12, 1), (6, 1), (9, 0)])
def test_hessian_response_rejects_bad_filters(size, step):
    with pytest.raises(SurfError):
        hessian_response(photo("camera"), size, step)


# --- sub-pixel and sub-scale refinement ----------------------------------------------------------


@pytest.mark.parametrize("sigma", [3.0, 8.0])
@pytest.mark.parametrize(("cx", "cy"), [(120.3, 90.7), (119.5, 100.25), (121.6, 99.3)])
def test_refinement_finds_a_blob_centre(sigma, cx, cy):
    kps = Surf(hessian_threshold=1.0).detect(blob(cx, cy, sigma))
    assert len(kps) >= 1
    error = np.hypot(kps[0, 0] - cx, kps[0, 1] - cy)
    # the sampling grid (step 1 for sigma 3, step 2 for sigma 8) alone is off by 0.3 to 1.2 px here
    step = 1 if sigma < 5 else 2
    grid_error = np.hypot(cx - step * round(cx / step), cy - step * round(cy / step))
    assert grid_error > 0.25
    assert error < 0.1


def test_refined_scale_is_proportional_to_blob_size():
    sigmas = np.array([3.0, 4.0, 6.0, 8.0, 12.0])
    found = np.array([Surf(hessian_threshold=1.0).detect(blob(120.4, 99.6, s))[0, 2] for s in sigmas])
    ratio = found / sigmas
    # box filters peak at about 0.7 of a Gaussian blob's sigma (scale s = 1.2 * size / 9 as in the paper);
    # without sub-scale interpolation the ratio would jump between filter sizes (15% steps and more)
    assert 0.55 < ratio.mean() < 0.85
    assert ratio.max() / ratio.min() < 1.08


# --- invariance: repeatability, matching, orientation --------------------------------------------


@pytest.mark.parametrize("name", ["camera", "astronaut", "gravel"])
@pytest.mark.parametrize(("angle", "scale"), [(30.0, 1.0), (0.0, 1.5)])
def test_keypoints_repeat_far_above_chance(name, angle, scale):
    kps, _ = features(name)
    found, _ = features(name, angle, scale)
    _, matrix, valid = warped(name, angle, scale)
    rate = repeatability(kps, found, matrix, valid, scale)
    rng = np.random.default_rng(1)
    shuffled = kps.copy()
    shuffled[:, 0] = rng.uniform(0, photo(name).shape[1], len(kps))
    shuffled[:, 1] = rng.uniform(0, photo(name).shape[0], len(kps))
    chance = repeatability(shuffled, found, matrix, valid, scale)
    assert len(kps) > 300
    assert rate > 0.5
    assert rate > 3 * chance


@pytest.mark.parametrize("name", ["camera", "astronaut", "gravel"])
@pytest.mark.parametrize(("angle", "scale"), [(30.0, 1.0), (0.0, 1.5), (30.0, 1.5)])
def test_descriptors_match_across_rotation_and_scale(name, angle, scale):
    kps_a, desc_a = features(name)
    kps_b, desc_b = features(name, angle, scale)
    matrix = warped(name, angle, scale)[1]
    matches, correct = correct_matches(kps_a, desc_a, kps_b, desc_b, matrix, scale)
    assert correct > 100
    assert correct / matches > 0.5


@pytest.mark.parametrize(("first", "second"), [("camera", "astronaut"), ("gravel", "grass"), ("astronaut", "brick")])
def test_unrelated_images_give_few_correct_matches(first, second):
    """A case that must not pass: the same transform, but descriptors of a different picture."""
    kps_a, desc_a = features(first)
    kps_b, desc_b = features(second, 30.0, 1.0)
    matrix = warped(second, 30.0, 1.0)[1]
    matches, correct = correct_matches(kps_a, desc_a, kps_b, desc_b, matrix, 1.0)
    assert correct <= max(5, 0.05 * matches)


def angle_error(kps_a, desc_a, kps_b, desc_b, matrix) -> np.ndarray:
    """Orientation change minus the transform's rotation (degrees, -180..180) over correct matches."""
    query, train = ratio_matches(desc_a, desc_b)
    ok = np.linalg.norm(transform(kps_a[query], matrix) - kps_b[train, :2], axis=1) < 3
    rotation = np.degrees(np.arctan2(matrix[1, 0], matrix[0, 0]))
    change = np.degrees(kps_b[train[ok], 3] - kps_a[query[ok], 3]) - rotation
    return (change + 180) % 360 - 180


@pytest.mark.parametrize("name", ["camera", "gravel"])
def test_orientation_turns_with_the_image(name):
    error = angle_error(*features(name), *features(name, 30.0, 1.0), warped(name, 30.0, 1.0)[1])
    assert len(error) > 100
    assert abs(np.median(error)) < 3
    assert (np.abs(error) < 10).mean() > 0.8


def test_orientation_of_an_exact_quarter_turn():
    image = photo("camera")
    kps_a, desc_a = Surf(THRESHOLD).detect_and_compute(image)
    kps_b, desc_b = Surf(THRESHOLD).detect_and_compute(np.ascontiguousarray(np.rot90(image)))
    h, w = image.shape
    matrix = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, w - 1.0]])  # np.rot90: (x, y) -> (y, w - 1 - x)
    error = angle_error(kps_a, desc_a, kps_b, desc_b, matrix)
    assert len(error) > 0.5 * len(kps_a)
    assert abs(np.median(error)) < 2
    assert (np.abs(error) < 10).mean() > 0.85


def test_upright_keeps_orientation_zero_and_does_not_rotate():
    kps, _ = features("camera", upright=True)
    assert len(kps) > 300 and np.all(kps[:, 3] == 0)
    rotated, _ = features("camera", 30.0, 1.0, upright=True)
    assert np.all(rotated[:, 3] == 0)


@pytest.mark.parametrize("name", ["camera", "gravel"])
def test_upright_matches_under_scale_but_not_under_rotation(name):
    """U-SURF gives up rotation invariance: at 30 degrees its matches must fail, under scaling they must not."""
    kps_a, desc_a = features(name, upright=True)
    for (angle, scale), wanted in (((0.0, 1.5), True), ((30.0, 1.0), False)):
        kps_b, desc_b = features(name, angle, scale, upright=True)
        matches, correct = correct_matches(kps_a, desc_a, kps_b, desc_b, warped(name, angle, scale)[1], scale)
        assert (correct > 100 and correct / matches > 0.5) is wanted


# --- frames of any layout -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((360, 640), np.uint8),
        np.full((360, 640, 3), 128, np.uint8),
        np.full((224, 224, 3), 0.5, np.float32),
        np.ones((224, 224), np.float64),
        np.full((10, 10), 7, np.uint8),
        np.zeros((1, 1), np.uint8),
    ],
    ids=["grey-640x360", "bgr-640x360", "float-bgr-224", "float-grey-224", "tiny", "one-pixel"],
)
@pytest.mark.parametrize("upright", [False, True])
def test_blank_frames_give_no_keypoints(frame, upright):
    surf = Surf(hessian_threshold=0.0, upright=upright)
    kps, desc = surf.detect_and_compute(frame)
    assert kps.shape == (0, 5) and kps.dtype == np.float32
    assert desc.shape == (0, 64) and desc.dtype == np.float32
    assert surf.detect(frame).shape == (0, 5)
    assert surf.describe(frame, kps).shape == (0, 64)


def test_colour_and_float_frames_match_grey():
    bgr = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    surf = Surf(THRESHOLD)
    kps, desc = surf.detect_and_compute(grey)
    for frame in (bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA), grey[:, :, None], grey / 255.0, (grey / 255.0).astype(np.float32)):
        other_kps, other_desc = surf.detect_and_compute(frame)
        np.testing.assert_array_equal(other_kps, kps)
        np.testing.assert_array_equal(other_desc, desc)


@pytest.mark.parametrize("shape", [(360, 640), (224, 224), (360, 640, 3), (224, 224, 3)])
def test_frames_of_the_robot_sizes(shape):
    image = photo("gravel")
    frame = cv2.resize(image, shape[1::-1])
    if len(shape) == 3:
        frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    kps, desc = Surf(THRESHOLD).detect_and_compute(frame)
    assert len(kps) > 50
    assert (kps[:, 0] >= 0).all() and (kps[:, 0] <= shape[1] - 1).all()
    assert (kps[:, 1] >= 0).all() and (kps[:, 1] <= shape[0] - 1).all()
    assert desc.shape == (len(kps), 64)


def test_output_contract():
    kps, desc = features("astronaut")
    assert kps.dtype == np.float32 and desc.dtype == np.float32
    assert np.all(np.diff(kps[:, 4]) <= 0)  # strongest first
    assert np.all(kps[:, 4] > THRESHOLD)
    assert np.all(kps[:, 2] >= 1.0)
    assert np.all(np.abs(kps[:, 3]) <= np.pi + 1e-6)
    np.testing.assert_allclose(np.linalg.norm(desc, axis=1), 1.0, rtol=1e-5)
    assert len(np.unique(kps[:, 3])) > 100  # orientations are really computed


def test_describe_agrees_with_detect_and_compute():
    image = photo("brick")
    surf = Surf(THRESHOLD)
    kps, desc = surf.detect_and_compute(image)
    np.testing.assert_array_equal(surf.detect(image), kps)
    np.testing.assert_allclose(surf.describe(image, kps), desc, atol=1e-6)
    np.testing.assert_allclose(surf.describe(image, kps[::-1]), desc[::-1], atol=1e-6)


def test_higher_threshold_keeps_the_stronger_subset():
    image = photo("grass")
    low, high = Surf(20.0).detect(image), Surf(200.0).detect(image)
    assert 0 < len(high) < len(low)
    rows = {tuple(row) for row in low}
    assert all(tuple(row) in rows for row in high)
    # the threshold applies before interpolation, which moves responses by a few percent at most
    strong = {tuple(row) for row in low[low[:, 4] > 220.0]}
    assert strong <= {tuple(row) for row in high}


@pytest.mark.parametrize("cap", [1, 50, 400])
def test_max_keypoints_keeps_the_strongest(cap):
    image = photo("grass")
    every_kps, every_desc = Surf(THRESHOLD).detect_and_compute(image)
    kps, desc = Surf(THRESHOLD, max_keypoints=cap).detect_and_compute(image)
    assert len(every_kps) > cap
    np.testing.assert_array_equal(kps, every_kps[:cap])
    np.testing.assert_allclose(desc, every_desc[:cap], atol=1e-6)


# --- errors ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [
        [[0, 1], [2, 3]],
        np.zeros((0, 10), np.uint8),
        np.zeros((10, 10, 2), np.uint8),
        np.zeros((2, 10, 10, 3), np.uint8),
        np.zeros((10, 10), np.int64),
        np.full((10, 10), np.nan),
        np.full((10, 10), 200.0),
    ],
    ids=["list", "empty", "two-channels", "4d", "int64", "nan", "float-0-255"],
)
def test_bad_frames_raise_surf_error(frame):
    with pytest.raises(SurfError):
        Surf().detect(frame)


@pytest.mark.parametrize(
    "kwargs",
    [{"hessian_threshold": -1.0}, {"hessian_threshold": float("nan")}, {"n_octaves": 0}, {"n_scales": 2}, {"max_keypoints": 0}],
)
def test_bad_parameters_raise_surf_error(kwargs):
    with pytest.raises(SurfError):
        Surf(**kwargs)


@pytest.mark.parametrize(
    "keypoints",
    [
        np.zeros((3, 4), np.float32),
        np.zeros(5, np.float32),
        np.array([[1.0, 1.0, 0.0, 0.0, 1.0]]),
        np.array([[np.nan, 1, 2, 0, 1]]),
        np.array([[600.0, 10, 2, 0, 1]]),
        np.array([[10.0, -3, 2, 0, 1]]),
        np.array([[10.0, 10, 1e6, 0, 1]]),
    ],
    ids=["four-columns", "one-dimensional", "zero-scale", "nan", "right-of-image", "above-image", "huge-scale"],
)
def test_bad_keypoints_raise_surf_error(keypoints):
    with pytest.raises(SurfError):
        Surf().describe(photo("camera"), keypoints)


def test_error_belongs_to_the_vision_layer():
    assert issubclass(SurfError, VisionError) and issubclass(SurfError, AmosError)


@settings(max_examples=25, deadline=None)
@given(
    arrays(np.uint8, st.tuples(st.integers(1, 80), st.integers(1, 80)), elements=st.integers(0, 255)),
    st.booleans(),
)
def test_any_small_frame_gives_well_formed_output(frame, upright):
    kps, desc = Surf(hessian_threshold=5.0, upright=upright).detect_and_compute(frame)
    assert kps.shape == (len(kps), 5) and desc.shape == (len(kps), 64)
    assert np.isfinite(kps).all() and np.isfinite(desc).all()
    if len(kps):
        np.testing.assert_allclose(np.linalg.norm(desc, axis=1), 1.0, rtol=1e-5)
