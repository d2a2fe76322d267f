"""The environment's reward: minus a normalised comfort cost made of the study's metrics.

Per tick k, from the logged quantities of the tick the action was applied at (its
accelerations with the new force, as the run's log has them)::

    cost_k = w_heave · (a_s / a_ref)²                                  heave: SMA z̈_s
           + w_pitch · (θ̈ / θ̈_ref)²                                   pitch acceleration
           + w_travel · ((x3² + x4²) / 2) / d_lim²                    strut travel
           + w_tire · ((ΔF_f/F_f0)² + (ΔF_r/F_r0)²) / 2               dynamic tire load
           + w_limit · Σ max(0, |x_i|/d_lim − 1)², i = 3, 4           beyond the travel limit
    reward_k = −cost_k

with a_ref = 1 m/s², θ̈_ref = 1 rad/s², d_lim the study's travel limit
(:data:`halfcar_mj.limits.THESIS_LIMITS`, 0.05 m) and F_0 the static axle loads
(:meth:`halfcar_mj.params.VehicleParams.static_axle_load`). So the mean cost of an
episode is the summary's metrics combined: w_heave·rms_sma² + w_pitch·rms_pitch_acc² +
w_travel·(rms_susp_defl_front² + rms_susp_defl_rear²)/(2 d_lim²) + w_tire·
(rms_tire_load_ratio_front² + rms_tire_load_ratio_rear²)/2 (+ the hinge), over the
episode's ticks 0 … n − 1. A test checks that identity on a run.

The default weights put heave first, as the thesis' ranking does (rms_sma), and price
pitch, travel and tire load so that the policy cannot buy heave with the wheel's
grip or the bump stops: 1, 0.5, 0.25, 0.25, and 20 beyond the limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from halfcar_mj import jit
from halfcar_mj.errors import check_range
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.model import HalfCar
from halfcar_mj.sim import Logged

__all__ = ["ComfortReward", "comfort_terms", "TERMS"]


@dataclass(frozen=True, kw_only=True)
class ComfortReward:
    """Weights and references of the comfort cost (see the module docstring).

    Attributes
    ----------
    heave, pitch, travel, tire, beyond_limit : float
        Weights, each >= 0.
    heave_ref_m_s2 : float
        a_ref [m/s²], > 0.
    pitch_ref_rad_s2 : float
        θ̈_ref [rad/s²], > 0.
    travel_limit_m : float
        d_lim [m], > 0.
    """

    heave: float = 1.0
    pitch: float = 0.5
    travel: float = 0.25
    tire: float = 0.25
    beyond_limit: float = 20.0
    heave_ref_m_s2: float = 1.0
    pitch_ref_rad_s2: float = 1.0
    travel_limit_m: float = THESIS_LIMITS.travel_m

    def __post_init__(self) -> None:
        for name in ("heave", "pitch", "travel", "tire", "beyond_limit"):
            check_range(f"reward weight '{name}'", getattr(self, name), 0.0, 1e6)
        for name, unit in (("heave_ref_m_s2", "m/s^2"), ("pitch_ref_rad_s2", "rad/s^2"), ("travel_limit_m", "m")):
            check_range(name, getattr(self, name), 0.0, 1e3, low_inclusive=False, unit=unit)

    @cached_property
    def weights(self) -> np.ndarray:
        """(heave, pitch, travel, tire, beyond_limit, a_ref, θ̈_ref, d_lim): :func:`comfort_terms`' ``w``."""
        w = np.array([self.heave, self.pitch, self.travel, self.tire, self.beyond_limit, self.heave_ref_m_s2,
                      self.pitch_ref_rad_s2, self.travel_limit_m])
        w.flags.writeable = False
        return w

    def terms(self, row: Logged, static_load: tuple[float, float]) -> dict[str, np.ndarray]:
        """The weighted terms of the tick(s) in ``row`` (rows (n, ...)): arrays of shape (n,)."""
        signals = np.column_stack([row.x[:, 2], row.x[:, 3], row.sma, row.body["pitch_acc"], row.tire[:, 0],
                                   row.tire[:, 1]])
        out = np.empty((signals.shape[0], 5))
        jit.compiled(comfort_terms)(self.weights, signals, float(static_load[0]), float(static_load[1]), out)
        return dict(zip(TERMS, out.T))

    def tick_terms(self, car: HalfCar, x3, x4, sens: np.ndarray, static_load: tuple[float, float],
                   signals: np.ndarray, out: np.ndarray) -> None:
        """:meth:`terms` of ticks from their x3, x4 [m] and their sensor data, without a
        ``Logged`` row (an environment's step): one tick (floats, ``sens`` (nsensordata,)) or
        n (arrays (n,), ``sens`` (n, nsensordata)). The signals (n, 6) of :func:`comfort_terms`
        (the columns :func:`halfcar_mj.sim.logged_from_rows` logs) into ``signals``, the terms
        (n, 5) into ``out``."""
        ix, g = car.index, car.params.gravity
        if sens.ndim == 1:  # (one row as one tuple: a single environment's step is short)
            signals[0] = (x3, x4, sens[ix.true_acc_cg_z] - g, sens[ix.pitch_acc], sens[ix.f_tire_f],
                          sens[ix.f_tire_r])
        else:
            signals[:, 0], signals[:, 1], signals[:, 2] = x3, x4, sens[:, ix.true_acc_cg_z] - g
            signals[:, 3], signals[:, 4] = sens[:, ix.pitch_acc], sens[:, ix.f_tire_f]
            signals[:, 5] = sens[:, ix.f_tire_r]
        jit.compiled(comfort_terms)(self.weights, signals, static_load[0], static_load[1], out)

    def cost(self, row: Logged, static_load: tuple[float, float]) -> np.ndarray:
        """The cost of the tick(s) in ``row``: shape (n,)."""
        return sum(self.terms(row, static_load).values())


#: The terms' names, in :func:`comfort_terms`' order.
TERMS = ("heave", "pitch", "travel", "tire", "beyond_limit")


def comfort_terms(w, signals, f0f, f0r, out):
    """The weighted terms of the module docstring, row by row, into ``out`` (n, 5).

    ``w``: :meth:`ComfortReward.weights`; ``signals`` (n, 6): x3, x4 [m], the SMA
    [m/s²], θ̈ [rad/s²], the front and rear tire forces [N]; ``f0f``, ``f0r`` [N]: the
    static axle loads.
    """
    lim = w[7]
    for r in range(signals.shape[0]):
        x3, x4, sma, pitch, tf, tr = signals[r, 0], signals[r, 1], signals[r, 2], signals[r, 3], signals[r, 4], \
            signals[r, 5]
        over = max(abs(x3) / lim - 1.0, 0.0) ** 2 + max(abs(x4) / lim - 1.0, 0.0) ** 2
        out[r, 0] = w[0] * (sma / w[5]) ** 2
        out[r, 1] = w[1] * (pitch / w[6]) ** 2
        out[r, 2] = w[2] * 0.5 * (x3 ** 2 + x4 ** 2) / lim ** 2
        out[r, 3] = w[3] * 0.5 * (((tf - f0f) / f0f) ** 2 + ((tr - f0r) / f0r) ** 2)
        out[r, 4] = w[4] * over
