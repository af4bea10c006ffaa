"""This suite's own fixtures, and the one rule for tests that need the real images.

The bench fixtures (hil_run, bench_model, hil_images) and the collection of scenario files
come from the amos pytest plugin (hil.pytest_plugin); ``hil_images`` is overridden here by
the data rule.

The real images (../shared/data, never copied in) are found as the bench finds
them: the terrain photos at $AMOS_TERRAIN_DATA, else ../shared/data/terrain
(hil.bench.model.terrain_data, relative to the working directory), the object
photos in ``caltech20`` beside that folder. A test needs them by asking for
``terrain_dir`` or ``objects_dir`` (directly or through another fixture); such
tests are marked ``realdata``. Where the images are absent such a test skips,
and the run ends with one line counting the skips and saying how to give the
data; with AMOS_REQUIRE_DATA=1 (set by .ci/run) it fails instead, naming the
folder. Nothing else skips quietly: the project's own modules are imported
plainly and a missing fixture file is an error.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import settings

from hil.paths import DATA_ENV
from hil.bench.model import terrain_data

# CI: the same examples on every run and no example database carried between runs.
settings.register_profile("ci", derandomize=True, database=None, deadline=None)
settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
#: "1": a test that needs the real images fails where they are absent (.ci/run sets it).
REQUIRE_ENV = "AMOS_REQUIRE_DATA"
#: The fixtures through which a test asks for the real images.
DATA_FIXTURES = frozenset({"terrain_dir", "objects_dir"})
#: Start of every skip reason of the data rule (the summary line counts them by it).
_DATA_SKIP = "needs the real images: "


def data_required() -> bool:
    return os.environ.get(REQUIRE_ENV) == "1"


def real_data(folder: Path) -> Path:
    """``folder``, absolute (tests symlink into it), if it is there; else skip the test, or fail it
    under AMOS_REQUIRE_DATA=1."""
    if folder.is_dir():
        return folder.resolve()
    where = folder.resolve()
    if data_required():
        pytest.fail(f"{where} is absent and {REQUIRE_ENV}=1 (.ci/run) requires the real images: "
                    f"give them with {DATA_ENV}=DIR/terrain (object photos in DIR/caltech20)", pytrace=False)
    pytest.skip(f"{_DATA_SKIP}{where} is absent")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``realdata`` every test that reaches a data fixture (``-m 'not realdata'`` leaves them out)."""
    for item in items:
        if DATA_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.realdata)


def _skip_reason(report: pytest.TestReport) -> str:
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return reason.removeprefix("Skipped: ")


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """One line: how many tests skipped, why, and how to give the real images if that is why."""
    reasons = Counter(_skip_reason(r) for r in terminalreporter.stats.get("skipped", ()))
    if not reasons:
        return
    for_data = sum(n for reason, n in reasons.items() if reason.startswith(_DATA_SKIP))
    parts = []
    if for_data:
        folders = sorted({r.removeprefix(_DATA_SKIP).removesuffix(" is absent")
                          for r in reasons if r.startswith(_DATA_SKIP)})
        parts.append(f"{for_data} need the real images, absent at {' and '.join(folders)} "
                     f"(give them with {DATA_ENV}=DIR/terrain, object photos in DIR/caltech20; "
                     f"{REQUIRE_ENV}=1 makes them fail)")
    parts += [f"{n}: {reason}" for reason, n in sorted(reasons.items()) if not reason.startswith(_DATA_SKIP)]
    total = sum(reasons.values())
    terminalreporter.write_line(f"amos: {total} test{'s' if total != 1 else ''} skipped — {'; '.join(parts)}")


@pytest.fixture(scope="session")
def hil_images() -> Path | None:
    """The plugin's bench image folder (hil.pytest_plugin) under the data rule: as the bench finds
    it, except that under AMOS_REQUIRE_DATA=1 the real images must be there."""
    return real_data(terrain_data()) if data_required() else None


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def terrain_dir() -> Path:
    """The real terrain photos (<class>/<image>.jpg), by the data rule above."""
    return real_data(terrain_data())


@pytest.fixture(scope="session")
def objects_dir() -> Path:
    """The real object photos (caltech20, beside the terrain folder), by the data rule above."""
    return real_data(terrain_data().parent / "caltech20")


@pytest.fixture(scope="session")
def course_walk(bench_model: Path | None, tmp_path_factory: pytest.TempPathFactory):
    """``course_walk(name) -> BenchResult``: the shipped scenario ``name`` walked on the emulator once per
    session (hil.campaign.session.run_checked, with its amendments: a demanded saving walks the fixed gaits too),
    for every test that judges that walk. Those tests carry ``pytest.mark.xdist_group("walk-NAME")``,
    so that under ``--dist loadgroup`` (pyproject) they share one worker and so one walk. An incomplete
    walk fails each test that asks for it, as ``hil_run`` fails it."""
    from hil.check.assertions import INCOMPLETE
    from hil.campaign.session import run_checked

    runs = tmp_path_factory.mktemp("course-walks")
    walks: dict[str, object] = {}

    def walk(name: str):
        if name not in walks:
            walks[name] = run_checked(ROOT / "hil" / "scenarios" / f"{name}.toml", port=None, runs_dir=runs)
        result = walks[name]
        if result.verdict == INCOMPLETE:
            pytest.fail(f"{name} is incomplete, not passed: "
                        + "; ".join(f"{c.name}: {c.detail}" for c in result.evaluation.missing), pytrace=False)
        return result

    return walk


def _train_small(terrain_dir: Path, model_file: Path, sure_file: Path) -> None:
    """Train the small SURF model into ``model_file``; held-out images it (as loaded) classifies confidently
    into ``sure_file``."""
    import json

    import cv2

    from amos import vision

    paths, labels = [], []
    for name in ("floor", "gravel", "grass", "sand"):
        files = sorted((terrain_dir / name).glob("*.jpg"))
        paths += files[:12]
        labels += [name] * 12
    vision.TerrainClassifier(features="surf", vocabulary_size=20).fit(paths, labels).save(model_file)
    model = vision.load_model(model_file)
    sure: dict[str, list[str]] = {}
    for name in ("gravel", "grass"):
        for path in sorted((terrain_dir / name).glob("*.jpg"))[100:160]:
            result = model.classify(cv2.imread(str(path)))
            if result.terrain == name and result.confidence >= 0.6:
                sure.setdefault(name, []).append(str(path))
    sure_file.write_text(json.dumps(sure), encoding="utf-8")


@pytest.fixture(scope="session")
def trained(terrain_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """A small SURF model trained on real images, and held-out images it classifies confidently.

    Here, not in a test module: a session fixture imported into several modules is built once per
    module that imports it. Trained once per run: under pytest-xdist the first worker to ask trains
    it into the run's temporary folder (the workers' folders' parent, a lock between them) and every
    worker loads that file.
    """
    import json

    from filelock import FileLock

    from amos import vision

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    model_file, sure_file = shared / "trained-model.npz", shared / "trained-sure.json"
    with FileLock(shared / "trained.lock"):
        if not sure_file.is_file():
            _train_small(terrain_dir, model_file, sure_file)
    sure = {name: [Path(p) for p in paths] for name, paths in json.loads(sure_file.read_text(encoding="utf-8")).items()}
    assert len(sure.get("gravel", [])) >= 8 and len(sure.get("grass", [])) >= 2
    return vision.load_model(model_file), sure
