"""The bench's one exception base."""


class HilError(Exception):
    """An error a user can act on; the CLI prints its message on one line."""
