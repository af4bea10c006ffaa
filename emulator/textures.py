"""Procedural ground textures, one look per terrain class.

Deterministic for (class, seed, index); classes differ in colour and in
texture (tiles, slabs, bricks, stones, grain, blades), so a bag-of-words or
colour classifier can tell them apart. Used by the camera when no image
folder is given, and by `amos-emulator textures` to write a labelled folder
(`<out>/<class>/<index>.jpg`) a classifier can be trained on.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

#: Classes with a designed look (reference terrains plus the data set's brick).
TEXTURE_CLASSES: tuple[str, ...] = (
    "asphalt", "brick", "fine_gravel", "floor", "grass", "gravel", "mud", "pavement", "sand",
)


def class_key(terrain: str) -> str:
    """Folder/texture name of a terrain: lower case, spaces and hyphens as '_'."""
    return terrain.strip().lower().replace(" ", "_").replace("-", "_")


def texture(terrain: str, size: int = 224, seed: int = 0, index: int = 0) -> np.ndarray:
    """A ground image of `terrain`, shape (size, size, 3) uint8 BGR.

    Unknown classes get a look derived from the name's hash, so any course
    terrain has a texture.
    """
    if size < 16:
        raise ValueError(f"texture size must be at least 16 px, got {size}")
    key = class_key(terrain)
    rng = np.random.default_rng([seed, zlib.crc32(key.encode()), index])
    painter = _PAINTERS.get(key)
    if painter is None:
        hue = zlib.crc32(key.encode()) % 180
        return _hashed(rng, size, hue)
    return painter(rng, size)


def _noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth value noise in [0, 1], shape (size, size) float32, `cells` blobs across."""
    import cv2

    grid = rng.random((cells + 1, cells + 1)).astype(np.float32)
    return cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _fractal(rng: np.random.Generator, size: int, base_cells: int, octaves: int = 3) -> np.ndarray:
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for k in range(octaves):
        out += amp * _noise(rng, size, min(base_cells * 2**k, size // 2))
        total += amp
        amp *= 0.5
    return out / total


def _colour(base_bgr: tuple[float, float, float], shade: np.ndarray) -> np.ndarray:
    """Image from a base colour modulated by shade (H, W) around 1."""
    img = np.asarray(base_bgr, np.float32)[None, None, :] * shade[..., None]
    return img.clip(0, 255).astype(np.uint8)


def _grain(rng: np.random.Generator, size: int, sigma: float) -> np.ndarray:
    return rng.normal(1.0, sigma, (size, size)).astype(np.float32)


def _floor(rng: np.random.Generator, size: int) -> np.ndarray:
    shade = 0.95 + 0.05 * _fractal(rng, size, 2) + (_grain(rng, size, 0.015) - 1)
    tile = max(size // int(rng.integers(3, 5)), 8)
    off = int(rng.integers(0, tile))
    yy, xx = np.mgrid[0:size, 0:size]
    joints = (((yy + off) % tile) < 2) | (((xx + off) % tile) < 2)
    shade = np.where(joints, shade * 0.8, shade)
    return _colour((196, 206, 214), shade)


def _pavement(rng: np.random.Generator, size: int) -> np.ndarray:
    shade = 0.8 + 0.3 * _fractal(rng, size, 6) + (_grain(rng, size, 0.06) - 1)
    slab = max(size // 2, 8)
    off_y, off_x = rng.integers(0, slab, 2)
    yy, xx = np.mgrid[0:size, 0:size]
    joints = (((yy + off_y) % slab) < 4) | (((xx + off_x) % slab) < 4)
    shade = np.where(joints, shade * 0.45, shade)
    return _colour((150, 152, 150), shade)


def _asphalt(rng: np.random.Generator, size: int) -> np.ndarray:
    shade = 0.85 + 0.2 * _fractal(rng, size, 3) + (_grain(rng, size, 0.18) - 1)
    speckle = rng.random((size, size)) < 0.02
    shade = np.where(speckle, shade * 1.9, shade)
    return _colour((72, 72, 76), shade)


def _brick(rng: np.random.Generator, size: int) -> np.ndarray:
    import cv2

    img = np.full((size, size, 3), (170, 180, 185), np.uint8)  # mortar
    h = max(size // 7, 6)
    w = 2 * h
    shift = int(rng.integers(0, w))
    for row, y in enumerate(range(-h, size + h, h)):
        x0 = -w + (shift + (w // 2) * (row % 2)) % w
        for x in range(x0, size + w, w):
            b, g, r = 40 + rng.integers(0, 25), 55 + rng.integers(0, 30), 140 + rng.integers(0, 60)
            cv2.rectangle(img, (x + 2, y + 2), (x + w - 2, y + h - 2), (int(b), int(g), int(r)), -1)
    shade = 0.9 + 0.2 * _fractal(rng, size, 8) + (_grain(rng, size, 0.05) - 1)
    return (img.astype(np.float32) * shade[..., None]).clip(0, 255).astype(np.uint8)


def _stones(rng: np.random.Generator, size: int, count: int, radius: tuple[int, int],
            ground: tuple[int, int, int], palette: list[tuple[int, int, int]]) -> np.ndarray:
    import cv2

    img = np.full((size, size, 3), ground, np.uint8)
    for _ in range(count):
        cx, cy = (int(v) for v in rng.integers(0, size, 2))
        ax, ay = (int(v) for v in rng.integers(radius[0], radius[1] + 1, 2))
        base = np.asarray(palette[int(rng.integers(0, len(palette)))], np.float32)
        col = (base * rng.uniform(0.75, 1.2)).clip(0, 255)
        cv2.ellipse(img, (cx, cy), (ax, ay), float(rng.uniform(0, 180)), 0, 360,
                    tuple(float(c) for c in col), -1, cv2.LINE_AA)
        cv2.ellipse(img, (cx, cy), (ax, ay), 0, 0, 360, (30, 30, 30), 1, cv2.LINE_AA)
    shade = _grain(rng, size, 0.05)
    return (img.astype(np.float32) * shade[..., None]).clip(0, 255).astype(np.uint8)


def _gravel(rng: np.random.Generator, size: int) -> np.ndarray:
    r = max(size // 28, 3)
    return _stones(rng, size, size * size // (r * r * 2), (r, 2 * r), (60, 70, 80),
                   [(120, 125, 130), (90, 100, 115), (150, 150, 150), (80, 95, 120)])


def _fine_gravel(rng: np.random.Generator, size: int) -> np.ndarray:
    r = max(size // 80, 1)
    return _stones(rng, size, size * size // (r * r * 6), (r, 2 * r), (110, 140, 165),
                   [(140, 170, 195), (120, 140, 160), (170, 185, 200)])


def _sand(rng: np.random.Generator, size: int) -> np.ndarray:
    yy = np.mgrid[0:size, 0:size][0].astype(np.float32)
    phase = 6 * _noise(rng, size, 2)
    ripples = 0.06 * np.sin(yy * (2 * np.pi / max(size / 9, 4)) + phase)
    shade = 0.95 + ripples + 0.08 * _fractal(rng, size, 4) + (_grain(rng, size, 0.05) - 1)
    return _colour((130, 190, 220), shade)


def _mud(rng: np.random.Generator, size: int) -> np.ndarray:
    blot = _fractal(rng, size, 4)
    shade = 0.6 + 0.6 * blot + (_grain(rng, size, 0.03) - 1)
    wet = _noise(rng, size, 10) > 0.85
    shade = np.where(wet, shade * 1.6, shade)
    return _colour((40, 65, 95), shade)


def _grass(rng: np.random.Generator, size: int) -> np.ndarray:
    import cv2

    shade = 0.7 + 0.4 * _fractal(rng, size, 4)
    img = _colour((40, 110, 60), shade)
    for _ in range(size * 3):
        x, y = (int(v) for v in rng.integers(0, size, 2))
        length = int(rng.integers(size // 25 + 2, size // 8 + 4))
        angle = rng.normal(np.pi / 2, 0.35)
        x2, y2 = int(x + length * np.cos(angle)), int(y - length * np.sin(angle))
        g = int(rng.integers(110, 220))
        cv2.line(img, (x, y), (x2, y2), (int(g * 0.3), g, int(g * 0.45)), 1, cv2.LINE_AA)
    return img


def _hashed(rng: np.random.Generator, size: int, hue: int) -> np.ndarray:
    import cv2

    shade = 0.6 + 0.5 * _fractal(rng, size, 5) + (_grain(rng, size, 0.08) - 1)
    hsv = np.zeros((size, size, 3), np.uint8)
    hsv[..., 0] = hue
    hsv[..., 1] = 150
    hsv[..., 2] = (160 * shade).clip(0, 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


_PAINTERS: dict[str, Callable[[np.random.Generator, int], np.ndarray]] = {
    "asphalt": _asphalt, "brick": _brick, "fine_gravel": _fine_gravel, "floor": _floor,
    "grass": _grass, "gravel": _gravel, "mud": _mud, "pavement": _pavement, "sand": _sand,
}


def write_folder(out: Path, per_class: int, size: int = 224, seed: int = 0,
                 classes: tuple[str, ...] = TEXTURE_CLASSES) -> int:
    """Write `<out>/<class>/<index>.jpg` for each class; return the number of images.

    A new folder appears whole: it is built in a temporary folder beside
    `out` and renamed into place, so a reader never sees half of it, and when
    another run with the same arguments published it first, that copy stays
    (the images are the same). Into an existing folder each image is written
    to a temporary file and renamed over the old one.
    """
    out = Path(out)
    if out.is_dir():
        return _write_images(out, per_class, size, seed, classes)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        n = _write_images(tmp, per_class, size, seed, classes)
        try:
            os.rename(tmp, out)
        except OSError:
            if not out.is_dir():
                raise
            log.info("textures: %s was made meanwhile by another run; keeping it", out)
        return n
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone already after the rename


def _write_images(out: Path, per_class: int, size: int, seed: int, classes: tuple[str, ...]) -> int:
    import cv2

    n = 0
    for name in classes:
        folder = out / class_key(name)
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(per_class):
            ok, data = cv2.imencode(".jpg", texture(name, size, seed, i))
            if not ok:
                raise OSError(f"could not encode {folder / f'{i}.jpg'}")
            part = folder / f".{i}.jpg.{os.getpid()}"
            part.write_bytes(data.tobytes())
            os.replace(part, folder / f"{i}.jpg")
            n += 1
    return n


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("textures", help="write a labelled folder of generated terrain textures")
    p.add_argument("--out", type=Path, required=True, help="output folder (<out>/<class>/<index>.jpg)")
    p.add_argument("--per-class", type=int, required=True, help="images per class")
    p.add_argument("--size", type=int, default=224, help="image side in pixels (default 224)")
    p.add_argument("--seed", type=int, default=0, help="texture seed (default 0)")
    p.add_argument("--classes", default=",".join(TEXTURE_CLASSES),
                   help="comma-separated classes (default: all designed classes)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from emulator.errors import EmulatorError

    classes = tuple(c for c in (s.strip() for s in args.classes.split(",")) if c)
    if args.per_class < 1 or args.size < 16 or not classes:
        raise EmulatorError("textures: need --per-class ≥ 1, --size ≥ 16 and at least one class")
    try:
        n = write_folder(args.out, args.per_class, args.size, args.seed, classes)
    except OSError as exc:
        raise EmulatorError(f"textures: {exc}") from None
    print(f"wrote {n} images in {len(classes)} classes to {args.out}")
    return 0
