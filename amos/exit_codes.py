"""Exit codes of every `amos`, `amos-hil` and `amos-emulator` command, and what each means.

The emulator keeps its own copy of this table (it imports nothing from amos);
tests/test_cli_entry.py pins the two together.
"""

from __future__ import annotations

#: Done: the duration was reached, the scenario passed, the file was written.
EXIT_OK = 0
#: An error the one line on stderr explains (a bad file, model, port or value),
#: or, for `amos-hil run` and `amos-hil replay`, a scenario whose checks failed.
EXIT_ERROR = 1
#: The command line itself is wrong (argparse's code).
EXIT_USAGE = 2
#: `amos run` stopped on the link (timed out, kept replying corrupt bytes or went
#: away) after sending the standing posture; the reason is on stderr and in the summary.
EXIT_SAFETY_STOP = 3
#: `amos-hil run` on a port: the scenario needs the emulator (fault injection, truth); the reason is on stderr.
EXIT_SKIPPED = 4
#: Interrupted by SIGINT (Ctrl-C): the run stopped cleanly, as for its duration.
EXIT_INTERRUPTED = 130
#: The reader of stdout went away (e.g. `| head`): output stopped quietly (128 + SIGPIPE, as a shell reports).
EXIT_BROKEN_PIPE = 141

#: Code → one-line meaning for `amos`, in the order --help lists them.
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_ERROR: "error, explained in one line on stderr",
    EXIT_USAGE: "usage error: the command line is wrong",
    EXIT_SAFETY_STOP: "safety stop (amos run): the link failed; the standing posture was sent",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
    EXIT_BROKEN_PIPE: "stdout was closed early (e.g. piped into head); output stopped quietly",
}
#: The same for `amos-hil`: a scenario's verdict is its exit code; the stack's own code is in the report.
HIL_EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success (run, replay: the scenario passed)",
    EXIT_ERROR: "error, explained in one line on stderr (run, replay: or the scenario failed)",
    EXIT_USAGE: EXIT_CODES[EXIT_USAGE],
    EXIT_SKIPPED: "skipped (run on a port: the scenario needs the emulator; the reason is on stderr)",
    EXIT_INTERRUPTED: EXIT_CODES[EXIT_INTERRUPTED] + " (run: the robot stopped and stands; not a failure)",
    EXIT_BROKEN_PIPE: EXIT_CODES[EXIT_BROKEN_PIPE],
}


def exit_codes_epilog(codes: dict[int, str]) -> str:
    """The "exit codes" block every --help ends with."""
    return "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in codes.items())
