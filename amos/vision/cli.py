"""``amos vision``: train, classify and evaluate terrain models."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from amos.vision.options import FEATURES, KERNELS


def register(subparsers) -> None:
    parser = subparsers.add_parser("vision", help="terrain classifier: train, classify, evaluate")
    sub = parser.add_subparsers(dest="vision_command", required=True)

    train = sub.add_parser("train", help="train a model on DATA_DIR/<class>/<image>")
    train.add_argument("data_dir", metavar="DATA_DIR")
    train.add_argument("--features", choices=FEATURES, default="sift")
    train.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.npz)")
    train.add_argument("--train-per-class", type=int, default=None, metavar="N", help="training images per class (default: all outside the held-out block)")
    train.add_argument("--vocabulary-size", type=int, default=None, metavar="K")
    train.add_argument("--kernel", choices=KERNELS, default=None)
    preset = train.add_mutually_exclusive_group()
    preset.add_argument("--paper", action="store_true", help="the paper's configuration (keypoint SIFT, RBF kernel, full frames)")
    preset.add_argument(
        "--objects", action="store_true", help="the object-photo configuration (dense SIFT, 1000 words, spatial pyramid, no blur augmentation)"
    )
    train.add_argument("--pyramid-levels", type=int, default=None, metavar="L", help="spatial pyramid 1x1 + 2x2 + ... up to 2^L x 2^L cells (0: off)")
    train.add_argument("--dense-step", type=int, default=None, metavar="PX", help="dense SIFT on a grid every PX pixels instead of keypoints")
    train.add_argument("--seed", type=int, default=0, help="chooses the held-out block and seeds k-means")
    train.add_argument(
        "--all", action="store_true", help="train on every image (the model for the robot) and report cross-validated accuracy instead"
    )
    train.add_argument("--folds", type=int, default=5, metavar="K", help="cross-validation folds per class with --all (default 5)")
    train.add_argument("--json", action="store_true", help="print the training report as JSON")
    train.set_defaults(func=_train)

    classify = sub.add_parser("classify", help="classify image files")
    classify.add_argument("model", metavar="MODEL")
    classify.add_argument("images", nargs="+", metavar="IMAGE")
    classify.add_argument("--json", action="store_true", help="one JSON object per image")
    classify.set_defaults(func=_classify)

    evaluate = sub.add_parser(
        "evaluate",
        help="accuracy on every image of DATA_DIR (--held-out: only the block the model held out at training)",
    )
    evaluate.add_argument("model", metavar="MODEL")
    evaluate.add_argument("data_dir", metavar="DATA_DIR")
    evaluate.add_argument("--held-out", action="store_true",
                          help="score only the files the model recorded as held out (for the folder it trained on)")
    evaluate.add_argument("--plot", metavar="PNG", help="also draw the confusion matrix into this PNG file")
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(func=_evaluate)

    experiments = sub.add_parser(
        "experiments",
        help="reproduce the paper's Figs. 4, 6-9 and accuracy under motion blur (PNG, CSV, report.md)",
        description="Reproduce the paper's vision figures (Zenker et al. 2013, Figs. 4, 6, 7, 8, 9) and accuracy under motion blur.",
    )
    experiments.add_argument("--terrain", required=True, help="labelled terrain folder <DIR>/<class>/<image> (Figs. 6, 7, 8, 9, blur)")
    experiments.add_argument("--objects", required=True, help="labelled object folder, e.g. caltech20 (Figs. 4, 7, 8)")
    experiments.add_argument("--out", required=True, help="folder for the PNGs, CSVs, run.json and report.md")
    experiments.add_argument("--quick", action="store_true", help="few classes and images, small vocabulary (seconds)")
    experiments.add_argument("--seed", type=int, default=0, help="seed of splits, class subsets and k-means (default 0)")
    experiments.add_argument("--threads", type=int, default=1, help="OpenCV / BLAS threads (default 1)")
    experiments.add_argument("--progress", action="store_true", help="progress bars on stderr")
    experiments.add_argument("--json", action="store_true", help="print the written files and runtime as JSON")
    experiments.set_defaults(func=_experiments)


def _bars() -> bool:
    """Progress bars only on a terminal: a CI log or a bench run's captured stderr gets none."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _experiments(args: argparse.Namespace) -> int:
    from amos.experiments.cli import run_cli

    return run_cli(args)


def _train(args: argparse.Namespace) -> int:
    from amos.vision.classifier import OBJECTS_CONFIG, PAPER_CONFIG
    from amos.vision.modelfile import check_writable
    from amos.vision.training import train_classifier

    params = dict(PAPER_CONFIG) if args.paper else dict(OBJECTS_CONFIG) if args.objects else {}
    params.pop("features", None)
    for name in ("vocabulary_size", "kernel", "pyramid_levels", "dense_step"):
        if getattr(args, name) is not None:
            params[name] = getattr(args, name)
    check_writable(args.out)  # before the training, not after it
    split = {"test_blocks": 0, "folds": args.folds} if args.all else {}
    model, report = train_classifier(
        args.data_dir, features=args.features, train_per_class=args.train_per_class, seed=args.seed, progress=_bars(), **split, **params
    )
    model.save(args.out)
    if args.json:
        print(json.dumps(report.to_dict()))
    else:
        held = f", held-out accuracy {report.test.accuracy:.3f} on {report.test.n}" if report.test else ""
        if (cv := report.cross_validation) is not None:
            held = f", cross-validated accuracy {cv.accuracy:.3f} ± {cv.std:.3f} over {cv.folds} folds"
        print(f"trained on {report.n_train} images ({report.skipped} skipped) in {report.seconds:.1f} s{held}; wrote {args.out}")
    return 0


def _classify(args: argparse.Namespace) -> int:
    from amos.vision.classifier import load_model
    from amos.vision.images import read_image

    model = load_model(args.model)
    for path in args.images:
        result = model.classify(read_image(path))
        if args.json:
            print(json.dumps({"image": path, "class": result.terrain, "group": result.group,
                              "confidence": result.confidence, "ms": result.latency_ms,
                              "probabilities": result.probabilities}))
        else:
            print(f"{path}: {result.terrain} ({result.group}) confidence {result.confidence:.2f}, {result.latency_ms:.1f} ms")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from amos.vision.classifier import load_model
    from amos.vision.training import evaluate_folder

    scope = "held-out" if args.held_out else "all"
    result = evaluate_folder(load_model(args.model), args.data_dir, progress=_bars(), scope=scope)
    if args.plot:
        from amos.vision.confusion_plot import plot_confusion

        scored = "held-out block" if result.scope == "held-out" else "every image"
        plot_confusion(result, args.plot, f"{Path(args.model).name} on {Path(args.data_dir).name}/ ({scored})")
    if args.json:
        print(json.dumps(result.to_dict() | ({"plot": args.plot} if args.plot else {})))
    else:
        print(f"accuracy {result.accuracy:.3f} on {_scope_text(result)} of {args.data_dir} ({result.skipped} skipped)")
        for name, stats in result.per_class.items():
            if stats["n"]:
                print(f"  {name:>12}: recall {stats['recall']:.3f}, precision {stats['precision']:.3f}, n {stats['n']}")
            else:
                print(f"  {name:>12}: no images")
        if args.plot:
            print(f"confusion matrix: {args.plot}")
    return 0


def _scope_text(result) -> str:
    if result.scope == "held-out":
        return f"the model's held-out block: {result.n} of {result.folder_images} images"
    return f"every image: {result.n}"
