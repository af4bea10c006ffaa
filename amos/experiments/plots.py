"""Figures (PNG) and the Markdown report of the experiments, drawn from their CSV files and run.json (:mod:`amos.experiments.results`)."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from amos.experiments.results import CSV_FILES, DEFAULT, read_csv
from amos.vision.groups import UNKNOWN

#: The paper's statements (Zenker et al. 2013, section II) that the report puts beside ours.
PAPER = {
    "terrain": "SIFT, SURF almost 90 %; colour clearly lower",
    "objects": "SIFT, SURF almost 60 %; colour much lower",
    "classes": "falls as classes are added",
    "time": "SURF 0.2 s (best) to SIFT 5 s (worst) per frame on a 2 GHz Atom; SURF faster at equal accuracy",
    "blur": "SIFT copes better with motion blur than SURF",
}
PAPER_TERRAIN, PAPER_OBJECTS = 0.9, 0.6  # "almost 90 %", "almost 60 %"

#: Figure files, in report order.
FIGURES = ("fig4_classes.png", "fig6_training.png", "fig7_keypoints.png", "fig8_time.png", "fig9_confusion.png", "blur.png")

_COLOURS = {"sift": "tab:blue", "surf": "tab:orange", "hue": "tab:green", DEFAULT: "tab:purple"}


def _label(name: str, configs: dict) -> str:
    if name == DEFAULT:
        return f"default ({configs[name]['features']}, {configs[name]['kernel']})"
    return f"{name} (paper)" if name != "hue" else "colour: hue (paper)"


def _mean_std(rows: list[dict], key: str, value: str = "accuracy") -> dict[str, dict]:
    """config → x → (mean, std, n) of ``value`` over repeats."""
    groups: dict[str, dict] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        groups[row["config"]][row[key]].append(row[value])
    return {c: {x: (float(np.mean(v)), float(np.std(v)), len(v)) for x, v in sorted(xs.items())} for c, xs in groups.items()}


def _pct(stats: tuple[float, float, int] | None) -> str:
    if stats is None:
        return "–"
    mean, std, n = stats
    return f"{100 * mean:.1f} %" + (f" ± {100 * std:.1f}" if n > 1 else "")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    _pyplot().close(fig)


def _accuracy_plot(stats: dict, configs: dict, xlabel: str, title: str, path: Path, paper: tuple[float, float, str] | None, chance=None, logx=False):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for name, xs in stats.items():
        x = np.array(list(xs))
        mean = np.array([m for m, _, _ in xs.values()])
        std = np.array([s for _, s, _ in xs.values()])
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=_label(name, configs), color=_COLOURS.get(name))
    if chance is not None:
        xs = sorted({x for s in stats.values() for x in s})
        ax.plot(xs, [chance(x) for x in xs], ls=":", color="grey", label="chance")
    if paper is not None:
        ax.plot([paper[0]], [paper[1]], marker="*", ms=14, color="black", ls="none", label=paper[2])
    ticks = sorted({x for s in stats.values() for x in s})
    if logx:
        ax.set_xscale("log")
        ax.minorticks_off()
    ax.set_xticks(ticks)
    ax.set_xticklabels([str(t) for t in ticks])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("test accuracy")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False)
    _save(fig, path)


def _keypoint_plot(rows: list[dict], path: Path) -> None:
    plt = _pyplot()
    datasets = list(dict.fromkeys(r["dataset"] for r in rows))
    fig, axes = plt.subplots(len(datasets), 1, figsize=(8.0, 2.8 * len(datasets)), squeeze=False)
    for ax, dataset in zip(axes[:, 0], datasets):
        mine = [r for r in rows if r["dataset"] == dataset]
        classes = list(dict.fromkeys(r["cls"] for r in mine))
        names = list(dict.fromkeys(r["config"] for r in mine))
        width = 0.8 / len(names)
        for i, name in enumerate(names):
            by = {r["cls"]: r for r in mine if r["config"] == name}
            x = np.arange(len(classes)) + (i - (len(names) - 1) / 2) * width
            ax.bar(x, [by[c]["mean"] for c in classes], width, yerr=[by[c]["std"] for c in classes], capsize=2, label=name.upper(), color=_COLOURS.get(name))
        ax.set_xticks(np.arange(len(classes)))
        ax.set_xticklabels(classes, rotation=45 if len(classes) > 8 else 0, ha="right" if len(classes) > 8 else "center", fontsize=8)
        ax.set_ylabel("keypoints / image")
        ax.set_title(f"{dataset}: mean detected keypoints per image (± std), paper configuration", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


def _time_plot(rows: list[dict], configs: dict, path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    markers = {"terrain": "o", "objects": "^"}
    for name in dict.fromkeys(r["config"] for r in rows):
        if name == "hue":
            continue
        for dataset, marker in markers.items():
            mine = [r for r in rows if r["config"] == name and r["dataset"] == dataset]
            if mine:
                ax.scatter(
                    [r["keypoints"] for r in mine],
                    [1000 * r["seconds"] for r in mine],
                    s=10,
                    marker=marker,
                    alpha=0.6,
                    color=_COLOURS.get(name),
                    label=f"{_label(name, configs)}, {dataset}",
                )
    hue = [1000 * r["seconds"] for r in rows if r["config"] == "hue"]
    if hue:
        ax.axhline(float(np.median(hue)), color=_COLOURS["hue"], ls="--", label="colour: hue (median, no keypoints)")
    ax.set_xlabel("keypoints in the frame")
    ax.set_ylabel("classify() time per frame [ms]")
    ax.set_title("Fig. 8: time against keypoints (features + words + SVM, 1 thread)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


def _confusions(rows: list[dict]) -> dict[str, tuple[list[str], np.ndarray]]:
    out = {}
    unknown = [UNKNOWN] if any(r["predicted"] == UNKNOWN and r["count"] for r in rows) else []  # same columns in every panel
    for name in dict.fromkeys(r["config"] for r in rows):
        mine = [r for r in rows if r["config"] == name]
        classes = list(dict.fromkeys(r["true"] for r in mine))
        columns = classes + unknown
        index = {c: i for i, c in enumerate(columns)}
        matrix = np.zeros((len(classes), len(columns)), int)
        for r in mine:
            if r["predicted"] in index:
                matrix[index[r["true"]], index[r["predicted"]]] = r["count"]
        out[name] = (columns, matrix)
    return out


def _confusion_plot(confusions: dict, configs: dict, train_per_class: int, path: Path) -> None:
    plt = _pyplot()
    n = len(confusions)
    fig, axes = plt.subplots(1, n, figsize=(3.3 * n, 3.6), squeeze=False)
    for ax, (name, (columns, matrix)) in zip(axes[0], confusions.items()):
        rates = matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1)
        ax.imshow(rates, vmin=0, vmax=1, cmap="Blues")
        for i, j in zip(*np.nonzero(rates >= 0.05)):
            ax.text(j, i, f"{100 * rates[i, j]:.0f}", ha="center", va="center", fontsize=6, color="white" if rates[i, j] > 0.5 else "black")
        ax.set_xticks(range(len(columns)))
        ax.set_yticks(range(len(matrix)))
        ax.set_xticklabels(columns, rotation=90, fontsize=7)
        ax.set_yticklabels(columns[: len(matrix)], fontsize=7)
        accuracy = np.trace(matrix[:, : len(matrix)]) / max(matrix.sum(), 1)
        ax.set_title(f"{_label(name, configs)}\naccuracy {100 * accuracy:.1f} %", fontsize=8)
        ax.set_xlabel("predicted", fontsize=7)
    axes[0, 0].set_ylabel("true", fontsize=7)
    fig.suptitle(f"Fig. 9: terrain confusion (row %), {train_per_class} training images per class", fontsize=9)
    _save(fig, path)


def render(out_dir: str | Path) -> list[Path]:
    """Draw the figures and write ``report.md`` in ``out_dir`` from the files :func:`write_results` left there."""
    out = Path(out_dir)
    run = json.loads((out / "run.json").read_text())
    rows = {attr: read_csv(out / name) for attr, name in CSV_FILES.items()}
    configs = run["configs"]
    plan = run["plan"]
    classes = _mean_std(rows["classes"], "n_classes")
    training = _mean_std(rows["training"], "train_per_class")
    blur = _mean_std(rows["blur"], "blur_px")
    confusions = _confusions(rows["confusion"])
    n_terrain = len(run["datasets"]["terrain"]["classes"])
    max_classes = max((r["n_classes"] for r in rows["classes"]), default=0)
    _accuracy_plot(
        classes,
        configs,
        "object classes",
        f"Fig. 4: accuracy as classes are added ({plan['objects_train_per_class']} training images per class)",
        out / FIGURES[0],
        (20, PAPER_OBJECTS, "paper: SIFT/SURF, 20 classes") if max_classes >= 20 else None,
        chance=lambda k: 1.0 / k,
    )
    _accuracy_plot(
        training,
        configs,
        "training images per class",
        "Fig. 6: terrain accuracy as training images are added",
        out / FIGURES[1],
        (39, PAPER_TERRAIN, "paper: SIFT/SURF, 39 per class") if plan["confusion_train_per_class"] == 39 else None,
        chance=lambda _: 1.0 / n_terrain,
        logx=True,
    )
    _keypoint_plot(rows["keypoints"], out / FIGURES[2])
    _time_plot(rows["timing"], configs, out / FIGURES[3])
    _confusion_plot(confusions, configs, plan["confusion_train_per_class"], out / FIGURES[4])
    _accuracy_plot(
        blur,
        configs,
        "linear motion blur of the test frames [px]",
        f"Accuracy under motion blur (terrain, {plan['confusion_train_per_class']} training images per class)",
        out / FIGURES[5],
        None,
    )
    report = out / "report.md"
    report.write_text(_report(run, rows, classes, training, blur, confusions))
    return [out / f for f in FIGURES] + [report]


def _times(rows: list[dict]) -> dict[tuple[str, str], tuple[float, float]]:
    """(dataset, config) → median seconds and median keypoints."""
    groups = defaultdict(list)
    for r in rows:
        groups[(r["dataset"], r["config"])].append((r["seconds"], r["keypoints"]))
    return {k: (float(np.median([s for s, _ in v])), float(np.median([n for _, n in v]))) for k, v in groups.items()}


def _observations(configs: dict, n39: int, classes: dict, training: dict, blur: dict, times: dict, confusions: dict) -> str:
    """Bullet points that hold the measured numbers against each of the paper's statements."""

    def mean(stats: dict, name: str, x) -> float | None:
        value = stats.get(name, {}).get(x)
        return None if value is None else value[0]

    def pts(value: float) -> str:
        return f"{100 * value:.1f} %"

    lines = []
    counts = sorted({x for xs in classes.values() for x in xs})
    blurs = sorted({x for xs in blur.values() for x in xs})
    for title, stats, x in (("Terrain", training, n39), ("Objects", classes, counts[-1] if counts else None)):
        sift, surf, hue = (mean(stats, n, x) for n in ("sift", "surf", "hue"))
        if None not in (sift, surf, hue):
            verdict = "below both keypoint features" if hue < min(sift, surf) else "not below both keypoint features"
            lines.append(f"{title}: SIFT {pts(sift)}, SURF {pts(surf)}, colour {pts(hue)}; colour is {verdict}.")
    if len(counts) > 1:
        falls = [n for n in configs if (mean(classes, n, counts[0]) or 0) > (mean(classes, n, counts[-1]) or 0)]
        lines.append(f"Accuracy falls from {counts[0]} to {counts[-1]} classes for {len(falls)} of {len(configs)} configurations ({', '.join(falls) or 'none'}).")
    for dataset in ("terrain", "objects"):
        if (dataset, "sift") in times and (dataset, "surf") in times:
            (t_sift, k_sift), (t_surf, k_surf) = times[(dataset, "sift")], times[(dataset, "surf")]
            lines.append(
                f"Speed, {dataset}: SURF takes {t_surf / t_sift:.2f}x SIFT's median time per frame "
                f"({1000 * t_surf:.0f} vs {1000 * t_sift:.0f} ms) and finds {k_surf:.0f} vs {k_sift:.0f} keypoints (medians)."
            )
    if len(blurs) > 1:
        top = blurs[-1]
        drops = {n: mean(blur, n, 0) - mean(blur, n, top) for n in configs if mean(blur, n, 0) is not None and mean(blur, n, top) is not None}
        if "sift" in drops and "surf" in drops:
            sift, surf = mean(blur, "sift", top), mean(blur, "surf", top)
            others = ", ".join(f"{_label(n, configs)} {100 * d:.1f}" for n, d in drops.items() if n not in ("sift", "surf"))
            lines.append(
                f"Blur {top} px: SIFT {pts(sift)}, SURF {pts(surf)} on blurred frames, so SIFT is "
                f"{'better' if sift > surf else 'not better'} there; drops from sharp: SIFT {100 * drops['sift']:.1f} points, "
                f"SURF {100 * drops['surf']:.1f}{', ' + others if others else ''}."
            )
    for name, (columns, matrix) in confusions.items():
        unknown = int(matrix[:, len(matrix) :].sum())
        if unknown:
            lines.append(f"{_label(name, configs)} finds no keypoints in {unknown} of {int(matrix.sum())} held-out terrain frames (Fig. 9), which count as wrong.")
    d_ter, s_ter = mean(training, DEFAULT, n39), mean(training, "sift", n39)
    if d_ter is not None and s_ter is not None:
        d_obj = mean(classes, DEFAULT, counts[-1]) if counts else None
        s_obj = mean(classes, "sift", counts[-1]) if counts else None
        objects = f", objects {pts(s_obj)} → {pts(d_obj)}" if d_obj is not None and s_obj is not None else ""
        lines.append(f"The default configuration against the paper's SIFT: terrain {pts(s_ter)} → {pts(d_ter)}{objects}.")
    return "".join(f"- {line}\n" for line in lines)


def _report(run: dict, rows: dict, classes: dict, training: dict, blur: dict, confusions: dict) -> str:
    configs, plan = run["configs"], run["plan"]
    names = list(configs)
    n39 = plan["confusion_train_per_class"]
    counts = sorted({r["n_classes"] for r in rows["classes"]})
    sizes = sorted({r["train_per_class"] for r in rows["training"]})
    blurs = sorted({r["blur_px"] for r in rows["blur"]})
    times = _times(rows["timing"])
    head = "| | paper | " + " | ".join(_label(n, configs) for n in names) + " |\n|---|---|" + "---|" * len(names) + "\n"

    def line(title: str, paper: str, cells: list[str]) -> str:
        return f"| {title} | {paper} | " + " | ".join(cells) + " |\n"

    def get(stats, name, x):
        return stats.get(name, {}).get(x)

    lo, hi = (counts[0], counts[-1]) if counts else (None, None)
    big_blur = blurs[-1] if blurs else 0
    summary = head
    summary += line(f"Terrain, {n39} training images / class (Fig. 6, 9)", PAPER["terrain"], [_pct(get(training, n, n39)) for n in names])
    summary += line(f"Objects, {hi} classes, {plan['objects_train_per_class']} training images / class (Fig. 4)", PAPER["objects"], [_pct(get(classes, n, hi)) for n in names])
    summary += line(
        f"Objects, {lo} → {hi} classes (Fig. 4)",
        PAPER["classes"],
        [f"{_pct(get(classes, n, lo))} → {_pct(get(classes, n, hi))}" for n in names],
    )
    summary += line(
        "Time per frame, median, terrain / objects (Fig. 8)",
        PAPER["time"],
        [" / ".join(f"{1000 * times[(d, n)][0]:.0f} ms" if (d, n) in times else "–" for d in ("terrain", "objects")) for n in names],
    )
    summary += line(
        f"Terrain with {big_blur} px motion blur (sharp → blurred)",
        PAPER["blur"],
        [f"{_pct(get(blur, n, 0))} → {_pct(get(blur, n, big_blur))}" for n in names],
    )

    def table(stats: dict, xs: list, xname: str) -> str:
        text = f"| {xname} | " + " | ".join(_label(n, configs) for n in names) + " |\n|---|" + "---|" * len(names) + "\n"
        for x in xs:
            text += f"| {x} | " + " | ".join(_pct(get(stats, n, x)) for n in names) + " |\n"
        return text

    keypoint_table = "| data set | class | SIFT | SURF |\n|---|---|---|---|\n"
    by = {(r["dataset"], r["cls"], r["config"]): r for r in rows["keypoints"]}
    for dataset, cls in dict.fromkeys((r["dataset"], r["cls"]) for r in rows["keypoints"]):
        cells = [f"{by[(dataset, cls, c)]['mean']:.0f} ± {by[(dataset, cls, c)]['std']:.0f}" if (dataset, cls, c) in by else "–" for c in ("sift", "surf")]
        keypoint_table += f"| {dataset} | {cls} | {cells[0]} | {cells[1]} |\n"

    time_table = "| data set | configuration | median time / frame | median keypoints | frames |\n|---|---|---|---|---|\n"
    n_timed = defaultdict(int)
    for r in rows["timing"]:
        n_timed[(r["dataset"], r["config"])] += 1
    for (dataset, name), (seconds, keypoints) in times.items():
        time_table += f"| {dataset} | {_label(name, configs)} | {1000 * seconds:.1f} ms | {keypoints:.0f} | {n_timed[(dataset, name)]} |\n"

    confusion_text = ""
    for name, (columns, matrix) in confusions.items():
        k = len(matrix)
        recall = np.diag(matrix[:, :k]) / np.maximum(matrix.sum(axis=1), 1)
        worst = int(np.argmin(recall))
        off = matrix[:, :k].copy()
        np.fill_diagonal(off, 0)
        i, j = np.unravel_index(int(np.argmax(off)), off.shape)
        unknown = int(matrix[:, k:].sum())
        confusion_text += (
            f"- {_label(name, configs)}: weakest class {columns[worst]} (recall {100 * recall[worst]:.0f} %); "
            f"most frequent confusion {columns[i]} → {columns[j]} ({off[i, j]} frames)"
            + (f"; {unknown} frames without keypoints answered \"unknown\"" if unknown else "")
            + ".\n"
        )

    paper_params = run["paper_config"]
    default_params = configs[DEFAULT]
    differs = {k: v for k, v in default_params.items() if configs["sift"].get(k) != v and k not in ("seed",)}
    blurred = [_label(n, configs) for n, p in configs.items() if p.get("blur_augment", 0) > 1]
    augmented = (
        "Trained on sharp frames, except " + ", ".join(blurred) + ", which also trains on one copy of each training frame "
        f"blurred over 4..{max(configs[n].get('blur_augment', 0) for n in configs)} px in a random direction (`blur_augment`)."
        if blurred
        else "All are trained on sharp frames."
    )
    inherited = ", ".join(f"`{k}={configs['sift'][k]}`" for k in ("vocabulary_size", "C", "hessian_threshold") if k in configs["sift"])
    data = run["datasets"]
    minutes = run["seconds"] / 60.0
    return f"""# Vision experiments: the paper's Figs. 4, 6, 7, 8, 9 and motion blur

Reproduces the vision figures of Zenker et al., "Visual Terrain Classification for
Selecting Energy Efficient Gaits of a Hexapod Robot" (IEEE AIM 2013), section II, for
SIFT, SURF and the colour baseline (hue histogram), each in the paper's configuration
(`PAPER_CONFIG` = `{json.dumps(paper_params)}` with the feature type swapped; the parameters
the paper does not fix are the project's defaults: {inherited}), and for the
project's default configuration ("default": `TerrainClassifier()` as of this run; it
differs from the paper's SIFT configuration in `{json.dumps(differs)}`).

- Command: `{run['command']}`
- Date: {run['date']}; runtime {minutes:.1f} min in one process (OpenCV {run['opencv']},
  1 OpenCV / BLAS / OpenMP thread, machine shared with other jobs, so times are upper bounds).
- Data: terrain `{data['terrain']['root']}` ({data['terrain']['images']} images, {len(data['terrain']['classes'])} classes);
  objects `{data['objects']['root']}` ({data['objects']['images']} images, {len(data['objects']['classes'])} classes).
- Splits follow file order and are seeded (seed {plan['seed']} + repeat). Terrain: each class in
  {plan['n_blocks']} contiguous blocks, one held out for testing (chosen per class with the repeat's seed),
  {plan['gap']} frames dropped on each side of it, the training images spread evenly over the rest
  ({plan['train_repeats']} repeats). Objects: a contiguous block of {plan['objects_train_per_class']} files
  per class trains, the rest test; class subsets are nested seeded draws ({plan['class_repeats']} repeats).
- Features are extracted once per image and extractor configuration and reused by all experiments.
- Numbers are mean ± standard deviation over repeats.

## Paper beside ours

{summary}
{_observations(configs, n39, classes, training, blur, times, confusions)}
The paper's terrain set differs from ours: 8 classes, ≥ 80 images each at 640x360 taken
standing still, against 7 classes of 224x224 frames from a moving ground robot (some
blurred). Its object benchmark is 20 Caltech-256 classes; ours 20 Caltech-101 classes.
Its times are on a 2 GHz Atom; ours on one core of a shared modern x86 machine.

## Fig. 4: accuracy as classes are added (objects)

![Fig. 4](fig4_classes.png)

{table(classes, counts, "classes")}
## Fig. 6: accuracy as training images are added (terrain)

![Fig. 6](fig6_training.png)

{table(training, sizes, "training images / class")}
## Fig. 7: keypoints per class

![Fig. 7](fig7_keypoints.png)

{keypoint_table}
## Fig. 8: time against keypoints

End-to-end `TerrainClassifier.classify` on single frames (features, visual words, SVM
and probabilities), second of two calls per frame, test frames of the
{n39}-per-class terrain models and of the {hi}-class object models.

![Fig. 8](fig8_time.png)

{time_table}
## Fig. 9: confusion matrices (terrain, {n39} training images per class, first repeat)

![Fig. 9](fig9_confusion.png)

{confusion_text}
## Motion blur

The robot classifies while walking. The held-out terrain frames are blurred with a
linear kernel (vertical, the direction the ground moves in the image) of the given
length; the models are those of Fig. 9. {augmented}

![Motion blur](blur.png)

{table(blur, blurs, "blur [px]")}
## Files

{", ".join(f"`{name}`" for name in CSV_FILES.values())}: the measured rows; `run.json`: plan,
configurations, data sets and runtime. Redraw the figures and this report from them with
`python -c "from amos.experiments.plots import render; render('DIR')"`.
"""
