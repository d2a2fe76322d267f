"""A Dask client for the work that outgrows one machine (sweeps, the study).

``halfcar-mj sweep --scheduler ADDRESS`` and ``halfcar-mj validate --scheduler ADDRESS``
send their runs to a running Dask distributed scheduler; how to start one on several
machines is in ``docs/cluster.md``. The address is checked before any work: a TCP
connect first (an unreachable host is known within a second, where the client would
retry for its whole timeout), then the client itself.
"""

from __future__ import annotations

import contextlib
import socket
from typing import Iterator

from halfcar_mj.errors import InputError

__all__ = ["client", "local", "MAX_LOCAL_WORKERS"]

#: Most worker processes of a local cluster (``validate --workers``).
MAX_LOCAL_WORKERS = 256


def client(scheduler: str):
    """A Dask client, or one line saying the scheduler cannot be reached (within seconds)."""
    if not isinstance(scheduler, str) or not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise InputError("scheduler", scheduler, "a Dask scheduler address such as tcp://host:8786")
    import distributed

    if scheduler.startswith(("tcp://", "tls://")):
        # A plain TCP connect first: an unreachable address is known within a second,
        # where the client would retry for its whole timeout.
        hostport = scheduler.split("://", 1)[1].rsplit("/", 1)[0]
        host, _, port = hostport.rpartition(":")
        try:
            socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=1.0).close()
        except (OSError, ValueError) as exc:
            raise InputError("scheduler", scheduler, f"a reachable Dask scheduler (tcp://host:port; "
                             f"{type(exc).__name__}: {' '.join(str(exc).split())[:80]})") from None
    try:
        return distributed.Client(scheduler, timeout="5s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError("scheduler", scheduler, f"a reachable Dask scheduler ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:120]})") from None


@contextlib.contextmanager
def local(workers: int) -> Iterator:
    """A Dask client over a cluster of ``workers`` single-threaded processes on this machine.

    What ``validate --workers N`` runs the study's runs on: the same tasks as on a real
    cluster (``docs/cluster.md``), so the tables are the serial ones. One thread per
    process because a MuJoCo run holds the interpreter for its whole loop.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_LOCAL_WORKERS:
        raise InputError("workers", workers, f"an integer from 1 to {MAX_LOCAL_WORKERS}")
    import distributed

    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cl, distributed.Client(cl) as c:
        yield c
