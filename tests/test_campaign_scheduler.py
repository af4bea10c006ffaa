"""A lab's cluster, shared by this module's tests: `dask scheduler` and `dask worker` as their own
processes, the campaign through --scheduler, a worker killed mid-run (its run walked by the other);
Ctrl-C keeps what finished and the same command continues."""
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

# one worker for the module under --dist loadgroup (pyproject): one lab, not one per worker
pytestmark = [pytest.mark.hil, pytest.mark.xdist_group(__name__)]

DASK = Path(sys.executable).with_name("dask")
WAIT_S = 240


#: The lab's campaigns: courses of one segment of 0.5-0.6 m on the floor, no camera (about 6 s each).
SPEC = """seed = 21
courses = {courses}
segments = [1, 1]
length_m = [0.5, 0.6]
terrains = ["floor", "asphalt"]
camera = "none"
"""


@dataclass
class Lab:
    """A scheduler and its `dask worker` processes (``workers[k]``: machine k's worker)."""

    address: str
    home: Path
    workers: list[subprocess.Popen]

    def start_worker(self, k: int) -> subprocess.Popen:
        home = self.home / f"machine{k}"
        home.mkdir(exist_ok=True)
        return subprocess.Popen(
            [str(DASK), "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
             "--name", f"machine{k}", "--local-directory", str(home)], cwd=home, start_new_session=True,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def wait_for_workers(self) -> None:
        from distributed import Client

        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(len(self.workers), timeout=120)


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


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    """A scheduler and two workers, each in its own session and folder, as a lab starts them; shared by
    this module's tests (a test that kills a worker starts its replacement)."""
    home = tmp_path_factory.mktemp("lab")
    info = home / "scheduler.json"
    scheduler = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(info)], start_new_session=True,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lab = None
    try:
        _wait("the scheduler", lambda: info.is_file() and info.stat().st_size > 0, 60)
        lab = Lab(json.loads(info.read_text())["address"], home, [])
        lab.workers += [lab.start_worker(k) for k in range(2)]
        lab.wait_for_workers()
        yield lab
    finally:
        for p in reversed(lab.workers if lab else []):
            _stop(p)
        _stop(scheduler)


def _spec(tmp_path: Path, courses: int) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(courses=courses))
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


def test_a_campaign_through_a_labs_scheduler_gets_every_result_when_a_worker_is_killed_mid_run(
        lab: Lab, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _campaign(_spec(tmp_path, 3), out, lab.address)
    victim = lab.workers[0]
    _wait("a run on the first worker", lambda: _walking(victim) or proc.poll() is not None)
    assert proc.poll() is None
    os.killpg(victim.pid, signal.SIGKILL)  # the machine goes away: the worker and its run's processes
    victim.wait()
    try:
        stdout, stderr = proc.communicate(timeout=WAIT_S * 2)
        assert proc.returncode == 0, stderr
        rows = _rows(out)
        assert len(rows) == 3 and {r["verdict"] for r in rows} == {"passed"}
        retried = [r for r in rows if r["attempts"] > 1]
        assert len(retried) == 1 and len(retried[0]["workers"]) == 2  # walked again by the other worker
        assert all(r["attempts"] == 1 for r in rows if r not in retried)
        assert json.loads(stdout)["configs"]["A"]["retried"] == 1
    finally:
        lab.workers[0] = lab.start_worker(0)  # the machine comes back for the module's other tests
        lab.wait_for_workers()


def test_ctrl_c_keeps_what_finished_and_the_same_command_continues(lab: Lab, tmp_path: Path) -> None:
    out = tmp_path / "out"
    spec = _spec(tmp_path, 3)
    proc = _campaign(spec, out, lab.address)
    _wait("a finished run", lambda: bool(_rows(out)) or proc.poll() is not None)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr
    kept = (out / "results.jsonl").read_text()
    assert 1 <= len(kept.splitlines()) < 3
    _wait("the runs in progress to stop", lambda: not any(_walking(w) for w in lab.workers), 60)

    again = _campaign(spec, out, lab.address)
    _, stderr = again.communicate(timeout=WAIT_S * 2)
    assert again.returncode == 0, stderr
    assert (out / "results.jsonl").read_text().startswith(kept)  # the finished runs were not walked again
    rows = _rows(out)
    assert len(rows) == 3 and len({r["run_id"] for r in rows}) == 3
