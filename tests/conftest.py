"""Shared fixtures, and one BLAS thread per test process."""

from __future__ import annotations

import os

import pytest

from halfcar_mj.params import named
from validation.cluster import ONE_THREAD_ENV, one_blas_thread

# The suite runs as two processes on two cores (README: pytest -n 2). Left at its
# default, each process's OpenBLAS keeps a thread spinning on the other's core after
# every call: measured, two processes running the same 180 study runs side by side took
# 1.36× as long as one alone, and 1.00–1.03× with one BLAS thread each. The numbers are
# the same bits (their products are on 8×8 matrices, one thread either way). The
# commands the tests start inherit the environment.
os.environ.update(ONE_THREAD_ENV)
one_blas_thread()
# The study's disk cache (validation.cache) is off: a test computes what it checks (the
# cache's own test gives it a directory), and the commands the tests start inherit this.
os.environ["HALFCAR_MJ_CACHE"] = "off"


def warm(part: str) -> None:
    """Compile (or load) one part of what :func:`pytest_configure` warms: ``"car"``, MuJoCo's
    kernel (one for every law) and the linear engine's; ``"rest"``, the environment's ticks and
    the steps as the Python loop's objects call them: split so that the two, side by side on a
    fresh checkout, take about as long to compile. A broken run is the tests' to report, not the
    warm-up's."""
    import numpy as np

    from halfcar_mj import sim
    from validation.experiment import RunConfig, prepare, simulate

    try:
        if part == "car":
            simulate(RunConfig(road="iso:B", duration_s=0.05), "lqr-ga")
            simulate(RunConfig(road="iso:B", duration_s=0.05, engine="linear"), "lqr-ga")
            return
        from halfcar_gym import HalfCarSuspensionEnv  # the environment's tick (car_kernel.sample_at, act_at)

        from halfcar_gym import HalfCarSuspensionVectorEnv  # and the batch's (car_kernel.act_all, rows)

        env = HalfCarSuspensionEnv(observation="kalman", duration_s=0.05)
        env.reset(seed=0)
        env.step(np.zeros(1, dtype=np.float32))
        venv = HalfCarSuspensionVectorEnv(2, observation="kalman", duration_s=0.05)
        venv.reset(seed=0)
        venv.step(np.zeros((2, 1), dtype=np.float32))
        for params, name in (("thesis_code", "lqr-ga"), ("thesis_code", "smc"), ("thesis_code", "mpc-preview"),
                             ("thesis_code", "rl"), ("realistic", "lqg")):
            p = prepare(RunConfig(road="iso:B", duration_s=0.05, params=params), name)
            sim.run(p.car, p.runtime, duration_s=0.05, rng=np.random.default_rng(0), compiled_loop=False)
    except Exception:  # noqa: BLE001
        return


def pytest_configure(config):
    """Load or compile the compiled loop's kernels and steps once, before the test processes start.

    Numba caches them beside their source (tens of seconds to compile on a fresh
    checkout, about a second to load). Left to the tests, the two xdist workers and the
    commands they start each compiled them side by side; warmed here, in the process that
    starts the workers (and, for the other half, in a process beside it, on the second
    core), every later process loads them.
    """
    if hasattr(config, "workerinput"):  # an xdist worker: its controller has done it
        return
    from halfcar_mj import compiled

    if not compiled.available():
        return
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parent
    other = subprocess.Popen([sys.executable, "-c", "import conftest; conftest.warm('rest')"], cwd=here,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        warm("car")
    finally:
        other.wait()


@pytest.fixture(scope="session")
def code_params():
    """Appendix F parameter set."""
    return named("thesis_code")
