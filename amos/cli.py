"""The `amos` command line: one sub-command group per layer.

Each layer module exposes ``register(subparsers)`` which adds its parser and
sets ``func``; amos.cli_entry does the rest (``-v``, exit codes, errors).
"""

from __future__ import annotations

import sys

from amos.cli_entry import Program, run

PROGRAM = Program(
    prog="amos",
    description=__doc__.splitlines()[0],
    #: Modules that contribute sub-commands, in the order they appear in --help.
    command_modules=("amos.control.cli", "amos.vision.cli", "amos.runtime.cli", "amos.mboard.cli"),
)


def main(argv: list[str] | None = None) -> int:
    return run(PROGRAM, argv)


if __name__ == "__main__":
    sys.exit(main())
