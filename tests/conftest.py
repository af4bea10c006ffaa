"""Shared test fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# CI: the same examples on every run and no example database carried between runs.
settings.register_profile("ci", derandomize=True, database=None, deadline=None)
settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def bench_model(request: pytest.FixtureRequest) -> Path | None:
    """The bench's terrain model for the shipped camera scenarios, made where missing.

    ensure_model trains it under a lock, so of several pytest-xdist workers one
    trains and the others wait and find it. None without camera images or with --hil-model.
    """
    from hil import runner
    from hil.scenario import load_scenario

    if request.config.getoption("--hil-model", default=None):
        return None
    scenario = load_scenario(ROOT / "hil" / "scenarios" / "fig12a.toml")
    images = runner.image_source(scenario)
    if images is None:
        return None
    return runner.ensure_model(runner.default_model(images), images, scenario.camera.image_range)


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def terrain_dir() -> Path:
    """$AMOS_TERRAIN_DATA (as for the bench), else ../shared/data/terrain; skip where it is absent."""
    from hil.paths import DATA_ENV

    path = Path(os.environ[DATA_ENV]) if os.environ.get(DATA_ENV) else SHARED_DATA / "terrain"
    if not path.is_dir():
        pytest.skip(f"no terrain images at {path} (set ${DATA_ENV} to a <class>/<image> folder)")
    return path


@pytest.fixture(scope="session")
def objects_dir() -> Path:
    """../shared/data/caltech20, or skip where it is absent."""
    path = SHARED_DATA / "caltech20"
    if not path.is_dir():
        pytest.skip("../shared/data/caltech20 is absent")
    return path
