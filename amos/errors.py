"""One exception base for the production stack; each layer subclasses it."""


class AmosError(Exception):
    """An error a user can act on; the CLI prints its message on one line."""
