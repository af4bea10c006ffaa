"""Camera sources: whatever OpenCV opens, a folder of images, or an HTTP snapshot URL.

``open_camera(source)`` picks by the source string:

- digits (``"0"``): a capture device index;
- an existing directory: its images (.jpg .jpeg .png .bmp), in name order, once each;
- an ``http(s)://`` URL whose path ends in ``.jpg``/``.jpeg``: one JPEG fetched per frame
  (IP-camera snapshot style);
- another ``http(s)://`` URL that answers ``multipart/x-mixed-replace``: an MJPEG stream,
  read here with a timeout on every read and a bound on every part's size;
- anything else (a video file, an RTSP URL, an HTTP video): ``cv2.VideoCapture``, URLs with
  open and read timeouts.

``read()`` returns the next ``CameraFrame`` or None when the source has ended.
A network read that stalls for ``timeout_s`` or a frame that takes longer
than ``FRAME_DEADLINE_S`` to arrive (a trickling server) raises
``CameraLost``, as does a stream or device that ends.

``open_recovering(source)`` is what the stack uses: a live source (device,
URL) that is lost is reopened with backoff (``RecoveringCamera``) while the
run goes on; a folder or a video file is opened as is and ends.
"""

from __future__ import annotations

import logging
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
#: Longest time one frame (a snapshot, an MJPEG part) may take to arrive, however its bytes trickle in.
FRAME_DEADLINE_S = 5.0
#: First wait before reopening a lost camera; doubles per failed attempt up to MAX_REOPEN_BACKOFF_S.
REOPEN_BACKOFF_S = 0.5
MAX_REOPEN_BACKOFF_S = 5.0
#: Bytes asked of the socket per read.
_CHUNK = 64 * 1024


class CameraError(AmosError):
    """A camera source cannot be opened or stopped delivering readable frames."""


class CameraLost(CameraError):
    """The source itself went away: it ended, stalled, refused the connection (not one bad frame)."""

    kind = "camera lost"


class CameraDown(CameraError):
    """A lost camera is not back yet (``RecoveringCamera`` is reopening it)."""

    kind = "camera down"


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
        deadline = time.monotonic() + FRAME_DEADLINE_S
        data = bytearray()
        try:
            with urllib.request.urlopen(self.url, timeout=self.timeout_s) as reply:
                while len(data) <= MAX_SNAPSHOT_BYTES and (chunk := _read_some(reply, deadline, self.description)):
                    data += chunk
        except urllib.error.HTTPError as exc:
            raise CameraError(f"cannot fetch snapshot {self.url}: {exc}") from exc
        except (urllib.error.URLError, OSError, ValueError) as exc:
            raise CameraLost(f"cannot fetch snapshot {self.url}: {exc}") from exc
        data = bytes(data)
        if len(data) > MAX_SNAPSHOT_BYTES:
            raise CameraError(f"snapshot {self.url} is larger than {MAX_SNAPSHOT_BYTES} bytes")
        return self._frame(_decode(data, f"snapshot {self.url}"), data)


def _read_some(reply: Any, deadline: float, what: str) -> bytes:
    """The next bytes of an HTTP reply (b"" at its end); CameraLost past ``deadline`` or on a stalled socket."""
    if time.monotonic() > deadline:
        raise CameraLost(f"{what} too slow: a frame took more than {FRAME_DEADLINE_S:g} s to arrive")
    try:
        return reply.read1(_CHUNK)
    except (socket.timeout, TimeoutError) as exc:
        raise CameraLost(f"{what} stalled: no data within the read timeout") from exc
    except OSError as exc:
        raise CameraLost(f"{what}: {exc}") from exc


class MjpegCamera(Camera):
    """An HTTP MJPEG stream (``multipart/x-mixed-replace``): one JPEG part per frame.

    ``reply``: the open HTTP response (``open_camera`` opens it with the
    timeout every read then has). Every frame has ``FRAME_DEADLINE_S``; a
    part longer than ``MAX_SNAPSHOT_BYTES`` is refused from its header, before
    its bytes are read. The end of the stream returns None; a stall or a
    refused part is ``CameraLost``; a part that is not an image is one bad
    frame (CameraError).
    """

    def __init__(self, url: str, reply: Any) -> None:
        super().__init__()
        self.url = url
        self.description = f"MJPEG stream {url}"
        self._reply = reply
        ctype = reply.headers.get("Content-Type", "")
        boundary = ctype.partition("boundary=")[2].split(";")[0].strip().strip('"')
        if not ctype.lower().startswith("multipart/") or not boundary:
            reply.close()
            raise CameraError(f"{url} is not an MJPEG stream (Content-Type {ctype!r})")
        self._boundary = b"--" + boundary.removeprefix("--").encode("latin-1")
        self._buf = bytearray()

    def read(self) -> CameraFrame | None:
        deadline = time.monotonic() + FRAME_DEADLINE_S
        what = f"frame {self._count} of {self.description}"
        try:
            self._until(self._boundary, deadline, what, consume=True)  # what comes before it is not a frame
            head = self._until(b"\r\n\r\n", deadline, what, consume=True)
        except EOFError:
            return None
        if head.startswith(b"--"):  # the closing boundary
            return None
        headers = {}
        for line in head.decode("latin-1").split("\r\n"):
            name, _, value = line.partition(":")
            headers[name.strip().lower()] = value.strip()
        length_text = headers.get("content-length")
        try:
            if length_text is None:
                data = self._until(b"\r\n" + self._boundary, deadline, what, consume=False)
            elif not length_text.isdigit():
                raise CameraLost(f"{what}: bad Content-Length {length_text[:40]!r}")
            elif int(length_text) > MAX_SNAPSHOT_BYTES:
                raise CameraLost(f"{what} announces {int(length_text)} bytes, more than the "
                                 f"{MAX_SNAPSHOT_BYTES} a frame may have")
            else:
                data = self._take(int(length_text), deadline, what)
        except EOFError:
            raise CameraLost(f"{what}: the stream ended inside the frame") from None
        return self._frame(_decode(data, what), data)

    def close(self) -> None:
        self._reply.close()

    def _fill(self, deadline: float, what: str) -> None:
        chunk = _read_some(self._reply, deadline, what)
        if not chunk:
            raise EOFError
        self._buf += chunk

    def _until(self, marker: bytes, deadline: float, what: str, *, consume: bool) -> bytes:
        """The bytes before ``marker``, taken off the buffer (the marker too if ``consume``); EOFError at the end."""
        while (at := self._buf.find(marker)) < 0:
            if len(self._buf) > MAX_SNAPSHOT_BYTES:
                raise CameraLost(f"{what}: no part boundary in {MAX_SNAPSHOT_BYTES} bytes")
            self._fill(deadline, what)
        data = bytes(self._buf[:at])
        del self._buf[:at + (len(marker) if consume else 0)]
        return data

    def _take(self, n: int, deadline: float, what: str) -> bytes:
        while len(self._buf) < n:
            self._fill(deadline, what)
        data = bytes(self._buf[:n])
        del self._buf[:n]
        return data


class OpenCVCamera(Camera):
    """A device index, video file or stream URL opened by ``cv2.VideoCapture``; URLs with timeouts."""

    def __init__(self, source: str | int, timeout_s: float = 2.0) -> None:
        super().__init__()
        if isinstance(source, str) and "://" in source:
            ms = int(timeout_s * 1000)
            params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]
            self._capture = cv2.VideoCapture(source, cv2.CAP_ANY, params)
        else:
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


def _open_http(url: str, timeout_s: float) -> Camera:
    """An MJPEG stream if the URL answers multipart, else whatever OpenCV makes of it."""
    try:
        reply = urllib.request.urlopen(url, timeout=timeout_s)
    except urllib.error.HTTPError as exc:
        raise CameraError(f"cannot open camera stream {url}: {exc}") from exc
    except (urllib.error.URLError, OSError, ValueError) as exc:
        raise CameraLost(f"cannot open camera stream {url}: {exc}") from exc
    if reply.headers.get("Content-Type", "").lower().startswith("multipart/"):
        return MjpegCamera(url, reply)
    reply.close()
    return OpenCVCamera(url, timeout_s)


def open_camera(source: str, timeout_s: float = 2.0) -> Camera:
    """Open a camera source (see the module docstring); raises CameraError."""
    if source.isdigit():
        return OpenCVCamera(int(source))
    if _is_snapshot_url(source):
        return SnapshotCamera(source, timeout_s)
    if urllib.parse.urlparse(source).scheme in ("http", "https"):
        return _open_http(source, timeout_s)
    path = Path(source)
    if path.is_dir():
        return FolderCamera(path)
    if "://" not in source and not path.exists():
        raise CameraError(f"camera source {source} is neither a device, a folder, a file nor a URL")
    return OpenCVCamera(source, timeout_s)


def is_live(source: str) -> bool:
    """A device or a URL: a source that can come back after it is lost (a folder or a file cannot)."""
    return source.isdigit() or "://" in source or source.startswith("/dev/")


class RecoveringCamera(Camera):
    """A live source that is reopened with backoff when it is lost, while the run goes on.

    ``read``: the next frame (numbered on across reopenings). When the source
    ends or ``CameraLost`` is raised, the source is closed and the loss raised
    (``CameraLost``, ``losses`` + 1); until it is back every read raises
    ``CameraDown`` at once, and tries to reopen it once the backoff
    (``REOPEN_BACKOFF_S`` doubling to ``MAX_REOPEN_BACKOFF_S``) has passed.
    The first frame after a reopening counts in ``recoveries``. A bad frame
    (any other CameraError) is raised as it is: the source is still there.
    """

    def __init__(self, opener: Callable[[], Camera]) -> None:
        super().__init__()
        self._open = opener
        self._camera: Camera | None = opener()  # the first open fails as it would without recovery
        self.description = self._camera.description
        self.losses = 0
        self.recoveries = 0
        self.attempts = 0
        self._backoff = REOPEN_BACKOFF_S
        self._next_try = 0.0

    def read(self) -> CameraFrame | None:
        if self._camera is None:
            self._reopen()
        try:
            frame = self._camera.read()
            if frame is None:
                raise CameraLost(f"{self.description} ended")
        except CameraLost as exc:
            self._lose()
            raise CameraLost(f"{exc}; reopening it") from exc
        if self.attempts:
            self.recoveries += 1
            self.attempts = 0
        return self._frame(frame.image, frame.jpeg)

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def _lose(self) -> None:
        self.losses += 1
        self.close()
        self._backoff = REOPEN_BACKOFF_S
        self._next_try = time.monotonic() + self._backoff

    def _reopen(self) -> None:
        wait = self._next_try - time.monotonic()
        if wait > 0:
            raise CameraDown(f"{self.description} lost; next reopening attempt in {wait:.1f} s")
        self.attempts += 1
        try:
            self._camera = self._open()
        except CameraError as exc:
            self._backoff = min(2 * self._backoff, MAX_REOPEN_BACKOFF_S)
            self._next_try = time.monotonic() + self._backoff
            raise CameraDown(f"{self.description} still lost: reopening attempt {self.attempts} failed: {exc}") from exc


def open_recovering(source: str, timeout_s: float = 2.0) -> Camera:
    """``open_camera``, a live source wrapped in a RecoveringCamera (reopened when lost)."""
    if not is_live(source):
        return open_camera(source, timeout_s)
    return RecoveringCamera(lambda: open_camera(source, timeout_s))
