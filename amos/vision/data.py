"""Labelled image folders (``<root>/<class>/<image>``) and block splits in file order."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from amos.vision.errors import VisionError

log = logging.getLogger(__name__)

#: File endings read as images (lower case).
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm"})


def natural_key(name: str) -> tuple:
    """Sort key that orders ``frame2`` before ``frame10`` (recording order)."""
    return tuple(int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name))


@dataclass(frozen=True)
class ImageFolder:
    """Readable images of a labelled folder, per class in recording (natural file-name) order."""

    root: Path
    paths: tuple[Path, ...]
    labels: tuple[str, ...]
    classes: tuple[str, ...]
    skipped: int

    def relative(self, index: int) -> str:
        """``class/file`` of image ``index``, the name a model records its split with."""
        return self.paths[index].relative_to(self.root).as_posix()


def _readable(path: Path) -> bool:
    data = np.fromfile(str(path), dtype=np.uint8)
    return data.size > 0 and cv2.imdecode(data, cv2.IMREAD_REDUCED_GRAYSCALE_8) is not None


def load_image_folder(root: str | Path, verify: bool = True) -> ImageFolder:
    """Index ``root/<class>/<image>``; unreadable files are skipped, counted and logged.

    ``verify`` decodes each file once (at 1/8 size) to find unreadable ones.
    """
    root = Path(root)
    if not root.is_dir():
        raise VisionError(f"image folder {root} does not exist or is not a directory")
    paths: list[Path] = []
    labels: list[str] = []
    skipped = 0
    class_dirs = sorted((d for d in root.iterdir() if d.is_dir() and not d.name.startswith(".")), key=lambda d: d.name)
    for class_dir in class_dirs:
        files = sorted((f for f in class_dir.iterdir() if f.is_file() and not f.name.startswith(".")), key=lambda f: natural_key(f.name))
        for path in files:
            if path.suffix.lower() not in IMAGE_SUFFIXES or (verify and not _readable(path)):
                skipped += 1
                continue
            paths.append(path)
            labels.append(class_dir.name)
    classes = tuple(sorted(set(labels)))
    if not classes:
        raise VisionError(f"no readable images in {root}: expected {root}/<class>/<image>")
    if skipped:
        log.warning("skipped %d unreadable or non-image files in %s", skipped, root)
    return ImageFolder(root, tuple(paths), tuple(labels), classes, skipped)


@dataclass(frozen=True)
class Split:
    """Indices (into the labels given to :func:`block_split`) for training and testing."""

    train: np.ndarray  # int64 (n_train,)
    test: np.ndarray  # int64 (n_test,)


def block_split(
    labels: tuple[str, ...] | list[str],
    n_blocks: int = 5,
    test_blocks: int = 1,
    train_per_class: int | None = None,
    gap: int = 5,
    seed: int = 0,
) -> Split:
    """Split each class, in file order, into ``n_blocks`` contiguous blocks.

    ``test_blocks`` blocks per class, chosen with ``seed``, are the test set;
    the other blocks train, less ``gap`` files on each side of a test block
    (neighbouring files are neighbouring video frames). ``train_per_class``
    keeps that many training images, evenly spaced over the training blocks.
    ``labels`` must list each class's files in recording order.
    """
    if not 0 <= test_blocks < n_blocks:
        raise VisionError(f"test_blocks must be in 0..{n_blocks - 1}, got {test_blocks}")
    rng = np.random.default_rng(seed)
    labels_arr = np.asarray(labels)
    train: list[np.ndarray] = []
    test: list[np.ndarray] = []
    for name in sorted(set(labels)):
        members = np.flatnonzero(labels_arr == name)
        if len(members) < n_blocks:
            raise VisionError(f"class {name!r} has {len(members)} images, fewer than {n_blocks} blocks")
        blocks = np.array_split(np.arange(len(members)), n_blocks)
        chosen = rng.choice(n_blocks, size=test_blocks, replace=False)
        held = np.zeros(len(members), bool)
        excluded = np.zeros(len(members), bool)
        for b in chosen:
            held[blocks[b]] = True
            excluded[max(0, blocks[b][0] - gap) : blocks[b][-1] + gap + 1] = True
        pool = np.flatnonzero(~excluded)
        if train_per_class is not None:
            if train_per_class > len(pool):
                raise VisionError(f"class {name!r} has {len(pool)} training images, fewer than {train_per_class} asked for")
            pool = pool[np.round(np.linspace(0, len(pool) - 1, train_per_class)).astype(int)] if train_per_class else pool[:0]
        train.append(members[pool])
        test.append(members[held])
    return Split(np.sort(np.concatenate(train)), np.sort(np.concatenate(test)))
