"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# CI: the same examples on every run and no example database carried between runs.
settings.register_profile("ci", derandomize=True, database=None)
settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def terrain_dir() -> Path:
    """../shared/data/terrain, or skip where it is absent."""
    path = SHARED_DATA / "terrain"
    if not path.is_dir():
        pytest.skip("../shared/data/terrain is absent")
    return path


@pytest.fixture(scope="session")
def objects_dir() -> Path:
    """../shared/data/caltech20, or skip where it is absent."""
    path = SHARED_DATA / "caltech20"
    if not path.is_dir():
        pytest.skip("../shared/data/caltech20 is absent")
    return path
