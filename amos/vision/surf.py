"""SURF (Bay et al., "Speeded-Up Robust Features", CVIU 2008), vectorised with numpy and OpenCV.

No packaged OpenCV build carries SURF (it is patented code in the non-free
contrib module), so it is implemented here:

* integral image (``cv2.integral``, exact int32 sums of the uint8 grey frame);
* box-filter approximation of the Hessian determinant,
  ``det = Dxx Dyy - (0.9 Dxy)^2`` with each response divided by the filter
  area, over octaves and scales (filter sizes 9, 15, 21, 27 | 15, 27, 39, 51 |
  ...; sampling step 2**octave), each layer a handful of strided slices of the
  integral image;
* 3x3x3 non-maximum suppression (``cv2.dilate`` per layer, max over adjacent
  layers) and a response threshold;
* sub-pixel / sub-scale refinement by fitting a 3-D quadratic (batched solve);
* dominant orientation: Haar responses of size 4s sampled at step s within 6s,
  Gaussian weighted (sigma 2s), summed in a sliding pi/3 window;
* the 64-value descriptor: a 20s window along the orientation, 4x4 subregions
  of 5x5 samples, each giving sum dx, sum dy, sum |dx|, sum |dy| of Haar
  responses of size 2s (Gaussian weighted, sigma 3.3s), unit-normalised;
* U-SURF (``upright=True``): orientation fixed at 0, no rotation invariance.

Haar responses are taken in the keypoint's rotated frame: a 21x21 grid of box
means (side s, spacing s) is sampled along the orientation from the integral
image of the replicate-padded frame, and dx, dy are 2x2 differences of that
grid. All keypoints of a frame are handled at once with fancy indexing.

Intensities are on a 0..255 scale, so ``hessian_threshold`` has the units of
OpenCV's ``xfeatures2d.SURF_create``.
"""

from __future__ import annotations

import cv2
import numpy as np

from amos.vision.errors import VisionError
from amos.vision.images import as_uint8, to_gray

#: Keypoint columns: x, y (pixels, pixel centres at integers), scale (sigma), orientation (radians), response.
KEYPOINT_COLUMNS = ("x", "y", "scale", "orientation", "response")
DESCRIPTOR_SIZE = 64
#: The classifier's threshold (chosen on frames shrunk to 320 px): terrain is low-contrast,
#: so weak blobs carry the texture (benchmarks/RESULTS-vision.md). On full 640x360 frames
#: 15 gives keypoint counts like OpenCV SIFT's defaults (benchmarks/RESULTS-surf.md).
DEFAULT_HESSIAN_THRESHOLD = 2.0

_SIGMA_PER_SIZE = 1.2 / 9.0  # a 9x9 box filter approximates a Gaussian second derivative with sigma 1.2
_DXY_WEIGHT = 0.81  # (0.9)^2, the paper's relative weight that balances the box-filter determinant
_MAX_OFFSET = 1.0  # refined extrema further than one sample from the grid point are dropped (as OpenCV)
_ORI_RADIUS = 6  # orientation samples within 6s ...
_ORI_SIGMA = 2.0  # ... weighted with a Gaussian of sigma 2s
_ORI_BINS = 72  # angles binned at 5 degrees ...
_ORI_WINDOW = 12  # ... and summed over a pi/3 sliding window (12 bins)
_DESC_SIGMA = 3.3  # descriptor Gaussian weight, in units of s
_DESC_REACH = 15.0  # a descriptor reaches 10*sqrt(2)*s + s/2 < 15s from its keypoint
_CHUNK = 512  # keypoints per batch in orientation and descriptor, to keep temporaries in cache


class SurfError(VisionError):
    """SURF cannot run: bad parameters, image or keypoint array."""


def filter_size(octave: int, layer: int) -> int:
    """Side of the box filter for ``octave`` and ``layer`` (both from 0): 9, 15, 21, 27, then 15, 27, 39, 51, ..."""
    return 3 * (2 ** (octave + 1) * (layer + 1) + 1)


def to_gray_uint8(image: np.ndarray) -> np.ndarray:
    """Validate a frame and return it as contiguous grey uint8 (H, W).

    The layouts and dtypes of :func:`amos.vision.images.as_uint8`, any size
    from 1x1; a float image must hold intensities in [0, 1] (the Hessian
    threshold is in 0..255 units, so a 0..255 float frame is refused, not clipped).
    """
    if isinstance(image, np.ndarray) and image.dtype.kind == "f" and image.size and np.isfinite(image).all():
        low, high = float(image.min()), float(image.max())
        if low < -1e-3 or high > 1.0 + 1e-3:
            raise SurfError(f"float images must hold intensities in [0, 1], got {low:g}..{high:g}; divide by 255 first")
    try:
        return to_gray(as_uint8(image, min_side=1))
    except VisionError as exc:
        raise SurfError(str(exc)) from exc


def _integral(gray: np.ndarray) -> np.ndarray:
    """Integral image, (H + 1, W + 1): int32 when the total fits, else float64."""
    exact = gray.size * 255 < 2**31
    return cv2.integral(gray, sdepth=cv2.CV_32S if exact else cv2.CV_64F)


def _hessian_layer(integral: np.ndarray, size: int, step: int, out: np.ndarray | None = None) -> np.ndarray:
    """Box-filter Hessian determinant on the grid (0, step, 2 step, ...), float32 (ny, nx); 0 where the filter does not fit.

    Grid entry [i, j] is pixel (step*j, step*i). Dxx is a (2 lobe - 1)-row
    strip of the integral image differenced at lobe boundaries +1, -2, +1;
    Dyy the same on columns; Dxy four lobe x lobe squares. Each response is
    divided by the filter area.
    """
    height, width = integral.shape[0] - 1, integral.shape[1] - 1
    ny, nx = (height - 1) // step + 1, (width - 1) // step + 1
    if out is None:
        out = np.empty((ny, nx), np.float32)
    out[...] = 0
    lobe, radius = size // 3, (size - 1) // 2
    first = -(-radius // step)  # first grid index whose filter fits
    ly, lx = (height - 1 - radius) // step - first + 1, (width - 1 - radius) // step - first + 1
    if ly <= 0 or lx <= 0:
        return out
    c0 = first * step  # first centre, same for rows and columns
    span_y, span_x = step * (ly - 1) + 1, step * (lx - 1) + 1

    def rows(a: int) -> np.ndarray:
        """Integral rows at centre + a, every ``step``, all columns."""
        return integral[c0 + a : c0 + a + span_y : step]

    def cols(strip: np.ndarray, a: int, b: int) -> np.ndarray:
        """Sums of strip columns centre + a .. centre + b (inclusive)."""
        return strip[:, c0 + b + 1 : c0 + b + 1 + span_x : step] - strip[:, c0 + a : c0 + a + span_x : step]

    mid = lobe // 2
    band = rows(lobe) - rows(-(lobe - 1))  # rows centre - (lobe - 1) .. centre + lobe - 1
    dxx = cols(band, -radius, radius) - 3 * cols(band, -mid, mid)
    upper, lower = rows(0) - rows(-lobe), rows(lobe + 1) - rows(1)  # rows -lobe..-1 and 1..lobe
    dxy = cols(upper, -lobe, -1) + cols(lower, 1, lobe) - cols(upper, 1, lobe) - cols(lower, -lobe, -1)
    whole, centre = rows(radius + 1) - rows(-radius), rows(mid + 1) - rows(-mid)
    dyy = cols(whole, -(lobe - 1), lobe - 1) - 3 * cols(centre, -(lobe - 1), lobe - 1)
    det = dxx.astype(np.float32) * dyy.astype(np.float32)
    cross = dxy.astype(np.float32)
    det -= np.float32(_DXY_WEIGHT) * cross * cross
    det *= np.float32(1.0 / float(size) ** 4)
    out[first : first + ly, first : first + lx] = det
    return out


def hessian_response(image: np.ndarray, size: int, step: int = 1) -> np.ndarray:
    """Box-filter Hessian determinant of one filter ``size`` (odd multiple of 3, >= 9), float32 (ny, nx).

    Entry [i, j] belongs to pixel (x, y) = (step*j, step*i); it is 0 where the
    filter does not fit inside the frame.
    """
    if size < 9 or size % 3 or size % 2 == 0:
        raise SurfError(f"a box filter size must be an odd multiple of 3 and at least 9, got {size}")
    if step < 1:
        raise SurfError(f"the sampling step must be at least 1, got {step}")
    return _hessian_layer(_integral(to_gray_uint8(image)), size, step)


def _octave_maxima(layers: np.ndarray, sizes: list[int], step: int, shape: tuple[int, int], threshold: float) -> np.ndarray:
    """Refined 3x3x3 maxima of one octave's response stack (L, ny, nx): float32 (K, 4) x, y, size, response."""
    n_layers = len(layers)
    kernel = np.ones((3, 3), np.uint8)
    spatial = np.stack([cv2.dilate(layer, kernel) for layer in layers])
    found = []
    for layer in range(1, n_layers - 1):
        # all 26 neighbours must come from filters that fit: the biggest (layer + 1) decides
        margin = -(-((sizes[layer + 1] - 1) // 2) // step) + 1
        last_y = (shape[0] - 1 - (sizes[layer + 1] - 1) // 2) // step - 1
        last_x = (shape[1] - 1 - (sizes[layer + 1] - 1) // 2) // step - 1
        if last_y < margin or last_x < margin:
            continue
        window = (slice(margin, last_y + 1), slice(margin, last_x + 1))
        centre = layers[layer][window]
        neighbourhood = np.maximum(np.maximum(spatial[layer - 1][window], spatial[layer][window]), spatial[layer + 1][window])
        iy, ix = np.nonzero((centre > threshold) & (centre >= neighbourhood))
        if len(iy):
            found.append(np.stack([np.full_like(iy, layer), iy + margin, ix + margin], axis=1))
    if not found:
        return np.zeros((0, 4), np.float32)
    s, y, x = np.concatenate(found).T

    def at(ds, dy, dx):
        return layers[s + ds, y + dy, x + dx].astype(np.float64)

    c = at(0, 0, 0)
    grad = np.stack([at(0, 0, 1) - at(0, 0, -1), at(0, 1, 0) - at(0, -1, 0), at(1, 0, 0) - at(-1, 0, 0)], axis=1) / 2
    dxx = at(0, 0, 1) + at(0, 0, -1) - 2 * c
    dyy = at(0, 1, 0) + at(0, -1, 0) - 2 * c
    dss = at(1, 0, 0) + at(-1, 0, 0) - 2 * c
    dxy = (at(0, 1, 1) - at(0, 1, -1) - at(0, -1, 1) + at(0, -1, -1)) / 4
    dxs = (at(1, 0, 1) - at(1, 0, -1) - at(-1, 0, 1) + at(-1, 0, -1)) / 4
    dys = (at(1, 1, 0) - at(1, -1, 0) - at(-1, 1, 0) + at(-1, -1, 0)) / 4
    hess = np.stack([np.stack([dxx, dxy, dxs], 1), np.stack([dxy, dyy, dys], 1), np.stack([dxs, dys, dss], 1)], 1)
    solvable = np.linalg.det(hess) != 0
    offset = np.zeros_like(grad)
    if solvable.any():
        offset[solvable] = -np.linalg.solve(hess[solvable], grad[solvable][:, :, None])[:, :, 0]
    keep = solvable & (np.abs(offset) <= _MAX_OFFSET).all(axis=1)
    offset, s, y, x, c, grad = offset[keep], s[keep], y[keep], x[keep], c[keep], grad[keep]
    size_step = sizes[1] - sizes[0]
    size = np.asarray(sizes, np.float64)[s] + offset[:, 2] * size_step
    response = c + 0.5 * (grad * offset).sum(axis=1)
    return np.stack([(x + offset[:, 0]) * step, (y + offset[:, 1]) * step, size, response], axis=1).astype(np.float32)


def _padded_integral(gray: np.ndarray, max_scale: float) -> tuple[np.ndarray, int]:
    """Integral of the frame padded (replicated border) enough for windows of scale ``max_scale``, and the margin."""
    margin = int(np.ceil(_DESC_REACH * max_scale)) + 2
    padded = cv2.copyMakeBorder(gray, margin, margin, margin, margin, cv2.BORDER_REPLICATE)
    return _integral(padded), margin


def _boundary(coord: np.ndarray, margin: int) -> np.ndarray:
    """Padded-integral index of the pixel boundary nearest to ``coord`` (pixel centres at integers)."""
    return np.floor(coord + np.float32(0.5)).astype(np.intp) + margin


def _chunks(kps: np.ndarray):
    """Index arrays of at most ``_CHUNK`` keypoints, taken in order of y so lookups stay close in memory."""
    order = np.argsort(kps[:, 1], kind="stable")
    return [order[i : i + _CHUNK] for i in range(0, len(order), _CHUNK)]


def _orientations(integral: np.ndarray, margin: int, kps: np.ndarray) -> np.ndarray:
    """Dominant orientation (radians, image axes: y down) of keypoints float32 (N, >=3), float32 (N,)."""
    width = integral.shape[1]
    flat = integral.ravel()
    k = np.arange(-_ORI_RADIUS - 2, _ORI_RADIUS + 3, dtype=np.float32)  # cell boundaries at x + k s
    i = np.arange(-_ORI_RADIUS, _ORI_RADIUS + 1)
    r2 = i[:, None] ** 2 + i[None, :] ** 2
    inside = (r2 <= _ORI_RADIUS**2).ravel()
    weight = np.exp(-r2.ravel()[inside] / (2 * _ORI_SIGMA**2)).astype(np.float32)
    m = 2 * _ORI_RADIUS + 1
    lo, hi = slice(0, m), slice(2, m + 2)
    out = np.empty(len(kps), np.float32)
    for rows in _chunks(kps):
        n = len(rows)
        x, y, s = (kps[rows, c, None] for c in range(3))
        bx = _boundary(x + k * s, margin)  # (n, 17) integral columns of the cell boundaries
        by = _boundary(y + k * s, margin)
        corners = flat[(by * width)[:, :, None] + bx[:, None, :]]  # (n, 17, 17)
        strips = corners[:, 1:, :] - corners[:, :-1, :]
        sums = (strips[:, :, 1:] - strips[:, :, :-1]).astype(np.float32)  # (n, 16, 16) cell sums
        inv_h = 1 / np.maximum(np.diff(by, axis=1), 1).astype(np.float32)
        inv_w = 1 / np.maximum(np.diff(bx, axis=1), 1).astype(np.float32)
        means = sums * inv_h[:, :, None] * inv_w[:, None, :]
        pairs = means[:, 1:] + means[:, :-1]
        blocks = pairs[:, :, 1:] + pairs[:, :, :-1]  # (n, 15, 15) sums of 2x2 cells
        a, b, c, d = blocks[:, lo, hi], blocks[:, hi, hi], blocks[:, lo, lo], blocks[:, hi, lo]
        diagonal = b - c
        dx = (diagonal + a - d).reshape(n, -1)[:, inside] * weight  # (n, 109) Haar responses of size 4s
        dy = (diagonal + d - a).reshape(n, -1)[:, inside] * weight
        angle = cv2.phase(dx, dy, angleInDegrees=True)
        bins = (angle * np.float32(_ORI_BINS / 360.0)).astype(np.intp) % _ORI_BINS
        index = (bins + _ORI_BINS * np.arange(n)[:, None]).ravel()
        hist = np.stack([np.bincount(index, v.ravel(), n * _ORI_BINS).reshape(n, _ORI_BINS) for v in (dx, dy)])
        wrapped = np.concatenate([np.zeros((2, n, 1)), hist, hist[:, :, : _ORI_WINDOW - 1]], axis=2).cumsum(axis=2)
        window = wrapped[:, :, _ORI_WINDOW : _ORI_WINDOW + _ORI_BINS] - wrapped[:, :, :_ORI_BINS]  # (2, n, 72)
        best = np.argmax(window[0] ** 2 + window[1] ** 2, axis=1)
        pick = np.arange(n)
        out[rows] = np.arctan2(window[1, pick, best], window[0, pick, best])
    return out


def _descriptor_weights() -> tuple[np.ndarray, np.ndarray]:
    """Offsets (units of s) of the 21x21 box-mean grid, and Gaussian weights (20, 20) of the Haar responses between them."""
    u = np.arange(-10, 11, dtype=np.float32)
    centres = u[:-1] + 0.5
    g = np.exp(-(centres[:, None] ** 2 + centres[None, :] ** 2) / (2 * _DESC_SIGMA**2))
    return u, g.astype(np.float32)


def _descriptors(integral: np.ndarray, margin: int, kps: np.ndarray, upright: bool) -> np.ndarray:
    """64-value descriptors of keypoints float32 (N, >=4), float32 (N, 64), unit length.

    Box means of side round(s) on a 21x21 grid of spacing s along the
    orientation; dx, dy are 2x2 differences of that grid (Haar size 2s in the
    keypoint's frame). The per-keypoint box area is left out: normalisation
    removes it.
    """
    u, weight = _descriptor_weights()
    blocks = np.kron(np.eye(4, dtype=np.float32), np.ones((5, 1), np.float32))  # (20, 4): sums 5 samples per subregion
    width = integral.shape[1]
    flat = integral.ravel()
    out = np.empty((len(kps), DESCRIPTOR_SIZE), np.float32)
    for rows in _chunks(kps):
        n = len(rows)
        x, y, s = (kps[rows, c, None] for c in range(3))
        theta = np.zeros_like(x) if upright else kps[rows, 3, None]
        cos, sin = np.cos(theta) * s, np.sin(theta) * s
        side = np.maximum(np.rint(s), 1).astype(np.intp)  # (n, 1)
        half = side.astype(np.float32) / 2
        left = (x - half + cos * u)[:, None, :] - (sin * u)[:, :, None]  # (n, 21, 21): row v, column u
        top = (y - half + sin * u)[:, None, :] + (cos * u)[:, :, None]
        top_left = _boundary(top, margin) * width + _boundary(left, margin)
        side = side[:, :, None]
        top_right = top_left + side
        bottom_left = top_left + side * width
        sums = flat[bottom_left + side] - flat[top_right] - flat[bottom_left] + flat[top_left]
        means = sums.astype(np.float32)
        across = means[:, :, 1:] - means[:, :, :-1]
        down = means[:, 1:, :] - means[:, :-1, :]
        dx = (across[:, 1:] + across[:, :-1]) * weight  # (n, 20, 20)
        dy = (down[:, :, 1:] + down[:, :, :-1]) * weight
        parts = blocks.T @ np.stack([dx, dy, np.abs(dx), np.abs(dy)]) @ blocks  # (4, n, 4, 4) subregion sums
        desc = parts.transpose(1, 2, 3, 0).reshape(n, DESCRIPTOR_SIZE)
        norm = np.linalg.norm(desc, axis=1, keepdims=True)
        out[rows] = desc / np.maximum(norm, 1e-12)
    return out


class Surf:
    """SURF detector and descriptor.

    ``hessian_threshold``: minimum box-filter Hessian determinant (0..255
    intensities, each response divided by the filter area, as OpenCV's
    SURF; the default 2 is the classifier's, for low-contrast terrain on
    shrunk frames; 15 matches SIFT's keypoint counts on full 640x360 frames,
    OpenCV's usual 100..400 suit sharp photos); ``n_octaves`` octaves of ``n_scales`` filter
    sizes each (extrema are sought in the inner ``n_scales - 2``);
    ``upright``: U-SURF, orientation 0; ``max_keypoints``: keep only the
    strongest N (None: all).
    """

    def __init__(
        self,
        hessian_threshold: float = DEFAULT_HESSIAN_THRESHOLD,
        n_octaves: int = 4,
        n_scales: int = 4,
        upright: bool = False,
        max_keypoints: int | None = None,
    ):
        if not np.isfinite(hessian_threshold) or hessian_threshold < 0:
            raise SurfError(f"hessian_threshold must be a finite number >= 0, got {hessian_threshold}")
        if n_octaves < 1:
            raise SurfError(f"n_octaves must be at least 1, got {n_octaves}")
        if n_scales < 3:
            raise SurfError(f"n_scales must be at least 3 (extrema need a scale above and below), got {n_scales}")
        if max_keypoints is not None and max_keypoints < 1:
            raise SurfError(f"max_keypoints must be None or at least 1, got {max_keypoints}")
        self.hessian_threshold = float(hessian_threshold)
        self.n_octaves = int(n_octaves)
        self.n_scales = int(n_scales)
        self.upright = bool(upright)
        self.max_keypoints = max_keypoints

    def __repr__(self) -> str:
        return (
            f"Surf(hessian_threshold={self.hessian_threshold:g}, n_octaves={self.n_octaves}, n_scales={self.n_scales}, "
            f"upright={self.upright}, max_keypoints={self.max_keypoints})"
        )

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Keypoints float32 (N, 5): x, y, scale (sigma), orientation (radians), response; strongest first."""
        gray = to_gray_uint8(image)
        return self._detect(gray)[0]

    def describe(self, image: np.ndarray, keypoints: np.ndarray) -> np.ndarray:
        """Descriptors float32 (N, 64), unit length, of keypoints (N, 5) as :meth:`detect` returns.

        The orientation column is used as given, or ignored (0) when ``upright``.
        """
        gray = to_gray_uint8(image)
        kps = self._check_keypoints(keypoints, gray.shape)
        if len(kps) == 0:
            return np.zeros((0, DESCRIPTOR_SIZE), np.float32)
        integral, margin = _padded_integral(gray, float(kps[:, 2].max()))
        return _descriptors(integral, margin, kps, self.upright)

    def detect_and_compute(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints float32 (N, 5) as :meth:`detect`, and their descriptors float32 (N, 64)."""
        gray = to_gray_uint8(image)
        kps, padded = self._detect(gray)
        if len(kps) == 0:
            return kps, np.zeros((0, DESCRIPTOR_SIZE), np.float32)
        return kps, _descriptors(*padded, kps, self.upright)

    def _detect(self, gray: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, int] | None]:
        """Keypoints (N, 5) and the padded integral image used for their orientation (None when N = 0)."""
        integral = _integral(gray)
        found = []
        previous = np.zeros((0, 0, 0), np.float32)
        for octave in range(self.n_octaves):
            step = 2**octave
            sizes = [filter_size(octave, layer) for layer in range(self.n_scales)]
            if (sizes[-1] - 1) // 2 + 2 * step > (min(gray.shape) - 1) // 2:
                break  # the biggest filter (and its neighbours) no longer fits
            height, width = (gray.shape[0] - 1) // step + 1, (gray.shape[1] - 1) // step + 1
            layers = np.empty((self.n_scales, height, width), np.float32)
            for layer, size in enumerate(sizes):
                reuse = 2 * layer + 1  # filter (octave, layer) equals (octave - 1, 2 layer + 1), on every other sample
                if reuse < len(previous):
                    layers[layer] = previous[reuse, ::2, ::2]
                else:
                    _hessian_layer(integral, size, step, layers[layer])
            previous = layers
            found.append(_octave_maxima(layers, sizes, step, gray.shape, self.hessian_threshold))
        points = np.concatenate(found) if found else np.zeros((0, 4), np.float32)
        points = points[np.argsort(-points[:, 3], kind="stable")]
        if self.max_keypoints is not None:
            points = points[: self.max_keypoints]
        kps = np.zeros((len(points), 5), np.float32)
        if len(points) == 0:
            return kps, None
        kps[:, 0], kps[:, 1], kps[:, 2], kps[:, 4] = points[:, 0], points[:, 1], points[:, 2] * _SIGMA_PER_SIZE, points[:, 3]
        padded = _padded_integral(gray, float(kps[:, 2].max()))
        if not self.upright:
            kps[:, 3] = _orientations(*padded, kps)
        return kps, padded

    @staticmethod
    def _check_keypoints(keypoints: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        kps = np.asarray(keypoints)
        if kps.ndim != 2 or kps.shape[1] != len(KEYPOINT_COLUMNS):
            raise SurfError(f"keypoints must be an (N, 5) array {KEYPOINT_COLUMNS}, got shape {kps.shape}")
        kps = kps.astype(np.float32, copy=False)
        if not len(kps):
            return kps
        if not np.isfinite(kps[:, :4]).all():
            raise SurfError("keypoints need finite x, y, scale and orientation")
        height, width = shape
        x, y, scale = kps[:, 0], kps[:, 1], kps[:, 2]
        if (x < -0.5).any() or (x > width - 0.5).any() or (y < -0.5).any() or (y > height - 0.5).any():
            raise SurfError(f"keypoints must lie inside the {width}x{height} image")
        if (scale <= 0).any() or (scale > max(height, width)).any():
            raise SurfError(f"keypoint scales must be positive and at most the image size {max(height, width)}")
        return kps
