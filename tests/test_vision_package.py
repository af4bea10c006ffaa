"""amos.vision imports its submodules on first use."""

from __future__ import annotations

import subprocess
import sys

import pytest

import amos.vision


def test_every_public_name_resolves():
    for name in amos.vision.__all__:
        assert getattr(amos.vision, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        amos.vision.nothing  # noqa: B018


@pytest.mark.parametrize("module, heavy", [
    ("amos.vision.groups", ("cv2", "sklearn")),
    ("amos.vision.classification", ("cv2", "sklearn")),
    ("amos.runtime.loop", ("sklearn",)),  # the camera needs OpenCV; classification is in a child process
    ("amos.vision.classifier", ("sklearn.cluster",)),  # the vocabulary's k-means: training only
])
def test_light_modules_cost_no_opencv_or_sklearn(module: str, heavy: tuple[str, ...]):
    """scikit-learn takes 1.5 s to import: the loop's process never needs it."""
    code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.strip() == "[]"
