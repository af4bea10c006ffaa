"""Bad-input campaign for `amos vision`: broken images and model files through the real CLI.

Every case runs ``amos vision classify|evaluate|train`` and must end with exit
code 0 (the input was usable after all) or 1 (the documented "error" code of
``amos``, an AmosError) and one line on stderr starting "amos: error:";
"Traceback" never appears. Each test prints its count of cases tried and
cases that ended cleanly.

The campaigns call the CLI's entry (``amos.cli.main``) in this process, with
its stderr caught as a subprocess's would be (Python's and the native
libraries' file descriptor 2, warnings, log records); every
``CLI_EVERY``-th case, the folder and train cases and the memory check run
``python -m amos`` as a subprocess, as a user does (each such interpreter
imports scikit-learn: about 3 s of CPU).
"""

from __future__ import annotations

import functools
import io
import os
import re
import struct
import subprocess
import sys
import zipfile
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data

from amos.cli import main as amos_main
from amos.exit_codes import EXIT_ERROR
from amos.vision.modelfile import read_model, write_model
from amos.vision.training import train_classifier
from cli_in_process import fresh_warning_filters, run_here

#: Its module fixtures are built once: under --dist loadgroup (pyproject) its tests share one worker.
pytestmark = [pytest.mark.timeout(1200), pytest.mark.xdist_group(__name__)]
#: Of a campaign's cases, every CLI_EVERY-th runs as its own `python -m amos` (the rest in this process).
CLI_EVERY = 20

ROOT = Path(__file__).resolve().parents[1]
#: Peak memory allowed to `classify` of a 20000 x 20000 PNG: decoding it would take 1.2 GB.
REFUSED_RSS_BYTES = 600 * 1024 * 1024


@dataclass(frozen=True)
class Case:
    """One CLI run: ``expect`` is "error" (exit 1, one line naming ``message``), "ok" or "either"."""

    name: str
    argv: tuple[str, ...]
    expect: str
    message: str = ""


@dataclass(frozen=True)
class Outcome:
    code: int
    stdout: str
    stderr: str
    max_rss_bytes: int


#: `LAUNCH FD ARGV...` starts ARGV and writes "exit-code peak-RSS-KiB" to FD. A process's peak RSS counts
#: the image it was forked from, so `amos` is started from this small interpreter, not from the test's
#: process (a pytest-xdist worker grown to 700 MB made a refused image look like 700 MB).
_LAUNCH = (
    "import os, subprocess, sys\n"
    "p = subprocess.Popen(sys.argv[2:])\n"
    "_, status, usage = os.wait4(p.pid, 0)\n"
    "p.returncode = os.waitstatus_to_exitcode(status)\n"
    "os.write(int(sys.argv[1]), f'{p.returncode} {usage.ru_maxrss}'.encode())\n"
)


def run_amos(argv) -> Outcome:
    """`python -m amos ARGV` in a subprocess; its own peak RSS from wait4 (in a small launcher)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="default")
    with open(os.devnull, "rb") as stdin:
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        res_r, res_w = os.pipe()
        launcher = subprocess.Popen([sys.executable, "-c", _LAUNCH, str(res_w), sys.executable, "-m", "amos", *argv],
                                    stdin=stdin, stdout=out_w, stderr=err_w, env=env, cwd=ROOT, pass_fds=(res_w,))
        os.close(out_w)
        os.close(err_w)
        os.close(res_w)
        with ThreadPoolExecutor(3) as pool:
            out = pool.submit(_drain, out_r)
            err = pool.submit(_drain, err_r)
            res = pool.submit(_drain, res_r)
            launcher.wait()
            stdout, stderr, result = out.result(), err.result(), res.result()
    code, max_rss_kib = map(int, result.split())
    return Outcome(code, stdout, stderr, max_rss_kib * 1024)


@pytest.fixture(scope="module")
def cli_warning_filters() -> list[tuple]:
    """A fresh `python -m amos vision` process's warning filters (PYTHONWARNINGS=default, then what amos
    sets on import)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONWARNINGS="default")
    return fresh_warning_filters(("amos.cli", "amos.vision", "amos.vision.cli", "amos.vision.images"), env, ROOT)


def run_amos_here(argv, filters: list[tuple]) -> Outcome:
    """``amos ARGV`` through ``amos.cli.main`` in this process (tests/cli_in_process.py). No RSS (0)."""
    return Outcome(*run_here(amos_main, argv, filters), 0)


def _drain(fd: int) -> str:
    with os.fdopen(fd, "rb") as stream:
        return stream.read().decode(errors="replace")


def problem(case: Case, outcome: Outcome) -> str | None:
    """Why the outcome is not clean, or None."""
    if "Traceback" in outcome.stdout + outcome.stderr:
        return "Traceback"
    # progress bars redraw with "\r" and are not lines of their own
    errors = [line for line in outcome.stderr.split("\n") if line.strip() and "\r" not in line]
    if outcome.code == EXIT_ERROR and case.expect in ("error", "either"):
        if len(errors) != 1 or not errors[0].startswith("amos: error: "):
            return f"not one error line: {errors!r}"
        if case.message not in errors[0]:
            return f"error does not say {case.message!r}: {errors[0]!r}"
        return None
    if outcome.code == 0 and case.expect in ("ok", "either"):
        return None if "amos: error" not in outcome.stderr else "exit 0 with an error line"
    return f"exit {outcome.code}, expected {case.expect}: {outcome.stderr[-300:]!r}"


def campaign(cases: list[Case], filters: list[tuple]) -> tuple[int, int, list[str]]:
    """(tried, clean, failures) of ``cases``: every CLI_EVERY-th as a subprocess (beside the others), the
    rest in this process (under ``filters``: ``cli_warning_filters``)."""
    with ThreadPoolExecutor(2) as pool:
        children = {i: pool.submit(run_amos, c.argv) for i, c in enumerate(cases) if i % CLI_EVERY == 0}
        here = {i: run_amos_here(c.argv, filters) for i, c in enumerate(cases) if i not in children}
        outcomes = [children[i].result() if i in children else here[i] for i in range(len(cases))]
    failures = [f"{c.name}: {p}" for c, o in zip(cases, outcomes) if (p := problem(c, o))]
    return len(cases), len(cases) - len(failures), failures


# -- corpus -----------------------------------------------------------------------------------


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def zero_png(width: int, height: int, rows_per_block: int = 100) -> bytes:
    """A valid 8-bit grey PNG of zeros, built in milliseconds: fully flushed deflate blocks of
    zero rows are byte-identical, so one is compressed and repeated (Adler-32 of n zeros is n << 16 | 1)."""
    deflate = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = bytes((width + 1) * rows_per_block)
    repeated = deflate.compress(block) + deflate.flush(zlib.Z_FULL_FLUSH)
    raw = repeated * (height // rows_per_block) + deflate.flush()
    adler = ((((width + 1) * (height // rows_per_block) * rows_per_block) % 65521) << 16) | 1
    ihdr = struct.pack(">IIBBBBB", width, (height // rows_per_block) * rows_per_block, 8, 0, 0, 0, 0)
    idat = b"\x78\xda" + raw + struct.pack(">I", adler)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def _patched(data: bytes, marker: bytes, offset: int, value: bytes) -> bytes:
    at = data.find(marker) + offset
    return data[:at] + value + data[at + len(value) :]


def bad_images(good: np.ndarray) -> dict[str, tuple[bytes, str, str]]:
    """name → (bytes, expect, message) for `classify`."""
    png = cv2.imencode(".png", good)[1].tobytes()
    jpg = cv2.imencode(".jpg", good)[1].tobytes()
    bmp = cv2.imencode(".bmp", good)[1].tobytes()
    tif = cv2.imencode(".tiff", good)[1].tobytes()
    webp = cv2.imencode(".webp", good)[1].tobytes()
    ppm = cv2.imencode(".ppm", good)[1].tobytes()
    idat = png.find(b"IDAT")
    n = struct.unpack(">I", png[idat - 4 : idat])[0]
    bad_zlib = bytearray(png)
    bad_zlib[idat + 4 + n // 2] ^= 0xFF
    bad_zlib[idat + 4 + n : idat + 8 + n] = struct.pack(">I", zlib.crc32(bytes(bad_zlib[idat : idat + 4 + n])))
    flipped = bytearray(png)
    flipped[idat + 4 + n // 2] ^= 0xFF
    rng = np.random.default_rng(0)
    return {
        "zero-byte.png": (b"", "error", "is empty"),
        "truncated.jpg": (jpg[: len(jpg) // 2], "error", "truncated or corrupt"),
        "truncated-header.jpg": (jpg[:40], "error", "not a readable image"),
        "truncated.png": (png[: len(png) // 2], "error", "truncated or corrupt"),
        "truncated.bmp": (bmp[: len(bmp) // 2], "error", "truncated or corrupt"),
        "truncated.tiff": (tif[: len(tif) // 2], "error", "not a readable image"),
        "truncated.webp": (webp[: len(webp) // 2], "error", "not a readable image"),
        "truncated.ppm": (ppm[: len(ppm) // 2], "error", "truncated or corrupt"),
        "crc-flipped.png": (bytes(flipped), "error", "truncated or corrupt"),
        "bad-deflate-valid-crc.png": (bytes(bad_zlib), "error", "truncated or corrupt"),
        "huge-header.png": (png[:8] + _chunk(b"IHDR", struct.pack(">II", 9000, 9000) + png[24:29]) + png[33:], "error",
                            "9000x9000 pixels, more than the 50000000"),
        "huge-header.jpg": (_patched(jpg, b"\xff\xc0", 5, struct.pack(">HH", 9000, 9000)), "error", "9000x9000 pixels, more than"),
        "huge-header.bmp": (_patched(bmp, b"BM", 18, struct.pack("<ii", 30000, 30000)), "error", "pixels, more than the 50000000"),
        "huge-header.ppm": (b"P6\n30000 30000\n255\n" + bytes(300), "error", "pixels, more than the 50000000"),
        "tiny-5px.png": (cv2.imencode(".png", good[:5, :5])[1].tobytes(), "error", "at least 8x8"),
        "one-pixel.jpg": (cv2.imencode(".jpg", good[:1, :1])[1].tobytes(), "error", "at least 8x8"),
        "garbage.jpg": (bytes(rng.integers(0, 256, 5000, np.uint8)), "error", "not a readable image"),
        "text.png": (b"this is not an image\n" * 10, "error", "not a readable image"),
        "gif-named.jpg": (b"GIF89a\x10\x00\x10\x00\x00\x00\x00;", "error", "not a readable image"),
        "jpeg-named.png": (jpg, "ok", ""),  # the bytes decide, not the name
        "grey-16bit.png": (cv2.imencode(".png", (good[..., 0].astype(np.uint16) * 257))[1].tobytes(), "ok", ""),
    }


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return build_corpus(tmp_path_factory.mktemp("bad-inputs"))


def build_corpus(root: Path) -> Path:
    """``root/terrain`` (3 classes of 25 real texture crops), ``root/model.npz`` trained on it, ``root/images``."""
    data = root / "terrain"
    for name in ("grass", "gravel", "brick"):
        image = getattr(skimage.data, name)()
        (data / name).mkdir(parents=True)
        for n, y in enumerate(range(0, 512 - 96 + 1, 84)):
            for m, x in enumerate(range(0, 512 - 96 + 1, 84)):
                cv2.imwrite(str(data / name / f"{n * 10 + m}.png"), image[y : y + 96, x : x + 96])
    model, _ = train_classifier(data, train_per_class=8, vocabulary_size=12, blur_augment=0, evaluate_test=False)
    model.save(root / "model.npz")
    good = cv2.cvtColor(skimage.data.brick()[:96, :96], cv2.COLOR_GRAY2BGR)
    images = root / "images"
    images.mkdir()
    for name, (content, _, _) in bad_images(good).items():
        (images / name).write_bytes(content)
    return root


# -- images -----------------------------------------------------------------------------------


def test_bad_images_through_classify(corpus, capsys, cli_warning_filters):
    model = str(corpus / "model.npz")
    cases = [Case(name, ("vision", "classify", model, str(corpus / "images" / name)), expect, message)
             for name, (_, expect, message) in bad_images(np.zeros((96, 96, 3), np.uint8)).items()]
    cases += [
        Case("missing file", ("vision", "classify", model, str(corpus / "nowhere.png")), "error", "does not exist"),
        Case("a folder", ("vision", "classify", model, str(corpus / "images")), "error", "does not exist or is not a file"),
    ]
    tried, clean, failures = campaign(cases, cli_warning_filters)
    with capsys.disabled():
        print(f"\nbad images through classify: {tried} tried, {clean} clean")
    assert failures == []


def test_in_process_runs_end_as_the_cli_does(corpus, cli_warning_filters):
    """The in-process runner is faithful: exit code, stdout and stderr as `python -m amos` gives them."""
    model = str(corpus / "model.npz")
    argvs = [("vision", "classify", model, str(corpus / "images" / "truncated.png")),
             ("vision", "classify", model, "--no-such-option"),  # argparse: exit 2, usage on stderr
             ("vision", "classify", model, str(corpus / "images" / "jpeg-named.png"))]
    with ThreadPoolExecutor(len(argvs)) as pool:
        children = list(pool.map(run_amos, argvs))
    timeless = functools.partial(re.sub, r"[0-9.]+ ms", "N ms")  # the classification's own time
    for argv, child in zip(argvs, children):
        here = run_amos_here(argv, cli_warning_filters)
        assert (here.code, timeless(here.stdout), here.stderr) == (child.code, timeless(child.stdout), child.stderr)
    assert [c.code for c in children] == [EXIT_ERROR, 2, 0]


def test_a_20000_square_png_is_refused_without_decoding(corpus, tmp_path):
    path = tmp_path / "20000x20000.png"
    path.write_bytes(zero_png(20000, 20000))
    assert path.stat().st_size < 1_500_000
    outcome = run_amos(["vision", "classify", str(corpus / "model.npz"), str(path)])
    case = Case("20000x20000", (), "error", "more than the 50000000")
    assert problem(case, outcome) is None
    assert outcome.max_rss_bytes < REFUSED_RSS_BYTES  # 20000 x 20000 x 3 bytes were never allocated


def test_bad_images_in_folders_are_skipped_and_counted(corpus, tmp_path):
    mixed = tmp_path / "mixed"
    for class_dir in (corpus / "terrain").iterdir():
        (mixed / class_dir.name).mkdir(parents=True)
        for f in class_dir.iterdir():
            (mixed / class_dir.name / f.name).symlink_to(f)
    bad = [p for p in (corpus / "images").iterdir() if p.name not in ("jpeg-named.png", "grey-16bit.png")]
    for i, path in enumerate(sorted(bad)):
        (mixed / ("grass", "gravel", "brick")[i % 3] / f"z{path.name}").write_bytes(path.read_bytes())
    only_bad = tmp_path / "only-bad" / "grass"
    only_bad.mkdir(parents=True)
    for path in bad:
        (only_bad / path.name).write_bytes(path.read_bytes())
    model = str(corpus / "model.npz")
    cases = [
        Case("evaluate mixed", ("vision", "evaluate", model, str(mixed)), "ok"),
        Case("train mixed", ("vision", "train", str(mixed), "--train-per-class", "6", "--vocabulary-size", "10",
                             "--out", str(tmp_path / "m.npz")), "ok"),
        Case("evaluate only bad", ("vision", "evaluate", model, str(only_bad.parent)), "error", "no readable images"),
        Case("train only bad", ("vision", "train", str(only_bad.parent), "--out", str(tmp_path / "x.npz")), "error", "no readable images"),
    ]
    with ThreadPoolExecutor(2) as pool:
        outcomes = list(pool.map(lambda c: run_amos(c.argv), cases))
    failures = [f"{c.name}: {p}" for c, o in zip(cases, outcomes) if (p := problem(c, o))]
    assert failures == []
    evaluated, trained = outcomes[0], outcomes[1]
    assert f"({len(bad)} skipped)" in evaluated.stdout and f"({len(bad)} skipped)" in trained.stdout
    assert f"skipped {len(bad)} files" in evaluated.stderr
    assert "inv_scale_x" not in evaluated.stderr + trained.stderr


# -- model files ------------------------------------------------------------------------------


def _crafted(root: Path, name: str, change) -> Path:
    meta, arrays = read_model(root / "model.npz")
    meta = {k: v for k, v in meta.items() if k not in ("format", "version")}
    change(meta, arrays)
    write_model(root / "models" / name, meta, arrays)  # with a fresh digest: only the layout check can refuse it
    return root / "models" / name


def _zip_with(root: Path, name: str, member: str, data: bytes) -> Path:
    with zipfile.ZipFile(root / "model.npz") as src, zipfile.ZipFile(root / "models" / name, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, data if info.filename == member else src.read(info))
    return root / "models" / name


def _npy_header(descr: str, shape: tuple) -> bytes:
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": descr, "fortran_order": False, "shape": shape})
    return header.getvalue()


def bad_models(root: Path) -> list[tuple[str, Path, str, str]]:
    """(name, path, expect, message) for `classify`."""
    (root / "models").mkdir(exist_ok=True)
    good = (root / "model.npz").read_bytes()
    out: list[tuple[str, Path, str, str]] = []

    def write(name: str, data: bytes, expect: str = "error", message: str = "") -> None:
        (root / "models" / name).write_bytes(data)
        out.append((name, root / "models" / name, expect, message))

    for at in np.linspace(0, len(good) - 1, 8).astype(int):  # a byte flipped anywhere: refused, or harmless
        data = bytearray(good)
        data[at] ^= 0xFF
        write(f"flipped-at-{at}.npz", bytes(data), "either")
    for cut in (30, len(good) // 2, len(good) - 22, len(good) - 1):
        write(f"truncated-to-{cut}.npz", good[:cut], "error", "model")
    write("empty.npz", b"", "error", "model")
    write("text.npz", b"not a model\n", "error", "truncated, corrupt or not an amos vision model")
    write("png.npz", cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1].tobytes(), "error", "not an amos vision model")
    foreign = io.BytesIO()
    np.savez(foreign, weights=np.arange(10.0))
    write("foreign.npz", foreign.getvalue(), "error", "no metadata")
    bomb = bytearray(good)
    central = bomb.find(b"PK\x01\x02")
    bomb[central + 24 : central + 28] = struct.pack("<I", 0xFFFFFFF0)  # declared uncompressed size
    write("declares-4gb.npz", bytes(bomb), "error", "larger than")
    crafted = {
        "params-not-an-object": (lambda m, a: m.update(params=[1]), "params is not an object"),
        "vocabulary-size-a-string": (lambda m, a: m["params"].update(vocabulary_size="many"), "parameter vocabulary_size"),
        "cv-threads-huge": (lambda m, a: m["params"].update(cv_threads=10**12), "parameter cv_threads"),
        "power-negative": (lambda m, a: m["params"].update(power=-1.0), "parameter power"),
        "max-keypoints-huge": (lambda m, a: m["params"].update(max_keypoints=10**12), "parameter max_keypoints"),
        "unknown-parameter": (lambda m, a: m["params"].update(evil=True), "unknown parameter"),
        "missing-parameter": (lambda m, a: m["params"].pop("seed"), "parameter seed is missing"),
        "missing-classes": (lambda m, a: m.pop("classes"), "classes is not a list"),
        "gamma-a-list": (lambda m, a: m.update(gamma=[1]), "gamma is not a number"),
        "test-files-a-number": (lambda m, a: m["training"].update(test_files=3), "training.test_files"),
        "unknown-features": (lambda m, a: m["params"].update(features="pixels"), "unknown features"),
        "vocabulary-wrong-rows": (lambda m, a: a.update(vocabulary=a["vocabulary"][:3]), "vocabulary does not match"),
        "support-vectors-1d": (lambda m, a: a.update(support_vectors=a["support_vectors"].ravel()), "support vector"),
        "missing-array": (lambda m, a: a.pop("intercept"), "array intercept is missing"),
        "non-finite-array": (lambda m, a: a.update(dual_coef=np.full_like(a["dual_coef"], np.inf)), "non-finite"),
    }
    for name, (change, message) in crafted.items():
        out.append((name, _crafted(root, f"{name}.npz", change), "error", message))
    out.append(("shape-1e12", _zip_with(root, "shape.npz", "support_vectors.npy", _npy_header("<f8", (10**6, 10**6)) + bytes(16)),
                "error", "declares shape"))
    out.append(("object-array", _zip_with(root, "object.npz", "intercept.npy", _npy_header("|O", (3,)) + bytes(24)),
                "error", "not a number type"))
    meta, arrays = read_model(root / "model.npz")
    for name, value, message in (("version-99", 99, "format version 99"), ("foreign-format", "x", "foreign metadata")):
        m = dict(meta, version=value) if name == "version-99" else dict(meta, format=value)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, metadata=np.array(__import__("json").dumps(m)), **arrays)
        write(f"{name}.npz", buffer.getvalue(), "error", message)
    out.append(("missing", root / "models" / "nowhere.npz", "error", "does not exist"))
    out.append(("a folder", root / "models", "error", "does not exist"))
    return out


def test_bad_model_files_through_classify_and_evaluate(corpus, capsys, cli_warning_filters):
    image = str(corpus / "terrain" / "brick" / "0.png")
    models = bad_models(corpus)
    cases = [Case(name, ("vision", "classify", str(path), image), expect, message) for name, path, expect, message in models]
    cases += [Case(f"evaluate {name}", ("vision", "evaluate", str(path), str(corpus / "terrain")), expect, message)
              for name, path, expect, message in models[::8]]
    tried, clean, failures = campaign(cases, cli_warning_filters)
    with capsys.disabled():
        print(f"\nbad model files through classify/evaluate: {tried} tried, {clean} clean")
    assert failures == []


# -- train arguments --------------------------------------------------------------------------


def test_bad_train_requests_are_one_line_errors(corpus, tmp_path, capsys, cli_warning_filters):
    data = str(corpus / "terrain")
    small = ("--train-per-class", "4", "--vocabulary-size", "8")
    cases = [
        Case("out in a missing folder", ("vision", "train", data, *small, "--out", str(tmp_path / "no" / "m.npz")), "error", "cannot write model"),
        Case("out is a folder", ("vision", "train", data, *small, "--out", str(tmp_path)), "error", "cannot write model"),
        Case("one fold", ("vision", "train", data, "--all", "--folds", "1", "--out", str(tmp_path / "m.npz")), "error", "at least 2 folds"),
        Case("more folds than images", ("vision", "train", data, "--all", "--folds", "40", "--out", str(tmp_path / "m.npz")), "error", "40 images per class"),
        Case("data is a file", ("vision", "train", str(corpus / "model.npz"), "--out", str(tmp_path / "m.npz")), "error", "not a directory"),
    ]
    tried, clean, failures = campaign(cases, cli_warning_filters)
    with capsys.disabled():
        print(f"\nbad train requests: {tried} tried, {clean} clean")
    assert failures == []
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no model and no temporary file left behind
