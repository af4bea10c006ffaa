"""Camera frames in any layout → the grey or BGR uint8 arrays the features need."""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from amos.vision.errors import VisionError

#: A frame whose grey standard deviation is below this carries no texture.
BLANK_STD = 2.0
#: Fewest pixels each way of a frame the features accept.
MIN_SIDE = 8
#: Most pixels (width x height) of an image file decoded, read from its header first.
#: A PNG of 1.2 MB can declare 20000 x 20000 pixels (1.2 GB decoded, 18 s); 50 MP is above
#: any phone or DSLR photo (the terrain and Caltech images are 0.05 MP, the robot's camera
#: 0.9 MP), 150 MB decoded as BGR, well under a second to decode.
MAX_PIXELS = 50_000_000
#: Encoded formats read, as Pillow names them (header and integrity); OpenCV decodes all of them.
FORMATS = ("PNG", "JPEG", "BMP", "TIFF", "WEBP", "PPM")

# Pillow warns from 89 MP on, in Image.open; every such image is above MAX_PIXELS and refused.
warnings.simplefilter("ignore", Image.DecompressionBombWarning)


def as_uint8(image: np.ndarray, min_side: int = MIN_SIDE) -> np.ndarray:
    """Validate a frame and return it as uint8, shape (H, W) or (H, W, 3) BGR.

    Accepts grey (H, W) or (H, W, 1), BGR (H, W, 3) and BGRA (H, W, 4) in
    uint8, uint16 (scaled by 1/257) or float (0..1), at least ``min_side``
    pixels each way.
    """
    if not isinstance(image, np.ndarray):
        raise VisionError(f"a frame must be a numpy array, got {type(image).__name__}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (3, 4)):
        raise VisionError(f"a frame must be (H, W), (H, W, 3) or (H, W, 4), got {image.shape}")
    if image.shape[0] < min_side or image.shape[1] < min_side:
        raise VisionError(
            f"a frame must be at least {min_side}x{min_side} pixels, got {image.shape[1]}x{image.shape[0]}"
        )
    if image.dtype == np.uint16:
        image = (image // 257).astype(np.uint8)
    elif image.dtype.kind == "f":
        if not np.isfinite(image).all():
            raise VisionError("a float frame contains NaN or infinity")
        image = np.clip(image * 255.0 + 0.5, 0, 255).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise VisionError(f"a frame must be uint8, uint16 or float, got {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(image)


def shrink(image: np.ndarray, max_side: int | None) -> np.ndarray:
    """Downscale (area filter) so the longer side is at most ``max_side``; never upscale."""
    if max_side is None:
        return image
    height, width = image.shape[:2]
    scale = max_side / max(height, width)
    if scale >= 1.0:
        return image
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 (H, W) grey of a validated frame."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def is_blank(image: np.ndarray) -> bool:
    """True for a frame with no texture at all (lens cap, uniform colour); looks at every 4th pixel."""
    return float(to_gray(np.ascontiguousarray(as_uint8(image)[::4, ::4])).std()) < BLANK_STD


def check_image(source: bytes | str | Path, what: str, max_pixels: int = MAX_PIXELS, min_side: int = 1) -> tuple[int, int]:
    """(width, height) of encoded image bytes or an image file, checked before OpenCV decodes it.

    The size comes from the header (Pillow reads only the header), so an image
    over ``max_pixels`` is refused without decoding; then Pillow decodes it
    (JPEG at 1/8 scale) to find truncated or corrupt data, which OpenCV would
    report only on stderr. VisionError names what is wrong.
    """
    if isinstance(source, bytes):
        stream = io.BytesIO(source)
    elif not Path(source).is_file():
        raise VisionError(f"{what} does not exist or is not a file")
    else:
        try:
            stream = open(source, "rb")  # noqa: SIM115 - closed below, after Pillow read it
        except OSError as exc:
            raise VisionError(f"cannot read {what}: {exc.strerror or exc}") from exc
    with stream:
        return _check_stream(stream, what, max_pixels, min_side)


def _check_stream(stream, what: str, max_pixels: int, min_side: int) -> tuple[int, int]:
    if stream.read(1) == b"":
        raise VisionError(f"{what} is empty, not an image")
    stream.seek(0)
    try:
        with Image.open(stream, formats=FORMATS) as image:
            width, height = image.size
            if width * height > max_pixels:
                raise VisionError(f"{what} is {width}x{height} pixels, more than the {max_pixels} amos decodes")
            if min(width, height) < min_side:
                raise VisionError(f"{what} is {width}x{height} pixels, smaller than {min_side}x{min_side}")
            image.draft(image.mode, (max(1, width // 8), max(1, height // 8)))
            image.load()
    except VisionError:
        raise
    except Image.DecompressionBombError as exc:
        raise VisionError(f"{what} declares over {2 * Image.MAX_IMAGE_PIXELS} pixels, more than the {max_pixels} amos decodes") from exc
    except Exception as exc:  # Pillow's plugins raise OSError, SyntaxError, struct.error, ValueError... on bad bytes
        raise VisionError(f"{what} is not a readable image: {_reason(exc)}") from exc
    return width, height


def _reason(exc: Exception) -> str:
    if isinstance(exc, Image.UnidentifiedImageError):
        return f"not a {', '.join(FORMATS[:-1])} or {FORMATS[-1]} image, or its header is damaged"
    return f"truncated or corrupt ({type(exc).__name__}: {exc})"


def decode_image(data: bytes, what: str, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Encoded image bytes as BGR uint8 (H, W, 3), checked by :func:`check_image` first."""
    check_image(data, what, max_pixels)
    return _opencv_decode(data, what)


def _opencv_decode(data: bytes, what: str) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise VisionError(f"{what} is not a readable image: OpenCV cannot decode it")
    return image


def read_image(path: str | Path, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read an image file as BGR uint8 (H, W, 3); VisionError when it is missing, too large or not an image."""
    what = str(path)
    check_image(path, what, max_pixels)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise VisionError(f"cannot read {what}: {exc.strerror or exc}") from exc
    return _opencv_decode(data, what)


def motion_blur(image: np.ndarray, length: int, angle: float = 0.0) -> np.ndarray:
    """Linear motion blur over ``length`` pixels in direction ``angle`` (radians, 0 = horizontal)."""
    if length <= 1:
        return image
    kernel = np.zeros((length, length), np.float32)
    centre = (length - 1) / 2.0
    for t in np.linspace(-centre, centre, 4 * length):
        kernel[int(round(centre + t * np.sin(angle))), int(round(centre + t * np.cos(angle)))] = 1.0
    return cv2.filter2D(image, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REFLECT)


@dataclass(frozen=True)
class Blurred:
    """A training frame seen through motion blur, read and blurred on demand (keeps memory low)."""

    source: np.ndarray | str | Path
    length: int
    angle: float


def load_frame(item: np.ndarray | str | Path | Blurred) -> np.ndarray:
    """An element of a pipeline's X (an array, a path read on demand, or :class:`Blurred`) as a frame."""
    if isinstance(item, Blurred):
        return motion_blur(load_frame(item.source), item.length, item.angle)
    if isinstance(item, (str, Path)):
        return read_image(item)
    return as_uint8(item)
