"""The entry every `amos` and `amos-hil` command line shares.

It builds the parser from modules that each expose ``register(subparsers)``
(setting ``func``: parsed args → exit code), accepts ``-v`` anywhere on the
line, ends every --help with the exit codes (amos.exit_codes), and turns the
project's errors into one line on stderr and a documented code, never a
traceback. Handlers import heavy dependencies themselves, so --help stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import select
import sys
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from amos.errors import AmosError
from amos.exit_codes import EXIT_BROKEN_PIPE, EXIT_CODES, EXIT_ERROR, EXIT_INTERRUPTED, exit_codes_epilog

VERBOSE_FLAGS = ("-v", "--verbose")


@dataclass(frozen=True)
class Program:
    """One command line: its name, sub-command modules, the errors it reports as one line, its exit codes."""

    prog: str
    description: str
    command_modules: tuple[str, ...]
    errors: tuple[type[BaseException], ...] = (AmosError,)
    #: Code → meaning, listed at the end of every --help.
    exit_codes: Mapping[int, str] = field(default_factory=lambda: dict(EXIT_CODES))


class HelpFormatter(argparse.HelpFormatter):
    """Wraps each paragraph on its own and keeps indented lines (tables) as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        paragraphs = []
        for para in text.strip("\n").split("\n\n"):
            lines = para.splitlines()
            if any(line.startswith(" ") for line in lines[1:]):
                paragraphs.append("\n".join(indent + line for line in lines))
            else:
                paragraphs.append(super()._fill_text(para, width, indent))
        return "\n\n".join(paragraphs)


def split_verbose(argv: Sequence[str]) -> tuple[list[str], bool]:
    """The arguments without -v/--verbose (before any ``--``), and whether one was there."""
    rest: list[str] = []
    verbose = False
    for i, arg in enumerate(argv):
        if arg == "--":
            rest += argv[i:]
            break
        if arg in VERBOSE_FLAGS:
            verbose = True
        else:
            rest.append(arg)
    return rest, verbose


def _document_exit_codes(parser: argparse.ArgumentParser, epilog: str) -> None:
    """Append the exit codes to the --help of ``parser`` and of every sub-command below it."""
    parser.epilog = f"{parser.epilog}\n\n{epilog}" if parser.epilog else epilog
    if parser.formatter_class is argparse.HelpFormatter:
        parser.formatter_class = HelpFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in set(action.choices.values()):
                _document_exit_codes(sub, epilog)


class VersionAction(argparse.Action):
    """``--version``: the amos version and git commit (looked up only when asked), then exit 0."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the amos version and git commit, then exit")

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from amos.version import version_line

        print(version_line(parser.prog))
        parser.exit()


def build_parser(program: Program) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=program.prog, description=program.description, formatter_class=HelpFormatter)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level (anywhere on the line)")
    parser.add_argument("--version", action=VersionAction)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in program.command_modules:
        importlib.import_module(name).register(sub)
    _document_exit_codes(parser, exit_codes_epilog(dict(program.exit_codes)))
    return parser


def _stdout_reader_gone() -> bool:
    """True when stdout is a pipe whose reading end is closed (poll reports POLLERR)."""
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):  # stdout is not a file descriptor (captured)
        return False
    poller = select.poll()
    poller.register(fd, 0)
    return any(events & select.POLLERR for _, events in poller.poll(0))


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's exit flush cannot fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _parse(program: Program, argv: Sequence[str] | None) -> argparse.Namespace:
    parser = build_parser(program)
    rest, verbose = split_verbose(list(sys.argv[1:] if argv is None else argv))
    try:
        args = parser.parse_args(rest)
    except SystemExit:
        sys.stdout.flush()  # --help into a closed pipe fails here, not in the interpreter's exit
        raise
    args.verbose = verbose
    return args


def run(program: Program, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default sys.argv[1:]), run the sub-command, return its exit code."""
    try:
        args = _parse(program, argv)
        logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
        code = int(args.func(args) or 0)
        sys.stdout.flush()
        return code
    except BrokenPipeError as exc:
        if _stdout_reader_gone():
            _silence_stdout()
            return EXIT_BROKEN_PIPE
        print(f"{program.prog}: error: {exc}", file=sys.stderr)  # another pipe (a child process)
        return EXIT_ERROR
    except (*program.errors, OSError) as exc:  # OSError: a full disk, a missing or forbidden path
        print(f"{program.prog}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
