"""Shared test fixtures."""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import settings

# CI: the same examples on every run and no example database carried between runs.
settings.register_profile("ci", derandomize=True, database=None, deadline=None)
settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
SHARED_DATA = ROOT.parent / "shared" / "data"


@contextmanager
def exclusive(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path`` (created if missing) across processes, e.g. pytest-xdist workers."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def bench_model(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path | None:
    """The bench's terrain model for the shipped camera scenarios, made where missing.

    One process makes it (and the generated textures when there are no
    terrain images) while the others (pytest-xdist workers) wait on a lock in
    the run's shared temporary folder and then find it, so two workers never
    write the same file. None without camera images or with --hil-model.
    """
    from hil import runner
    from hil.scenario import load_scenario

    if request.config.getoption("--hil-model", default=None):
        return None
    scenario = load_scenario(ROOT / "hil" / "scenarios" / "fig12a.toml")
    with exclusive(tmp_path_factory.getbasetemp().parent / "bench-model.lock"):
        images = runner.image_source(scenario)
        if images is None:
            return None
        return runner.ensure_model(runner.default_model(images), images, scenario.camera.image_range)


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
