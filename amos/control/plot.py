"""Joint angle traces of a command sequence, drawn with matplotlib to an image file."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from amos.control.errors import ControlError
from amos.control.joints import commands_to_degrees
from amos.control.names import CONTROL_PERIOD_S, LEG_NAMES, leg_motor_indices


def plot_joint_traces(commands: Sequence[np.ndarray] | np.ndarray, path: str | Path, title: str = "") -> None:
    """Draw TC, CTr and FTi angles of the six legs, and BJ, against time.

    commands: float (T, 19) in MOTOR_NAMES order; path: image file to write
    (format from the suffix, e.g. .png).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    degrees = commands_to_degrees(np.asarray(commands, dtype=np.float64))
    t = np.arange(len(degrees)) * CONTROL_PERIOD_S
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(10, 9))
    for row, joint in enumerate(("TC", "CTr", "FTi")):
        ax = axes[row]
        for leg in LEG_NAMES:
            ax.plot(t, degrees[:, leg_motor_indices(leg)[row]], label=leg, lw=1)
        ax.set_ylabel(f"{joint} [°]")
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=6, fontsize="small", loc="upper right")
    axes[3].plot(t, degrees[:, -1], color="k", lw=1)
    axes[3].set_ylabel("BJ [°]")
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        fig.savefig(path)
    except (OSError, ValueError) as exc:
        raise ControlError(f"cannot write plot {path}: {exc}") from None
    finally:
        plt.close(fig)
