"""Untrusted images and model files: the pixel limit, skipped folder images, model layout checks,
concurrent model writes, and training on every image with cross-validation."""

from __future__ import annotations

import copy
import http.server
import json
import struct
import threading
import zlib

import cv2
import numpy as np
import pytest

from amos.camera import MAX_FRAME_PIXELS, CameraError, open_camera
from amos.cli import main
from amos.vision import ModelFormatError, TerrainClassifier, VisionError, load_image_folder
from amos.vision.data import block_folds, widest_gap
from amos.vision.images import MAX_PIXELS, check_image, decode_image, read_image
from amos.vision.modelfile import PARAMETERS, read_model, write_model
from amos.vision.training import train_classifier


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_header_only(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width`` x ``height`` and whose image data is a few bytes."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", zlib.compress(b"\0" * 64)) + _png_chunk(b"IEND", b"")


def jpeg_declaring(width: int, height: int) -> bytes:
    """A real JPEG with its frame header (SOF0) patched to ``width`` x ``height``."""
    ok, buf = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (32, 32, 3), np.uint8))
    data = bytearray(buf.tobytes())
    sof = data.find(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def _texture(seed: int, size: int = 48) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (size, size, 3), np.uint8)


# -- the pixel limit ------------------------------------------------------------------------


def test_a_large_header_is_refused_before_any_decoding():
    # the image data could not even be decoded: only the header can have refused it
    with pytest.raises(VisionError, match=r"declares over \d+ pixels, more than the 50000000"):
        check_image(png_header_only(20000, 20000), "frame")
    with pytest.raises(VisionError, match=r"declares over \d+ pixels, more than the 50000000"):
        check_image(jpeg_declaring(60000, 60000), "frame")
    with pytest.raises(VisionError, match=r"8000x7000 pixels, more than the 50000000"):
        check_image(jpeg_declaring(8000, 7000), "frame")
    with pytest.raises(VisionError, match=r"pixels, more than the 1000"):
        decode_image(cv2.imencode(".png", _texture(0))[1].tobytes(), "frame", max_pixels=1000)


def test_sound_images_pass_and_damaged_ones_say_why(tmp_path):
    image = _texture(1, 64)
    png = cv2.imencode(".png", image)[1].tobytes()
    jpg = cv2.imencode(".jpg", image)[1].tobytes()
    assert check_image(png, "png") == (64, 64)
    assert np.array_equal(decode_image(png, "png"), image)
    (tmp_path / "named-png.jpg").write_bytes(png)  # the bytes decide, not the file name
    assert np.array_equal(read_image(tmp_path / "named-png.jpg"), image)
    for data, reason in (
        (png[: len(png) // 2], "truncated or corrupt"),
        (jpg[: len(jpg) // 2], "truncated or corrupt"),
        (b"", "empty"),
        (b"GIF89a" + bytes(100), "not a PNG, JPEG"),
        (bytes(np.random.default_rng(2).integers(0, 256, 4096, np.uint8)), "not a PNG, JPEG"),
    ):
        with pytest.raises(VisionError, match=reason):
            decode_image(data, "frame")
    with pytest.raises(VisionError, match="does not exist"):
        read_image(tmp_path / "missing.png")
    with pytest.raises(VisionError, match="smaller than 8x8"):
        check_image(cv2.imencode(".png", _texture(3, 5))[1].tobytes(), "tiny", min_side=8)


def test_camera_frames_above_4k_are_refused_from_the_header(tmp_path):
    assert MAX_FRAME_PIXELS < MAX_PIXELS
    (tmp_path / "a.jpg").write_bytes(jpeg_declaring(5000, 5000))
    with open_camera(str(tmp_path)) as cam, pytest.raises(CameraError, match="5000x5000 pixels, more than the 8294400"):
        cam.read()


def test_a_video_larger_than_4k_is_refused_when_opened(tmp_path):
    path = tmp_path / "big.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 5, (4000, 2200))
    writer.write(np.zeros((2200, 4000, 3), np.uint8))
    writer.release()
    with pytest.raises(CameraError, match="4000x2200 pixels, more than the 8294400"):
        open_camera(str(path))


@pytest.fixture
def snapshot_url():
    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - http.server API
            body = png_header_only(20000, 20000)
            self.send_response(200)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}/snap.jpg"
    server.shutdown()
    server.server_close()


def test_a_snapshot_declaring_20000_square_is_refused(snapshot_url):
    with pytest.raises(CameraError, match="snap.jpg declares over"):
        open_camera(snapshot_url)


# -- folders --------------------------------------------------------------------------------


def test_folder_skips_tiny_huge_and_broken_images_with_their_reasons(tmp_path, caplog):
    for n in range(3):
        (tmp_path / "sand").mkdir(exist_ok=True)
        cv2.imwrite(str(tmp_path / "sand" / f"{n}.png"), _texture(n))
    cv2.imwrite(str(tmp_path / "sand" / "tiny.png"), _texture(9, 5))
    (tmp_path / "sand" / "huge.png").write_bytes(png_header_only(20000, 20000))
    (tmp_path / "sand" / "cut.jpg").write_bytes(cv2.imencode(".jpg", _texture(4))[1].tobytes()[:300])
    folder = load_image_folder(tmp_path)
    assert [p.name for p in folder.paths] == ["0.png", "1.png", "2.png"]
    reasons = dict(folder.skipped_files)
    assert folder.skipped == 3
    assert "smaller than 8x8" in reasons["sand/tiny.png"]
    assert "more than the 50000000" in reasons["sand/huge.png"]
    assert "truncated or corrupt" in reasons["sand/cut.jpg"]
    assert "skipped 3 files" in caplog.text and "sand/tiny.png" in caplog.text


def test_block_folds_test_every_image_once_per_class_with_a_gap():
    labels = ["a"] * 40 + ["b"] * 31
    folds = block_folds(labels, n_folds=4, gap=2)
    tested = np.concatenate([f.test for f in folds])
    assert sorted(tested) == list(range(len(labels)))
    for fold in folds:
        assert set(np.asarray(labels)[fold.test]) == {"a", "b"}  # stratified
        for lo, hi in ((0, 40), (40, 71)):
            test = fold.test[(fold.test >= lo) & (fold.test < hi)]
            train = fold.train[(fold.train >= lo) & (fold.train < hi)]
            assert np.all(np.diff(test) == 1)  # one contiguous block in file order
            assert np.min(np.abs(train[:, None] - test[None, :])) > 2
    with pytest.raises(VisionError, match="fewer than 3 blocks"):
        block_folds(["a"] * 2 + ["b"] * 40, n_folds=3, gap=5)


def test_a_small_class_gets_a_narrower_gap_and_still_trains_in_every_fold(caplog):
    """The smallest class that folds has k images: its gap narrows (logged), the big class keeps the whole gap."""
    labels = ["a"] * 12 + ["b"] * 40
    folds = block_folds(labels, n_folds=3, gap=5)
    assert "narrowed from 5" in caplog.text and "a (12 images): 3" in caplog.text and "b (40" not in caplog.text
    for fold in folds:
        a_train, a_test = fold.train[fold.train < 12], fold.test[fold.test < 12]
        assert len(a_train) and np.min(np.abs(a_train[:, None] - a_test[None, :])) > 3  # the narrowed gap, kept
        b_train, b_test = fold.train[fold.train >= 12], fold.test[fold.test >= 12]
        assert np.min(np.abs(b_train[:, None] - b_test[None, :])) > 5
    assert widest_gap(12, 3, [np.array([1])], 5) == 3  # middle block 4..7: 3 files each side leave 0 and 11
    assert widest_gap(3, 3, [np.array([f]) for f in range(3)], 5) == 0  # one image per block: no gap at all
    tiny = block_folds(["a"] * 3 + ["b"] * 3, n_folds=3)
    assert all(len(f.train) == 4 and len(f.test) == 2 for f in tiny)
    with pytest.raises(VisionError, match="at least 2 folds"):
        block_folds(labels, n_folds=1)


# -- model files ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def hue_model() -> TerrainClassifier:
    images, labels = [], []
    for hue, name in ((20, "sand"), (60, "grass"), (110, "water")):
        for s in range(6):
            hsv = np.zeros((32, 32, 3), np.uint8)
            hsv[..., 0] = (hue + np.random.default_rng(s).integers(-6, 7, (32, 32))) % 180
            hsv[..., 1:] = 200
            images.append(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR))
            labels.append(name)
    return TerrainClassifier(features="hue").fit(images, labels)


def test_parameters_checked_are_the_classifiers_parameters():
    assert set(PARAMETERS) == set(TerrainClassifier().get_params())


CRAFTED = [
    ("params", "vocabulary_size", "many", "parameter vocabulary_size"),
    ("params", "cv_threads", 10**12, "parameter cv_threads"),
    ("params", "cv_threads", "4", "parameter cv_threads"),
    ("params", "power", -1.0, "parameter power"),
    ("params", "max_side", float("nan"), "parameter max_side"),
    ("params", "max_keypoints", 10**12, "parameter max_keypoints"),
    ("params", "contrast_threshold", [], "parameter contrast_threshold"),
    ("params", "root_sift", 1, "parameter root_sift"),
    ("params", "features", "pixels", "unknown features"),
    ("params", "evil", 1, "unknown parameter 'evil'"),
    ("params", "kernel", None, "kernel"),
    (None, "params", [1, 2], "params is not an object"),
    (None, "classes", "sand", "classes is not a list"),
    (None, "classes", ["sand", "sand", "sand"], "classes is not a list"),
    (None, "gamma", -1.0, "gamma is not a number"),
    (None, "training", [], "training is not an object"),
    ("training", "test_files", 7, "training.test_files"),
]


@pytest.mark.parametrize(("where", "key", "value", "message"), CRAFTED, ids=[f"{w}.{k}={v!r}" for w, k, v, _ in CRAFTED])
def test_crafted_metadata_with_a_valid_digest_is_refused(hue_model, tmp_path, where, key, value, message):
    hue_model.save(tmp_path / "m.npz")
    meta, arrays = read_model(tmp_path / "m.npz")
    for name in ("format", "version"):
        meta.pop(name)
    (meta if where is None else meta[where])[key] = value
    write_model(tmp_path / "crafted.npz", meta, arrays)  # a fresh digest: only the layout check can refuse it
    with pytest.raises(ModelFormatError, match=message):
        TerrainClassifier.load(tmp_path / "crafted.npz")


def test_missing_parameter_and_damaged_compressed_data_are_refused(hue_model, tmp_path):
    hue_model.save(tmp_path / "m.npz")
    meta, arrays = read_model(tmp_path / "m.npz")
    del meta["params"]["seed"]
    write_model(tmp_path / "missing.npz", {k: v for k, v in meta.items() if k not in ("format", "version")}, arrays)
    with pytest.raises(ModelFormatError, match="parameter seed is missing"):
        read_model(tmp_path / "missing.npz")
    data = bytearray((tmp_path / "m.npz").read_bytes())
    data[120] ^= 0xFF  # inside the first member's deflate stream
    (tmp_path / "flipped.npz").write_bytes(bytes(data))
    with pytest.raises(ModelFormatError, match="truncated, corrupt"):
        read_model(tmp_path / "flipped.npz")


def test_an_array_header_declaring_more_than_its_bytes_is_refused(hue_model, tmp_path):
    import io
    import zipfile

    hue_model.save(tmp_path / "m.npz")
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**6)})
    with zipfile.ZipFile(tmp_path / "m.npz") as src, zipfile.ZipFile(tmp_path / "absurd.npz", "w") as dst:
        for info in src.infolist():
            data = header.getvalue() + bytes(16) if info.filename == "support_vectors.npy" else src.read(info)
            dst.writestr(info.filename, data)
    with pytest.raises(ModelFormatError, match=r"declares shape \(1000000, 1000000\)"):
        read_model(tmp_path / "absurd.npz")


def test_two_writers_of_one_model_never_share_a_partial_file(hue_model, tmp_path):
    path = tmp_path / "model.npz"
    models = []
    for i in range(4):
        m = copy.deepcopy(hue_model)
        m.training_ = {"writer": i, "padding": list(range(20000))}  # big enough to overlap
        models.append(m)
    barrier = threading.Barrier(len(models))
    errors: list[Exception] = []

    def write(model):
        barrier.wait()
        for _ in range(10):
            try:
                model.save(path)
            except Exception as exc:  # noqa: BLE001 - collected and asserted below
                errors.append(exc)

    threads = [threading.Thread(target=write, args=(m,)) for m in models]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert TerrainClassifier.load(path).training_["writer"] in range(4)
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]  # no temporary file left


# -- training on every image ----------------------------------------------------------------


def test_train_all_reports_cross_validated_accuracy(terrain_dir, tmp_path, capsys):
    data = tmp_path / "terrain"
    for name in ("brick", "grass", "gravel"):
        (data / name).mkdir(parents=True)
        files = sorted((terrain_dir / name).iterdir(), key=lambda p: int(p.stem))[::10][:24]
        for f in files:
            (data / name / f.name).symlink_to(f)
    (data / "grass" / "9999.png").write_bytes(png_header_only(20000, 20000))
    out = tmp_path / "robot.npz"
    argv = ["vision", "train", str(data), "--all", "--folds", "3", "--paper", "--vocabulary-size", "20",
            "--train-per-class", "5", "--out", str(out), "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    cv = report["cross_validation"]
    assert report["n_test"] == 0 and report["test"] is None and report["skipped"] == 1
    assert report["n_train"] == 15  # 5 a class, from every block: nothing held out
    assert cv["folds"] == 3 and len(cv["fold_accuracy"]) == 3
    assert cv["n"] == 72 and sum(map(sum, cv["confusion"])) <= 72  # every image predicted once
    assert cv["accuracy"] >= 0.6  # three textures, chance is 0.33
    model = TerrainClassifier.load(out)
    assert model.training_["test_files"] == [] and model.training_["cross_validation"]["folds"] == 3
    assert main(["vision", "train", str(data), "--all", "--folds", "1", "--out", str(out)]) == 1
    assert "at least 2 folds" in capsys.readouterr().err


def test_train_all_library_call_refuses_a_held_out_block_with_folds(tmp_path):
    with pytest.raises(VisionError, match="test_blocks=0"):
        train_classifier(tmp_path, test_blocks=1, folds=3)
