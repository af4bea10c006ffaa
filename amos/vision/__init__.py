"""The robot's eye: classify a camera frame into a terrain class and its terrain group.

Features (SIFT via OpenCV, SURF, hue histogram) → bag of visual words →
kernel SVM with per-class probabilities, as one scikit-learn estimator.
"""

from amos.vision.classifier import (
    FEATURES,
    OBJECTS_CONFIG,
    PAPER_CONFIG,
    Classification,
    TerrainClassifier,
    augment_blurred,
    build_pipeline,
    load_model,
)
from amos.vision.data import ImageFolder, Split, block_split, load_image_folder
from amos.vision.errors import ModelFormatError, VisionError
from amos.vision.groups import TERRAIN_GROUPS, UNKNOWN, terrain_group
from amos.vision.training import (
    Evaluation,
    TrainingReport,
    evaluate,
    evaluate_folder,
    run_config,
    train_classifier,
)

__all__ = [
    "FEATURES",
    "OBJECTS_CONFIG",
    "PAPER_CONFIG",
    "TERRAIN_GROUPS",
    "UNKNOWN",
    "Classification",
    "Evaluation",
    "ImageFolder",
    "ModelFormatError",
    "Split",
    "TerrainClassifier",
    "TrainingReport",
    "VisionError",
    "augment_blurred",
    "block_split",
    "build_pipeline",
    "evaluate",
    "evaluate_folder",
    "load_image_folder",
    "load_model",
    "run_config",
    "terrain_group",
    "train_classifier",
]
