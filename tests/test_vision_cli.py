"""`amos vision` train / classify / evaluate on a small generated image folder."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import skimage.data

from amos.cli import main

# one worker for the module under --dist loadgroup (pyproject): its folder and model are made once
pytestmark = pytest.mark.xdist_group(__name__)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("terrain")
    for name in ("grass", "gravel", "brick"):
        image = getattr(skimage.data, name)()
        (root / name).mkdir()
        for n, y in enumerate(range(0, 512 - 96 + 1, 42)):
            for m, x in enumerate(range(0, 512 - 96 + 1, 84)):
                cv2.imwrite(str(root / name / f"{n * 10 + m}.png"), image[y : y + 96, x : x + 96])
    (root / "grass" / "broken.png").write_bytes(b"\x89PNG truncated")
    return root


@pytest.fixture(scope="module")
def small_model(folder, tmp_path_factory):
    """(model, its --json report): `vision train --train-per-class 10 --vocabulary-size 12` on ``folder``,
    trained once for the tests that only read it."""
    import contextlib
    import io

    model = tmp_path_factory.mktemp("small-model") / "m.npz"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["vision", "train", str(folder), "--out", str(model), "--train-per-class", "10",
                     "--vocabulary-size", "12", "--json"]) == 0
    return model, json.loads(out.getvalue())


def _few(folder, to, per_class: int = 3):
    """A copy of ``per_class`` readable images of each of ``folder``'s classes (a quick folder to score)."""
    import shutil

    for cls in sorted(p for p in folder.iterdir() if p.is_dir()):
        (to / cls.name).mkdir(parents=True)
        for image in sorted(f for f in cls.glob("*.png") if f.name != "broken.png")[:per_class]:
            shutil.copy(image, to / cls.name / image.name)
    return to


def test_train_classify_evaluate(folder, tmp_path, capsys):
    model = tmp_path / "m.npz"
    assert main(["vision", "train", str(folder), "--features", "sift", "--out", str(model),
                 "--train-per-class", "20", "--vocabulary-size", "20", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_train"] == 60 and report["skipped"] == 1 and report["n_test"] > 0

    assert main(["vision", "classify", str(model), str(folder / "brick" / "0.png"), "--json"]) == 0
    line = json.loads(capsys.readouterr().out)
    assert line["class"] == "brick" and line["group"] == "stiff"
    assert 0 < line["confidence"] <= 1 and line["ms"] > 0

    assert main(["vision", "evaluate", str(model), str(folder), "--held-out", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {"accuracy", "n", "per_class", "confusion", "classes", "skipped", "scope", "folder_images"}
    assert result["skipped"] == 1  # broken.png
    assert result["scope"] == "held-out" and result["n"] == report["n_test"]  # the held-out block the model recorded
    assert result["folder_images"] > result["n"]
    assert result["classes"] == ["brick", "grass", "gravel"]
    assert result["accuracy"] >= 0.8


def test_evaluate_scores_a_new_folder_whole_and_says_so(folder, small_model, tmp_path, capsys, caplog):
    """A folder the model never saw, whose file names happen to match its held-out block, is scored whole."""
    import shutil

    model, report = small_model
    n_test = report["n_test"]
    new = tmp_path / "new"
    for name in ("grass", "gravel"):  # same names as the training folder's files; brick absent
        shutil.copytree(folder / name, new / name)
    (new / "grass" / "broken.png").unlink()
    n_new = sum(1 for _ in new.glob("*/*.png"))
    assert main(["vision", "evaluate", str(model), str(new)]) == 0
    out = capsys.readouterr().out
    assert f"on every image: {n_new} of {new}" in out
    assert "brick: no images" in out and "recall 0.000, precision 0.000, n 0" not in out
    assert main(["vision", "evaluate", str(model), str(new), "--held-out"]) == 0
    out = capsys.readouterr().out
    assert "the model's held-out block:" in out and f"of {n_new} images" in out and n_new > n_test * 2 // 3
    # its own training folder, whole: said to include training images
    assert main(["vision", "evaluate", str(model), str(folder), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scope"] == "all" and "includes its training images" in caplog.text
    # a model trained on every image has no held-out block to score
    model = tmp_path / "all.npz"
    assert main(["vision", "train", str(folder), "--all", "--folds", "0", "--out", str(model), "--train-per-class", "5",
                 "--vocabulary-size", "12"]) == 0
    capsys.readouterr()
    assert main(["vision", "evaluate", str(model), str(new), "--held-out"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no held-out block" in err


def test_evaluate_plot_draws_the_confusion_matrix(folder, small_model, tmp_path, capsys):
    from PIL import Image

    from amos.vision.classifier import load_model
    from amos.vision.confusion_plot import confusion_table
    from amos.vision.training import evaluate_folder

    model, _ = small_model
    png = tmp_path / "confusion.png"
    assert main(["vision", "evaluate", str(model), str(folder), "--held-out", "--plot", str(png)]) == 0
    assert f"confusion matrix: {png}" in capsys.readouterr().out
    with Image.open(png) as image:
        assert image.format == "PNG" and image.width > 300 and image.height > 300
    result = evaluate_folder(load_model(model), folder, scope="held-out")
    rows, columns, matrix = confusion_table(result)
    assert rows == ["brick", "grass", "gravel"] and columns[:3] == rows
    assert matrix.sum() == result.n  # every scored frame in one cell, "unknown" included
    assert [int(matrix[i, i]) for i in range(3)] == [result.confusion[i][i] for i in range(3)]


def test_errors_are_one_line_and_non_zero(folder, tmp_path, capsys):
    bogus = tmp_path / "bogus.npz"
    bogus.write_text("nope")
    assert main(["vision", "classify", str(bogus), str(folder / "brick" / "0.png")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("amos: error:") and err.count("\n") == 1 and "Traceback" not in err
    assert main(["vision", "train", str(tmp_path / "nowhere"), "--out", str(bogus)]) == 1
    assert "does not exist" in capsys.readouterr().err


def test_train_with_pyramid_and_dense_sift(folder, tmp_path, capsys):
    model = tmp_path / "pyramid.npz"
    assert main(["vision", "train", str(folder), "--out", str(model), "--train-per-class", "10", "--vocabulary-size", "12",
                 "--pyramid-levels", "1", "--dense-step", "16", "--json"]) == 0
    capsys.readouterr()
    with np.load(model, allow_pickle=False) as archive:
        params = json.loads(str(archive["metadata"][()]))["params"]
        assert archive["support_vectors"].shape[1] == 12 * 5
    assert params["pyramid_levels"] == 1 and params["dense_step"] == 16
    assert main(["vision", "train", str(folder), "--out", str(model), "--pyramid-levels", "9"]) == 1
    assert "pyramid_levels" in capsys.readouterr().err


def test_evaluate_json_into_a_closed_pipe_ends_quietly(folder, small_model, tmp_path):
    """`amos vision evaluate --json | head`: the reader may go before the line is written; no traceback."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from amos.exit_codes import EXIT_BROKEN_PIPE

    model, _ = small_model
    few = _few(folder, tmp_path / "few")  # what is scored does not matter, only where the line goes
    read, write = os.pipe()
    os.close(read)
    root = Path(__file__).resolve().parents[1]
    try:
        proc = subprocess.run([sys.executable, "-m", "amos", "vision", "evaluate", str(model), str(few), "--json"],
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=300, cwd=root,
                              env={**os.environ, "PYTHONPATH": str(root)})
    finally:
        os.close(write)
    assert proc.returncode == EXIT_BROKEN_PIPE and "Traceback" not in proc.stderr, proc.stderr


def test_no_progress_bars_into_a_stderr_that_is_not_a_terminal(folder, tmp_path):
    """Issue 23: tqdm bars were written into CI logs; on a pipe stderr holds only the log lines."""
    import subprocess
    import sys

    model = tmp_path / "m.npz"
    few = _few(folder, tmp_path / "few", per_class=10)  # a bar's worth of frames: what is scored does not matter
    for argv in (["train", str(folder), "--out", str(model), "--train-per-class", "5", "--vocabulary-size", "12"],
                 ["evaluate", str(model), str(few)]):
        done = subprocess.run([sys.executable, "-m", "amos", "vision", *argv], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert "\r" not in done.stderr and "img/s" not in done.stderr and "it/s" not in done.stderr, done.stderr
        assert all(line.startswith("WARNING ") for line in done.stderr.splitlines()), done.stderr
