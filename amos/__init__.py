"""amos: the AMOS II hexapod's production stack (vision, control, MBoard link)."""

__version__ = "0.1.0"
