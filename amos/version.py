"""The installed amos version and the git commit of its source, for ``--version`` and capture metadata."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

#: What a capture's metadata says when the source is not a git checkout (an installed wheel) or git is absent.
UNKNOWN_COMMIT = "unknown"


@functools.cache
def version() -> str:
    """The installed distribution's version (pyproject.toml is its one home)."""
    try:
        return metadata.version("amos")
    except metadata.PackageNotFoundError:
        return "0+unknown"  # running from a source tree that was never installed


@functools.cache
def commit() -> str:
    """The source's git commit (40 hex digits, "-dirty" when the tree has changes), else UNKNOWN_COMMIT."""
    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"], cwd=Path(__file__).parent,
                              capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return UNKNOWN_COMMIT
    text = done.stdout.strip()
    return text if done.returncode == 0 and text else UNKNOWN_COMMIT


def build_info() -> dict[str, str]:
    """The capture metadata fields that say which code made a capture."""
    return {"amos_version": version(), "amos_commit": commit()}


def version_line(prog: str) -> str:
    """``PROG 0.1.0 (commit abc…)``: what every CLI's ``--version`` prints."""
    return f"{prog} {version()} (commit {commit()})"
