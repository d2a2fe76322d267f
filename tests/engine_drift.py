"""How closely a committed number must be reproduced, from the versions that made it.

With the versions a number was recorded with installed (validation/constraints.txt,
what the README and CI install) it is reproduced exactly: same seed, same bits. Under
any other numeric library (a new MuJoCo) it must come within the drift one engine
release was measured to cause, so that a release passes and a regression of the code
does not go unnoticed at twice that size.

Measured between MuJoCo 4.1.0 and 4.2.0 (every other library the same), on 32 golden
10 s runs (both cars, every controller kind, ISO, bump, pothole, cleat and sine roads,
2 seeds) and on the committed lqr-ga-mujoco design's 4 × 20 s fitness runs:

=========================================  ==================  =====================
quantity                                   largest drift seen  tolerance (≈ 2 × it)
=========================================  ==================  =====================
RMS values (SMA, W_k, pitch rate, force)   1.1e-2 relative     :data:`RMS_RTOL`
peaks (deflections, force, VDV)            4.5e-2 relative     :data:`PEAK_RTOL`
a 4-run mean RMS SMA (lqr-ga-mujoco)       1.1e-3 relative     :data:`RMS_RTOL`
=========================================  ==================  =====================

The drift has one cause, found by bisecting the model: 4.2 integrates the damping of
a tendon that spans two kinematic trees (the strut: chassis to hub) explicitly, where
4.1's implicitfast took its diagonal implicitly. With the Euler integrator both
releases give the same bits on all 32 runs (docs/versions.md).
"""

from __future__ import annotations

from halfcar_mj.provenance import NUMERIC_LIBRARIES, library_versions

#: Relative tolerance of an RMS value (or a mean of them) under other library versions.
RMS_RTOL = 2.5e-2
#: Relative tolerance of a peak value under other library versions.
PEAK_RTOL = 1.0e-1


def same_numerics(recorded: dict[str, str] | None) -> bool:
    """Whether every library that can move a number is at the version ``recorded``."""
    if not recorded:
        return False
    now = library_versions()
    return all(recorded.get(name) == now[name] for name in NUMERIC_LIBRARIES)


def rtol(recorded: dict[str, str] | None, *, peak: bool = False) -> float:
    """0 (exact) under the recorded versions, else the engine-release tolerance."""
    if same_numerics(recorded):
        return 0.0
    return PEAK_RTOL if peak else RMS_RTOL
