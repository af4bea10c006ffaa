"""The MBoard emulator: a pty board with servo, pymunk leg, terrain and sensor models.

It must not import `amos`: it implements the board side of the protocol itself.
"""


def __getattr__(name: str) -> str:
    """``emulator.__version__`` (emulator.version), looked up when asked: reading the
    installed distribution's metadata is a visible part of the emulator's start-up."""
    if name == "__version__":
        from emulator.version import version

        return version()
    raise AttributeError(f"module 'emulator' has no attribute {name!r}")
