"""Labelled image folders (``<root>/<class>/<image>``) and block splits in file order."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amos.vision.errors import VisionError
from amos.vision.images import MAX_PIXELS, MIN_SIDE, check_image

log = logging.getLogger(__name__)

#: File endings read as images (lower case).
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm"})
#: Skipped files named in the warning (the rest are counted).
SKIPPED_LOGGED = 5


def natural_key(name: str) -> tuple:
    """Sort key that orders ``frame2`` before ``frame10`` (recording order)."""
    return tuple(int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name))


@dataclass(frozen=True)
class ImageFolder:
    """Readable images of a labelled folder, per class in recording (natural file-name) order.

    ``skipped_files``: ``(class/file, reason)`` of every file left out.
    """

    root: Path
    paths: tuple[Path, ...]
    labels: tuple[str, ...]
    classes: tuple[str, ...]
    skipped_files: tuple[tuple[str, str], ...] = ()

    @property
    def skipped(self) -> int:
        """How many files were left out (not images, unreadable, too small or too large)."""
        return len(self.skipped_files)

    def relative(self, index: int) -> str:
        """``class/file`` of image ``index``, the name a model records its split with."""
        return self.paths[index].relative_to(self.root).as_posix()


def _problem(path: Path) -> str | None:
    """Why ``path`` cannot be trained or scored on (see :func:`~amos.vision.images.check_image`), or None."""
    try:
        check_image(path, path.name, MAX_PIXELS, MIN_SIDE)
    except VisionError as exc:
        return str(exc)
    return None


def load_image_folder(root: str | Path, verify: bool = True) -> ImageFolder:
    """Index ``root/<class>/<image>``; files that are not usable images are skipped, counted and logged.

    ``verify`` checks each file once to find unreadable ones, those under
    ``MIN_SIDE`` pixels a side and those over ``MAX_PIXELS`` (header first,
    then a decode at 1/8 scale: :func:`~amos.vision.images.check_image`).
    """
    root = Path(root)
    if not root.is_dir():
        raise VisionError(f"image folder {root} does not exist or is not a directory")
    paths: list[Path] = []
    labels: list[str] = []
    skipped: list[tuple[str, str]] = []
    class_dirs = sorted((d for d in root.iterdir() if d.is_dir() and not d.name.startswith(".")), key=lambda d: d.name)
    for class_dir in class_dirs:
        files = sorted((f for f in class_dir.iterdir() if f.is_file() and not f.name.startswith(".")), key=lambda f: natural_key(f.name))
        for path in files:
            reason = "not an image file name" if path.suffix.lower() not in IMAGE_SUFFIXES else _problem(path) if verify else None
            if reason is not None:
                skipped.append((path.relative_to(root).as_posix(), reason))
                continue
            paths.append(path)
            labels.append(class_dir.name)
    classes = tuple(sorted(set(labels)))
    if not classes:
        raise VisionError(f"no readable images in {root}: expected {root}/<class>/<image>")
    if skipped:
        shown = "; ".join(f"{name}: {reason}" for name, reason in skipped[:SKIPPED_LOGGED])
        more = f"; and {len(skipped) - SKIPPED_LOGGED} more" if len(skipped) > SKIPPED_LOGGED else ""
        log.warning("skipped %d files in %s: %s%s", len(skipped), root, shown, more)
    return ImageFolder(root, tuple(paths), tuple(labels), classes, tuple(skipped))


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
    (neighbouring files are neighbouring video frames; see :func:`widest_gap`
    for a class too small for the whole gap). ``train_per_class``
    keeps that many training images, evenly spaced over the training blocks.
    ``labels`` must list each class's files in recording order. The smallest
    class that splits has ``n_blocks`` images.
    """
    if not 0 <= test_blocks < n_blocks:
        raise VisionError(f"test_blocks must be in 0..{n_blocks - 1}, got {test_blocks}")
    rng = np.random.default_rng(seed)
    held = {name: rng.choice(n_blocks, size=test_blocks, replace=False) for name in sorted(set(labels))}
    return _split(labels, n_blocks, held, _gaps(labels, n_blocks, {n: [b] for n, b in held.items()}, gap), train_per_class)


def block_folds(
    labels: tuple[str, ...] | list[str], n_folds: int = 5, train_per_class: int | None = None, gap: int = 5
) -> list[Split]:
    """Stratified k-fold cross-validation over the blocks of :func:`block_split`.

    Fold ``f`` tests on block ``f`` of every class and trains on the others,
    less ``gap`` files each side of it (narrowed for a small class: see
    :func:`widest_gap`), so every image is tested exactly once and never beside
    its own neighbouring video frames. (scikit-learn's
    ``StratifiedKFold(shuffle=False)`` makes the same contiguous folds, without
    the gap.) The smallest class that folds has ``n_folds`` images.
    """
    if n_folds < 2:
        raise VisionError(f"cross-validation needs at least 2 folds, got {n_folds}")
    names = sorted(set(labels))
    gaps = _gaps(labels, n_folds, {name: [np.array([f]) for f in range(n_folds)] for name in names}, gap)
    return [_split(labels, n_folds, {name: np.array([f]) for name in names}, gaps, train_per_class) for f in range(n_folds)]


def widest_gap(n_images: int, n_blocks: int, held_sets: list[np.ndarray], gap: int) -> int:
    """The widest gap, at most ``gap``, that leaves training images beside every set of held-out blocks.

    A class of ``n_images`` files in ``n_blocks`` blocks keeps the whole gap
    when it can; a smaller class (a harvested folder of a few distinct
    pictures) gets a narrower one rather than no training images, down to 0
    (with ``n_images >= n_blocks`` there is always a block left to train on).
    """
    blocks = np.array_split(np.arange(n_images), n_blocks)
    for width in range(gap, 0, -1):
        if all((~_excluded(blocks, held, width, n_images)).any() for held in held_sets):
            return width
    return 0


def _excluded(blocks: list[np.ndarray], held: np.ndarray, gap: int, n_images: int) -> np.ndarray:
    """Files of one class that do not train: the held-out blocks and ``gap`` files each side of them."""
    excluded = np.zeros(n_images, bool)
    for b in held:
        excluded[max(0, blocks[b][0] - gap) : blocks[b][-1] + gap + 1] = True
    return excluded


def _gaps(labels, n_blocks: int, held_sets: dict[str, list[np.ndarray]], gap: int) -> dict[str, int]:
    """Each class's gap (:func:`widest_gap`), logging the classes whose gap was narrowed."""
    counts = {name: int(np.sum(np.asarray(labels) == name)) for name in held_sets}
    for name, count in counts.items():
        if count < n_blocks:
            raise VisionError(f"class {name!r} has {count} images, fewer than {n_blocks} blocks")
    gaps = {name: widest_gap(counts[name], n_blocks, sets, gap) for name, sets in held_sets.items()}
    narrowed = [f"{name} ({counts[name]} images): {width}" for name, width in gaps.items() if width < gap]
    if narrowed:
        log.warning("gap between test and training files narrowed from %d for small classes: %s", gap, ", ".join(narrowed))
    return gaps


def _split(labels, n_blocks: int, held: dict[str, np.ndarray], gaps: dict[str, int], train_per_class: int | None) -> Split:
    """Per class in file order: ``n_blocks`` blocks, ``held[name]`` held out, ``gaps[name]`` files around them."""
    labels_arr = np.asarray(labels)
    train: list[np.ndarray] = []
    test: list[np.ndarray] = []
    for name in sorted(set(labels)):
        members = np.flatnonzero(labels_arr == name)
        blocks = np.array_split(np.arange(len(members)), n_blocks)
        is_held = np.zeros(len(members), bool)
        for b in held[name]:
            is_held[blocks[b]] = True
        pool = np.flatnonzero(~_excluded(blocks, held[name], gaps[name], len(members)))
        if train_per_class is not None:
            if train_per_class > len(pool):
                raise VisionError(f"class {name!r} has {len(pool)} training images, fewer than {train_per_class} asked for")
            pool = pool[np.round(np.linspace(0, len(pool) - 1, train_per_class)).astype(int)] if train_per_class else pool[:0]
        train.append(members[pool])
        test.append(members[is_held])
    return Split(np.sort(np.concatenate(train)), np.sort(np.concatenate(test)))
