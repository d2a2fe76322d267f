"""Which library versions made a number: recorded beside every result and design.

A run's numbers depend on the physics engine and on the numerical libraries below it
(a MuJoCo release changed how a tendon's damping is integrated and moved the study's
RMS values by up to 1 %, docs/versions.md). :func:`library_versions` reads the installed
distributions' metadata, so it imports none of them (``linear_design`` may record it
without importing mujoco).
"""

from __future__ import annotations

import platform
from functools import cache
from importlib import metadata

from halfcar_mj import __version__

__all__ = ["NUMERIC_LIBRARIES", "library_versions"]

#: Distributions whose version can move a committed number, by the name a result
#: records them under -> their distribution name on PyPI.
NUMERIC_LIBRARIES: dict[str, str] = {
    "mujoco": "mujoco",
    "numpy": "numpy",
    "scipy": "scipy",
    "numba": "numba",
    "llvmlite": "llvmlite",
    "daqp": "daqp",
    "clarabel": "clarabel",
    "cvxpy": "cvxpy",
    "control": "control",
    "pygad": "pygad",
    "filterpy": "filterpy",
}


def library_versions() -> dict[str, str]:
    """The versions a result records: Python, this package and :data:`NUMERIC_LIBRARIES`.

    Returns
    -------
    dict of str to str
        ``{"python": "3.11.7", "halfcar_mj": "0.1.0", "mujoco": "4.2.0", ...}``; a library
        that is not installed reads ``"absent"``. A fresh dict each call (a caller may
        change it).
    """
    return dict(_installed())


@cache
def _installed() -> tuple[tuple[str, str], ...]:
    # Read once per process: the metadata lookups are slow, every run's summary records
    # them, and a process's installed versions do not change under it.
    out = {"python": platform.python_version(), "halfcar_mj": __version__}
    for name, dist in NUMERIC_LIBRARIES.items():
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return tuple(out.items())
