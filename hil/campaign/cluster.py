"""Where the runs go: an embedded Dask LocalCluster, or a scheduler the lab already runs."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from hil.campaign.errors import CampaignError

log = logging.getLogger(__name__)

#: Seconds to wait for a --scheduler to answer.
CONNECT_TIMEOUT_S = 30


def default_workers() -> int:
    """The machine's cores (the embedded cluster's size without --workers)."""
    return os.cpu_count() or 1


@contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[object]:
    """A ``distributed.Client``: to ``scheduler`` (tcp://HOST:PORT), else to a new LocalCluster of
    ``workers`` processes with one thread each (one run per process at a time)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            if not client.scheduler_info().get("workers"):
                log.warning("the scheduler at %s has no workers yet: runs wait for one", scheduler)
            yield client
        finally:
            client.close()
        return
    if not logging.getLogger().isEnabledFor(logging.INFO):  # the scheduler runs here: its INFO lines only with -v
        logging.getLogger("distributed").setLevel(logging.WARNING)
    n = workers or default_workers()
    if n < 1:
        raise CampaignError(f"--workers must be at least 1, got {n}")
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.WARNING) as cluster, \
            Client(cluster) as client:
        yield client


def _interrupt_children() -> int:
    """On a worker: SIGINT to its child processes (a run's stack stops and stands, its emulator stops)."""
    import signal

    import psutil

    children = psutil.Process().children(recursive=False)
    for child in children:
        try:
            child.send_signal(signal.SIGINT)
        except psutil.Error:
            pass
    return len(children)


def interrupt_runs(client: object) -> None:
    """Stop the runs in progress on every worker as Ctrl-C stops one `amos-hil run` (their results are
    not kept: the campaign walks them again when it continues)."""
    try:
        client.run(_interrupt_children, wait=True)
    except Exception as exc:  # noqa: BLE001 - a worker that has gone: nothing of it to stop
        log.warning("could not stop the runs in progress on every worker: %s", exc)
