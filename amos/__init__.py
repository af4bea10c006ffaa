"""amos: the AMOS II hexapod's production stack (vision, control, MBoard link)."""

from amos.version import version as _version

__version__ = _version()
