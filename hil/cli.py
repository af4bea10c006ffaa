"""The `amos-hil` command line: run scenarios, calibrate gait tables, triage and replay captures.

Each module in COMMAND_MODULES exposes ``register(subparsers)`` and sets ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from hil.errors import HilError

COMMAND_MODULES = (
    "hil.runner",
    "hil.calibrate",
    "hil.compare",
    "hil.bounds",
    "hil.triage",
    "hil.replay",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="amos-hil", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except HilError as exc:
        print(f"amos-hil: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
