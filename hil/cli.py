"""The `amos-hil` command line: run scenarios, calibrate gait tables, triage, replay and harvest captures.

Each module in the program's command modules exposes ``register(subparsers)``
and sets ``func``; amos.cli_entry does the rest (``-v``, exit codes, errors of
every layer the bench drives: amos's, the emulator's and its own).
"""

from __future__ import annotations

import sys

from amos.cli_entry import Program, run
from amos.errors import AmosError
from amos.exit_codes import HIL_EXIT_CODES
from emulator.errors import EmulatorError

PROGRAM = Program(
    prog="amos-hil",
    description=__doc__.splitlines()[0],
    command_modules=("hil.runner", "hil.calibrate", "hil.compare", "hil.bounds", "hil.triage", "hil.replay", "hil.harvest",
                     "hil.campaign.cli"),
    errors=(AmosError, EmulatorError),
    exit_codes=HIL_EXIT_CODES,
)


def main(argv: list[str] | None = None) -> int:
    return run(PROGRAM, argv)


if __name__ == "__main__":
    sys.exit(main())
