"""The MBoard emulator: a pty board with servo, pymunk leg, terrain and sensor models.

It must not import `amos`: it implements the board side of the protocol itself.
"""

from importlib import metadata as _metadata

try:  # the "amos" distribution ships the emulator; its version lives in pyproject.toml only
    __version__ = _metadata.version("amos")
except _metadata.PackageNotFoundError:
    __version__ = "0+unknown"
