"""The emulator's one exception base."""


class EmulatorError(Exception):
    """An error a user can act on; the CLI prints its message on one line."""
