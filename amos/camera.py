"""Camera sources: whatever OpenCV opens, a folder of images, or an HTTP snapshot URL.

``open_camera(source)`` picks by the source string:

- digits (``"0"``): a capture device index;
- an existing directory: its images (.jpg .jpeg .png .bmp), in name order, once each;
- an ``http(s)://`` URL whose path ends in ``.jpg``/``.jpeg``: one JPEG fetched per frame
  (IP-camera snapshot style);
- anything else (a video file, an MJPEG or RTSP URL): ``cv2.VideoCapture``.

``read()`` returns the next ``CameraFrame`` or None when the source has ended.
"""

from __future__ import annotations

import logging
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from amos.errors import AmosError
from amos.vision.errors import VisionError
from amos.vision.images import decode_image

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
#: A snapshot larger than this is refused (a 720p JPEG is well under 1 MB).
MAX_SNAPSHOT_BYTES = 16 * 1024 * 1024
#: Most pixels of a camera frame: 4K UHD, nine times the robot's 720p camera. The classifier
#: process takes no larger frame (``amos.runtime.vision_server.MAX_FRAME_BYTES`` is this in
#: BGR); a file or snapshot is refused from its header, before the camera thread decodes it.
MAX_FRAME_PIXELS = 3840 * 2160


class CameraError(AmosError):
    """A camera source cannot be opened or stopped delivering readable frames."""


@dataclass(frozen=True)
class CameraFrame:
    """One frame: ``image`` BGR uint8 (H, W, 3); ``jpeg`` the source's own bytes when it had them."""

    index: int
    image: np.ndarray
    jpeg: bytes | None = None

    def jpeg_bytes(self, quality: int = 85) -> bytes:
        """The frame as JPEG: the source's bytes, or the image encoded now."""
        if self.jpeg is not None:
            return self.jpeg
        ok, buf = cv2.imencode(".jpg", self.image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise CameraError(f"cannot encode frame {self.index} as JPEG")
        return buf.tobytes()


def _decode(data: bytes, what: str) -> np.ndarray:
    """BGR frame of an encoded image; CameraError when it is not one or has over MAX_FRAME_PIXELS."""
    try:
        return decode_image(data, what, MAX_FRAME_PIXELS)
    except VisionError as exc:
        raise CameraError(str(exc)) from exc


def _check_size(width: float, height: float, what: str) -> None:
    if width * height > MAX_FRAME_PIXELS:
        raise CameraError(f"{what} is {width:.0f}x{height:.0f} pixels, more than the {MAX_FRAME_PIXELS} of a camera frame")


class Camera:
    """Base of the sources: ``read()``, ``close()``, context manager."""

    description = "camera"

    def __init__(self) -> None:
        self._count = 0

    def read(self) -> CameraFrame | None:
        """The next frame, or None when the source has ended."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the source."""

    def _frame(self, image: np.ndarray, jpeg: bytes | None = None) -> CameraFrame:
        frame = CameraFrame(self._count, image, jpeg)
        self._count += 1
        return frame

    def __enter__(self) -> Camera:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class FolderCamera(Camera):
    """The images of a folder in name order, each once."""

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self._files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self._files:
            raise CameraError(f"folder {folder} holds no {'/'.join(IMAGE_SUFFIXES)} images")
        self._next = 0
        self.description = f"folder {folder} ({len(self._files)} images)"

    def read(self) -> CameraFrame | None:
        if self._next >= len(self._files):
            return None
        path = self._files[self._next]
        self._next += 1
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise CameraError(f"cannot read {path}: {exc}") from exc
        jpeg = data if path.suffix.lower() in (".jpg", ".jpeg") else None
        return self._frame(_decode(data, str(path)), jpeg)


class SnapshotCamera(Camera):
    """One JPEG fetched from an HTTP URL per frame."""

    def __init__(self, url: str, timeout_s: float) -> None:
        super().__init__()
        self.url = url
        self.timeout_s = timeout_s
        self.description = f"snapshot {url}"
        self._first: CameraFrame | None = self._fetch()  # fail now if the URL does not answer

    def read(self) -> CameraFrame | None:
        first, self._first = self._first, None
        return first if first is not None else self._fetch()

    def _fetch(self) -> CameraFrame:
        try:
            with urllib.request.urlopen(self.url, timeout=self.timeout_s) as reply:
                data = reply.read(MAX_SNAPSHOT_BYTES + 1)
        except (urllib.error.URLError, OSError, ValueError) as exc:
            raise CameraError(f"cannot fetch snapshot {self.url}: {exc}") from exc
        if len(data) > MAX_SNAPSHOT_BYTES:
            raise CameraError(f"snapshot {self.url} is larger than {MAX_SNAPSHOT_BYTES} bytes")
        return self._frame(_decode(data, f"snapshot {self.url}"), data)


class OpenCVCamera(Camera):
    """A device index, video file or stream URL opened by ``cv2.VideoCapture``."""

    def __init__(self, source: str | int) -> None:
        super().__init__()
        self._capture = cv2.VideoCapture(source)
        if not self._capture.isOpened():
            self._capture.release()
            raise CameraError(f"OpenCV cannot open camera source {source!r}")
        if isinstance(source, int):
            self._capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # newest frame, not a stale one
        self.description = f"opencv {source}"
        try:
            _check_size(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH), self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT), self.description)
        except CameraError:
            self._capture.release()
            raise

    def read(self) -> CameraFrame | None:
        ok, image = self._capture.read()
        if not ok or image is None:
            return None
        _check_size(image.shape[1], image.shape[0], f"frame {self._count} of {self.description}")
        return self._frame(image)

    def close(self) -> None:
        self._capture.release()


def _is_snapshot_url(source: str) -> bool:
    parsed = urllib.parse.urlparse(source)
    return parsed.scheme in ("http", "https") and parsed.path.lower().endswith((".jpg", ".jpeg"))


def open_camera(source: str, timeout_s: float = 2.0) -> Camera:
    """Open a camera source (see the module docstring); raises CameraError."""
    if source.isdigit():
        return OpenCVCamera(int(source))
    if _is_snapshot_url(source):
        return SnapshotCamera(source, timeout_s)
    path = Path(source)
    if path.is_dir():
        return FolderCamera(path)
    if "://" not in source and not path.exists():
        raise CameraError(f"camera source {source} is neither a device, a folder, a file nor a URL")
    return OpenCVCamera(source)
