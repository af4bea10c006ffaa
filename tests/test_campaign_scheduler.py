"""A lab's cluster: `dask scheduler` and `dask worker` as their own processes, the campaign through
--scheduler; a worker killed mid-run; Ctrl-C keeps what finished and the same command continues."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import psutil
import pytest

pytestmark = pytest.mark.hil

DASK = Path(sys.executable).with_name("dask")
WAIT_S = 240


@dataclass
class Lab:
    address: str
    workers: list[subprocess.Popen]


def _wait(what: str, ok, timeout: float = WAIT_S) -> None:
    t0 = time.monotonic()
    while not ok():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture
def lab(tmp_path: Path) -> Iterator[Lab]:
    """A scheduler and two workers, each in its own session and folder, as a lab starts them."""
    from distributed import Client

    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        _wait("the scheduler", lambda: info.is_file() and info.stat().st_size > 0, 60)
        address = json.loads(info.read_text())["address"]
        workers = []
        for k in range(2):
            home = tmp_path / f"machine{k}"
            home.mkdir()
            workers.append(subprocess.Popen(
                [str(DASK), "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                 "--name", f"machine{k}", "--local-directory", str(home)], cwd=home, start_new_session=True,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs += workers
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        yield Lab(address, workers)
    finally:
        for p in reversed(procs):
            _stop(p)


def _spec(fixtures_dir: Path, tmp_path: Path, courses: int) -> Path:
    text = (fixtures_dir / "campaigns" / "ci.toml").read_text().replace("courses = 6", f"courses = {courses}")
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def _campaign(spec: Path, out: Path, address: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hil", "campaign", str(spec), "--out", str(out), "--scheduler",
                             address, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _rows(out: Path) -> list[dict]:
    path = out / "results.jsonl"
    return [json.loads(x) for x in path.read_text().splitlines()] if path.is_file() else []


def _walking(worker: subprocess.Popen) -> bool:
    """The worker has a run in progress (its emulator and stack are its children)."""
    try:
        return bool(psutil.Process(worker.pid).children())
    except psutil.NoSuchProcess:
        return False


def test_a_campaign_runs_through_a_labs_scheduler(lab: Lab, fixtures_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _campaign(_spec(fixtures_dir, tmp_path, 4), out, lab.address)
    stdout, stderr = proc.communicate(timeout=WAIT_S * 2)
    assert proc.returncode == 0, stderr
    rows = _rows(out)
    assert len(rows) == 4 and {r["verdict"] for r in rows} == {"passed"}
    assert json.loads(stdout)["configs"]["A"]["passed"] == 4
    assert all(r["attempts"] == 1 for r in rows)


def test_a_worker_killed_mid_run_has_its_run_walked_again_by_another(lab: Lab, fixtures_dir: Path,
                                                                       tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _campaign(_spec(fixtures_dir, tmp_path, 3), out, lab.address)
    victim = lab.workers[0]
    _wait("a run on the first worker", lambda: _walking(victim) or proc.poll() is not None)
    assert proc.poll() is None
    os.killpg(victim.pid, signal.SIGKILL)  # the machine goes away: the worker and its run's processes
    victim.wait()
    stdout, stderr = proc.communicate(timeout=WAIT_S * 2)
    assert proc.returncode == 0, stderr
    rows = _rows(out)
    assert len(rows) == 3 and {r["verdict"] for r in rows} == {"passed"}
    retried = [r for r in rows if r["attempts"] > 1]
    assert len(retried) == 1 and len(retried[0]["workers"]) == 2
    assert json.loads(stdout)["configs"]["A"]["retried"] == 1


def test_ctrl_c_keeps_what_finished_and_the_same_command_continues(lab: Lab, fixtures_dir: Path,
                                                                   tmp_path: Path) -> None:
    out = tmp_path / "out"
    spec = _spec(fixtures_dir, tmp_path, 5)
    proc = _campaign(spec, out, lab.address)
    _wait("a finished run", lambda: bool(_rows(out)) or proc.poll() is not None)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr
    kept = (out / "results.jsonl").read_text()
    assert 1 <= len(kept.splitlines()) < 5
    _wait("the runs in progress to stop", lambda: not any(_walking(w) for w in lab.workers), 60)

    again = _campaign(spec, out, lab.address)
    _, stderr = again.communicate(timeout=WAIT_S * 2)
    assert again.returncode == 0, stderr
    assert (out / "results.jsonl").read_text().startswith(kept)  # the finished runs were not walked again
    rows = _rows(out)
    assert len(rows) == 5 and len({r["run_id"] for r in rows}) == 5
