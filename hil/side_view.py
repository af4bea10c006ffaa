"""A short side-view animation (GIF) of the emulated robot around a moment of a run.

``write_side_view_gif`` draws the robot's ``RobotPicture`` frames (body, legs,
feet coloured by contact, the ground profile) with the terrain under the body
and the gait label of the step in each frame's title; triage writes one for
the seconds around each failed check or classification miss.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from hil.scene import RobotPicture  # noqa: E402

#: Frames per second of the GIF; every frame shows one captured step.
GIF_FPS = 10
#: At most this many frames (steps are subsampled evenly beyond it).
MAX_FRAMES = 60


def _subsample(n: int) -> list[int]:
    if n <= MAX_FRAMES:
        return list(range(n))
    return [round(i * (n - 1) / (MAX_FRAMES - 1)) for i in range(MAX_FRAMES)]


def write_side_view_gif(pictures: Sequence[RobotPicture], labels: Sequence[str], out: Path,
                        title: str) -> Path:
    """Animate ``pictures`` (one per step, ``labels`` the gait label of each) into ``out``."""
    if not pictures or len(pictures) != len(labels):
        raise ValueError("need one gait label per picture and at least one picture")
    keep = _subsample(len(pictures))
    fig, ax = plt.subplots(figsize=(6, 2.6), dpi=80)
    (ground,) = ax.plot([], [], color="saddlebrown", lw=1.5)
    (body,) = ax.plot([], [], color="royalblue", lw=4)
    legs = [ax.plot([], [], color="darkorange", lw=1.5)[0] for _ in range(6)]
    feet = ax.scatter([0.0] * 6, [0.0] * 6, s=18, zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")

    def draw(k: int) -> list:
        p = pictures[keep[k]]
        ground.set_data(p.ground[:, 0], p.ground[:, 1])
        body.set_data(p.body[:, 0], p.body[:, 1])
        for line, leg in zip(legs, p.legs):
            line.set_data(leg[:, 0], leg[:, 1])
        feet.set_offsets(p.legs[:, -1, :])
        feet.set_color(["green" if on else "grey" for on in p.on_ground])
        ax.set_xlim(p.x_m - 0.45, p.x_m + 0.45)
        ax.set_ylim(p.z_m - 0.3, p.z_m + 0.15)
        ax.set_title(f"{title}  t={p.t_s:.2f} s  {p.terrain}  gait: {labels[keep[k]]}", fontsize=8)
        return [ground, body, feet, *legs]

    animation = FuncAnimation(fig, draw, frames=len(keep), blit=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    animation.save(out, writer=PillowWriter(fps=GIF_FPS))
    plt.close(fig)
    return out
