"""Model files without pickle: a .npz of plain arrays plus a JSON metadata string.

The metadata carries a SHA-256 digest over itself (less the digest) and every
array's name, dtype, shape and bytes, so a truncated, foreign or edited file
is refused with :class:`ModelFormatError` before anything uses it. The digest
is no signature (anyone can recompute it), so a crafted file is also checked
against the layout: each array's header against its bytes, and the metadata's
keys and value types (:data:`PARAMETERS`).
"""

from __future__ import annotations

import hashlib
import io
import json
import lzma
import math
import numbers
import os
import uuid
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from amos.vision.errors import ModelFormatError, VisionError
from amos.vision.images import MIN_SIDE

#: Written into every file; a file without it is not ours.
FORMAT = "amos-vision-model"
#: Bumped when the layout changes; written into every file. Version 2 added the
#: ``pyramid_levels`` and ``dense_step`` parameters (version 1 files have neither: both off).
FORMAT_VERSION = 2
#: Versions this amos reads; files of other versions are refused.
READABLE_VERSIONS = (1, 2)
#: Largest total uncompressed size read (a model is a few MB; this stops zip bombs).
MAX_BYTES = 512 * 1024 * 1024
#: Array dtypes a model may contain (no object arrays).
ALLOWED_KINDS = frozenset("fiub")
#: What a damaged zip member raises while it is read (besides OSError, EOFError, ValueError).
_DAMAGED = (zipfile.BadZipFile, zlib.error, lzma.LZMAError, NotImplementedError, RuntimeError, EOFError, ValueError, OSError)


#: Largest integer parameter: OpenCV takes them as C ints.
INT_MAX = 2**31 - 1


def _integer(low: int, high: int = INT_MAX) -> Callable[[object], bool]:
    return lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool) and low <= v <= high


def _real(low: float, high: float = math.inf, above: bool = False) -> Callable[[object], bool]:
    def check(v: object) -> bool:
        ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
        return ok and (v > low if above else v >= low) and v <= high

    return check


def _optional(check: Callable[[object], bool]) -> Callable[[object], bool]:
    return lambda v: v is None or check(v)


def _text(v: object) -> bool:
    return isinstance(v, str)


#: The classifier's hyperparameters a file records (``TerrainClassifier.get_params()``), each
#: with what it may hold. Names and values are checked again when the pipeline is built;
#: this stops wrong types and values no training produces (which would fail only later,
#: inside OpenCV or BLAS, during classification). Files of version 1 lack :data:`ADDED_IN_2`.
PARAMETERS: dict[str, tuple[str, Callable[[object], bool]]] = {
    "features": ("a feature set name", _text),
    "vocabulary_size": ("an integer 2..2**31-1", _integer(2)),
    "kernel": ("a kernel name", _text),
    "C": ("a number > 0", _real(0.0, above=True)),
    "gamma": ("null or a number > 0", _optional(_real(0.0, above=True))),
    "max_side": (f"null or an integer {MIN_SIDE}..2**31-1", _optional(_integer(MIN_SIDE))),
    "max_keypoints": ("null or an integer 1..2**31-1", _optional(_integer(1))),
    "contrast_threshold": ("a number >= 0", _real(0.0)),
    "root_sift": ("true or false", lambda v: isinstance(v, bool)),
    "hessian_threshold": ("a number >= 0", _real(0.0)),
    "power": ("a number in (0, 1]", _real(0.0, 1.0, above=True)),
    "hue_bins": ("an integer 1..2**31-1", _integer(1)),
    "colour_weight": ("a number >= 0", _real(0.0)),
    "blur_augment": ("an integer 0..2**31-1", _integer(0)),
    "pyramid_levels": ("an integer 0..2**31-1", _integer(0)),
    "dense_step": ("null or an integer 1..2**31-1", _optional(_integer(1))),
    # more threads than any machine has cores; OpenCV and threadpoolctl fail on absurd counts
    "cv_threads": ("an integer 1..1024", _integer(1, 1024)),
    "seed": ("an integer 0..2**32-1", _integer(0, 2**32 - 1)),
}
#: Parameters version 2 added; a version 1 file has neither (both off).
ADDED_IN_2 = frozenset({"pyramid_levels", "dense_step"})


def _digest(metadata: dict, arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256(json.dumps(metadata, sort_keys=True, separators=(",", ":")).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_model(path: str | Path, metadata: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` and JSON-serialisable ``metadata`` to ``path`` (atomically)."""
    path = Path(path)
    meta = {"format": FORMAT, "version": FORMAT_VERSION, **metadata}
    meta["digest"] = _digest(meta, arrays)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, metadata=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    # a temporary file of this writer alone, beside the model: two trainings writing the
    # same model never share it, and os.replace swaps in one complete file or the other
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:12]}.tmp")
    try:
        with open(tmp, "xb") as out:
            out.write(buffer.getvalue())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise VisionError(f"cannot write model {path}: {exc.strerror or exc}") from exc


def read_model(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and verify a model file: (metadata, arrays). ModelFormatError when it is not sound."""
    path = Path(path)
    if not path.is_file():
        raise VisionError(f"model file {path} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if sum(i.file_size for i in infos) > MAX_BYTES:
                raise ModelFormatError(f"{path} is larger than {MAX_BYTES} bytes unpacked: not an amos vision model")
            if "metadata.npy" not in archive.namelist():
                raise ModelFormatError(f"{path} is not an amos vision model (no metadata)")
            arrays = {info.filename.removesuffix(".npy"): _read_array(path, archive, info) for info in infos}
    except ModelFormatError:
        raise
    except _DAMAGED as exc:
        raise ModelFormatError(f"{path} is truncated, corrupt or not an amos vision model: {type(exc).__name__}: {exc}") from exc
    raw = arrays.pop("metadata")
    try:
        meta = json.loads(str(raw[()])) if raw.dtype.kind == "U" and raw.ndim == 0 else None
    except json.JSONDecodeError:
        meta = None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelFormatError(f"{path} is not an amos vision model (foreign metadata)")
    if meta.get("version") not in READABLE_VERSIONS:
        raise ModelFormatError(
            f"{path} has model format version {meta.get('version')!r}; this amos reads "
            f"{', '.join(map(str, READABLE_VERSIONS))}: retrain it"
        )
    for name, a in arrays.items():
        if a.dtype.kind not in ALLOWED_KINDS:
            raise ModelFormatError(f"{path}: array {name!r} has dtype {a.dtype}, not a number type")
    digest = meta.pop("digest", None)
    if digest != _digest(meta, arrays):
        raise ModelFormatError(f"{path} fails its integrity check: the file was modified after it was written")
    problems = _layout_problems(meta)
    if problems:
        raise ModelFormatError(f"{path} is not a usable amos vision model: {'; '.join(problems)}")
    return meta, arrays


def _read_array(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One .npy member, its header checked against its bytes before numpy allocates the array."""
    with archive.open(info) as member:
        data = member.read()
    buffer = io.BytesIO(data)
    version = np.lib.format.read_magic(buffer)
    header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, _, dtype = header(buffer)
    if dtype.hasobject or dtype.kind not in ALLOWED_KINDS | {"U"}:
        raise ModelFormatError(f"{path}: array {info.filename!r} has dtype {dtype}, not a number type")
    if math.prod(shape) * dtype.itemsize != len(data) - buffer.tell():
        raise ModelFormatError(f"{path}: array {info.filename!r} declares shape {shape} of {dtype}, which its bytes do not hold")
    buffer.seek(0)
    return np.lib.format.read_array(buffer, allow_pickle=False)


def _layout_problems(meta: dict) -> list[str]:
    """What in the metadata does not fit the layout a model file has (empty when it fits)."""
    problems = []
    params = meta.get("params")
    if not isinstance(params, dict):
        return ["params is not an object"]
    for name, (what, fits) in PARAMETERS.items():
        if name not in params:
            if not (meta.get("version") == 1 and name in ADDED_IN_2):
                problems.append(f"parameter {name} is missing")
        elif not fits(params[name]):
            problems.append(f"parameter {name} is {params[name]!r}, not {what}")
    problems += [f"unknown parameter {name!r}" for name in sorted(set(params) - set(PARAMETERS))]
    classes = meta.get("classes")
    if not (isinstance(classes, list) and all(isinstance(c, str) and c for c in classes) and len(set(classes)) == len(classes) >= 2):
        problems.append("classes is not a list of two or more distinct names")
    if not _real(0.0, above=True)(meta.get("gamma")):
        problems.append("gamma is not a number > 0")
    training = meta.get("training", {})
    if not isinstance(training, dict):
        problems.append("training is not an object")
    elif not (isinstance(training.get("test_files", []), list) and all(map(_text, training.get("test_files", [])))):
        problems.append("training.test_files is not a list of file names")
    elif not isinstance(training.get("data_dir", ""), str):
        problems.append("training.data_dir is not a folder name")
    return problems
