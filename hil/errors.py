"""The bench's one exception base, a kind of the project's (amos.errors.AmosError)."""

from amos.errors import AmosError


class HilError(AmosError):
    """An error a user can act on; the CLI prints its message on one line."""
