"""Camera and textures, in process: rendering, image folders, HTTP snapshot and MJPEG."""

from __future__ import annotations

import urllib.request

import cv2
import numpy as np
import pytest

from emulator.camera import (
    JPEG_QUALITY,
    CameraError,
    CameraRenderer,
    CameraServer,
    CameraView,
    FolderImages,
    TextureImages,
    parse_image_range,
)
from emulator.textures import TEXTURE_CLASSES, texture, write_folder


def view(x=1.0, speed=0.0, terrain="grass", step=0):
    return CameraView(step=step, x_m=x, speed_m_s=speed, terrain=terrain)


def sharpness(img: np.ndarray) -> float:
    """Mean squared vertical gradient: falls when blurred along the walking direction."""
    g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float64)
    return float(np.mean(np.diff(g, axis=0) ** 2))


@pytest.fixture(scope="module")
def renderer():
    return CameraRenderer(TextureImages(seed=0), image_step_m=0.25)


def test_textures_deterministic_and_distinct_per_class():
    a = texture("sand", 64, seed=1, index=2)
    assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    assert np.array_equal(a, texture("sand", 64, seed=1, index=2))
    assert not np.array_equal(a, texture("sand", 64, seed=1, index=3))
    means = np.array([texture(c, 96).reshape(-1, 3).mean(0) for c in TEXTURE_CLASSES])
    # mean colours of every pair of classes differ by more than a few levels
    gaps = [np.abs(means[i] - means[j]).max()
            for i in range(len(means)) for j in range(i + 1, len(means))]
    assert min(gaps) > 8


def test_textures_command_writes_a_labelled_folder(tmp_path):
    from emulator.cli import main

    assert main(["textures", "--out", str(tmp_path), "--per-class", "2", "--size", "32",
                 "--classes", "sand,grass"]) == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.jpg")) == [
        "grass/0.jpg", "grass/1.jpg", "sand/0.jpg", "sand/1.jpg"]
    assert cv2.imread(str(tmp_path / "sand" / "1.jpg")).shape == (32, 32, 3)


def test_render_size_determinism_and_terrain(renderer):
    a = renderer.render(view())
    assert a.shape == (360, 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, renderer.render(view()))
    assert renderer.jpeg(view()) == renderer.jpeg(view(step=0))
    assert np.abs(a.astype(int) - renderer.render(view(terrain="floor")).astype(int)).mean() > 20


def test_image_advances_with_position(renderer):
    same = renderer.render(view(x=1.01))
    nxt = renderer.render(view(x=1.26))
    assert np.array_equal(renderer.render(view(x=1.0)), same)
    assert not np.array_equal(same, nxt)


def test_motion_blur_grows_with_speed(renderer):
    still, slow, fast = (sharpness(renderer.render(view(speed=s))) for s in (0.0, 0.1, 0.4))
    assert still > slow > fast
    assert fast < 0.7 * still


def test_image_range_parsing():
    assert parse_image_range("0.8:1.0") == (0.8, 1.0)
    for bad in ("0.8", "a:b", "0.9:0.1", "0:1.5"):
        with pytest.raises(CameraError):
            parse_image_range(bad)


def test_folder_range_shows_only_its_slice(tmp_path):
    write_folder(tmp_path, per_class=10, size=32, classes=("sand", "grass"))
    shown = FolderImages(tmp_path, (0.8, 1.0))
    all_sand = sorted((tmp_path / "sand").iterdir())  # 0.jpg 1.jpg ... 9.jpg by name
    allowed = [cv2.imread(str(p)) for p in all_sand[8:]]
    held_back = [cv2.imread(str(p)) for p in all_sand[:8]]
    for pos in range(6):
        img = shown.image("sand", pos)
        assert any(np.array_equal(img, a) for a in allowed)
        assert not any(np.array_equal(img, h) for h in held_back)
    with pytest.raises(CameraError, match="no images for terrain"):
        shown.require({"sand", "gravel"})
    shown.require({"sand", "grass"})


def test_real_terrain_folder_upscaled(terrain_dir):
    r = CameraRenderer(FolderImages(terrain_dir, (0.8, 1.0)))
    img = r.render(view(terrain="gravel"))
    assert img.shape == (360, 640, 3)


def test_bad_folder_is_a_clear_error(tmp_path):
    with pytest.raises(CameraError, match="not a folder"):
        FolderImages(tmp_path / "nope")
    with pytest.raises(CameraError, match="no <class>/<image>"):
        FolderImages(tmp_path)


def test_http_snapshot_and_mjpeg_stream(renderer):
    state = {"view": view(x=0.0, terrain="sand")}
    server = CameraServer(renderer, lambda: state["view"], port=0, fps=30)
    try:
        with urllib.request.urlopen(server.snapshot_url, timeout=5) as resp:
            assert resp.headers["Content-Type"] == "image/jpeg"
            first = resp.read()
        img = cv2.imdecode(np.frombuffer(first, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (360, 640, 3)
        state["view"] = view(x=0.0, terrain="grass", step=1)  # the state moved on
        with urllib.request.urlopen(server.snapshot_url, timeout=5) as resp:
            assert resp.read() != first
        cap = cv2.VideoCapture(server.stream_url, cv2.CAP_FFMPEG)
        try:
            assert cap.isOpened()
            ok, frame = cap.read()
            assert ok and frame.shape == (360, 640, 3)
        finally:
            cap.release()
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(f"http://127.0.0.1:{server.port}/nothing", timeout=5)
    finally:
        server.close()


def test_a_snapshot_is_the_encoded_picture_and_only_the_picture_key_changes_it():
    """JPEGs are kept per picture_key: views that differ only in what the picture ignores (the
    step, x within one image, speed within one blur pixel) get the same bytes, which are the
    encoding of render(view); a view with another image or blur gets other bytes."""
    renderer = CameraRenderer(TextureImages(seed=0), image_step_m=0.25)
    first = view(x=1.01, speed=0.1, step=3)
    same = view(x=1.2, speed=0.101, step=40)
    assert renderer.picture_key(first) == renderer.picture_key(same)
    data = renderer.jpeg(first)
    ok, fresh = cv2.imencode(".jpg", renderer.render(same), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    assert ok and renderer.jpeg(same) == data == fresh.tobytes()
    assert renderer.jpeg(view(x=1.3, speed=0.1)) != data  # the next image
    assert renderer.jpeg(view(x=1.01, speed=0.2)) != data  # more blur
