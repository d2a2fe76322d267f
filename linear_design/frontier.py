"""The LQ frontier: what linear full-state feedback can buy in heave comfort, computed exactly.

A bound for LTI full-state feedback under stated assumptions: the linear plant (Eq 2.9,
physical coupling by default), one rear force, the state known (no estimator, noise or
sampling), an unlimited ISO 8608 road (so the front road velocity is white, one-sided
PSD (2π·n0)²·G_d(n0)·V), and the rear's delay (a + b)/V by a Padé approximant
(:func:`delay_model`). The force limit enters statistically: 3σ of the force equals the
motors' total.

For a weighting w = (w_pitch, w_travel, w_tire) the LQR minimises

    E[ z̈_s² + w_pitch·θ̈² + w_travel·x4² + w_tire·(ΔF_tr/F_r0)² + ρ·u² ]

(with the cross terms of z̈_s's and θ̈'s feedthrough), ρ bisected so that 3σ_u is the
limit; a Lyapunov equation gives every RMS exactly. *With preview* the gain also feeds back
the Padé states (the road between the wheels); *without*, the 8-state LQR on the same
road. The frontier: non-dominated (heave, pitch, rear travel, rear tire load) points over a
grid of weightings; :func:`constrained_best` reads it at constraints.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from halfcar_mj.comfort import wk_section_polynomials
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.road import velocity_intensity
from linear_design.plant import Plant, plant as make_plant

__all__ = ["exact_rms", "FrontierProblem", "Point", "problem", "evaluate", "passive_point", "frontier", "constrained_best", "weight_grid",
           "cheapest", "OUTPUTS", "PADE_ORDER", "SIGMA_FORCE", "study", "THESIS_HEAVE_RATIOS", "delay_model",
           "road_velocity_intensity"]

#: The outputs whose RMS the frontier trades: heave acceleration [m/s²], pitch acceleration
#: [rad/s²], rear suspension deflection x4 [m], rear dynamic tire load over static [-].
OUTPUTS: tuple[str, ...] = ("heave", "pitch", "travel_rear", "tire_rear")
#: Order of the wheelbase delay's model (:func:`delay_model`: 20 cascaded second-order
#: Padé sections): one low-order Padé's phase stops turning above a few Hz, keeping front
#: and rear coherent where the delay decorrelates them (heave RMS too high).
PADE_ORDER = 40
#: Standard deviations of the force at the motors' limit: 3σ (99.7 % of a Gaussian force).
SIGMA_FORCE = 3.0


@dataclass(frozen=True)
class FrontierProblem:
    """The linear plant with the road's delay, ready for LQR and Lyapunov.

    Attributes
    ----------
    A, B, E : ndarray
        Augmented dynamics x_a = [x (8), Padé states (N)]: ẋ_a = A x_a + B u + E w,
        w the front road velocity [m/s].
    W : float
        Two-sided intensity of w, E[w(t) w(s)] = W δ(t − s) [m²/s].
    C, D : ndarray, shapes (4, n), (4,)
        The :data:`OUTPUTS` as y = C x_a + D u.
    n_plant : int
        States a gain without preview feeds back: the vehicle's 8 (and, for the W_k seat
        objective, the weighting filter's); the rest are the delay's.
    force_limit : float
        Total force the 3σ bound is held to [N].
    plant : Plant
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    W: float
    C: np.ndarray
    D: np.ndarray
    n_plant: int
    force_limit: float
    plant: Plant
    #: The designs :func:`evaluate` has computed, by their arguments' bits: the searches
    #: ask for the same weighting again, and a design is a pure function of them.
    designs: dict = field(default_factory=dict, init=False, compare=False, repr=False)
    #: The vehicle block's Riccati solutions (P11, K1) of :func:`_gain`, by weighting's and
    #: ρ's bits: shared with and without preview, and by the force search's first two ρ.
    riccati: dict = field(default_factory=dict, init=False, compare=False, repr=False)


@dataclass(frozen=True)
class Point:
    """One LQ design and its exact RMS values (:data:`OUTPUTS` order) and force."""

    weights: tuple[float, float, float]
    rho: float
    preview: bool
    rms: tuple[float, float, float, float]
    rms_force: float
    K: np.ndarray

    @property
    def heave(self) -> float:
        return self.rms[0]


def delay_model(tau: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space (A, B, C, D) of the delay e^{−sτ}: order/2 cascaded (2, 2) Padé sections of τ/(order/2).

    One high-order Padé is numerically unusable (its companion form spans tens of decades);
    a cascade of identical all-pass second-order sections is well conditioned, |·| = 1
    everywhere, with a phase error falling as the sections shorten.
    """
    import control

    if order % 2:
        raise InputError("pade_order", order, "an even order (cascaded second-order Padé sections)")
    m = order // 2
    num, den = control.pade(tau / m, 2)
    section = control.ss(control.tf(num, den))
    sys = section
    for _ in range(m - 1):
        sys = control.series(sys, section)
    return tuple(np.atleast_2d(np.asarray(x, dtype=float)) for x in (sys.A, sys.B, sys.C, sys.D))


def road_velocity_intensity(road_class: str, speed_mps: float, *, level: str = "mean") -> float:
    """:func:`halfcar_mj.road.velocity_intensity` (the frontier's road) [m²/s]."""
    return velocity_intensity(road_class, speed_mps, level=level)


def _wk_state_space() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ISO 2631-1 W_k weighting as a state space, its factors in cascade (well conditioned)."""
    import scipy.signal

    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for num, den in wk_section_polynomials():
        a, b, c, d = scipy.signal.tf2ss(num, den)
        # series: this section after the cascade so far
        n0, n1 = A.shape[0], a.shape[0]
        A = np.block([[A, np.zeros((n0, n1))], [b @ C, a]])
        B = np.vstack([B, b @ D])
        C = np.hstack([d @ C, c])
        D = d @ D
    return A, B, C, D


def output_map(P: Plant) -> tuple[np.ndarray, np.ndarray]:
    """The :data:`OUTPUTS` of a plant as z = C x + D u: C (4, 8), D (4,); the rear tire
    load over its static load (the frontier's and the MPC's stage outputs)."""
    F_r0 = P.params.static_axle_load()[1]
    rows, feed = [], []
    for name, scale in (("sma", 1.0), ("pitch_acc", 1.0), ("susp_defl_rear", 1.0), ("tire_load_rear", 1.0 / F_r0)):
        c, d = P.output(name)
        rows.append(c * scale)
        feed.append(d * scale)
    return np.array(rows), np.array(feed)


def problem(params: VehicleParams, *, speed_mps: float, road_class: str = "B", level: str = "mean",
            coupling: str = "physical", active: bool = True, pade_order: int = PADE_ORDER,
            objective: str = "heave") -> FrontierProblem:
    """The augmented plant of the frontier (module doc) for a car, speed and ISO class.

    ``objective="seat_wk"``: the first output is the W_k-weighted vertical acceleration at
    the driver's seat (``VehicleParams.driver_seat_x``) instead of the heave, the W_k
    filter's states joining the augmented state, so the same LQR/Lyapunov machinery applies.
    """
    import control

    if not isinstance(pade_order, int) or not 2 <= pade_order <= 200:
        raise InputError("pade_order", pade_order, "an even integer in [2, 200]")
    P = make_plant(params, speed_mps=speed_mps, coupling=coupling, active=active)
    tau = params.wheelbase / speed_mps
    Ap, Bp, Cp, Dp = delay_model(tau, pade_order)
    n, m = P.A.shape[0], Ap.shape[0]
    g_f, g_r = P.G[:, [0]], P.G[:, [1]]
    A = np.block([[P.A, g_r @ Cp], [np.zeros((m, n)), Ap]])
    B = np.vstack([P.B, np.zeros((m, 1))])
    E = np.vstack([g_f + g_r @ Dp, Bp])
    C8, D_out = output_map(P)
    C_out = np.hstack([C8, np.zeros((C8.shape[0], m))])
    n_fb = n  # the states a gain without preview feeds back
    if objective == "seat_wk":
        # The W_k filter's states go right after the vehicle's (before the delay's): a
        # controller can run the filter on its own state, so they are fed back too.
        cs, ds = P.output("sma")
        cp, dp = P.output("pitch_acc")
        c_seat = cs - params.driver_seat_x * cp
        d_seat = ds - params.driver_seat_x * dp
        Aw, Bw, Cw, Dw = _wk_state_space()
        k = Aw.shape[0]
        Z = np.zeros
        A = np.block([[P.A, Z((n, k)), g_r @ Cp],
                      [Bw @ c_seat[None, :], Aw, Z((k, m))],
                      [Z((m, n)), Z((m, k)), Ap]])
        B = np.vstack([P.B, Bw * d_seat, Z((m, 1))])
        E = np.vstack([g_f + g_r @ Dp, Z((k, 1)), Bp])
        C_out = np.hstack([C_out[:, :n], Z((C_out.shape[0], k)), C_out[:, n:]])
        C_out[0] = np.concatenate([float(Dw[0, 0]) * c_seat, Cw[0], Z(m)])
        D_out = D_out.copy()
        D_out[0] = float(Dw[0, 0]) * d_seat
        n_fb = n + k
    elif objective != "heave":
        raise InputError("objective", objective, "'heave' or 'seat_wk'")
    return FrontierProblem(A=A, B=B, E=E, W=road_velocity_intensity(road_class, speed_mps, level=level),
                           C=C_out, D=D_out, n_plant=n_fb,
                           force_limit=WHEELS_PER_AXLE * params.motor_force_max, plant=P)


def exact_rms(prob: FrontierProblem, K: np.ndarray) -> tuple[np.ndarray, float]:
    """Exact stationary RMS of the :data:`OUTPUTS` and of u for u = −K x_a (K over the augmented state:
    pad an 8-state gain with zeros); inf for a loop that is not stable."""
    return _rms(prob, K)


def _rms(prob: FrontierProblem, K: np.ndarray) -> tuple[np.ndarray, float]:
    """Exact stationary RMS of the outputs and of u for u = −K x_a (K over the full augmented state).

    One real Schur form T = Uᵀ A_cl U gives the stability test (its diagonal holds the
    eigenvalues' real parts) and the Lyapunov solve A_cl X + X A_clᵀ = −Q, done as
    ``scipy.linalg.solve_continuous_lyapunov``'s own Bartels–Stewart steps, so X has the
    same bits (``tests/test_frontier.py`` checks them) without a second factorisation.
    """
    Acl = prob.A - prob.B @ K[None, :]
    T, U = scipy.linalg.schur(Acl, output="real")
    if np.max(np.diag(T)) >= 0.0:
        return np.full(len(OUTPUTS), np.inf), math.inf
    Q = prob.W * prob.E @ prob.E.T
    F = U.conj().T.dot((-Q).dot(U))
    trsyl = scipy.linalg.get_lapack_funcs("trsyl", (T, F))
    Y, scale, info = trsyl(T, T, F, tranb="T")
    if info < 0:
        raise ValueError(f"?TRSYL: illegal value in argument {-info}")
    if info == 1:  # as scipy warns: two eigenvalues nearly opposite, the solve perturbed them
        warnings.warn("the closed loop has an eigenvalue pair whose sum is nearly zero: the Lyapunov "
                      "solution was obtained by perturbing it", RuntimeWarning, stacklevel=3)
    Y *= scale
    X = U.dot(Y).dot(U.conj().T)
    Ccl = prob.C - prob.D[:, None] * K[None, :]
    rms = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Ccl, X, Ccl), 0.0))
    return rms, math.sqrt(max(float(K @ X @ K), 0.0))


def _gain(prob: FrontierProblem, weights: tuple[float, float, float], rho: float, preview: bool) -> np.ndarray:
    """The LQR gain over the augmented state (zeros on the delay's states without preview).

    The delay's states are exogenous, so the augmented Riccati equation splits: P11 is the
    vehicle's own solution, K1 the gain without preview, and the preview gain is
    K2 = R⁻¹ B1ᵀ P12 with (A11 − B1 K1)ᵀ P12 + P12 A22 + P11 A12 = 0 (unique: both Hurwitz).
    Exact, with an 8-state instead of a 48-state Riccati solve (``tests/test_frontier.py``).
    """
    w = np.array([1.0, *weights])
    C, D = prob.C, prob.D
    n = prob.n_plant
    Cn = C[:, :n]
    R = np.array([[float(w @ (D * D)) + rho]])
    A11, B1 = prob.A[:n, :n], prob.B[:n]
    key = (tuple(float(x).hex() for x in weights), float(rho).hex())
    hit = prob.riccati.get(key)
    if hit is None:
        Q = (Cn.T * w) @ Cn
        Q = 0.5 * (Q + Q.T)  # exactly symmetric (the products round differently)
        N = ((Cn.T * w) @ D)[:, None]
        P11 = scipy.linalg.solve_continuous_are(A11, B1, Q, R, s=N)
        K1 = np.linalg.solve(R, B1.T @ P11 + N.T).reshape(n)
        hit = prob.riccati[key] = (P11, K1)
    P11, K1 = hit
    if not preview:
        return np.concatenate([K1, np.zeros(prob.A.shape[0] - n)])
    A12, A22 = prob.A[:n, n:], prob.A[n:, n:]
    P12 = scipy.linalg.solve_sylvester((A11 - B1 @ K1[None, :]).T, A22, -P11 @ A12)
    K2 = np.linalg.solve(R, B1.T @ P12).reshape(-1)
    return np.concatenate([K1, K2])


def evaluate(prob: FrontierProblem, weights: tuple[float, float, float], *, preview: bool,
             rho: float | None = None) -> Point:
    """The LQ design of one weighting; ρ from the 3σ force bound unless given [1/N²]. A
    weighting asked for again (same bits) gets its first Point (``prob.designs``)."""
    key = (tuple(float(x).hex() for x in weights), bool(preview), None if rho is None else float(rho).hex())
    hit = prob.designs.get(key)
    if hit is not None:
        return hit
    if rho is None:
        rho, K, (rms, su) = _rho_for_force(prob, weights, preview)
    else:
        K = _gain(prob, weights, rho, preview)
        rms, su = _rms(prob, K)
    K.flags.writeable = False  # shared by every caller that asks for this weighting again
    point = Point(weights=tuple(float(x) for x in weights), rho=float(rho), preview=preview,
                  rms=tuple(float(x) for x in rms), rms_force=su, K=K)
    prob.designs[key] = point
    return point


def _rho_for_force(prob: FrontierProblem, weights, preview: bool) -> tuple[float, np.ndarray, tuple]:
    """ρ with SIGMA_FORCE·σ_u = force limit, to 0.1 %, with its gain and :func:`_rms`.

    σ_u falls monotonically in ρ: the root of log σ_u(log ρ) − log(bound) by Illinois regula
    falsi on [−14, 2] (safe, superlinear: a handful of solves). If even ρ = 1e-14 keeps σ_u
    under the bound, that ρ is returned. Gain and RMS are those at the ρ returned.
    """
    target = math.log(prob.force_limit / SIGMA_FORCE)
    last: list = []

    def f(log_rho: float) -> float:
        K = _gain(prob, weights, 10.0 ** log_rho, preview)
        out = _rms(prob, K)
        last[:] = [10.0 ** log_rho, K, out]
        su = out[1]
        if not math.isfinite(su):
            return 1e3  # an unstable loop counts as far too much force
        return math.log(max(su, 1e-300)) - target

    a, b = -14.0, 2.0
    fa = f(a)
    if fa <= 0.0:
        return tuple(last)
    fb = f(b)
    if fb >= 0.0:
        return tuple(last)
    side = 0
    for _ in range(60):
        c = b - fb * (b - a) / (fb - fa)
        fc = f(c)
        if abs(fc) < 1e-3:
            return tuple(last)
        if fc > 0.0:
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
    return tuple(last)


def passive_point(params: VehicleParams, *, speed_mps: float, road_class: str = "B", level: str = "mean",
                  pade_order: int = PADE_ORDER) -> tuple[float, float, float, float]:
    """RMS of :data:`OUTPUTS` of the passive car (rear damper fitted, no force) on the same road."""
    prob = problem(params, speed_mps=speed_mps, road_class=road_class, level=level, active=False,
                   pade_order=pade_order)
    rms, _ = _rms(prob, np.zeros(prob.A.shape[0]))
    return tuple(float(x) for x in rms)


def frontier(prob: FrontierProblem, *, preview: bool, grid: dict[str, np.ndarray]) -> list[Point]:
    """Designs over a grid of weightings (keys ``pitch``, ``travel``, ``tire``: weight values)."""
    return [evaluate(prob, (wp, wt, wr), preview=preview)
            for wp, wt, wr in itertools.product(grid["pitch"], grid["travel"], grid["tire"])]


def cheapest(points: list[Point], passive: tuple[float, ...], heave_ratio: float, *, key: int) -> Point | None:
    """Among points with heave ≤ ``heave_ratio``·passive, the one lowest in output ``key`` (1 pitch, 2 travel)."""
    ok = [p for p in points if p.heave <= heave_ratio * passive[0]]
    return min(ok, key=lambda p: p.rms[key]) if ok else None


def constrained_best(prob: FrontierProblem, passive: tuple[float, ...], *, preview: bool, pitch_max: float = 1.0,
                     travel_max: float = math.inf, grid: list[Point] | None = None,
                     max_evaluations: int = 60, starts: list[Point] = (),
                     pool: list[Point] | None = None) -> Point | None:
    """The lowest heave with pitch ≤ ``pitch_max``·passive and rear travel ≤ ``travel_max``·passive.

    The constrained optimum is an LQR weighted by the constraints' multipliers, so the search
    is over (log10 w_pitch, log10 w_travel), w_tire = 0: along the curve where the travel
    bound is just met (bisection on w_travel per w_pitch), then bisecting w_pitch for the
    pitch bound; the best of that and of ``grid``'s and ``starts``' feasible points, polished
    by Nelder–Mead within ``max_evaluations`` designs (≤ 0: none), or None if none is
    feasible. An upper bound of the optimum; ``pool`` collects every design evaluated.
    """
    limits = np.array([pitch_max * passive[1], travel_max * passive[2]])
    pts = [p for p in [*(grid or []), *starts] if p.preview == preview and p.weights[2] == 0.0]
    found = [p for p in pts if p.rms[1] <= limits[0] * (1 + 1e-9) and p.rms[2] <= limits[1] * (1 + 1e-9)]
    if max_evaluations > 0:
        found += _travel_curve_search(prob, limits, preview=preview, pool=pool)
    if not found:
        return None
    start = min(found, key=lambda p: p.heave)
    if max_evaluations <= 0:
        return start

    # Polish: Nelder–Mead on log10 (w_pitch, w_travel) from the best point, the heave
    # with a steep penalty for a violated bound (the bisections stop 0.03 decades short).
    def cost(z: np.ndarray) -> float:
        p = evaluate(prob, (10.0 ** z[0], 10.0 ** z[1], 0.0), preview=preview)
        if pool is not None:
            pool.append(p)
        over = np.maximum(np.array(p.rms[1:3]) / limits - 1.0, 0.0)
        return p.heave / passive[0] + 100.0 * float(np.sum(over))

    z0 = np.log10(np.maximum(np.array(start.weights[:2]), 1e-300))
    res = scipy.optimize.minimize(cost, z0, method="Nelder-Mead",
                                  options={"xatol": 0.005, "fatol": 1e-6, "maxfev": max_evaluations,
                                           "initial_simplex": np.array([z0, z0 + [0.1, 0.0], z0 + [0.0, 0.1]])})
    best = evaluate(prob, (10.0 ** res.x[0], 10.0 ** res.x[1], 0.0), preview=preview)
    ok = best.rms[1] <= limits[0] * (1 + 1e-9) and best.rms[2] <= limits[1] * (1 + 1e-9)
    return best if ok and best.heave < start.heave else start


#: log10 w_pitch and w_travel brackets and bisection steps of :func:`_travel_curve_search`
#: (8 halvings of 8 or 11 decades: 0.03–0.04 decades).
_LOG_PITCH_BRACKET = (-4.0, 4.0)
_LOG_TRAVEL_BRACKET = (-2.0, 9.0)
_BISECTION_STEPS = 8


def _travel_curve_search(prob: FrontierProblem, limits: np.ndarray, *, preview: bool,
                         pool: list[Point] | None = None) -> list[Point]:
    """Feasible designs along the curve where the rear travel bound is just met (see :func:`constrained_best`)."""
    lo_t, hi_t = _LOG_TRAVEL_BRACKET

    def design(wp: float, log_wt: float) -> Point:
        p = evaluate(prob, (wp, 10.0 ** log_wt, 0.0), preview=preview)
        if pool is not None:
            pool.append(p)
        return p

    def on_curve(log_wp: float) -> Point | None:
        wp = 10.0 ** log_wp
        p_lo = design(wp, lo_t)
        if p_lo.rms[2] <= limits[1]:
            return p_lo
        p_hi = design(wp, hi_t)
        if p_hi.rms[2] > limits[1]:
            return None  # even the heaviest travel weight cannot meet the bound
        a, b, best = lo_t, hi_t, p_hi
        for _ in range(_BISECTION_STEPS):
            m = 0.5 * (a + b)
            p = design(wp, m)
            if p.rms[2] <= limits[1]:
                b, best = m, p
            else:
                a = m
        return best

    # Along the curve pitch falls, heave rises with w_pitch: bisect for the least meeting the bound.
    lo_p, hi_p = _LOG_PITCH_BRACKET
    out: list[Point] = []

    def feasible(p: Point | None) -> bool:
        return p is not None and p.rms[1] <= limits[0] * (1 + 1e-9)

    p = on_curve(lo_p)
    if feasible(p):
        return [p]
    p = on_curve(hi_p)
    if not feasible(p):
        return []
    out.append(p)
    a, b = lo_p, hi_p
    for _ in range(_BISECTION_STEPS):
        m = 0.5 * (a + b)
        p = on_curve(m)
        if feasible(p):
            b = m
            out.append(p)
        else:
            a = m
    return out


def weight_grid(prob: FrontierProblem, *, preview: bool, log_pitch: np.ndarray, log_travel: np.ndarray,
                log_tire: tuple[float, ...] = (-np.inf,)) -> list[Point]:
    """Designs over a grid of log10 weights (−inf: weight 0)."""
    return [evaluate(prob, (10.0 ** a, 10.0 ** b, 10.0 ** c), preview=preview)
            for a in log_pitch for b in log_travel for c in log_tire]


#: The thesis' heave ratios (Table 7.2's best designs over passive) whose cost the study reads off the frontier.
THESIS_HEAVE_RATIOS = (0.12, 0.19, 0.39)


def study(params: VehicleParams, *, speed_mps: float, road_class: str = "B", fine: bool = True,
          step: float | None = None, refine: int | None = None,
          candidates: tuple[tuple[float, float], ...] = (),
          queries: tuple[tuple[float, float], ...] = ()) -> dict:
    """The frontier as the validation study reports it (JSON-able).

    A grid of weightings (``fine``: 0.5-decade steps, with and without preview, plus three
    tire weights; else coarse, unrefined; ``candidates``: more (w_pitch, w_travel) starts),
    the best heave at pitch ≤ passive with rear travel ≤ 1, 2, 3 × passive
    (:func:`constrained_best`), and what the thesis' heave ratios cost in pitch and travel;
    every value an upper bound of the optimum. ``queries``: (pitch, rear travel) ratios
    over passive at which to report the heave without preview (``out["queries"]``).
    """
    prob = problem(params, speed_mps=speed_mps, road_class=road_class)
    passive = passive_point(params, speed_mps=speed_mps, road_class=road_class)
    step = step if step is not None else (0.5 if fine else 1.5)
    refine = refine if refine is not None else (60 if fine else 0)
    lp = np.arange(-3.0, 3.0 + 1e-9, step)
    lt = np.arange(-1.0, 7.0 + 1e-9, step)
    out: dict = {"road_class": road_class, "speed_kmh": speed_mps * 3.6, "pade_order": PADE_ORDER,
                 "sigma_force": SIGMA_FORCE, "passive": dict(zip(OUTPUTS, passive)), "points": [], "table": [],
                 "thesis_claims": [], "target": [], "queries": []}
    seat_pass_prob = problem(params, speed_mps=speed_mps, road_class=road_class, objective="seat_wk", active=False)
    seat_passive_wk = float(exact_rms(seat_pass_prob, np.zeros(seat_pass_prob.A.shape[0]))[0][0])
    out["passive"]["seat_wk"] = seat_passive_wk
    for preview in (False, True):
        grid = weight_grid(prob, preview=preview, log_pitch=lp, log_travel=lt)
        grid += [evaluate(prob, (wp, wt, 0.0), preview=preview) for wp, wt in candidates]
        if fine:
            grid += weight_grid(prob, preview=preview, log_pitch=lp[::2], log_travel=lt[::2], log_tire=(-1.0, 1.0, 3.0))
        out["points"] += [{"preview": preview, "weights": list(p.weights), "rho": p.rho,
                           "ratio": [r / q for r, q in zip(p.rms, passive)], "rms_force": p.rms_force} for p in grid]
        # The thesis' limits in 3σ terms: RMS pitch acceleration ≤ passive, 3σ rear travel ≤ 0.05 m.
        limit_travel = THESIS_LIMITS.travel_m / 3.0 / passive[2]
        # Bounds in ascending order, each search also started from the tighter optima.
        found: dict[float, Point] = {}
        pool: list[Point] = []
        for travel in sorted((1.0, 2.0, 3.0, limit_travel)):
            best = constrained_best(prob, passive, preview=preview, travel_max=travel, grid=grid,
                                    max_evaluations=refine, starts=list(found.values()), pool=pool)
            if best is not None:
                found[travel] = best
        for travel in (1.0, 2.0, 3.0):
            best = found.get(travel)
            out["table"].append({"preview": preview, "travel_max": travel, "pitch_max": 1.0,
                                 "ratio": None if best is None else [r / q for r, q in zip(best.rms, passive)],
                                 "weights": None if best is None else list(best.weights),
                                 "rms_force": None if best is None else best.rms_force})
        best = found.get(limit_travel)
        seat_prob = problem(params, speed_mps=speed_mps, road_class=road_class, objective="seat_wk")
        seat_passive = list(passive)
        seat_passive[0] = seat_passive_wk
        seat_grid = weight_grid(seat_prob, preview=preview, log_pitch=lp, log_travel=lt)
        seat_grid += [evaluate(seat_prob, (wp, wt, 0.0), preview=preview) for wp, wt in candidates]
        seat_best = constrained_best(seat_prob, seat_passive, preview=preview, travel_max=limit_travel, grid=seat_grid,
                                     max_evaluations=refine)
        out["target"].append({
            "preview": preview, "travel_3sigma_max_m": THESIS_LIMITS.travel_m, "pitch_max": 1.0,
            "heave_ratio": None if best is None else best.rms[0] / passive[0],
            "heave_design_ratios": None if best is None else [r / q for r, q in zip(best.rms, passive)],
            "seat_wk_ratio": None if seat_best is None else seat_best.rms[0] / seat_passive_wk,
        })
        pts = [p for p in grid if p.weights[2] == 0.0] + pool
        if not preview:
            for pitch, travel in queries:
                q = constrained_best(prob, passive, preview=False, pitch_max=pitch, travel_max=travel, grid=pts,
                                     max_evaluations=0)
                out["queries"].append({"pitch_max": pitch, "travel_max": travel,
                                       "heave_ratio": None if q is None else q.rms[0] / passive[0]})
        for r in THESIS_HEAVE_RATIOS:
            low_pitch = cheapest(pts + [evaluate(prob, (0.0, 0.0, 0.0), preview=preview)], passive, r, key=1)
            low_travel = cheapest(pts + [evaluate(prob, (0.0, 0.0, 0.0), preview=preview)], passive, r, key=2)
            out["thesis_claims"].append({
                "preview": preview, "heave_ratio": r,
                "least_pitch": None if low_pitch is None else [x / q for x, q in zip(low_pitch.rms, passive)],
                "least_travel": None if low_travel is None else [x / q for x, q in zip(low_travel.rms, passive)],
            })
    return out
