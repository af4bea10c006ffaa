"""amos: the AMOS II hexapod's production stack (vision, control, MBoard link)."""


def __getattr__(name: str) -> str:
    # __version__ on first use: importlib.metadata costs every `amos` process (the stack, its
    # classifier process) some 0.05 s at start-up, and few of them ask.
    if name == "__version__":
        from amos.version import version

        return version()
    raise AttributeError(f"module 'amos' has no attribute {name!r}")
