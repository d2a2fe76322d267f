"""The declared characteristics of the suspension elements the linear model lacks.

Each function here is the curve a parameter set declares, per corner, in SI units; the
MuJoCo car (:mod:`halfcar_mj.model`) builds each element from MuJoCo's own actuators
(no Python per physics step), and the tests measure the compiled model against these
curves. Sources of the ``realistic`` values: ``docs/car.md``. Strut convention
(``docs/conventions.md``): compression δ > 0 shortens the strut, v = dL/dt > 0 is
extension, F > 0 lengthens the strut.

Bump and rebound stops
    Elastomer stops reached at ``*_stop_clearance`` from static, stiffening linearly
    from k0 to k1 over their travel T: F(s) = k0·s + (k1 − k0)·s²/(2T) for 0 ≤ s ≤ T (the
    shape of MuJoCo's muscle passive force), plus damping c·ds/dt clamped so a stop never
    pulls. At s = T the elastomer is solid: a MuJoCo tendon limit holds the strut there.

Dampers
    Asymmetric and digressive about the axle's linear coefficient c: low-speed slopes
    c·2r/(1 + r) in rebound and c·2/(1 + r) in compression (r =
    ``damper_rebound_ratio``; their mean is c, the linear model's), times
    ``damper_high_speed_ratio`` beyond ``damper_knee_velocity``.

Motor envelope
    A tubular permanent-magnet motor: its force lags the command by
    ``motor_time_constant``, and the motoring force falls with strut velocity by
    ``motor_back_emf`` per m/s while braking is limited by the current alone:
    F ∈ [clip(−F_max − c_e·v), clip(F_max − c_e·v)], clip to [−F_max, F_max].
"""

from __future__ import annotations

import numpy as np

from halfcar_mj.params import VehicleParams

__all__ = ["stop_force", "damper_force", "damper_slopes", "motor_envelope", "STOPS"]

#: The two stops of each strut.
STOPS: tuple[str, ...] = ("bump", "rebound")


def stop_force(params: VehicleParams, stop: str, s: np.ndarray | float) -> np.ndarray:
    """Quasi-static force of one corner's stop [N] at stop compression ``s`` [m].

    Parameters
    ----------
    params : VehicleParams
    stop : {"bump", "rebound"}
    s : float or ndarray
        Compression of the stop itself [m]: strut compression minus
        ``bump_stop_clearance`` (bump), strut extension minus ``rebound_stop_clearance``
        (rebound). Zero or negative: not in contact.

    Returns
    -------
    ndarray
        Magnitude of the stop's force [N], >= 0 (the bump stop pushes the strut
        longer, the rebound stop pulls it shorter).
    """
    if stop not in STOPS:
        raise ValueError(f"stop must be one of {STOPS}, not {stop!r}")
    k0 = getattr(params, f"{stop}_stop_rate")
    k1 = getattr(params, f"{stop}_stop_rate_end")
    T = getattr(params, f"{stop}_stop_travel")
    s = np.maximum(np.asarray(s, dtype=float), 0.0)
    progressive = np.where(s <= T, 0.5 * s * s / T, 0.5 * T + (s - T))
    return k0 * s + (k1 - k0) * progressive


def damper_slopes(params: VehicleParams, c: float) -> tuple[float, float, float, float]:
    """Slopes of one corner's damper [N·s/m]: rebound low, rebound high, compression low, compression high.

    ``c`` is the axle's linear coefficient per corner; the low-speed slopes have mean c.
    """
    r = params.damper_rebound_ratio
    hs = params.damper_high_speed_ratio
    reb = c * 2.0 * r / (1.0 + r)
    comp = c * 2.0 / (1.0 + r)
    return reb, reb * hs, comp, comp * hs


def damper_force(params: VehicleParams, c: float, v: np.ndarray | float) -> np.ndarray:
    """Force of one corner's damper [N] at strut velocity ``v`` [m/s] (> 0 extension).

    Opposes the motion: negative in rebound (v > 0), positive in compression.
    """
    reb_lo, reb_hi, comp_lo, comp_hi = damper_slopes(params, c)
    vk = params.damper_knee_velocity
    v = np.asarray(v, dtype=float)
    rebound = np.where(v <= vk, reb_lo * v, reb_lo * vk + reb_hi * (v - vk))
    compression = np.where(v >= -vk, comp_lo * v, -comp_lo * vk + comp_hi * (v + vk))
    return -np.where(v >= 0.0, rebound, compression)


def motor_envelope(params: VehicleParams, v: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Force range one rear motor can produce at strut velocity ``v`` [m/s]: (low, high) [N]."""
    f = params.motor_force_max
    ce = params.motor_back_emf
    v = np.asarray(v, dtype=float)
    # Beyond twice the no-load speed both edges pass the current limit on the braking
    # side: the force is held there.
    return np.clip(-f - ce * v, -f, f), np.clip(f - ce * v, -f, f)
