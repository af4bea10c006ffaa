"""The robot's camera: pictures of the ground ahead, served over HTTP.

The picture depends on the simulated state only (`CameraView`): the terrain
under the camera's point (`CAMERA_AHEAD_M` ahead of the body) picks the class,
the camera's distance along the course picks the image (one image per
`image_step_m`, advancing through the class's list), and the body's speed sets
a linear motion blur along the walking direction (vertical in the picture).
So in lockstep a snapshot taken while the simulation waits for its next motor
frame is the same on every run.

Images come from a labelled folder (`<dir>/<class>/<image>`, a slice of each
class's name-sorted file list) or from emulator.textures. Each image is
centre-cropped to the output aspect ratio and resized (224×224 → 640×360).

HTTP on 127.0.0.1: `/frame.jpg` (a snapshot of the current state) and
`/stream.mjpg` (multipart/x-mixed-replace, boundary "frame", `fps` per second).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from emulator.errors import EmulatorError
from emulator.textures import class_key, texture

if TYPE_CHECKING:
    from http.server import BaseHTTPRequestHandler

log = logging.getLogger(__name__)

#: How far ahead of the body the camera's image centre looks at the ground.
CAMERA_AHEAD_M = 0.3
#: Blur length in pixels (at 360 px picture height) per m/s of body speed.
BLUR_PX_PER_M_S = 40.0
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
JPEG_QUALITY = 90
_CACHE_SIZE = 64
#: JPEGs kept by picture_key (a few blur lengths of the last images).
_JPEG_CACHE_SIZE = 32
#: Seconds between the camera server's looks at its stop flag (the emulator's stop waits for one).
STOP_POLL_S = 0.05


class CameraError(EmulatorError):
    """A camera option or image folder that cannot be used."""


@dataclass(frozen=True)
class CameraView:
    """What the camera sees, from the simulated state: all a picture depends on."""

    step: int
    x_m: float  # the camera's point on the course: body x + CAMERA_AHEAD_M
    speed_m_s: float
    terrain: str  # terrain class under x_m


def parse_image_range(text: str) -> tuple[float, float]:
    """Parse "A:B" (fractions, 0 ≤ A < B ≤ 1) into (A, B)."""
    try:
        a_text, b_text = text.split(":")
        a, b = float(a_text), float(b_text)
    except ValueError:
        raise CameraError(f"--image-range {text!r}: expected A:B with fractions, e.g. 0.8:1.0") from None
    if not 0.0 <= a < b <= 1.0:
        raise CameraError(f"--image-range {text!r}: need 0 ≤ A < B ≤ 1")
    return a, b


class FolderImages:
    """A labelled image folder: `<root>/<class>/<image>`, a fraction of each class."""

    def __init__(self, root: Path, image_range: tuple[float, float] = (0.0, 1.0)) -> None:
        if not root.is_dir():
            raise CameraError(f"--images {root}: not a folder")
        self.root = root
        self.image_range = image_range
        self._files: dict[str, list[Path]] = {}
        for folder in sorted(p for p in root.iterdir() if p.is_dir()):
            files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            lo, hi = (int(f * len(files)) for f in image_range)
            if files[lo:hi]:
                self._files[class_key(folder.name)] = files[lo:hi]
        if not self._files:
            raise CameraError(f"--images {root}: no <class>/<image> files in the selected range")

    def require(self, terrains: set[str]) -> None:
        """Fail now, with the names, if a course terrain has no images."""
        missing = sorted(t for t in terrains if class_key(t) not in self._files)
        if missing:
            raise CameraError(
                f"--images {self.root}: no images for terrain(s) {', '.join(missing)}"
                f" (folders with images: {', '.join(sorted(self._files))})"
            )

    def image(self, terrain: str, position: int) -> np.ndarray:
        """The image at `position` (wrapping) in the terrain's list, (H, W, 3) uint8 BGR."""
        import cv2

        files = self._files[class_key(terrain)]
        path = files[position % len(files)]
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise CameraError(f"cannot decode image {path}")
        return img


class TextureImages:
    """Generated textures (emulator.textures), `size`×`size`, as an image source."""

    def __init__(self, seed: int = 0, size: int = 224) -> None:
        self.seed = seed
        self.size = size

    def require(self, terrains: set[str]) -> None:
        """Every terrain has a texture."""

    def image(self, terrain: str, position: int) -> np.ndarray:
        return texture(terrain, self.size, self.seed, position)


class CameraRenderer:
    """Turns a CameraView into a picture (and a JPEG); thread-safe."""

    def __init__(self, source: FolderImages | TextureImages, size: tuple[int, int] = (640, 360),
                 image_step_m: float = 0.25) -> None:
        if size[0] < 16 or size[1] < 16:
            raise CameraError(f"camera size {size[0]}x{size[1]} is too small")
        if not image_step_m > 0:
            raise CameraError(f"image step must be > 0 m, got {image_step_m}")
        self.source = source
        self.size = size
        self.image_step_m = image_step_m
        self._lock = threading.Lock()
        self._frames: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self._jpegs: OrderedDict[tuple[str, int, int], bytes] = OrderedDict()

    def _base(self, terrain: str, position: int) -> np.ndarray:
        import cv2

        key = (terrain, position)
        with self._lock:
            if key in self._frames:
                self._frames.move_to_end(key)
                return self._frames[key]
        img = self.source.image(terrain, position)
        w, h = self.size
        ih, iw = img.shape[:2]
        if iw * h > ih * w:  # too wide: crop the sides
            cw = max(1, round(ih * w / h))
            img = img[:, (iw - cw) // 2 : (iw - cw) // 2 + cw]
        else:  # too tall: crop top and bottom
            ch = max(1, round(iw * h / w))
            img = img[(ih - ch) // 2 : (ih - ch) // 2 + ch]
        frame = cv2.resize(img, (w, h), interpolation=cv2.INTER_LINEAR)
        with self._lock:
            self._frames[key] = frame
            while len(self._frames) > _CACHE_SIZE:
                self._frames.popitem(last=False)
        return frame

    def picture_key(self, view: CameraView) -> tuple[str, int, int]:
        """All the picture depends on: the terrain, the image's position in its list, the blur length (px)."""
        position = int(np.floor(max(view.x_m, 0.0) / self.image_step_m))
        length = int(round(abs(view.speed_m_s) * BLUR_PX_PER_M_S * self.size[1] / 360))
        return view.terrain, position, length

    def render(self, view: CameraView) -> np.ndarray:
        """The picture, shape (height, width, 3) uint8 BGR."""
        return self._picture(*self.picture_key(view))

    def _picture(self, terrain: str, position: int, length: int) -> np.ndarray:
        import cv2

        frame = self._base(terrain, position)
        if length >= 2:
            kernel = np.full((length, 1), 1.0 / length, np.float32)
            frame = cv2.filter2D(frame, -1, kernel, borderType=cv2.BORDER_REFLECT)
        return frame

    def jpeg(self, view: CameraView) -> bytes:
        """The picture as JPEG bytes, encoded once per picture_key (the walk shows the same picture for
        many steps: one image per image_step_m, a blur that changes with the speed's pixels)."""
        import cv2

        key = self.picture_key(view)
        with self._lock:
            if key in self._jpegs:
                self._jpegs.move_to_end(key)
                return self._jpegs[key]
        ok, buf = cv2.imencode(".jpg", self._picture(*key), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise CameraError("JPEG encoding failed")
        data = buf.tobytes()
        with self._lock:
            self._jpegs[key] = data
            while len(self._jpegs) > _JPEG_CACHE_SIZE:
                self._jpegs.popitem(last=False)
        return data


class CameraServer:
    """HTTP server on 127.0.0.1 in a daemon thread: /frame.jpg and /stream.mjpg."""

    def __init__(self, renderer: CameraRenderer, view: Callable[[], CameraView],
                 port: int = 0, fps: float = 15.0) -> None:
        if not 0 <= port <= 65535:
            raise CameraError(f"--camera-port {port}: not a TCP port (0 picks a free one)")
        if not 0 < fps <= 120:
            raise CameraError(f"camera fps must be in (0, 120], got {fps}")
        from http.server import ThreadingHTTPServer  # only with a camera: a visible part of the start-up

        self._closing = threading.Event()
        handler = _make_handler(renderer, view, fps, self._closing)
        try:
            self._httpd = ThreadingHTTPServer(("127.0.0.1", port), handler)
        except OSError as exc:
            raise CameraError(f"cannot serve the camera on 127.0.0.1:{port}: {exc}") from None
        self._httpd.daemon_threads = True
        self.port = self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(STOP_POLL_S,), name="camera",
                                        daemon=True)
        self._thread.start()

    @property
    def stream_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/stream.mjpg"

    @property
    def snapshot_url(self) -> str:
        return f"http://127.0.0.1:{self.port}/frame.jpg"

    def close(self) -> None:
        self._closing.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=2)


def _make_handler(renderer: CameraRenderer, view: Callable[[], CameraView], fps: float,
                  closing: threading.Event) -> type[BaseHTTPRequestHandler]:
    from http.server import BaseHTTPRequestHandler

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (stdlib name)
            log.debug("camera: " + format, *args)

        def do_GET(self) -> None:  # noqa: N802 (stdlib name)
            path = self.path.split("?", 1)[0]
            try:
                if path == "/frame.jpg":
                    self._snapshot()
                elif path == "/stream.mjpg":
                    self._stream()
                else:
                    self.send_error(404, "try /frame.jpg or /stream.mjpg")
            except (BrokenPipeError, ConnectionResetError):
                pass
            except CameraError as exc:
                log.error("camera: %s", exc)
                self.send_error(500, str(exc))

        def _snapshot(self) -> None:
            data = renderer.jpeg(view())
            self.send_response(200)
            self.send_header("Content-Type", "image/jpeg")
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(data)

        def _stream(self) -> None:
            self.close_connection = True
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            period = 1.0 / fps
            next_t = time.monotonic()
            while not closing.is_set():
                data = renderer.jpeg(view())
                self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                 + str(len(data)).encode() + b"\r\n\r\n" + data + b"\r\n")
                self.wfile.flush()
                next_t += period
                closing.wait(max(0.0, next_t - time.monotonic()))

    return Handler
