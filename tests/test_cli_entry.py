"""The shared command-line entry: -v anywhere, documented exit codes, one line instead of a traceback."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from amos import exit_codes
from amos.cli import PROGRAM as AMOS
from amos.cli import main as amos_main
from amos.cli_entry import build_parser, split_verbose
from amos.errors import AmosError
from emulator import cli as emulator_cli
from hil.cli import PROGRAM as HIL
from hil.cli import main as hil_main
from hil.errors import HilError

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _helps(parser: argparse.ArgumentParser, path: str = ""):
    """(command path, --help text) of a parser and every sub-command below it."""
    yield path or parser.prog, parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _helps(sub, f"{path} {name}".strip())


def test_safety_stop_has_its_own_code():
    codes = [exit_codes.EXIT_OK, exit_codes.EXIT_ERROR, exit_codes.EXIT_USAGE, exit_codes.EXIT_SAFETY_STOP,
             exit_codes.EXIT_INTERRUPTED, exit_codes.EXIT_BROKEN_PIPE]
    assert len(set(codes)) == len(codes)
    assert exit_codes.EXIT_USAGE == 2  # argparse's own
    from amos.runtime import EXIT_SAFETY_STOP

    assert EXIT_SAFETY_STOP == exit_codes.EXIT_SAFETY_STOP != 2


@pytest.mark.parametrize("program", [AMOS, HIL], ids=["amos", "amos-hil"])
def test_every_help_lists_every_exit_code(program):
    helps = dict(_helps(build_parser(program)))
    assert len(helps) >= 5
    for command, text in helps.items():
        block = text[text.index("exit codes:"):]
        for code, meaning in program.exit_codes.items():
            assert f"  {code:<4} {meaning}" in block, (command, code)


def test_every_emulator_help_lists_every_exit_code():
    parser, _ = emulator_cli.build_parser()
    for command, text in _helps(parser):
        for code in emulator_cli.EXIT_CODES:
            assert f"\n  {code:<4} " in text[text.index("exit codes:"):], (command, code)


def test_emulator_copy_of_the_exit_codes_agrees_with_amos():
    """The emulator keeps its own table (it imports nothing from amos); same numbers, same meaning."""
    assert (emulator_cli.EXIT_OK, emulator_cli.EXIT_ERROR, emulator_cli.EXIT_USAGE,
            emulator_cli.EXIT_INTERRUPTED, emulator_cli.EXIT_BROKEN_PIPE) == (
        exit_codes.EXIT_OK, exit_codes.EXIT_ERROR, exit_codes.EXIT_USAGE,
        exit_codes.EXIT_INTERRUPTED, exit_codes.EXIT_BROKEN_PIPE)
    assert emulator_cli.EXIT_CODES == {c: exit_codes.EXIT_CODES[c] for c in emulator_cli.EXIT_CODES}
    assert emulator_cli.VERBOSE_FLAGS == ("-v", "--verbose")


def test_verbose_is_taken_from_anywhere_but_after_a_double_dash():
    assert split_verbose(["control", "-v", "trace", "--c", "0.1"]) == (["control", "trace", "--c", "0.1"], True)
    assert split_verbose(["control", "trace", "--verbose"]) == (["control", "trace"], True)
    assert split_verbose(["control", "trace", "--", "-v"]) == (["control", "trace", "--", "-v"], False)


def test_verbose_after_the_sub_command_is_accepted(capsys):
    assert amos_main(["control", "trace", "--c", "0.19", "--steps", "2", "-v"]) == 0
    assert capsys.readouterr().out.count("\n") == 3
    assert amos_main(["control", "-v", "stats", "--c", "0.19", "--json"]) == 0


def test_emulator_takes_verbose_anywhere_and_serves_by_default(capsys):
    with pytest.raises(SystemExit) as exc:  # serve needs --link: the default command was chosen
        emulator_cli.main(["-v", "--mode", "lockstep"])
    assert exc.value.code == exit_codes.EXIT_USAGE
    assert "--link" in capsys.readouterr().err


def test_bench_errors_are_the_projects_errors():
    assert issubclass(HilError, AmosError)
    from emulator.errors import EmulatorError

    assert AmosError in HIL.errors and EmulatorError in HIL.errors


def test_a_foreign_capture_is_one_line_in_the_bench_cli(tmp_path, capsys):
    bad = tmp_path / "run.mcap"
    bad.write_bytes(b"not an MCAP file at all")
    code = hil_main(["replay", str(bad)])
    err = capsys.readouterr().err
    assert code == exit_codes.EXIT_ERROR and err.startswith("amos-hil: error: ") and err.count("\n") == 1


def _into_closed_pipe(*args: str) -> subprocess.CompletedProcess:
    """Run ``python -m ...`` with stdout a pipe whose reader has gone (as `| head` after its lines)."""
    read, write = os.pipe()
    os.close(read)
    try:
        return subprocess.run([sys.executable, *args], stdout=write, stderr=subprocess.PIPE, text=True, env=ENV,
                              cwd=ROOT, timeout=120)
    finally:
        os.close(write)


def test_a_closed_stdout_ends_quietly_with_its_code():
    proc = _into_closed_pipe("-m", "amos", "control", "trace", "--c", "0.19", "--steps", "3000")
    assert proc.returncode == exit_codes.EXIT_BROKEN_PIPE, proc.stderr
    assert proc.stderr == ""


@pytest.mark.parametrize("module", ["amos", "hil", "emulator"])
def test_help_into_a_closed_stdout_ends_quietly(module):
    proc = _into_closed_pipe("-m", module, "--help")
    assert proc.returncode in (exit_codes.EXIT_OK, exit_codes.EXIT_BROKEN_PIPE) and proc.stderr == ""


def test_control_trace_into_head_prints_its_lines_and_no_traceback():
    proc = subprocess.run(
        f"'{sys.executable}' -m amos control trace --c 0.19 --steps 20000 | head -n 3", shell=True,
        capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120,
    )
    assert proc.stdout.count("\n") == 3 and proc.stderr == ""
