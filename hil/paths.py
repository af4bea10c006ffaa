"""Where the bench finds files, installed or not.

Files shipped in the package (scenarios) are found through the package; the
user's files through flags and environment variables, and otherwise relative
to the current working directory, never to the source folder (an installed
wheel has none).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: Environment variable naming the terrain image folder (<dir>/<class>/<image>).
DATA_ENV = "AMOS_TERRAIN_DATA"
#: Terrain images when neither ``--data`` nor $AMOS_TERRAIN_DATA is given (relative to the working directory).
SHARED_TERRAIN = Path("..") / "shared" / "data" / "terrain"
#: The bench's trained models and generated textures (relative to the working directory).
MODELS_DIR = Path("models")
#: Run folders when ``--runs`` is not given (relative to the working directory).
DEFAULT_RUNS = Path("runs")
#: The scenarios shipped with the package (a folder of TOML files).
PACKAGED_SCENARIOS = Path(str(files("hil") / "scenarios"))
