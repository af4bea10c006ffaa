"""Camera sources against real files, a real video and a real local HTTP server."""

from __future__ import annotations

import http.server
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from amos.camera import CameraError, FolderCamera, OpenCVCamera, SnapshotCamera, open_camera


def _images(terrain_dir: Path, n: int) -> list[Path]:
    return sorted((terrain_dir / "grass").glob("*.jpg"))[:n]


def test_folder_of_images_in_name_order(tmp_path, terrain_dir):
    for i, src in enumerate(_images(terrain_dir, 3)):
        (tmp_path / f"{i:02d}.jpg").write_bytes(src.read_bytes())
    (tmp_path / "notes.txt").write_text("not an image")
    cv2.imwrite(str(tmp_path / "03.png"), np.full((20, 30, 3), 200, np.uint8))
    with open_camera(str(tmp_path)) as cam:
        assert isinstance(cam, FolderCamera)
        frames = [cam.read() for _ in range(4)]
        assert cam.read() is None
    assert [f.index for f in frames] == [0, 1, 2, 3]
    assert frames[0].jpeg == (tmp_path / "00.jpg").read_bytes()
    assert frames[0].image.ndim == 3 and frames[0].image.dtype == np.uint8
    assert frames[3].jpeg is None and frames[3].image.shape == (20, 30, 3)
    assert cv2.imdecode(np.frombuffer(frames[3].jpeg_bytes(), np.uint8), cv2.IMREAD_COLOR).shape == (20, 30, 3)


def test_folder_with_a_broken_image_is_an_error(tmp_path):
    (tmp_path / "a.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    with open_camera(str(tmp_path)) as cam, pytest.raises(CameraError, match="not a readable image"):
        cam.read()


def test_empty_folder_and_missing_source(tmp_path):
    with pytest.raises(CameraError, match="no .jpg"):
        open_camera(str(tmp_path))
    with pytest.raises(CameraError, match="neither"):
        open_camera(str(tmp_path / "absent.avi"))


def test_video_file_written_with_videowriter(tmp_path):
    path = tmp_path / "walk.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert writer.isOpened()
    for level in (40, 120, 200):
        writer.write(np.full((48, 64, 3), level, np.uint8))
    writer.release()
    with open_camera(str(path)) as cam:
        assert isinstance(cam, OpenCVCamera)
        frames = []
        while (frame := cam.read()) is not None:
            frames.append(frame)
    assert len(frames) == 3
    assert [abs(f.image.mean() - level) < 10 for f, level in zip(frames, (40, 120, 200))] == [True] * 3


def test_not_a_video_is_an_error(tmp_path):
    path = tmp_path / "fake.avi"
    path.write_bytes(b"nothing here")
    with pytest.raises(CameraError, match="cannot open"):
        open_camera(str(path))


@pytest.fixture
def snapshot_server(terrain_dir):
    """A tiny http.server serving /frame.jpg (a different real image each time) and /bad.jpg."""
    images = [p.read_bytes() for p in _images(terrain_dir, 2)]
    served = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - http.server API
            if self.path == "/frame.jpg":
                body = images[len(served) % len(images)]
                served.append(body)
            elif self.path == "/bad.jpg":
                body = b"garbage"
            else:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "image/jpeg")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}", served
    server.shutdown()
    server.server_close()


def test_snapshot_url_fetches_one_jpeg_per_frame(snapshot_server):
    base, served = snapshot_server
    with open_camera(base + "/frame.jpg") as cam:
        assert isinstance(cam, SnapshotCamera)
        frames = [cam.read() for _ in range(3)]
    assert len(served) == 3
    assert [f.jpeg for f in frames] == served
    assert frames[0].jpeg != frames[1].jpeg and frames[0].image.shape[2] == 3


def test_snapshot_errors(snapshot_server):
    base, _ = snapshot_server
    with pytest.raises(CameraError, match="not a readable image"):
        open_camera(base + "/bad.jpg")
    with pytest.raises(CameraError, match="cannot fetch"):
        open_camera(base + "/missing.jpg")
