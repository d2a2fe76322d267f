"""halfcar-mj: active suspension designs on a linear half car, validated on MuJoCo.

Foundations (``params``, ``road``, ``comfort``) and the nonlinear model. The nonlinear
modules import mujoco; ``params``, ``road``, ``comfort`` and ``runio`` do not.
"""

from __future__ import annotations

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("halfcar-mj")
except _metadata.PackageNotFoundError:  # running from a source tree without install
    __version__ = "0+unknown"
