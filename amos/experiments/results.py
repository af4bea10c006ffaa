"""The experiments' results as files: what was planned, the measured rows, one CSV each plus ``run.json``.

:mod:`amos.experiments.measure` produces the rows and
:mod:`amos.experiments.plots` reads them back; both use this module, so the
file names and formats live in one place.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

#: Name of the project's default configuration in the results.
DEFAULT = "default"


@dataclass(frozen=True)
class ExperimentPlan:
    """What to run. Sizes larger than a data set allows are dropped (and logged)."""

    class_counts: tuple[int, ...] = (2, 5, 10, 15, 20)
    class_repeats: int = 3  # seeded class subsets (and object splits) per count
    objects_train_per_class: int = 30
    train_sizes: tuple[int, ...] = (5, 10, 20, 39, 80, 160)
    train_repeats: int = 3  # seeded held-out terrain blocks
    confusion_train_per_class: int = 39
    blur_lengths: tuple[int, ...] = (5, 10, 20)
    vocabulary_size: int | None = None  # None: each configuration's own
    max_images_per_class: int | None = None  # None: all (first N in file order otherwise)
    timing_images: int = 100  # frames per data set and configuration timed end to end
    n_blocks: int = 5
    gap: int = 5
    seed: int = 0
    cv_threads: int = 1  # OpenCV, BLAS and OpenMP threads (more than 1 thrashes on a loaded machine)


#: A few classes and images and a small vocabulary: seconds, for tests and a first look.
QUICK_PLAN = ExperimentPlan(
    class_counts=(2, 3),
    class_repeats=1,
    objects_train_per_class=10,
    train_sizes=(4, 8, 16),
    train_repeats=1,
    confusion_train_per_class=16,
    blur_lengths=(5, 10),
    vocabulary_size=20,
    max_images_per_class=60,
    timing_images=10,
)


@dataclass(frozen=True)
class ExperimentResults:
    """Rows of every experiment (lists of flat dicts, one CSV each) and run facts."""

    plan: ExperimentPlan
    configs: dict[str, dict]
    datasets: dict[str, dict]
    classes: list[dict] = field(default_factory=list)  # Fig. 4
    training: list[dict] = field(default_factory=list)  # Fig. 6
    keypoints: list[dict] = field(default_factory=list)  # Fig. 7
    timing: list[dict] = field(default_factory=list)  # Fig. 8
    confusion: list[dict] = field(default_factory=list)  # Fig. 9
    blur: list[dict] = field(default_factory=list)
    seconds: float = 0.0


#: CSV file of each result list.
CSV_FILES = {
    "classes": "fig4_classes.csv",
    "training": "fig6_training.csv",
    "keypoints": "fig7_keypoints.csv",
    "timing": "fig8_time.csv",
    "confusion": "fig9_confusion.csv",
    "blur": "blur.csv",
}


def write_results(results: ExperimentResults, out_dir: str | Path, command: str = "") -> list[Path]:
    """Write one CSV per experiment and ``run.json`` (plan, configurations, data sets, runtime) to ``out_dir``."""
    import cv2

    from amos.vision.classifier import PAPER_CONFIG

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for attr, name in CSV_FILES.items():
        rows = getattr(results, attr)
        path = out / name
        with path.open("w", newline="") as fh:
            if rows:
                writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()} for row in rows)
        written.append(path)
    run = {
        "command": command,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "seconds": round(results.seconds, 1),
        "plan": asdict(results.plan),
        "configs": results.configs,
        "paper_config": dict(PAPER_CONFIG),
        "datasets": results.datasets,
        "opencv": cv2.__version__,
    }
    path = out / "run.json"
    path.write_text(json.dumps(run, indent=2) + "\n")
    written.append(path)
    return written


def read_csv(path: str | Path) -> list[dict]:
    """Rows of a results CSV, numbers converted back to int or float."""
    rows = []
    with Path(path).open(newline="") as fh:
        for row in csv.DictReader(fh):
            rows.append({k: _number(v) for k, v in row.items()})
    return rows


def _number(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
