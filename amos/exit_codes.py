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
#: `amos run` could not write its capture (e.g. the disk is full): the legs stood,
#: the file so far stays readable; the reason is on stderr and in the summary.
EXIT_CAPTURE_FAILED = 4
#: Stopped by signal N: 128 + N (SIGHUP 129, SIGINT 130, SIGQUIT 131, SIGTERM 143);
#: the run stopped cleanly (standing posture sent, capture closed), as for its duration.
EXIT_SIGNAL_BASE = 128
#: Interrupted by SIGINT (Ctrl-C).
EXIT_INTERRUPTED = EXIT_SIGNAL_BASE + 2
#: `amos-hil run` on a port: the scenario needs the emulator (fault injection, truth); the reason is on stderr.
EXIT_SKIPPED = 5
#: `amos-hil run` and `replay`: nothing failed, but a check the scenario demands could not run
#: (no truth, no marks, ...); the checks that could not run are named on stderr. Never a pass.
EXIT_INCOMPLETE = 6
#: The reader of stdout went away (e.g. `| head`): output stopped quietly (128 + SIGPIPE, as a shell reports).
EXIT_BROKEN_PIPE = 141

#: Code → one-line meaning for `amos`, in the order --help lists them.
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_ERROR: "error, explained in one line on stderr",
    EXIT_USAGE: "usage error: the command line is wrong",
    EXIT_SAFETY_STOP: "safety stop (amos run): the link failed; the standing posture was sent",
    EXIT_CAPTURE_FAILED: "capture failed (amos run): e.g. disk full; the legs stood, the file so far is readable",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
    129: "amos run stopped by SIGHUP (128 + N for signal N); standing posture sent, capture closed",
    131: "amos run stopped by SIGQUIT",
    143: "amos run stopped by SIGTERM",
    EXIT_BROKEN_PIPE: "stdout was closed early (e.g. piped into head); output stopped quietly",
}
#: The same for `amos-hil`: a scenario's verdict is its exit code; the stack's own code is in the report.
HIL_EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success (run, replay: the scenario passed)",
    EXIT_ERROR: "error, explained in one line on stderr (run, replay: or the scenario failed)",
    EXIT_USAGE: EXIT_CODES[EXIT_USAGE],
    EXIT_SKIPPED: "skipped (run on a port: the scenario needs the emulator; the reason is on stderr)",
    EXIT_INCOMPLETE: "incomplete (run, replay: nothing failed, but a demanded check could not run; "
                     "named on stderr)",
    EXIT_INTERRUPTED: EXIT_CODES[EXIT_INTERRUPTED] + " (run: the robot stopped and stands; not a failure)",
    129: "stopped by SIGHUP (128 + N for signal N), handled as Ctrl-C: the robot stopped and stands",
    131: "stopped by SIGQUIT, as Ctrl-C",
    143: "stopped by SIGTERM, as Ctrl-C",
    EXIT_BROKEN_PIPE: EXIT_CODES[EXIT_BROKEN_PIPE],
}


def exit_codes_epilog(codes: dict[int, str]) -> str:
    """The "exit codes" block every --help ends with."""
    return "exit codes:\n" + "\n".join(f"  {code:<4} {text}" for code, text in codes.items())
