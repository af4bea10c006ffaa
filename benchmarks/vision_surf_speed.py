"""SURF (amos.vision.surf, plain and upright) against OpenCV SIFT on the same 640x360 frames, one thread.

Frames: the first images of every class in ../shared/data/terrain (224x224,
resized to 640x360), or scikit-image's photos when that folder is absent.
The methods take turns, ``--repeat`` runs each per frame, and keep their fastest; the
table gives the median over frames of ms per frame and of keypoints, per
class and overall, plus keypoint counts against the Hessian threshold.

Run: .venv/bin/python benchmarks/vision_surf_speed.py [--per-class 6] [--repeat 3] [--json] [--output FILE]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from amos.vision.surf import Surf

ROOT = Path(__file__).resolve().parents[1]
TERRAIN = ROOT.parent / "shared" / "data" / "terrain"
SIZE = (640, 360)
SWEEP = (5.0, 10.0, 15.0, 20.0, 40.0, 80.0, 160.0)
#: Keypoint counts like OpenCV SIFT's defaults on full 640x360 terrain frames (the classifier uses 2 on 320 px frames).
SPEED_THRESHOLD = 15.0


def load_frames(per_class: int) -> tuple[str, list[tuple[str, np.ndarray]]]:
    """(source description, [(class, grey uint8 360x640)])."""
    frames = []
    if TERRAIN.is_dir():
        for folder in sorted(p for p in TERRAIN.iterdir() if p.is_dir()):
            paths = sorted(folder.glob("*.jpg"), key=lambda p: (len(p.stem), p.stem))[:per_class]
            for path in paths:
                image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
                if image is not None:
                    frames.append((folder.name, cv2.resize(image, SIZE, interpolation=cv2.INTER_LINEAR)))
        return f"{TERRAIN} ({per_class} per class, resized to {SIZE[0]}x{SIZE[1]})", frames
    import skimage.data

    for name in ("brick", "grass", "gravel", "camera", "astronaut", "coffee", "chelsea", "rocket"):
        image = getattr(skimage.data, name)()
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        frames.append((name, cv2.resize(grey, SIZE, interpolation=cv2.INTER_AREA)))
    return f"scikit-image photos resized to {SIZE[0]}x{SIZE[1]} ({TERRAIN} absent)", frames


def run(methods: dict, frames, repeat: int) -> dict[str, list[tuple[float, int]]]:
    """Per method and frame: (fastest ms of ``repeat`` runs, keypoints).

    The methods take turns on each frame, so a change in the machine's load
    hits all of them alike.
    """
    out: dict[str, list[tuple[float, int]]] = {name: [] for name in methods}
    for _, frame in frames:
        best = {name: float("inf") for name in methods}
        count = {}
        for _ in range(repeat):
            for name, method in methods.items():
                t0 = time.perf_counter()
                count[name] = method(frame)
                best[name] = min(best[name], (time.perf_counter() - t0) * 1e3)
        for name in methods:
            out[name].append((best[name], count[name]))
    return out


def summarise(rows: list[tuple[float, int]]) -> dict[str, float]:
    ms = [r[0] for r in rows]
    kps = [r[1] for r in rows]
    return {
        "median_ms": statistics.median(ms),
        "mean_ms": statistics.fmean(ms),
        "median_keypoints": statistics.median(kps),
        "mean_keypoints": statistics.fmean(kps),
        "us_per_keypoint": 1e3 * sum(ms) / max(sum(kps), 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-class", type=int, default=6, help="frames per terrain class")
    parser.add_argument("--repeat", type=int, default=3, help="runs per frame; the fastest counts")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--output", type=Path, default=ROOT / "benchmarks" / "RESULTS-surf.md", help="Markdown file to write")
    args = parser.parse_args()

    cv2.setNumThreads(1)
    source, frames = load_frames(args.per_class)
    sift = cv2.SIFT_create()
    surf = Surf(hessian_threshold=SPEED_THRESHOLD)
    upright = Surf(hessian_threshold=SPEED_THRESHOLD, upright=True)

    def sift_method(frame):
        kps, desc = sift.detectAndCompute(frame, None)
        return len(kps)

    methods = {
        "OpenCV SIFT (cv2.SIFT_create defaults)": sift_method,
        f"SURF (hessian_threshold={surf.hessian_threshold:g})": lambda f: len(surf.detect_and_compute(f)[0]),
        f"U-SURF (upright, hessian_threshold={upright.hessian_threshold:g})": lambda f: len(upright.detect_and_compute(f)[0]),
    }
    for method in methods.values():  # warm-up
        method(frames[0][1])
    load_before = os.getloadavg()[0]
    results = run(methods, frames, args.repeat)
    load_after = os.getloadavg()[0]
    overall = {name: summarise(rows) for name, rows in results.items()}
    classes = sorted({c for c, _ in frames})
    per_class = {
        c: {name: summarise([r for (fc, _), r in zip(frames, rows) if fc == c]) for name, rows in results.items()}
        for c in classes
    }
    sweep = {
        threshold: statistics.median(len(Surf(hessian_threshold=threshold, upright=True).detect(f)) for _, f in frames)
        for threshold in SWEEP
    }
    report = {
        "date": datetime.date.today().isoformat(),
        "source": source,
        "frames": len(frames),
        "repeat": args.repeat,
        "machine": f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, OpenCV {cv2.__version__}, numpy {np.__version__}",
        "load_average": [load_before, load_after],
        "overall": overall,
        "per_class": per_class,
        "sweep_median_keypoints": sweep,
    }
    args.output.write_text(markdown(report, " ".join(["benchmarks/vision_surf_speed.py", *_argv()])))
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(args.output.read_text())
    return 0


def _argv() -> list[str]:
    import sys

    return sys.argv[1:]


def markdown(report: dict, command: str) -> str:
    names = list(report["overall"])
    lines = [
        "# SURF vs SIFT speed (amos.vision.surf)",
        "",
        f"Date: {report['date']}. Command: `.venv/bin/python {command}`.",
        f"Machine: {report['machine']}; `cv2.setNumThreads(1)`, one process. The 2 cores are shared with other work",
        f"(1-min load average {report['load_average'][0]:.1f} before, {report['load_average'][1]:.1f} after), so absolute times are noisy;",
        "the ratios between methods are what to read.",
        f"Frames: {report['frames']} grey frames from {report['source']}; the methods took turns, {report['repeat']} runs",
        "each per frame, and the fastest run counts; medians are over frames. Grey conversion and file reading are not timed.",
        "",
        "## Overall",
        "",
        "| method | median ms/frame | mean ms/frame | median keypoints | mean keypoints | µs per keypoint (total) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in names:
        o = report["overall"][name]
        lines.append(
            f"| {name} | {o['median_ms']:.1f} | {o['mean_ms']:.1f} | {o['median_keypoints']:.0f} | {o['mean_keypoints']:.0f} | {o['us_per_keypoint']:.1f} |"
        )
    lines += ["", "## Per class (median ms / median keypoints)", ""]
    lines.append("| class | " + " | ".join(names) + " |")
    lines.append("|---|" + "---:|" * len(names))
    for c, by_name in report["per_class"].items():
        cells = [f"{by_name[n]['median_ms']:.1f} ms / {by_name[n]['median_keypoints']:.0f}" for n in names]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines += ["", "## U-SURF keypoints against the Hessian threshold (median over frames)", ""]
    lines.append("| hessian_threshold | " + " | ".join(f"{t:g}" for t in report["sweep_median_keypoints"]) + " |")
    lines.append("|---|" + "---:|" * len(report["sweep_median_keypoints"]))
    lines.append("| median keypoints | " + " | ".join(f"{v:.0f}" for v in report["sweep_median_keypoints"].values()) + " |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
