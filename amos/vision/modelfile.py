"""Model files without pickle: a .npz of plain arrays plus a JSON metadata string.

The metadata carries a SHA-256 digest over itself (less the digest) and every
array's name, dtype, shape and bytes, so a truncated, foreign or edited file
is refused with :class:`ModelFormatError` before anything uses it.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from amos.vision.errors import ModelFormatError, VisionError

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
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(buffer.getvalue())
        os.replace(tmp, path)
    except OSError as exc:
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
            arrays = {}
            for info in infos:
                with archive.open(info) as member:
                    arrays[info.filename.removesuffix(".npy")] = np.lib.format.read_array(
                        io.BytesIO(member.read()), allow_pickle=False
                    )
    except ModelFormatError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as exc:
        raise ModelFormatError(f"{path} is truncated, corrupt or not an amos vision model: {exc}") from exc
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
    return meta, arrays
