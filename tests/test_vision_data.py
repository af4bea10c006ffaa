"""Labelled image folders and block splits."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amos.vision import VisionError, block_split, load_image_folder
from amos.vision.data import natural_key


def _write(path, value=128):
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.full((16, 16, 3), value, np.uint8)
    image[::2, ::2] = 255 - value
    assert cv2.imwrite(str(path), image)


def test_folder_reads_classes_in_natural_order_and_counts_unreadable(tmp_path, caplog):
    for n in (10, 2, 1):
        _write(tmp_path / "sand" / f"{n}.png")
    _write(tmp_path / "grass" / "7.jpg")
    (tmp_path / "grass" / "8.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    (tmp_path / "grass" / "notes.txt").write_text("hello")
    (tmp_path / "grass" / "empty.png").write_bytes(b"")
    folder = load_image_folder(tmp_path)
    assert folder.classes == ("grass", "sand")
    assert [p.name for p in folder.paths] == ["7.jpg", "1.png", "2.png", "10.png"]
    assert folder.labels == ("grass", "sand", "sand", "sand")
    assert folder.skipped == 3
    assert "skipped 3" in caplog.text
    assert folder.relative(3) == "sand/10.png"


def test_folder_without_images_is_an_error(tmp_path):
    (tmp_path / "grass").mkdir()
    with pytest.raises(VisionError, match="no readable images"):
        load_image_folder(tmp_path)
    with pytest.raises(VisionError, match="does not exist"):
        load_image_folder(tmp_path / "missing")


def test_natural_key_orders_numbers_numerically():
    assert sorted(["b10", "b9", "a100", "b1"], key=natural_key) == ["a100", "b1", "b9", "b10"]


def test_block_split_holds_out_one_contiguous_block_per_class_with_a_gap():
    labels = ["a"] * 50 + ["b"] * 40
    split = block_split(labels, n_blocks=5, test_blocks=1, gap=3, seed=1)
    for name, offset, n in (("a", 0, 50), ("b", 50, 40)):
        test = split.test[(split.test >= offset) & (split.test < offset + n)] - offset
        train = split.train[(split.train >= offset) & (split.train < offset + n)] - offset
        assert len(test) == n // 5
        assert np.all(np.diff(test) == 1)  # one block, in file order
        assert np.min(np.abs(train[:, None] - test[None, :])) > 3  # the gap
    assert not set(split.train) & set(split.test)


def test_block_split_is_seeded_and_subsamples_evenly():
    labels = ["a"] * 100 + ["b"] * 100
    assert np.array_equal(block_split(labels, seed=3).test, block_split(labels, seed=3).test)
    assert any(not np.array_equal(block_split(labels, seed=0).test, block_split(labels, seed=s).test) for s in range(1, 6))
    split = block_split(labels, train_per_class=10, seed=0)
    a = split.train[split.train < 100]
    assert len(a) == 10 and len(split.train) == 20
    assert a.max() - a.min() > 50  # spread over the training blocks, not one run


def test_block_split_refuses_impossible_requests():
    with pytest.raises(VisionError, match="fewer than 200"):
        block_split(["a"] * 50 + ["b"] * 50, train_per_class=200)
    with pytest.raises(VisionError, match="fewer than 5 blocks"):
        block_split(["a"] * 3 + ["b"] * 50)


@settings(max_examples=50, deadline=None)
@given(
    counts=st.lists(st.integers(10, 60), min_size=2, max_size=4),
    n_blocks=st.integers(2, 6),
    gap=st.integers(0, 3),
    seed=st.integers(0, 1000),
)
def test_block_split_partitions_without_overlap(counts, n_blocks, gap, seed):
    labels = [f"c{i}" for i, n in enumerate(counts) for _ in range(n)]
    split = block_split(labels, n_blocks=n_blocks, test_blocks=1, gap=gap, seed=seed)
    assert not set(split.train) & set(split.test)
    assert len(split.test) + len(split.train) <= len(labels)
    assert set(np.asarray(labels)[split.test]) == set(labels)
