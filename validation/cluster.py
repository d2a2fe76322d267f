"""A Dask client for the work that outgrows one machine (sweeps, the study).

``halfcar-mj sweep --scheduler ADDRESS`` and ``halfcar-mj validate --scheduler ADDRESS``
send their runs to a running Dask distributed scheduler; how to start one on several
machines is in ``docs/cluster.md``. The address is checked before any work: a TCP
connect first (an unreachable host is known within a second, where the client would
retry for its whole timeout), then the client itself.
"""

from __future__ import annotations

import contextlib
import os
import socket
from typing import Iterator

import numpy  # noqa: F401 - loaded before one_blas_thread limits its OpenBLAS
import scipy.linalg  # noqa: F401 - SciPy's own OpenBLAS, likewise
from threadpoolctl import threadpool_limits

from halfcar_mj.errors import InputError

__all__ = ["client", "local", "one_blas_thread", "MAX_LOCAL_WORKERS", "ONE_THREAD_ENV", "QUIET_WORKERS"]

#: Most worker processes of a local cluster (``validate --workers``).
MAX_LOCAL_WORKERS = 256
#: The environment that gives a process one BLAS / OpenMP thread from its start.
ONE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Dask settings of the cluster :func:`local` starts.
#:
#: * Dask's housekeeping on the workers less often than its defaults (the profiler,
#:   the event-loop tick, the memory and system monitors): each wakes the worker's
#:   event loop, which then waits for the interpreter the run holds.
#: * The environment the nanny starts a worker in: Dask's own (one BLAS and OpenMP
#:   thread) without its ``MALLOC_TRIM_THRESHOLD_=65536`` (None unsets it), which stops
#:   glibc from raising its mmap threshold, so every array above 128 KiB would be mapped
#:   and unmapped again (page faults and system time). The price: a worker returns
#:   freed memory to the system later.
QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "500ms",
                 "distributed.admin.system-monitor.interval": "2s", "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def one_blas_thread() -> None:
    """Limit this process's BLAS and OpenMP thread pools to one thread (threadpoolctl).

    A worker process runs one task at a time on one core, on 8×8 matrices where a second
    BLAS thread only waits; left at its default, OpenBLAS keeps a thread per core spinning
    on the cores other workers compute on. The numbers are the same bits either way. NumPy
    and SciPy bring their own OpenBLAS, so this imports both; a pool that loads after this
    call is not limited.
    """
    threadpool_limits(limits=1)


def _one_blas_thread_plugin():
    """A Dask worker plugin that runs :func:`one_blas_thread` on every worker, present and future."""
    from distributed import WorkerPlugin

    class OneBlasThread(WorkerPlugin):
        name = "halfcar-mj-one-blas-thread"

        def setup(self, worker) -> None:
            one_blas_thread()

    return OneBlasThread()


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
        c = distributed.Client(scheduler, timeout="5s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError("scheduler", scheduler, f"a reachable Dask scheduler ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:120]})") from None
    c.register_plugin(_one_blas_thread_plugin())
    return c


@contextlib.contextmanager
def local(workers: int) -> Iterator:
    """A Dask client over a cluster of ``workers`` single-threaded processes on this machine.

    What ``validate --workers N`` runs on: the same tasks as on a real cluster
    (``docs/cluster.md``), so the tables are the serial ones. One thread per process (a
    MuJoCo run holds the interpreter for its loop), one BLAS thread each, and Dask's
    housekeeping tuned (:data:`QUIET_WORKERS`, :func:`one_blas_thread`).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_LOCAL_WORKERS:
        raise InputError("workers", workers, f"an integer from 1 to {MAX_LOCAL_WORKERS}")
    import dask
    import distributed

    # Dask's nanny writes its spawn environment into this process's os.environ, so an
    # earlier cluster of Dask's defaults would hand its trim threshold on to these workers.
    trim = os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    try:
        with dask.config.set(QUIET_WORKERS), \
                distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                         dashboard_address=None) as cl, distributed.Client(cl) as c:
            c.register_plugin(_one_blas_thread_plugin())
            yield c
    finally:
        if trim is not None:
            os.environ["MALLOC_TRIM_THRESHOLD_"] = trim
