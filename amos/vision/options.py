"""The classifier's choices and defaults that the CLI shows without importing scikit-learn or OpenCV."""

from __future__ import annotations

#: Feature sets: local descriptors (bag of words), the hue baseline, or both concatenated.
FEATURES: tuple[str, ...] = ("sift", "surf", "hue", "sift+hue", "surf+hue")
#: SVM kernels (amos.vision.svm).
KERNELS: tuple[str, ...] = ("rbf", "chi2")
#: Default ``blur_augment``: train also on one copy of each frame blurred over 4..15 px
#: (the robot walks; benchmarks/RESULTS-vision.md).
DEFAULT_BLUR_AUGMENT = 15
#: Default ``max_side``: frames are shrunk so the longer side is at most this many pixels.
#: 240 (the camera's 640x360 frame shows a 224 px crop of the ground blown up) classifies at camera
#: rate with the accuracy of 320 px on stored images and more on camera frames (benchmarks/RESULTS-speed.md).
DEFAULT_MAX_SIDE = 240
