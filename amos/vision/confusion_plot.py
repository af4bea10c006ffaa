"""The confusion matrix of an evaluation as a picture (``amos vision evaluate --plot``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amos.vision.groups import UNKNOWN
from amos.vision.training import Evaluation


def confusion_table(evaluation: Evaluation) -> tuple[list[str], list[str], np.ndarray]:
    """Rows (true classes that have frames), columns (classes, plus "unknown" when any frame got
    no class) and the counts, int64 (rows, columns)."""
    matrix = np.asarray(evaluation.confusion, dtype=np.int64).reshape(len(evaluation.classes), len(evaluation.classes))
    n_true = np.array([int(evaluation.per_class[c]["n"]) for c in evaluation.classes], dtype=np.int64)
    unanswered = n_true - matrix.sum(axis=1)  # frames answered "unknown" (or a class the model lacks)
    columns = list(evaluation.classes)
    if unanswered.any():
        matrix = np.column_stack([matrix, unanswered])
        columns.append(UNKNOWN)
    keep = n_true > 0
    return [c for c, k in zip(evaluation.classes, keep) if k], columns, matrix[keep]


def plot_confusion(evaluation: Evaluation, path: str | Path, title: str) -> Path:
    """Write the confusion matrix (row %: what each true class was predicted as) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, columns, matrix = confusion_table(evaluation)
    rates = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
    side = 2.8 + 0.6 * max(len(columns), 3)
    fig, ax = plt.subplots(figsize=(side + 1.5, side))
    image = ax.imshow(rates, vmin=0, vmax=1, cmap="Blues")
    for i, j in zip(*np.nonzero(matrix)):
        ax.text(j, i, f"{100 * rates[i, j]:.0f}\n({matrix[i, j]})", ha="center", va="center", fontsize=7,
                color="white" if rates[i, j] > 0.5 else "black")
    ax.set_xticks(range(len(columns)), columns, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(f"{title}\naccuracy {100 * evaluation.accuracy:.1f} % on {evaluation.n} images", fontsize=9)
    fig.colorbar(image, ax=ax, fraction=0.046, label="share of the true class")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
