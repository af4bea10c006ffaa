"""The gait diagram, one drawing for the runner, replay and triage.

Per leg (R0 R1 R2 L0 L1 L2, top to bottom) a bar wherever the foot is off
the ground, coloured by the gait label of the cycle it is in (grey: in no
cycle); shaded bands with the terrain's name for the segments; purple lines
for gait switches; optionally a top strip with the gait the stack commanded.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amos.control import CONTROL_PERIOD_S
from hil.check.analysis import LEG_NAMES, UNKNOWN, Cycle, gait_counts

GAIT_COLOURS = {"tripod": "tab:green", "tetrapod": "tab:orange", "wave": "tab:blue", UNKNOWN: "tab:red"}
_NO_CYCLE = "0.35"
#: Longest title drawn (a scenario's description can be any length; matplotlib lays out every character).
MAX_TITLE_CHARS = 160
_ROWS = ("R0", "R1", "R2", "L0", "L1", "L2")


def cycle_labels(n: int, cycles: Sequence[Cycle], outside: str = "") -> np.ndarray:
    """object (n,): each step's gait label, the label of the cycle it is in (``outside`` where none)."""
    label = np.full(n, outside, dtype=object)
    for c in cycles:
        label[c.start:c.stop] = c.gait
    return label


def cycle_counts(cycles: Sequence[Cycle]) -> str:
    """"12 cycles: 8 tripod, 3 wave, 1 unknown" (most first), for people, not a Python dict."""
    counts = gait_counts(Counter(c.gait for c in cycles))
    return f"{len(cycles)} cycles" + (f": {counts}" if counts else "")


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (files, no display), imported on first use: half a second."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_gait_diagram(
    contact: np.ndarray,
    path: str | Path,
    *,
    period_s: float = CONTROL_PERIOD_S,
    title: str = "",
    segments: Sequence[tuple[float, str]] = (),
    cycles: Sequence[Cycle] = (),
    events: Sequence[tuple[float, str]] = (),
    commanded: Sequence[tuple[float, float, str]] = (),
    failed: Sequence[tuple[float, float, str]] = (),
) -> Path:
    """Write the gait diagram PNG.

    contact: bool (T, 6), LEG_NAMES order, True = on the ground. segments:
    (start s, terrain) bands; cycles: the analysis's cycles (their labels
    colour the swing bars); events: (time s, text) switch markers;
    commanded: (start s, stop s, text) of the top strip, coloured by the
    gait named first in the text; failed: (start s, stop s, text) spans
    outlined in red with the failed checks' names (triage).
    """
    plt = pyplot()
    contact = np.asarray(contact, dtype=bool)
    t_end = len(contact) * period_s
    label = cycle_labels(len(contact), cycles)
    fig, ax = plt.subplots(figsize=(min(max(10.0, t_end / 2.5), 40.0), 3.8))
    for i, (start, terrain) in enumerate(segments):
        stop = segments[i + 1][0] if i + 1 < len(segments) else t_end
        ax.axvspan(start, stop, color="0.93" if i % 2 else "0.85", zorder=0)
        ax.text(start + 0.05, 6.55, terrain, fontsize=8, va="center")
    _outline_failed(ax, failed)
    for row, leg in enumerate(_ROWS):
        for colour, bars in _swing_bars(~contact[:, LEG_NAMES.index(leg)], label, period_s).items():
            ax.broken_barh(bars, (row - 0.4, 0.8), facecolors=colour)
    for start, stop, text in commanded:
        gait = text.split()[0] if text else ""
        ax.broken_barh([(start, stop - start)], (-1.3, 0.5), facecolors=GAIT_COLOURS.get(gait, "0.6"))
        if stop - start > 0.04 * t_end:  # room for the label
            ax.text(start + 0.05, -1.05, text, fontsize=7, va="center", color="w")
    for t, text in events:
        ax.axvline(t, color="tab:purple", lw=1)
        ax.text(t, -1.7, text, fontsize=7, color="tab:purple")
    ax.set_yticks([-1.05, *range(6)] if commanded else range(6), ["commanded", *_ROWS] if commanded else _ROWS)
    ax.set_ylim(7.4 if failed else 6.9, -1.9)
    ax.set_xlim(0, max(t_end, period_s))
    ax.set_xlabel("time (s)   bars: foot off the ground, coloured by the cycle's gait label")
    _legend_and_title(ax, title, cycles)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _swing_bars(swing: np.ndarray, label: np.ndarray, period_s: float) -> dict[str, list[tuple[float, float]]]:
    """One leg's swing bars (start s, length s) by colour, the gait label of the step each starts at:
    one bar collection per colour draws as a collection per bar would (they do not overlap), faster."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], swing.astype(np.int8), [0]))))
    bars: dict[str, list[tuple[float, float]]] = {}
    for a, b in zip(edges[::2], edges[1::2]):
        colour = GAIT_COLOURS.get(label[a], _NO_CYCLE) if label[a] else _NO_CYCLE
        bars.setdefault(colour, []).append((a * period_s, (b - a) * period_s))
    return bars


def _outline_failed(ax: Any, failed: Sequence[tuple[float, float, str]]) -> None:
    """Each (start s, stop s, text) span outlined and hatched in red, its text below the legs."""
    for start, stop, text in failed:
        ax.axvspan(start, stop, facecolor="none", edgecolor="tab:red", hatch="//", lw=1.5, zorder=0.5)
        ax.text(start + 0.05, 7.15, text, fontsize=7, va="center", color="tab:red")


def _legend_and_title(ax: Any, title: str, cycles: Sequence[Cycle]) -> None:
    """The swing bars' colours beside the plot; the title (cut to MAX_TITLE_CHARS) with the cycle counts."""
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=g) for g, c in GAIT_COLOURS.items()] + [Patch(color=_NO_CYCLE, label="no cycle")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, title="swing bars",
              title_fontsize=7)
    counted = cycle_counts(cycles)
    title = title if len(title) <= MAX_TITLE_CHARS else title[:MAX_TITLE_CHARS - 1] + "…"
    ax.set_title(f"{title}  ({counted})" if title else counted, fontsize=9)
