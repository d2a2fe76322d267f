"""Shared fixtures, and one BLAS thread per test process."""

from __future__ import annotations

import os

import pytest

from halfcar_mj.params import named
from validation.cluster import ONE_THREAD_ENV, one_blas_thread

# The suite runs as two processes on two cores (README: pytest -n 2). Left at its
# default, each process's OpenBLAS keeps a thread spinning on the other's core after
# every call: measured, two processes running the same 180 study runs side by side took
# 1.36× as long as one alone, and 1.00–1.03× with one BLAS thread each. The numbers are the
# same bits (their products are on 8×8 matrices, one thread either way). The commands
# the tests start inherit the environment.
os.environ.update(ONE_THREAD_ENV)
one_blas_thread()


@pytest.fixture(scope="session")
def code_params():
    """Appendix F parameter set."""
    return named("thesis_code")
