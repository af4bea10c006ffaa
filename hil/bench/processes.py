"""The bench's child processes: the emulator on a pty, the stack (`python -m amos run`), one-shot tools.

No child outlives the bench, however the bench dies: each is started with a
parent-death signal (SIGTERM, amos.runtime.supervision), and the stack also
watches its parent itself, so a SIGKILLed bench still leaves the robot
standing (the stack treats the signal as any stop: standing posture, capture
closed). Any exception while the stack runs (Ctrl-C, SIGTERM, pytest-timeout's
failure) stops the stack and waits for it to stand before it goes on.

Real-time runs start the emulator under SCHED_FIFO at a lower priority than
the stack's loop (a real board answers on time whatever the PC does); where
that is not permitted it runs with normal scheduling and a warning is logged.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from amos.runtime.supervision import PARENT_ENV, parent_death_preexec
from hil.bench.errors import RunnerError
from hil.bench.logs import EMULATOR_LOG_FILE
from hil.scenario import Scenario

log = logging.getLogger(__name__)

#: The emulator camera's picture size: the bench model shrinks frames to 240 px
#: anyway, and a quarter of the robot's 640x360 pixels costs a quarter to render,
#: JPEG-code, send and record (benchmarks/RESULTS-hil.md).
CAMERA_SIZE = "320x180"
#: SCHED_FIFO priority asked for in real-time runs (the stack falls back without privilege).
RT_PRIORITY = 50
#: ... and for the emulator in real-time runs, below the loop: a real MBoard answers on time
#: whatever the PC is doing; an emulator starved by other processes would show as loop jitter.
EMULATOR_RT_PRIORITY = 40
#: Seconds to wait for the emulator's "ready" line.
EMULATOR_START_S = 30.0
#: Seconds the stack gets to stop, stand and close its capture after Ctrl-C.
STACK_STOP_S = 30.0
#: Seconds between looks at run_stack_process's ``until``.
UNTIL_POLL_S = 0.1


def run_tool(cmd: Sequence[str], what: str, timeout: float = 3600) -> subprocess.CompletedProcess:
    log.info("running %s", " ".join(map(str, cmd)))
    proc = subprocess.run(list(map(str, cmd)), capture_output=True, text=True, timeout=timeout,
                          preexec_fn=parent_death_preexec())
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RunnerError(f"{what} failed (exit {proc.returncode}): {tail}")
    return proc



class Emulator:
    """The emulator as a child process; ``start`` returns its start-up lines."""

    def __init__(self, scenario: Scenario, run_dir: Path, images: Path | None, rt_priority: int = 0) -> None:
        self.rt_priority = rt_priority if scenario.mode == "realtime" else 0
        self.course = run_dir / "course.toml"
        self.course.write_text(scenario.course_toml(), encoding="utf-8")
        self.truth = run_dir / "truth.jsonl"
        self.link = run_dir / "tty"
        self.logs = run_dir / EMULATOR_LOG_FILE
        self.cmd = [
            sys.executable, "-m", "emulator", "--link", str(self.link), "--mode", scenario.mode,
            "--course", str(self.course), "--truth", str(self.truth), "--seed", str(scenario.seed),
            "--log-json", str(self.logs),
        ]
        if scenario.mode == "lockstep":
            # The line's byte times only matter against a wall clock; in lockstep they only slow the run.
            self.cmd.append("--no-wire-time")
        if images is not None:
            self.cmd += ["--camera-port", "0", "--images", str(images), "--camera-size", CAMERA_SIZE]
            if scenario.camera.image_range:
                self.cmd += ["--image-range", scenario.camera.image_range]
        self.stderr_path = run_dir / "emulator.log"
        self.proc: subprocess.Popen | None = None
        self.info: dict[str, str] = {}

    def start(self) -> dict[str, str]:
        self._err = open(self.stderr_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop
        self.proc = subprocess.Popen(self.cmd, stdout=subprocess.PIPE, stderr=self._err, text=True,
                                     preexec_fn=parent_death_preexec(
                                         then=_fifo(self.rt_priority) if self.rt_priority else None))
        if self.rt_priority and os.sched_getscheduler(self.proc.pid) != os.SCHED_FIFO:
            log.warning("the emulator runs with normal scheduling (SCHED_FIFO %d not permitted): "
                        "its replies may come late and count as loop jitter", self.rt_priority)
        deadline = time.monotonic() + EMULATOR_START_S
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            key, _, value = line.strip().partition(" ")
            if key == "ready":
                return self.info
            self.info[key] = value
        self.stop()
        err = self.stderr_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        raise RunnerError(f"the emulator did not start: {err[-1] if err else 'no output'} "
                          f"(command: {' '.join(self.cmd)})")

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system) the running emulator has used so far; None when unknown."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (AttributeError, OSError, ValueError, IndexError):
            return None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if getattr(self, "_err", None) is not None:
            self._err.close()


def _fifo(priority: int):
    """A preexec_fn that puts the child under SCHED_FIFO at priority, if permitted."""

    def apply() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError:
            pass  # the parent sees the policy and warns

    return apply


def run_stack_process(args: Sequence[str], timeout: float, until: Callable[[], bool] | None = None) -> dict[str, Any]:
    """Run `python -m amos run ... --json` and return its summary.

    Ctrl-C (or a signal hil.cli turns into it) while it runs reaches the
    stack as SIGINT (from the terminal, or passed on here): it stops cleanly,
    sends the standing posture and ends with exit 130, whose summary is
    returned like any other ("interrupted"). Any other exception (a test's
    timeout) stops the stack the same way and waits for it before it is
    raised on. until: polled every UNTIL_POLL_S while the stack runs; once it
    returns True the stack is stopped the same way.
    """
    cmd = [sys.executable, "-m", "amos", "run", *map(str, args), "--json"]
    log.info("stack: %s", " ".join(cmd))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, PARENT_ENV: str(os.getpid())}, preexec_fn=parent_death_preexec())
    try:
        stdout, stderr = _wait_stack(proc, timeout, until)
    except BaseException:
        _stand_and_reap(proc)
        raise
    try:
        return json.loads(stdout)
    except json.JSONDecodeError:
        raise RunnerError(_no_summary(proc.returncode, stderr, args)) from None


def _wait_stack(proc: subprocess.Popen, timeout: float, until: Callable[[], bool] | None) -> tuple[str, str]:
    deadline = time.monotonic() + timeout
    while True:
        left = max(deadline - time.monotonic(), 0.0)
        try:
            return proc.communicate(timeout=left if until is None else min(left, UNTIL_POLL_S))
        except KeyboardInterrupt:
            log.warning("interrupted: the stack stops and stands")
            deadline = _stop_stack(proc, deadline)
        except subprocess.TimeoutExpired:
            if until is not None and time.monotonic() < deadline:
                if until():
                    deadline, until = _stop_stack(proc, deadline), None
                continue
            proc.kill()
            proc.communicate()
            raise RunnerError(f"the stack did not finish within {timeout:.0f} s") from None


def _stand_and_reap(proc: subprocess.Popen) -> None:
    """Stop a stack the bench is leaving (SIGINT: it stands), wait for it, kill it past STACK_STOP_S."""
    if proc.poll() is None:
        log.warning("the bench stops: the stack stops and stands")
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=STACK_STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def _no_summary(code: int, stderr: str, args: Sequence[str]) -> str:
    """Why a stack left no summary: its exit (a signal by name), its run folder, its last stderr line."""
    tail = (stderr.strip().splitlines() or ["no output on stderr"])[-1]
    how = f"was killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals() \
        else f"failed (exit {code})"
    args = list(map(str, args))
    where = ""
    if "--record" in args[:-1]:
        record = Path(args[args.index("--record") + 1])
        where = (f"; run folder {record.parent}, its capture so far {record} (amos-hil triage reads it)"
                 if record.is_file() else f"; run folder {record.parent} (no capture)")
    return f"the stack {how} without a summary{where}: {tail}"


def _stop_stack(proc: subprocess.Popen, deadline: float) -> float:
    """SIGINT to a running stack (it stands and closes its capture); the deadline, with time to do so."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return max(deadline, time.monotonic() + STACK_STOP_S)
