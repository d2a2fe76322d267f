"""LQG on the loop's design plant, scheduled and supervised: the deployable design of the real car.

:class:`LoopLQG` runs the Kalman filter of :func:`linear_design.loop_plant.loop_plant`
(the vehicle, the motor's lag, the sensors' filter, latency and bias, estimated from the
car's own readings) and the loop's sampled LQ gain. With a :class:`Supervisor` it is
three laws blended by what the readings say::

    u = λ [(1 − s) u_design + s u_stiff] + (1 − λ) u_P,    u_P = −K_P x̂,  B K_P = A_active − A_passive

* ``u_design``: the least-heave design of the loop on the design road (the loop's LQ
  frontier at the study's constraints); ``u_stiff``: the next class' design, kept to a
  tighter 3σ travel, with its own filter (the same loop at that road's noise);
* ``u_P``: the motor emulating the passive car's rear damper (the active car's strut has
  ``c_r_active``; the motor adds the rest), so λ → 0 is the passive car by design;
* r, the **roughness**, the road's class estimated from the readings (no oracle), one of:

  - ``"nis"``: the running mean (time constant ``window_s``) of the design filter's
    normalised innovation squared per channel, νᵀ S⁻¹ ν / m: 1 on the design road, growing
    with the road's velocity intensity. The model predicts r on each ISO class
    (:func:`predicted_roughness`). Noisier sensors raise it as a rougher road does.
  - ``"covariance"``: covariance matching (Mehra 1970, :class:`RoughnessMatch`). The
    running means of ν² and of ν_k ν_{k−1} on the body channels are affine in the road's
    intensity (a, over the design road's) and in the sensors' white-noise variance (b, over
    Table 3.1's), through the design filter's Lyapunov equation; r = a by least squares,
    and b apart. A rougher road correlates successive innovations, noisier sensors
    anti-correlate them, so the two are told apart.

  s rises from 0 at r = 1 to 1 at the stiff design's road (its r; linear in log r), λ falls
  from 1 to 0 between that value and the next class';
* **end stops**: s also rises, as a smoothstep, while the estimated rear travel |x̂4| goes
  from ``travel_from_m`` to ``travel_to_m``: near a stop the stiff design takes the strut.

s rises at once and falls no faster than 1 per ``recover_s`` (λ the same way up), so the
blend does not chatter. Handing the car to the passive law near a stop or on an event
(a single tick's large innovation) was tried and measured worse (the switch itself jolts
the body: a pothole's peak 1.7 × passive's); the blend between two designs of the same
loop is what holds. The filters are told the force the motors deliver
(:func:`halfcar_mj.protocol.applied_force`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import VehicleParams
from halfcar_mj.protocol import applied_force
from halfcar_mj.provenance import library_versions
from halfcar_mj.road import parse_spec, velocity_intensity
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from linear_design import kalman
from linear_design.baselines import LQG_PITCH_MARGIN, LQG_TRAVEL_MARGIN
from linear_design.frontier import OUTPUTS, SIGMA_FORCE
from linear_design.loop_plant import LOOP_PADE_ORDER as PADE_ORDER, LoopPlant, loop_frontier, loop_plant, lq_gain, passive_rms
from linear_design.plant import plant as make_plant

__all__ = ["road_frontier", "Supervisor", "LoopLQG", "loop_filter", "passive_gain", "predicted_roughness", "build", "design_record",
           "KIND", "innovation_moments", "RoughnessMatch", "roughness_match", "MATCH_CHANNELS"]

#: The design files' ``kind`` of this controller.
KIND = "loop-lqg"
#: The class whose road the rough design is made for, after the design road's class.
ROUGH_CLASS = dict(zip("ABCDEFG", "BCDEFGH"))
#: 3σ of the rear travel the rough design keeps on its road [m]: the realistic car's worst
#: travel over 5 × 20 s on class C is 1.68 × the linear passive car's 3σ there (passive:
#: 0.047 m against 0.028 m), so 0.05 m / 1.68 ≈ 0.03 m keeps the limit on that road.
ROUGH_TRAVEL_3SIGMA_M = 0.03
#: The supervisor of the committed design, but its roughness band (from the model, per design).
SUPERVISOR = dict(travel_from_m=0.035, travel_to_m=0.05, window_s=2.0, recover_s=1.0)


def _fall(v: float, start: float, end: float) -> float:
    """1 up to ``start``, a smoothstep to 0 at ``end``."""
    s = (v - start) / (end - start)
    if s <= 0.0:
        return 1.0
    if s >= 1.0:
        return 0.0
    return 1.0 - s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True, kw_only=True)
class Supervisor:
    """The supervisor's numbers (module doc).

    Attributes
    ----------
    travel_from_m, travel_to_m : float
        |x̂4| [m] where the stiff design starts to take over and where it has.
    rough_from, rough_to : float
        The roughness r where the passive law starts to take over and where it has.
    window_s : float
        The time constant of r's running mean [s].
    recover_s : float
        [s] The shortest hand-back of a blend, from 1 to 0.
    """

    travel_from_m: float = 0.035
    travel_to_m: float = 0.05
    rough_from: float = 2.5
    rough_to: float = 8.0
    window_s: float = 2.0
    recover_s: float = 1.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise InputError(f"supervisor.{name}", v, "a finite number > 0")
        if not self.travel_from_m < self.travel_to_m <= 1.0:
            raise InputError("supervisor", (self.travel_from_m, self.travel_to_m),
                             "travel_from_m < travel_to_m <= 1 m")
        if not self.rough_from < self.rough_to:
            raise InputError("supervisor", (self.rough_from, self.rough_to), "rough_from < rough_to")

    def travel_weight(self, x4: float) -> float:
        """1 − the stiff design's share for the estimated rear travel ``x4`` [m]."""
        return _fall(abs(x4), self.travel_from_m, self.travel_to_m)

    def rough_weight(self, r: float) -> float:
        """λ for the roughness ``r``."""
        return _fall(r, self.rough_from, self.rough_to)


def passive_gain(params: VehicleParams, *, speed_mps: float, coupling: str = "physical") -> np.ndarray:
    """K_P of u = −K_P x, the motor emulating the passive car's rear damper: B K_P = A_active −
    A_passive (exact: damper and motor act along the same direction). Shape (8,)."""
    Pa = make_plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
    Pp = make_plant(params, speed_mps=speed_mps, coupling=coupling, active=False)
    B = Pa.B[:, 0]
    K = B @ (Pa.A - Pp.A) / (B @ B)
    residual = Pa.A - np.outer(B, K) - Pp.A
    if not np.allclose(residual, 0.0, atol=1e-9 * np.abs(Pp.A).max()):
        raise AssertionError("the passive damper does not act along the motor's direction")
    return K


def loop_filter(lp: LoopPlant) -> kalman.KalmanEstimator:
    """The time-varying Kalman filter of the loop's plant (the shared gain schedule of
    :mod:`linear_design.kalman`, its prior ``lp.P0``)."""
    n, m = lp.n, lp.C.shape[0]
    Pp, L = lp.P_prior, lp.L
    I_LC = np.eye(n) - L @ lp.C
    P = I_LC @ Pp @ I_LC.T + L @ lp.R @ L.T
    G = np.zeros((n, lp.plant.G.shape[1]))
    G[:8] = lp.plant.G
    d = kalman.KalmanDesign(Ad=lp.Phi, Bd=lp.Gam[:, None], C=lp.C, D=np.zeros((m, 1)), G=G, Qd=lp.Qd, R=lp.R,
                            dt=lp.dt, q=lp.q, P0=lp.P0, x0=np.zeros(n), L=L, P=0.5 * (P + P.T), P_prior=Pp,
                            plant=lp.plant)
    return kalman.KalmanEstimator(d)


def innovation_moments(design: LoopPlant, Qd: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E[ν_k ν_kᵀ] and E[ν_{k+1} ν_kᵀ], each (m, m), of ``design``'s steady-state filter when the
    true process noise is ``Qd`` (n, n) and the sensors' white noise ``R`` (m, m): with
    Σ_e the filter error's covariance (one discrete Lyapunov equation) and P = Φ Σ_e Φᵀ + Q
    the prior's, E[ννᵀ] = C P Cᵀ + R and E[ν_{k+1} νᵀ] = C Φ [(I − L C) P Cᵀ − L R]. Both
    vanish at lag 1 and equal the design's S at lag 0 when Qd and R are the design's."""
    n, C, Phi, L = design.n, design.C, design.Phi, design.L
    I_LC = np.eye(n) - L @ C
    W = I_LC @ Qd @ I_LC.T + L @ R @ L.T
    Se = scipy.linalg.solve_discrete_lyapunov(I_LC @ Phi, 0.5 * (W + W.T))
    P = Phi @ Se @ Phi.T + Qd
    return C @ P @ C.T + R, C @ Phi @ (I_LC @ P @ C.T - L @ R)


def predicted_roughness(design: LoopPlant, road: LoopPlant) -> float:
    """r, the mean NIS per channel of ``design``'s steady-state filter on ``road``'s process
    noise (the same loop on another road's intensity; :func:`innovation_moments`)."""
    C = design.C
    S = C @ design.P_prior @ C.T + design.R
    E, _ = innovation_moments(design, road.Qd, design.R)
    return float(np.trace(np.linalg.solve(S, E)) / C.shape[0])


#: The channels covariance matching reads (of Table 3.1's z̈_r, θ̇, z̈_s): the pitch-rate gyro
#: and the body accelerometer. The rear unsprung accelerometer is left out: its innovation
#: is the one the design plant models least well (the tire and the wheel's dynamics beyond
#: it), and on the realistic car it is correlated at lag 1 on the design road itself.
MATCH_CHANNELS = (1, 2)


@dataclass(frozen=True, eq=False)  # (arrays: compared and hashed by identity)
class RoughnessMatch:
    """Covariance matching of the design filter's innovations (module doc): the statistics
    g = (ν_c², ν_c,k ν_c,k−1) of the channels c, each the running mean of its product, are
    affine in (a, b) under the model, g = α + a β + b γ; (a, b) = M (g − α) / σ, M the
    least-squares inverse of [β γ] / σ, σ the design's ν_c² (each statistic's scale).

    Attributes
    ----------
    channels : tuple of int
        The readings matched (:data:`MATCH_CHANNELS`).
    alpha, scale, start : ndarray, shape (2c,)
        α, σ, and g on the filter's own road (the running means' start).
    M : ndarray, shape (2, 2c)
    unit : float
        The filter's road intensity over the reference road's: a is reported over the
        reference (1: the filter's own road; a ``matched:`` filter's road over the design's).
    """

    channels: tuple[int, ...]
    alpha: np.ndarray
    scale: np.ndarray
    start: np.ndarray
    M: np.ndarray
    unit: float = 1.0

    def estimate(self, g: np.ndarray) -> tuple[float, float]:
        """(a, b) of the running statistics ``g`` (2c,)."""
        a, b = self.M @ ((g - self.alpha) / self.scale)
        return float(a) * self.unit, float(b)


def roughness_match(design: LoopPlant, rough: LoopPlant, *, channels: tuple[int, ...] = MATCH_CHANNELS,
                    reference_q: float | None = None) -> RoughnessMatch:
    """:class:`RoughnessMatch` of ``design``'s filter: its road's process noise grows with
    the intensity as from ``design`` to ``rough`` (the same loop at another intensity
    ``rough.q``: Qd is affine in q, so any other one gives the same line), its sensors'
    white noise as b R; a reported over ``reference_q`` [m²/s] (None: ``design.q``)."""
    if not (rough.q > 0.0 and rough.q != design.q):
        raise ValueError(f"road intensity {rough.q!r}: one > 0 other than the filter's {design.q!r} is needed")
    ch = list(channels)

    def g(a: float, b: float) -> np.ndarray:
        Qd = design.Qd + (a - 1.0) / (rough.q / design.q - 1.0) * (rough.Qd - design.Qd)
        E0, E1 = innovation_moments(design, Qd, b * design.R)
        return np.concatenate([np.diag(E0)[ch], np.diag(E1)[ch]])

    g11 = g(1.0, 1.0)
    beta, gamma = g(2.0, 1.0) - g11, g(1.0, 2.0) - g11
    scale = np.concatenate([g11[:len(ch)], g11[:len(ch)]])
    M = np.linalg.pinv(np.stack([beta, gamma], axis=1) / scale[:, None])
    for a in (M, g11, scale):
        a.flags.writeable = False
    unit = 1.0 if reference_q is None else design.q / float(reference_q)
    return RoughnessMatch(channels=tuple(channels), alpha=g11 - beta - gamma, scale=scale, start=g11, M=M, unit=unit)


@dataclass
class LoopLQG:
    """u = −K X̂ on the loop's plant, blended with the passive car's law (module doc).

    Parameters
    ----------
    lp : LoopPlant
    K : ndarray, shape (n,)
        The loop's gain (:func:`linear_design.loop_plant.lq_gain`).
    estimator : KalmanEstimator
        :func:`loop_filter` of ``lp``.
    K_passive : ndarray, shape (8,)
        :func:`passive_gain` of the car.
    force_limit_per_motor : float
    supervisor : Supervisor or None
        None: the comfort law alone.
    rough : (K, estimator, r) or None
        The stiff design: its gain, its filter (the same loop at its class' road noise) and
        the roughness its road gives the design filter (used with ``supervisor``).
    match : RoughnessMatch or None
        The roughness by covariance matching (r = a; the design road's 1, the stiff
        design's road ``rough.q / lp.q``); None: the mean NIS.
    name : str
    """

    lp: LoopPlant
    K: np.ndarray
    estimator: kalman.KalmanEstimator
    K_passive: np.ndarray
    force_limit_per_motor: float
    supervisor: Supervisor | None = None
    rough: tuple[np.ndarray, kalman.KalmanEstimator, float] | None = None
    match: RoughnessMatch | None = None
    name: str = "lqg-real"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    x_hat_log: list[np.ndarray] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        n = self.lp.n
        self.K = np.asarray(self.K, dtype=float).reshape(n)
        self._Kp = np.zeros(n)
        self._Kp[:8] = self.K_passive
        d = self.estimator.design
        self._S_inv = np.linalg.inv(d.C @ d.P_prior @ d.C.T + d.R)  # the steady innovation's covariance
        self._m = d.C.shape[0]
        self.reset()

    def reset(self) -> None:
        self._u_applied = 0.0
        self._x = np.zeros(self.lp.n)
        self._r = 1.0  # the design road's roughness until the readings say otherwise
        self._noise = 1.0  # covariance matching's b
        self._nu = None  # the last innovation
        if self.match is not None:
            self._g = np.array(self.match.start)
        self._lam = 1.0
        self._s = 0.0
        self.events.clear()
        self.x_hat_log.clear()
        self.estimator.reset()
        if self.rough is not None:
            self.rough[1].reset()

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:  # noqa: ARG002 - no oracle
        """Total force command [N] (see :class:`halfcar_mj.protocol.Controller`)."""
        first = self.estimator.k == 0
        x = self.estimator.step(y, self._u_applied)
        u = -float(self.K @ x)
        sv = self.supervisor
        if sv is not None:
            dt = self.lp.dt
            if not first:
                prior = self.lp.Phi @ self._x + self.lp.Gam * self._u_applied
                nu = np.asarray(y, float) - self.lp.C @ prior
                if self.match is None:
                    self._r += (dt / sv.window_s) * (float(nu @ self._S_inv @ nu) / self._m - self._r)
                elif self._nu is not None:
                    c = list(self.match.channels)
                    self._g += (dt / sv.window_s) * (np.concatenate([nu[c] * nu[c], nu[c] * self._nu[c]]) - self._g)
                    self._r, self._noise = self.match.estimate(self._g)
                self._nu = nu
            self._x = x
            if self.rough is not None:
                K_r, est_r, r_rough = self.rough
                x_r = est_r.step(y, self._u_applied)
                s = min(max(math.log(max(self._r, 1e-12)) / math.log(r_rough), 0.0), 1.0)
                s = max(s, 1.0 - sv.travel_weight(float(x[3])))
                if s < self._s:  # the stiff design takes over at once and hands back slowly
                    s = max(s, self._s - dt / sv.recover_s)
                self._s = s
                u = (1.0 - s) * u - s * float(K_r @ x_r)
                x = (1.0 - s) * x + s * x_r
            self._lam = lam = min(sv.rough_weight(self._r), self._lam + dt / sv.recover_s)
            if lam < 1.0:
                u = lam * u + (1.0 - lam) * -float(self._Kp @ x)
        self.x_hat_log.append(np.array(x[:8]))
        self._u_applied = applied_force(u, self.force_limit_per_motor)
        return u


@functools.lru_cache(maxsize=32)
def _parts(params: VehicleParams, speed_mps: float, q: float, coupling: str, noise: SensorNoise,
           weights: tuple[float, float, float], rho: float, road: str = "independent",
           pade_order: int = PADE_ORDER) -> tuple[LoopPlant, np.ndarray, np.ndarray, kalman.KalmanEstimator]:
    """The plant, gain and a filter of one design on one car: a study builds the same one
    for every run of a table."""
    lp = loop_plant(params, speed_mps=speed_mps, q=q, coupling=coupling, noise=noise, road=road, pade_order=pade_order)
    K = lq_gain(lp, weights, rho)
    Kp = passive_gain(params, speed_mps=speed_mps, coupling=coupling)
    for a in (K, Kp):
        a.flags.writeable = False
    return lp, K, Kp, loop_filter(lp)


def build(design: dict, params: VehicleParams, *, speed_mps: float, q: float, noise: SensorNoise | None = None,
          name: str = "lqg-real") -> LoopLQG:
    """The runtime of a ``loop-lqg`` design file for the car ``params`` (its loop: lag and
    sensors) at ``speed_mps``, its filter's road noise ``q`` [m²/s]."""
    # The road the design's filter and gain assume (absent: each wheel's road independent,
    # the first lqg-real's), its delay for this run's speed.
    road = (design.get("road_model", "independent"), int(design.get("pade_order", PADE_ORDER)))
    coupling, sensors = design.get("coupling", "physical"), noise or TABLE_3_1

    def part(q_road: float, weights: dict, rho: float):
        return _parts(params, float(speed_mps), float(q_road), coupling, sensors,
                      (float(weights["pitch"]), float(weights["travel_rear"]), float(weights["tire_rear"])),
                      float(rho), *road)

    lp, K, Kp, est = part(q, design["weights"], design["R"])
    sv = design.get("supervisor")
    supervisor = None if sv is None else Supervisor(**{k: float(v) for k, v in sv.items()})
    how = design.get("roughness_estimate", "nis")
    if how not in ROUGHNESS_MEANING:
        raise InputError("roughness_estimate", how, " | ".join(ROUGHNESS_MEANING))
    rough = match = None
    if supervisor is not None:
        # The roughness is over the design road's intensity (a matched: filter's own road is the run's).
        kq = design.get("kalman_q")
        q_design = float(kq) if isinstance(kq, (int, float)) and not isinstance(kq, bool) else lp.q
        lp_r = None
        if "rough_weights" in design:
            lp_r, K_r, _, est_r = part(design["rough_q"], design["rough_weights"], design["rough_R"])
            r_rough = float(design["rough_q"]) / q_design if how == "covariance" else _roughness(lp, lp_r)
            rough = (K_r, kalman.KalmanEstimator(est_r.design), r_rough)
        if how == "covariance":
            # the road's direction from the rough design's loop, or (none, or a matched: filter
            # on that very road) the same loop at twice the intensity
            if lp_r is None or lp_r.q == lp.q:
                lp_r = part(2.0 * lp.q, design["weights"], design["R"])[0]
            match = _match(lp, lp_r, q_design)
    return LoopLQG(lp, K, kalman.KalmanEstimator(est.design), Kp, force_limit_per_motor=params.motor_force_max,
                   supervisor=supervisor, rough=rough, match=match, name=name)


@functools.lru_cache(maxsize=32)
def _roughness(design: LoopPlant, road: LoopPlant) -> float:
    return predicted_roughness(design, road)


@functools.lru_cache(maxsize=32)
def _match(design: LoopPlant, road: LoopPlant, reference_q: float) -> RoughnessMatch:
    return roughness_match(design, road, reference_q=reference_q)


def _frontier(params: VehicleParams, *, params_name: str, speed_mps: float, road_spec: str, road_model: str,
              pade_order: int):
    """The loop's frontier on the design road at ``lqg``'s constraints and margins: the
    parsed road, its q, the road model's keywords, the loop plant, passive's RMS, the best
    design and the grid's designs."""
    rs = parse_spec(road_spec)
    if rs.kind != "iso":
        raise InputError("road", road_spec, "an iso:<class> spec (the design road's spectrum)")
    q = velocity_intensity(rs.option("road_class"), speed_mps, level=rs.option("level"))
    road = dict(road=road_model, pade_order=pade_order)
    lp = loop_plant(params, speed_mps=speed_mps, q=q, **road)
    passive = passive_rms(params, speed_mps=speed_mps, q=q, **road)
    for name, v in zip(OUTPUTS, passive):
        if not (math.isfinite(float(v)) and float(v) > 0.0):
            raise InputError("params", params_name, f"a car whose passive RMS outputs on the design road are finite "
                                                    f"and > 0 (its {name} is {float(v)!r})")
    best, points = loop_frontier(lp, params, pitch_max=1.0 - LQG_PITCH_MARGIN,
                                 travel_max_m=THESIS_LIMITS.travel_m * (1.0 - LQG_TRAVEL_MARGIN), passive=passive)
    return rs, q, road, lp, passive, best, points


def road_frontier(params: VehicleParams, *, speed_mps: float, road_spec: str, road_model: str,
                  pade_order: int = PADE_ORDER) -> dict:
    """The loop's frontier at ``lqg-real``'s constraints on ``road_model``: the least heave
    over passive's (on that road), the design's pitch ratio and 3σ rear travel [m]."""
    _, _, _, _, passive, best, _ = _frontier(params, params_name="params", speed_mps=speed_mps, road_spec=road_spec,
                                             road_model=road_model, pade_order=pade_order)
    return {"road_model": road_model, "pade_order": pade_order, "heave": float(best.rms[0] / passive[0]),
            "pitch": float(best.rms[1] / passive[1]), "travel_3sigma_m": float(SIGMA_FORCE * best.rms[2])}


#: What each road model of a design file means (its ``road_meaning``).
ROAD_MEANING = {
    "independent": "each wheel's road velocity white with the design road's intensity (the wheelbase correlation "
                   "left out), as the Kalman filter assumes",
    "wheelbase": "the front wheel's road velocity white with the design road's intensity, the rear wheel's the same "
                 "a wheelbase later (cascaded Pade sections of pade_order): the filter estimates the road ahead of "
                 "the rear wheel and the gain feeds it forward",
}


#: What each roughness estimate of a design file means (its ``roughness.meaning``).
ROUGHNESS_MEANING = {
    "nis": "the design filter's predicted mean NIS per channel on each class' road "
           "(linear_design.loop_lqg.predicted_roughness)",
    "covariance": "the road's velocity intensity over the design road's, estimated by covariance matching of the "
                  "design filter's innovations on the gyro and body accelerometer, lags 0 and 1 "
                  "(linear_design.loop_lqg.RoughnessMatch): the sensors' noise is estimated apart",
}


def design_record(params: VehicleParams, *, params_name: str, speed_mps: float, road_spec: str,
                  command: str, road_model: str = "independent", pade_order: int = PADE_ORDER,
                  roughness_estimate: str = "covariance") -> dict:
    """The design file of ``lqg-real``: the least-heave design of the loop's LQ frontier
    (:func:`linear_design.loop_plant.loop_frontier`) at the ``lqg`` design's constraints and
    margins (RMS pitch ≤ 0.95 × passive, 3σ rear travel ≤ 0.045 m, 3σ command at the motors'
    limit), its filter's road noise the design road's (a number: no oracle of the run's road),
    on ``road_model`` (:data:`linear_design.loop_plant.ROADS`; ``wheelbase``: the filter and the
    gain know the rear wheel's road is the front's a wheelbase later); the roughness that
    blends in the next class' design read by ``roughness_estimate`` (module doc)."""
    if roughness_estimate not in ROUGHNESS_MEANING:
        raise InputError("roughness_estimate", roughness_estimate, " | ".join(ROUGHNESS_MEANING))
    rs, q, road, lp, passive, best, points = _frontier(params, params_name=params_name, speed_mps=speed_mps,
                                                        road_spec=road_spec, road_model=road_model,
                                                        pade_order=pade_order)
    pitch_max = 1.0 - LQG_PITCH_MARGIN
    travel_max = THESIS_LIMITS.travel_m * (1.0 - LQG_TRAVEL_MARGIN)
    # The rough road's design: the next class, at the same constraints on its own road.
    rough_class = ROUGH_CLASS[rs.option("road_class")]
    q_r = velocity_intensity(rough_class, speed_mps, level=rs.option("level"))
    lp_r = loop_plant(params, speed_mps=speed_mps, q=q_r, **road)
    rough, _ = loop_frontier(lp_r, params, pitch_max=pitch_max, travel_max_m=ROUGH_TRAVEL_3SIGMA_M,
                             passive=passive_rms(params, speed_mps=speed_mps, q=q_r, **road))
    beyond = ROUGH_CLASS[rough_class]
    q_beyond = velocity_intensity(beyond, speed_mps, level=rs.option("level"))
    if roughness_estimate == "nis":
        r_rough = predicted_roughness(lp, lp_r)
        r_beyond = predicted_roughness(lp, loop_plant(params, speed_mps=speed_mps, q=q_beyond, **road))
    else:  # the intensity ratios themselves
        r_rough, r_beyond = q_r / q, q_beyond / q
    supervisor = dict(SUPERVISOR, rough_from=r_rough, rough_to=r_beyond)
    return {
        "controller": "lqg-real", "kind": KIND,
        "K_convention": "u = -K X, X = the loop plant's state (linear_design.loop_plant: x1..x8, motor force, "
                        "filter, delay line, bias), u = total rear force [N]; the runtime designs K again on the car "
                        "it is built for",
        "params": params_name, "params_values": params.to_dict(), "coupling": "physical",
        "speed_kmh": speed_mps * 3.6, "road": rs.canonical(), "command": command, "versions": library_versions(),
        "weights": {"heave": 1.0, "pitch": best.weights[0], "travel_rear": best.weights[1], "tire_rear": 0.0},
        "R": best.rho, "kalman_q": q, "road_model": road_model, "pade_order": pade_order,
        "rough_class": rough_class, "rough_q": q_r,
        "rough_weights": {"heave": 1.0, "pitch": rough.weights[0], "travel_rear": rough.weights[1], "tire_rear": 0.0},
        "rough_R": rough.rho,
        "supervisor": supervisor,
        "roughness_estimate": roughness_estimate,
        "roughness": {"design": 1.0, rough_class: r_rough, beyond: r_beyond,
                      "meaning": f"{ROUGHNESS_MEANING[roughness_estimate]}: the rough design takes over from 1 "
                                 f"to the {rough_class} value, the passive law from there to the {beyond} value"},
        "objective": f"least RMS heave of the loop (motor lag, sensor filter, latency, bias; Kalman filter in the "
                     f"loop) at RMS pitch acceleration <= {pitch_max:g} x passive and 3 sigma of the rear travel "
                     f"<= {travel_max:g} m, 3 sigma of the command at the motors' limit",
        "loop": {"states": lp.n, "fed_back": lp.n_control, "delay_steps": lp.delay_steps,
                 "motor_time_constant_s": params.motor_time_constant,
                 "sensor_filter_cutoff_hz": params.sensor_filter_cutoff, "bias_states": lp.n_bias},
        "K_design": [float(k) for k in best.K],
        "rms_exact": dict(zip(OUTPUTS, (float(x) for x in best.rms))),
        "ratio_to_passive": dict(zip(OUTPUTS, (float(r / p) for r, p in zip(best.rms, passive)))),
        "rms_force_exact": best.rms_force,
        "constraints": {"travel_rear_3sigma_m": float(SIGMA_FORCE * best.rms[2]), "force_3sigma_N":
                        float(SIGMA_FORCE * best.rms_force), "pitch_max_ratio": pitch_max,
                        "travel_max_m": travel_max},
        "solver": {"method": "weight grid (log10 pitch -3..2, travel -2..6), bisection of rho on the force, "
                             "Nelder-Mead on the constraints (linear_design.loop_plant.loop_frontier)",
                   "grid_designs": len(points)},
        "road_meaning": ROAD_MEANING[road_model],
    }
