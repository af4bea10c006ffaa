"""What `amos run` imports before its classifier process starts: the parser's modules only, so the
child (scikit-learn: over a second) starts early; amos.capture and amos load their parts on first use."""

from __future__ import annotations

import subprocess
import sys

import pytest

import amos
import amos.capture

#: Imported by the recorder, the reader and the live view, none of which the parser needs.
HEAVY = ("mcap", "zstandard", "foxglove", "importlib.metadata", "cv2", "sklearn")


def _imported(code: str) -> list[str]:
    probe = f"import sys\n{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True)
    return eval(done.stdout.strip())  # noqa: S307 - our own print of a list of names


def test_the_amos_parser_imports_no_capture_writer_or_reader():
    assert _imported("from amos.cli import PROGRAM\nfrom amos.cli_entry import build_parser\n"
                     "build_parser(PROGRAM)") == []


def test_the_probe_sees_an_import():  # positive control: the recorder's imports show
    assert {"mcap", "zstandard"} <= set(_imported("from amos.capture import Recorder"))


def test_every_capture_name_resolves():
    for name in amos.capture.__all__:
        assert getattr(amos.capture, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        amos.capture.nothing  # noqa: B018


def test_the_version_is_there_when_asked():
    from amos.version import version

    assert amos.__version__ == version()
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        amos.nothing  # noqa: B018
