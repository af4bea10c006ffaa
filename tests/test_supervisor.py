"""Nothing drives the robot once its supervisor is gone: every process the bench starts dies with it.

Real processes throughout: `python -m hil run` with its emulator and stack,
a hand-started emulator on a pty for the `--port` path, a pytest run under
pytest-timeout, a `--jobs 2` batch. A bench is killed with SIGKILL or SIGTERM
and the test looks in /proc for what is left of its run, and in the
emulator's truth (one record per motor frame) for the last frame sent.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from amos.capture import read_capture
from amos.exit_codes import EXIT_INTERRUPTED, EXIT_SIGNAL_BASE

pytest.importorskip("emulator.serve")
from test_runtime_emulator import emulator  # noqa: E402,F401 - the emulator fixture
from test_runtime_safety import STANDING, STANDING_DEG, _truth, _wait_for_steps  # noqa: E402

pytestmark = pytest.mark.hil
pytest_plugins = ("pytester",)

ROOT = Path(__file__).resolve().parents[1]
FLOOR_SHORT = (ROOT / "fixtures" / "scenarios" / "floor-short.toml").read_text(encoding="utf-8")
#: A walk far longer than any test: it only ends when the bench stops it.
LONG = FLOOR_SHORT.replace("duration_s = 4.0", "duration_s = 600.0").replace("length_m = 5.0", "length_m = 100.0")
HIL = [sys.executable, "-m", "hil", "run"]
#: The issue's bounds: the run's processes are gone this long after the bench's death ...
GONE_S = 2.0
#: ... and on a port the robot stands (no motor frame after the standing posture) within this.
STAND_S = 1.0


def _scenario(tmp_path: Path, name: str = "long") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(LONG.replace('"floor-short"', f'"{name}"'), encoding="utf-8")
    return path


def _stat(pid: int) -> list[str] | None:
    """/proc/<pid>/stat after the command name (state first), None once the process is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _descendants(root: int) -> set[int]:
    """Every process below ``root`` now."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := _stat(int(entry.name))) is not None:
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` still running (a zombie has stopped: it only waits to be reaped)."""
    return {pid for pid in pids if (fields := _stat(pid)) is not None and fields[0] != "Z"}


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return "(gone)"


def _left_after(pids: set[int], within_s: float) -> set[int]:
    """Those of ``pids`` still running ``within_s`` after now."""
    deadline = time.monotonic() + within_s
    while (left := _alive(pids)) and time.monotonic() < deadline:
        time.sleep(0.02)
    return left


def _wait_for(predicate, what: str, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, what
        time.sleep(0.1)


def _stacks(pids: set[int]) -> set[int]:
    return {pid for pid in pids if " -m amos run " in _cmdline(pid)}


def _assert_robot_stood(truth: Path) -> None:
    """No motor frame reaches the emulator any more, and the last one was the standing posture."""
    rows = _truth(truth)
    time.sleep(0.5)
    later = _truth(truth)
    assert len(later) == len(rows), f"{len(later) - len(rows)} more motor frame(s) after the stack was gone"
    assert np.allclose(later[-1]["command_deg"], STANDING_DEG, atol=1e-5), "the last motor frame is not standing"


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_bench_leaves_no_process_of_its_run(tmp_path: Path, sig: int) -> None:
    runs = tmp_path / "runs"
    proc = subprocess.Popen([*HIL, str(_scenario(tmp_path)), "--runs", str(runs), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    _wait_for(lambda: any(len(_truth(t)) >= 30 for t in runs.glob("*/truth.jsonl")), "the run did not get going", proc)
    run = _descendants(proc.pid)
    assert len(_stacks(run)) == 1 and any(" -m emulator " in _cmdline(p) for p in run), [_cmdline(p) for p in run]
    proc.send_signal(sig)
    left = _left_after(run, GONE_S)
    assert not left, [_cmdline(p) for p in left]
    out, err = proc.communicate(timeout=120)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
        # The stack stopped on its own and closed its capture. The emulator got its SIGTERM at the same
        # moment: which the stack saw first, the signal or the closed pty, and whether the standing posture
        # still reached the emulator, is a race (the port test below is where standing is checked).
        (stack_mcap,) = runs.glob("*/stack.mcap")
        cap = read_capture(stack_mcap)
        assert cap.complete and cap.topic("/run/summary")[0].message["stop"] in ("signal", "link-closed")
    else:
        assert proc.returncode == EXIT_SIGNAL_BASE + signal.SIGTERM, err
        result = json.loads(out)
        assert result["interrupted"] and not result["passed"]
        assert "Traceback" not in err


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_on_a_port_the_robot_stands_within_a_second_of_the_bench_dying(emulator, tmp_path: Path, sig: int) -> None:
    truth = tmp_path / "truth.jsonl"
    emu = emulator("--truth", str(truth), "--no-wire-time")
    proc = subprocess.Popen([*HIL, str(_scenario(tmp_path)), "--port", str(emu.link), "--clock", "lockstep",
                             "--no-operator", "--runs", str(tmp_path / "runs"), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    _wait_for_steps(truth, 30, proc)
    stacks = _stacks(_descendants(proc.pid))
    assert len(stacks) == 1
    proc.send_signal(sig)
    assert not _left_after(stacks, STAND_S), "the stack drives on after the bench died"
    _assert_robot_stood(truth)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == (-signal.SIGKILL if sig == signal.SIGKILL else EXIT_SIGNAL_BASE + signal.SIGTERM), err
    assert emu.proc.poll() is None  # the robot itself is not the bench's: it stays up


def test_under_pytest_timeout_the_plugin_stands_the_robot_before_the_test_ends(
        emulator, pytester: pytest.Pytester, tmp_path: Path) -> None:
    truth = tmp_path / "truth.jsonl"
    emu = emulator("--truth", str(truth), "--no-wire-time")
    pytester.makepyfile(f"""
import pytest

@pytest.mark.timeout(8)
def test_walk(hil_run):
    hil_run({str(_scenario(tmp_path))!r})
""")
    result = pytester.runpytest_subprocess("--hil-port", str(emu.link), "--hil-clock", "lockstep",
                                           "--hil-marks", str(tmp_path / "no-marks"), "-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
    assert "Timeout" in result.stdout.str()
    assert len(_truth(truth)) >= 30, "the walk never started: the timeout proves nothing"
    _assert_robot_stood(truth)  # when pytest has ended, the stack had already stood


def _batch(tmp_path: Path) -> tuple[subprocess.Popen, Path, list[Path]]:
    paths = [_scenario(tmp_path, name) for name in ("one", "two", "three")]
    runs = tmp_path / "runs"
    proc = subprocess.Popen([*HIL, *map(str, paths), "--jobs", "2", "--json", "--runs", str(runs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    _wait_for(lambda: len(list(runs.glob("*/stack.mcap"))) >= 2 and all(
        len(_truth(t)) >= 30 for t in runs.glob("*/truth.jsonl")), "the two runs did not get going", proc)
    return proc, runs, paths


def test_a_sigtermed_batch_stops_every_run_and_reports_each(tmp_path: Path) -> None:
    proc, runs, paths = _batch(tmp_path)
    batch = _descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == EXIT_SIGNAL_BASE + signal.SIGTERM, err
    assert not _left_after(batch, GONE_S)
    entries = json.loads(out)
    assert [(e["scenario"], e["interrupted"], e["exit_code"]) for e in entries] == [
        ("one", True, EXIT_INTERRUPTED), ("two", True, EXIT_INTERRUPTED)]
    assert f"not started: {paths[2]}" in err


def test_a_killed_batch_stops_its_runs_which_keep_their_verdicts(tmp_path: Path) -> None:
    proc, runs, _ = _batch(tmp_path)
    batch = _descendants(proc.pid)
    stacks = _stacks(batch)
    assert len(stacks) == 2
    proc.kill()
    proc.communicate(timeout=30)
    assert not _left_after(stacks, GONE_S), "a stack drives on after the batch died"
    assert not _left_after(batch, 120), "a run of the batch is still going"
    (outputs,) = runs.glob("batch-*")
    verdicts = {path.name: json.loads(path.read_text()) for path in sorted(outputs.glob("*.out"))}
    assert sorted(verdicts) == ["00-one.out", "01-two.out"]
    assert all(v["interrupted"] and v["outcome"] == "interrupted" for v in verdicts.values()), verdicts
    assert "interrupted" in (outputs / "00-one.err").read_text()


def test_the_stack_alone_stops_when_its_parent_dies(emulator, tmp_path: Path) -> None:
    """A stack started by any process (here a shell that is then SIGKILLed) stands when it is gone."""
    truth = tmp_path / "truth.jsonl"
    emu = emulator("--truth", str(truth), "--no-wire-time")
    capture = tmp_path / "run.mcap"
    stack = (f"{sys.executable} -m amos run --clock lockstep --port {emu.link} --duration 600 "
             f"--record {capture} --json > {tmp_path / 'out.json'}")
    shell = subprocess.Popen(["sh", "-c", f"{stack}; echo done"], stdin=subprocess.DEVNULL)
    _wait_for_steps(truth, 30, shell)
    stacks = _stacks(_descendants(shell.pid))
    shell.kill()
    shell.wait()
    assert not _left_after(stacks, STAND_S)
    _assert_robot_stood(truth)
    summary = json.loads((tmp_path / "out.json").read_text())
    assert summary["signal"] == "SIGTERM" and summary["exit_code"] == EXIT_SIGNAL_BASE + signal.SIGTERM
    assert read_capture(capture).complete


def test_a_stack_whose_bench_is_already_gone_stops_at_once(emulator, tmp_path: Path) -> None:
    """The bench names itself in AMOS_PARENT_PID: a stack started after its death (the fork window) stops."""
    from amos.runtime.supervision import PARENT_ENV

    truth = tmp_path / "truth.jsonl"
    emu = emulator("--truth", str(truth), "--no-wire-time")
    gone = subprocess.Popen(["true"])
    gone.wait()
    done = subprocess.run([sys.executable, "-m", "amos", "run", "--clock", "lockstep", "--port", str(emu.link),
                           "--duration", "600", "--json"], capture_output=True, text=True, timeout=60,
                          env={**os.environ, PARENT_ENV: str(gone.pid)})
    assert done.returncode == EXIT_SIGNAL_BASE + signal.SIGTERM, done.stderr
    assert "supervisor" in done.stderr and "Traceback" not in done.stderr


def test_a_sigkilled_stack_is_reported_with_its_run_folder(emulator, tmp_path: Path) -> None:
    """Not "exit -9: (no output)": the signal by name, the run folder and the capture it kept."""
    import threading

    from hil.bench.errors import RunnerError
    from hil.bench.processes import run_stack_process

    emu = emulator("--no-wire-time")
    record = tmp_path / "run" / "stack.mcap"
    record.parent.mkdir()
    failure: list[BaseException] = []

    def bench() -> None:
        try:
            run_stack_process(["--port", str(emu.link), "--clock", "lockstep", "--duration", "600",
                               "--record", str(record)], timeout=300)
        except RunnerError as exc:
            failure.append(exc)

    thread = threading.Thread(target=bench)
    thread.start()
    deadline = time.monotonic() + 60
    while not (stacks := _stacks(_descendants(os.getpid()))) or not record.is_file():
        assert time.monotonic() < deadline, "the stack did not start"
        time.sleep(0.1)
    time.sleep(0.5)
    for pid in stacks:
        os.kill(pid, signal.SIGKILL)
    thread.join(60)
    (error,) = failure
    message = str(error)
    assert "was killed by SIGKILL" in message and f"run folder {record.parent}" in message
    assert str(record) in message and "(no output)" not in message
