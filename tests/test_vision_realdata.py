"""The classifier on the real terrain and object photos (tests/conftest.py: the real-data rule)."""

from __future__ import annotations

import numpy as np

from amos.vision import block_split, load_image_folder, run_config


def _subset(folder, split, per_class_test: int):
    labels = np.asarray(folder.labels)
    test = np.concatenate([split.test[labels[split.test] == c][:: max(1, int(np.sum(labels[split.test] == c)) // per_class_test)][:per_class_test] for c in folder.classes])
    return (
        [folder.paths[i] for i in split.train],
        [folder.labels[i] for i in split.train],
        [folder.paths[i] for i in test],
        [folder.labels[i] for i in test],
    )


def test_terrain_with_few_training_images(terrain_dir):
    folder = load_image_folder(terrain_dir, verify=False)
    assert len(folder.classes) == 7
    split = block_split(folder.labels, train_per_class=10, seed=0)
    train_x, train_y, test_x, test_y = _subset(folder, split, 10)
    result = run_config({"features": "sift", "vocabulary_size": 60}, train_x, train_y, test_x, test_y)
    assert result.n == 70
    assert result.accuracy >= 0.75
    shuffled = list(np.random.default_rng(0).permutation(train_y))
    assert run_config({"features": "sift", "vocabulary_size": 60}, train_x, shuffled, test_x, test_y).accuracy < 0.5


def test_objects_beat_chance(objects_dir):
    folder = load_image_folder(objects_dir, verify=False)
    classes = folder.classes[:5]
    keep = [i for i, label in enumerate(folder.labels) if label in classes]
    labels = [folder.labels[i] for i in keep]
    split = block_split(labels, n_blocks=10, test_blocks=5, gap=0, train_per_class=10, seed=0)
    test = split.test[::5]
    result = run_config(
        {"features": "sift", "vocabulary_size": 60},
        [folder.paths[keep[i]] for i in split.train], [labels[i] for i in split.train],
        [folder.paths[keep[i]] for i in test], [labels[i] for i in test],
    )
    assert result.accuracy > 0.45  # chance is 0.2


def test_train_all_on_a_harvested_size_folder_of_7_per_class(terrain_dir, tmp_path, capsys, caplog):
    """README: the smallest folder `vision train --all` takes is k images per class for k folds (7 ≥ 5 and ≥ 2)."""
    import json
    import shutil

    from amos.cli import main

    data = tmp_path / "harvested"
    for name in ("sand", "gravel", "floor"):  # fig12a's classes, 7 pictures each spread over the recording
        files = sorted((terrain_dir / name).iterdir(), key=lambda p: int(p.stem))
        (data / name).mkdir(parents=True)
        for f in files[:: len(files) // 7][:7]:
            shutil.copy(f, data / name / f.name)
    model = tmp_path / "rig.npz"
    for folds in ("2", "5"):
        assert main(["vision", "train", "--all", str(data), "--folds", folds, "--out", str(model), "--json"]) == 0
        captured = capsys.readouterr()
        report = json.loads(captured.out)
        assert report["n_train"] == 21 and report["cross_validation"]["folds"] == int(folds)
        assert report["cross_validation"]["n"] == 21  # every image predicted once
        # 7 pictures cannot keep 5 files each side of a test block (logged: stderr from the command line)
        assert "narrowed from 5" in caplog.text
        caplog.clear()
    assert main(["vision", "train", "--all", str(data), "--folds", "8", "--out", str(model)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "8-fold cross-validation needs 8 images per class" in err
