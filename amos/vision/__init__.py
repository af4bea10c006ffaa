"""The robot's eye: classify a camera frame into a terrain class and its terrain group.

Features (SIFT via OpenCV, SURF, hue histogram) → bag of visual words →
kernel SVM with per-class probabilities, as one scikit-learn estimator.
"""

from amos.lazy import lazy_exports

#: Where each public name lives; the submodule is imported on first use, so
#: `amos.vision.groups` (the terrain → group table) costs no OpenCV or
#: scikit-learn import.
_HOMES = {
    "FEATURES": "options", "OBJECTS_CONFIG": "classifier", "PAPER_CONFIG": "classifier",
    "Classification": "classification", "TerrainClassifier": "classifier", "augment_blurred": "classifier",
    "build_pipeline": "classifier", "load_model": "classifier",
    "ImageFolder": "data", "Split": "data", "block_split": "data", "load_image_folder": "data",
    "ModelFormatError": "errors", "VisionError": "errors",
    "TERRAIN_GROUPS": "groups", "UNKNOWN": "groups", "terrain_group": "groups",
    "Evaluation": "training", "TrainingReport": "training", "evaluate": "training",
    "evaluate_folder": "training", "run_config": "training", "train_classifier": "training",
}


__getattr__ = lazy_exports(__name__, _HOMES)


__all__ = sorted(_HOMES)
