"""Constrained H∞ state feedback by LMIs: entire frequency (Eq 5.24) and 4–8 Hz (Eq 5.27).

Problem (Section 5.3, Eq 5.18–5.23), in the thesis' convention u = +K x (converted to
the project's u = −K x on output):

    ẋ = A x + B u + G w,  w = [ż0f, ż0r] (road velocities)
    z1 = C1 x + D1 u = [z̈_s, θ̈]                      performance: ‖T_z1w‖∞ < γ
    z2 = C2 x + D2 u, |z2_i| ≤ 1                        constraints (Eq 5.20–5.22)

with z2 = [2k_t x1 / F_static,f,  2k_t x2 / F_static,r,  x3 / x_max,  x4 / x_max,
x7 / θ̇_max] and the force |u| ≤ F_max (both motors).

Corrections to the printed equations (each checked against Appendices C, D or the plant):

1. D1 (Eq 5.19, printed [1; M_s/b; I_yy]) is the B rows of z̈_s and θ̈: [1/M_s; b/I_yy].
2. D2 (Eq 5.21, six entries for five outputs) is 0: no output responds to u directly.
3. C2 rows 1–2: the axle's dynamic load 2 k_t x1 over its static load M_s g b/l + 2 m_u g
   (:meth:`VehicleParams.static_axle_load`), not k_t / (M_s g b/l + m g).
4. Eq C.11's "< 0" must be "< I" (a PSD matrix cannot be negative definite), as the
   printed third LMI of Eq 5.24 encodes.
5. The constraint LMIs carry √ρ, ρ = γ² w_max (Eq C.6), bilinear in γ: ρ is fixed per solve
   and searched (:func:`design_entire`), the certified energy ρ/γ² recorded.
6. Eq 5.27 lacks the force constraint the text says both designs have: the force LMI
   [[−I, (√ρ/F_max) K̄], [*, −P̄1]] < 0 is added (as D.22–D.24); the certified energy is ρ/η.

Numerics: the LMIs are solved in scaled coordinates (:data:`SCALES`; in SI the entries
span ~10 decades and Clarabel fails). γ is minimised in two phases (:func:`_minimise_gamma`);
only an 'optimal' solve whose LMIs verify with numpy is a certificate, and every result is
verified (:func:`verify`): stability, a dense sweep within γ, and the (generalised) KYP lemma
on the gain alone (:func:`certified_norm`). Eq 5.27's band γ is conservative (one slack
shared by all its LMIs, which K = K̄F̄⁻¹ needs). Unmeetable requests raise :class:`HinfError`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from halfcar_mj.provenance import library_versions
from halfcar_mj import __version__, road
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import WHEELS_PER_AXLE
from linear_design import analysis
from linear_design.plant import Plant, plant

__all__ = [
    "HinfProblem",
    "HinfResult",
    "HinfError",
    "problem_from_plant",
    "design_entire",
    "design_finite",
    "verify",
    "hinf_norm",
    "certified_norm",
    "NormCertificate",
    "SCALES",
]

#: Typical magnitudes used to scale the LMIs: states x1..x8 [m, m, m, m, m/s, m/s,
#: rad/s, m/s], force [N], road velocity [m/s], z1 = [z̈_s, θ̈] [m/s², rad/s²].
SCALES = {
    "x": np.array([1e-3, 1e-3, 1e-2, 1e-2, 1e-1, 1e-1, 5e-2, 5e-2]),
    "u": 1e3,
    "w": 1e-1,
    "z1": np.array([1.0, 1.0]),
    "t": 1.0 / (2 * np.pi * 5.0),  # time unit [s]: the band 4–8 Hz becomes 0.8–1.6 rad/unit
}


class HinfError(InputError):
    """An H∞ request the LMIs cannot meet (infeasible, or a solver failure)."""


@dataclass(frozen=True, eq=False)
class HinfProblem:
    """The H∞ synthesis problem in SI units (u = +K x convention of Eq 5.23).

    Attributes
    ----------
    A, B, G : ndarray
        Plant (8×8, 8×1, 8×2).
    C1, D1 : ndarray, shape (2, 8), (2, 1)
        z1 = [z̈_s, θ̈].
    C2, D2 : ndarray, shape (5, 8), (5, 1)
        Normalised constraints (|z2| ≤ 1).
    force_max, w_max : float
        Total force limit [N]; disturbance energy bound ‖w‖₂² [m²/s].
    description : dict
        The channels, units and limits, for the design record.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    C2: np.ndarray
    D2: np.ndarray
    force_max: float
    w_max: float
    description: dict = field(default_factory=dict)


def problem_from_plant(
    plant: Plant,
    *,
    susp_defl_max: float = THESIS_LIMITS.travel_m,
    pitch_rate_max: float = THESIS_LIMITS.pitch_rate_rad_s,
    w_max: float,
) -> HinfProblem:
    """Build Eq 5.18–5.22 (corrected, see module doc) from the active design plant, with
    the limits ``susp_defl_max`` x_{3,4 max} [m], ``pitch_rate_max`` x_{7 max} [rad/s] and
    the road-velocity energy bound ``w_max`` ‖w‖₂² [m²/s] > 0.
    """
    if not w_max > 0:
        raise InputError("w_max", w_max, "a disturbance energy bound > 0 m^2/s")
    p = plant.params
    c_sma, d_sma = plant.output("sma")
    c_pa, d_pa = plant.output("pitch_acc")
    C1 = np.vstack([c_sma, c_pa])
    D1 = np.array([[d_sma], [d_pa]])
    f_static = p.static_axle_load()
    kt2 = WHEELS_PER_AXLE * p.k_t
    C2 = np.zeros((5, 8))
    C2[0, 0] = kt2 / f_static[0]
    C2[1, 1] = kt2 / f_static[1]
    C2[2, 2] = 1.0 / susp_defl_max
    C2[3, 3] = 1.0 / susp_defl_max
    C2[4, 6] = 1.0 / pitch_rate_max
    return HinfProblem(
        A=plant.A.copy(), B=plant.B.copy(), G=plant.G.copy(), C1=C1, D1=D1, C2=C2, D2=np.zeros((5, 1)),
        force_max=WHEELS_PER_AXLE * p.motor_force_max, w_max=float(w_max),
        description={
            "w": "[road velocity front, road velocity rear] [m/s]",
            "z1": ["sma [m/s^2]", "pitch_acc [rad/s^2]"],
            "z1_weights": [1.0, 1.0],
            "z2": [
                f"front dynamic tire load / static load (2 k_t x1 / {f_static[0]:.2f} N)",
                f"rear dynamic tire load / static load (2 k_t x2 / {f_static[1]:.2f} N)",
                f"front suspension deflection / {susp_defl_max} m",
                f"rear suspension deflection / {susp_defl_max} m",
                f"pitch rate / {pitch_rate_max} rad/s",
            ],
            "force_max_N": WHEELS_PER_AXLE * p.motor_force_max,
            "w_max_m2_per_s": float(w_max),
        },
    )


@dataclass(frozen=True)
class HinfResult:
    """A verified H∞ design.

    Attributes
    ----------
    K : ndarray, shape (8,)
        Gain for u = −K x (project convention).
    gamma : float
        Certified bound on ‖T_z1w‖∞ (entire) or on its band peak [(m/s²) / (m/s)].
    band_hz : tuple[float, float] or None
        The finite-frequency band, None for the entire-frequency design.
    rho, solve_s : float
        The ρ the constraint LMIs used; wall time of the certifying solve [s].
    solver, status : str
    verification : dict
        What :func:`verify` found.
    gamma_minimised, phase1_status, gamma_relaxation : float, str, float
        The minimising solve's γ and status (phase 1 of :func:`_minimise_gamma`), and the
        δ of the certifying solve (0: the minimising solve itself certified).
    """

    K: np.ndarray
    gamma: float
    band_hz: tuple[float, float] | None
    rho: float
    solver: str
    status: str
    solve_s: float
    verification: dict
    gamma_minimised: float = float("nan")
    phase1_status: str = ""
    gamma_relaxation: float = 0.0


def _scaled(pb: HinfProblem, ts: float | None = None):
    """The problem in scaled units (:data:`SCALES`; time unit ``ts``, default SCALES["t"])."""
    S = np.diag(SCALES["x"])
    Si = np.diag(1.0 / SCALES["x"])
    su, sw = SCALES["u"], SCALES["w"]
    ts = SCALES["t"] if ts is None else float(ts)
    sz = np.diag(1.0 / SCALES["z1"])
    # Time in units of ts scales A, B, G: same norm, frequency re-parametrised; w energies scale 1/ts.
    A = ts * (Si @ pb.A @ S)
    B = ts * (Si @ pb.B * su)
    G = ts * (Si @ pb.G * sw)
    C1 = sz @ pb.C1 @ S
    D1 = sz @ pb.D1 * su
    C2 = pb.C2 @ S
    D2 = pb.D2 * su
    return A, B, G, C1, D1, C2, D2, pb.force_max / su, pb.w_max / sw**2 / ts


def _unscale_gain(Kt: np.ndarray) -> np.ndarray:
    """ũ = K̃ x̃ (u = +Kx) → K for u = −K x in SI."""
    return -(SCALES["u"] * Kt.reshape(-1) / SCALES["x"])


def _gamma_si(gamma_scaled: float) -> float:
    # z̃ = S_z⁻¹ z, w̃ = w / s_w  ⇒  ‖T_zw‖ = ‖T_z̃w̃‖ · s_z / s_w (s_z = 1 here).
    return float(gamma_scaled * np.max(SCALES["z1"]) / SCALES["w"])


def _solve(prob, solvers: tuple[str, ...], *, accept_inaccurate: bool = False) -> tuple[str, str]:
    """Solve with the first solver that answers; the status must be 'optimal'.

    ``accept_inaccurate`` also takes Clarabel's 'optimal_inaccurate' (phase 1 of
    :func:`_minimise_gamma` only, never a certificate). SCS's inaccurate answers are always
    refused: it reports "optimal" for solutions that violate the LMIs.
    """
    import cvxpy as cp

    last = ""
    for name in solvers:
        try:
            with warnings.catch_warnings():
                # the status is handled here (refused, or phase 2 of _minimise_gamma)
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                prob.solve(solver=getattr(cp, name))
        except cp.error.SolverError as exc:  # try the next solver
            last = f"{name}: {exc}"
            continue
        if prob.status == "optimal" or (accept_inaccurate and prob.status == "optimal_inaccurate" and name == "CLARABEL"):
            return name, prob.status
        last = f"{name}: {prob.status}"
    raise HinfError("H-infinity LMIs", last or "no solver", "a feasible request (status 'optimal')")


#: Relative relaxations of the minimised γ tried in turn by :func:`_minimise_gamma`'s phase 2.
GAMMA_RELAXATION = (1e-3, 1e-2)


def _minimise_gamma(build, check, solvers: tuple[str, ...], *, g_floor: float | None = None) -> tuple[dict, dict]:
    """Minimise γ̃² over an LMI set and return a solution solved to status 'optimal'.

    At the optimum the finite-frequency (GKYP) LMIs are degenerate and interior-point
    solvers stop at 'optimal_inaccurate'. So, as LMI-Lab-style bisection: (1) minimise γ̃²
    (a starting value, never a certificate); (2) unless that was 'optimal' with verified
    LMIs, solve the feasibility problem at γ₁(1 + δ), δ from :data:`GAMMA_RELAXATION` in
    turn, and take the first that is.

    Parameters
    ----------
    build : callable
        ``build(g_fixed)`` → (cvxpy problem, callable returning the solution's values as a
        dict with key "g"); ``g_fixed=None`` minimises g = γ̃², otherwise g is fixed.
    check : callable
        ``check(values)`` → True when the LMIs re-evaluated with numpy hold strictly.
    g_floor : float, optional
        A known lower bound on g (the squared sweep peak, for an analysis).

    Returns
    -------
    values, info : dict
        The certified solution's values; solver, status, solve_s, gamma_minimised_scaled
        (NaN when phase 1 failed), phase1_status, relaxation (δ).
    """
    prob, collect = build(None)
    t0 = time.perf_counter()
    try:
        name, status = _solve(prob, solvers, accept_inaccurate=True)
    except HinfError as exc:
        if g_floor is None:
            raise
        g1, status = float("nan"), f"failed ({exc})"
    else:
        dt = time.perf_counter() - t0
        var = collect()
        g1 = float(var["g"])
        if status == "optimal" and check(var):
            return var, {"gamma_minimised_scaled": float(np.sqrt(g1)), "phase1_status": status, "solver": name,
                         "status": status, "solve_s": dt, "relaxation": 0.0}
    info = {"gamma_minimised_scaled": float(np.sqrt(g1)), "phase1_status": status}
    g_base = g1 if g_floor is None else float(np.nanmax([g1, g_floor]))
    last = f"phase 1 ended {status!r}" + ("" if status != "optimal" else " with an LMI violated")
    for d in GAMMA_RELAXATION:
        prob, collect = build(g_base * (1.0 + d) ** 2)
        t0 = time.perf_counter()
        try:
            name, status = _solve(prob, solvers)
        except HinfError as exc:
            last = f"gamma relaxed by {d:g}: {exc}"
            continue
        dt = time.perf_counter() - t0
        var = collect()
        if check(var):
            return var, info | {"solver": name, "status": status, "solve_s": dt, "relaxation": d}
        last = f"gamma relaxed by {d:g}: the solution violates an LMI"
    raise HinfError("H-infinity LMIs", last, "a feasible request whose LMIs verify")


def _peak_lmis(C2, D2, X, Kx, Pm, rho: float, fmax: float, eps: float) -> list:
    """The energy-to-peak constraint LMIs shared by both designs (scaled units).

    One per constrained output, [[−1, √ρ (C2_i X + D2_i Kx)], [*, −Pm]] < 0 (|z2_i| ≤ 1), and
    the force's, [[−1, (√ρ/F_max) Kx], [*, −Pm]] < 0; X = Pm = Q, Kx = Y (entire frequency) or
    X = F̄, Kx = K̄, Pm = P̄1 (finite).
    """
    import cvxpy as cp

    n = C2.shape[1]
    sr = np.sqrt(rho)
    cons = []
    for i in range(C2.shape[0]):
        row = C2[i : i + 1] @ X + D2[i : i + 1] @ Kx
        M = cp.bmat([[-np.eye(1), sr * row], [sr * row.T, -Pm]])
        cons.append(0.5 * (M + M.T) << -eps * np.eye(n + 1))
    M = cp.bmat([[-np.eye(1), (sr / fmax) * Kx], [(sr / fmax) * Kx.T, -Pm]])
    cons.append(0.5 * (M + M.T) << -eps * np.eye(n + 1))
    return cons


def _entire_once(pb: HinfProblem, rho: float, eps: float, solvers: tuple[str, ...]):
    """Eq 5.24 (corrected) at fixed ρ → (K̃, γ̃, values, solve info); verified LMIs."""
    import cvxpy as cp

    A, B, G, C1, D1, C2, D2, fmax, _ = _scaled(pb)
    n, m, p1 = 8, G.shape[1], C1.shape[0]

    def build(g_fixed):
        Q = cp.Variable((n, n), symmetric=True)
        Y = cp.Variable((1, n))
        g = cp.Variable(nonneg=True) if g_fixed is None else g_fixed  # γ̃²
        AQBY = A @ Q + B @ Y
        M1 = cp.bmat([
            [AQBY + AQBY.T, G, (C1 @ Q + D1 @ Y).T],
            [G.T, -g * np.eye(m), np.zeros((m, p1))],
            [C1 @ Q + D1 @ Y, np.zeros((p1, m)), -np.eye(p1)],
        ])
        cons = [Q >> eps * np.eye(n), 0.5 * (M1 + M1.T) << -eps * np.eye(n + m + p1)]
        cons += _peak_lmis(C2, D2, Q, Y, Q, rho, fmax, eps)
        prob = cp.Problem(cp.Minimize(g if g_fixed is None else 0), cons)
        return prob, lambda: {"Q": Q.value, "Y": Y.value, "g": g.value if g_fixed is None else g_fixed}

    def check(var) -> bool:
        return max(_lmi_eigs(pb, "entire", var, rho, None).values()) < 0

    var, info = _minimise_gamma(build, check, solvers)
    Kt = var["Y"] @ np.linalg.inv(var["Q"])
    return Kt, float(np.sqrt(var["g"])), var, info


def _choose_rho(pb: HinfProblem, eps: float, solvers: tuple[str, ...], wmax_s: float, gamma_slack: float) -> float:
    """ρ policy (see :func:`design_entire`): verified solves on a log grid of ρ."""
    results = []
    for r in np.geomspace(1e-3, 1e4, 22):
        try:
            _, gamma_s, _, _ = _entire_once(pb, float(r), eps, solvers[:1])
        except HinfError:
            break  # larger ρ only tightens the constraints: the feasible edge is reached
        results.append((float(r), gamma_s))
        if r / gamma_s**2 >= wmax_s:
            return float(r)  # constraints certified for the requested energy
    if not results:
        raise HinfError("H-infinity LMIs", "infeasible for every rho in [1e-3, 1e4]", "a feasible request")
    g0 = results[0][1]
    ok = [r for r, g in results if g <= (1.0 + gamma_slack) * g0]
    return max(ok)


def _result(pb: HinfProblem, kind: str, Kt, gamma_s: float, var: dict, info: dict, rho: float, eps: float,
            band: tuple[float, float] | None, energy_s: float) -> HinfResult:
    """Verified :class:`HinfResult` from a solution (``energy_s``: certified energy, scaled)."""
    res = HinfResult(
        K=_unscale_gain(Kt), gamma=_gamma_si(gamma_s), band_hz=band, rho=float(rho),
        solver=info["solver"], status=info["status"], solve_s=info["solve_s"], verification={},
        gamma_minimised=_gamma_si(info["gamma_minimised_scaled"]), phase1_status=info["phase1_status"],
        gamma_relaxation=info["relaxation"],
    )
    ver = verify(pb, res, lmi=(kind, var, rho, eps))
    ver["certified_energy_m2_per_s"] = float(energy_s * SCALES["w"] ** 2 * SCALES["t"])
    ver["rho_consistent"] = bool(energy_s >= _scaled(pb)[-1])
    return HinfResult(**{**res.__dict__, "verification": ver})


def design_entire(
    pb: HinfProblem,
    *,
    rho: float | None = None,
    gamma_slack: float = 0.1,
    eps: float = 1e-7,
    solvers: tuple[str, ...] = ("CLARABEL", "SCS"),
) -> HinfResult:
    """Entire-frequency H∞ (Eq 5.24, corrected): minimise γ subject to the constraints.

    The constraint LMIs certify |z2| ≤ 1 and |u| ≤ F_max for every disturbance of energy
    ‖w‖₂² ≤ ρ/γ² (Eq C.6, V(0) = 0). ``rho=None`` searches ρ on a log grid (the thesis gives
    none): the smallest ρ whose ρ/γ(ρ)² covers ``pb.w_max`` (``rho_consistent`` true), else
    (the usual case for a 20 s random road) the largest ρ whose γ stays within
    ``gamma_slack`` (10%) of the unconstrained γ, with the certified energy recorded.
    """
    _, _, _, _, _, _, _, _, wmax_s = _scaled(pb)
    if rho is None:
        rho = _choose_rho(pb, eps, solvers, wmax_s, gamma_slack)
    Kt, gamma_s, var, info = _entire_once(pb, float(rho), eps, solvers)
    return _result(pb, "entire", Kt, gamma_s, var, info, rho, eps, None, rho / gamma_s**2)


def _finite_once(pb: HinfProblem, band: tuple[float, float], rho: float, eps: float, solvers: tuple[str, ...]):
    """Eq 5.27 (corrected) at fixed ρ → (K̃, γ̃, values, solve info); verified LMIs."""
    import cvxpy as cp

    A, B, G, C1, D1, C2, D2, fmax, wmax_s = _scaled(pb)
    n, m, p1 = 8, G.shape[1], C1.shape[0]
    w1, w2 = 2 * np.pi * band[0] * SCALES["t"], 2 * np.pi * band[1] * SCALES["t"]
    wc = 0.5 * (w1 + w2)
    Z = np.zeros

    def build(g_fixed):
        F = cp.Variable((n, n))
        Kb = cp.Variable((1, n))
        P1 = cp.Variable((n, n), symmetric=True)
        # Hermitian P, Q as real symmetric + skew parts; H = Hr + j·Hi < 0 is imposed as its
        # real embedding [[Hr, −Hi], [Hi, Hr]] < 0 (equivalent, what conic solvers take).
        Pr = cp.Variable((n, n), symmetric=True)
        Qr = cp.Variable((n, n), symmetric=True)
        Pi = cp.Variable((n, n))
        Qi = cp.Variable((n, n))
        eta = cp.Variable(nonneg=True)
        g = cp.Variable(nonneg=True) if g_fixed is None else g_fixed  # γ̃²
        AF = A @ F + B @ Kb
        L1 = cp.bmat([
            [-(F + F.T), AF + P1, F, G],
            [(AF + P1).T, -P1, Z((n, n)), Z((n, m))],
            [F.T, Z((n, n)), -P1, Z((n, m))],
            [G.T, Z((m, n)), Z((m, n)), -eta * np.eye(m)],
        ])
        CF = (C1 @ F + D1 @ Kb).T
        # X12 = P + j wc Q − Fᵀ: real part Pr − wc Qi − Fᵀ, imaginary part Pi + wc Qr.
        X12r = Pr - wc * Qi - F.T
        X12i = Pi + wc * Qr
        Hr = cp.bmat([
            [-Qr, X12r, Z((n, m)), Z((n, p1))],
            [X12r.T, -w1 * w2 * Qr + AF + AF.T, G, CF],
            [Z((m, n)), G.T, -g * np.eye(m), Z((m, p1))],
            [Z((p1, n)), CF.T, Z((p1, m)), -np.eye(p1)],
        ])
        Hi = cp.bmat([
            [-Qi, X12i, Z((n, m)), Z((n, p1))],
            [-X12i.T, -w1 * w2 * Qi, Z((n, m)), Z((n, p1))],
            [Z((m, n)), Z((m, n)), Z((m, m)), Z((m, p1))],
            [Z((p1, n)), Z((p1, n)), Z((p1, m)), Z((p1, p1))],
        ])
        L2 = cp.bmat([[Hr, -Hi], [Hi, Hr]])
        N2 = 2 * n + m + p1
        Qe = cp.bmat([[Qr, -Qi], [Qi, Qr]])
        cons = [
            0.5 * (L1 + L1.T) << -eps * np.eye(3 * n + m),
            0.5 * (L2 + L2.T) << -eps * np.eye(2 * N2),
            0.5 * (Qe + Qe.T) >> eps * np.eye(2 * n),
            P1 >> eps * np.eye(n),
            Pi == -Pi.T,
            Qi == -Qi.T,
            # η only enters LMI1; uncapped it runs off to infinity and the solver loses accuracy.
            eta <= 1e3,
        ]
        cons += _peak_lmis(C2, D2, F, Kb, P1, rho, fmax, eps)  # the force LMI is correction 6
        prob = cp.Problem(cp.Minimize(g if g_fixed is None else 0), cons)

        def collect() -> dict:
            return {"F": F.value, "Kb": Kb.value, "P1": P1.value, "P": Pr.value + 1j * Pi.value,
                    "Q": Qr.value + 1j * Qi.value, "eta": eta.value, "g": g.value if g_fixed is None else g_fixed}

        return prob, collect

    def check(var) -> bool:
        return max(_lmi_eigs(pb, "finite", var, rho, band).values()) < 0

    var, info = _minimise_gamma(build, check, solvers)
    Kt = var["Kb"] @ np.linalg.inv(var["F"])
    return Kt, float(np.sqrt(var["g"])), var, info


def design_finite(
    pb: HinfProblem,
    *,
    band_hz: tuple[float, float] = (4.0, 8.0),
    rho: float | None = None,
    eps: float = 1e-7,
    solvers: tuple[str, ...] = ("CLARABEL", "SCS"),
) -> HinfResult:
    """Finite-frequency H∞ over ``band_hz`` by the generalised KYP lemma (Eq 5.27, corrected).

    ``rho`` defaults to the entire-frequency design's, so both use the same ρ; if the LMIs
    fail there, ρ is relaxed by decades (recorded). Certified energy ρ/η (D.21), η from the
    certifying solve: the objective is γ alone, as in the thesis.
    """
    lo, hi = band_hz
    if not (0 < lo < hi):
        raise InputError("band_hz", band_hz, "0 < f_low < f_high")
    if rho is None:
        rho = design_entire(pb, eps=eps, solvers=solvers).rho
    err: HinfError | None = None
    # If the LMIs fail at ρ, relax ρ by decades with the first solver; the fallback solvers
    # get one try at the requested ρ (SCS is slow here).
    attempts = [(rho / 10.0**k, solvers[:1]) for k in range(8)] + ([(rho, solvers[1:])] if solvers[1:] else [])
    for rho_k, solv in attempts:
        try:
            Kt, gamma_s, var, info = _finite_once(pb, (lo, hi), rho_k, eps, solv)
            rho = rho_k
            break
        except HinfError as exc:
            err = exc
    else:
        raise err if err is not None else HinfError("H-infinity LMIs", "no solution", "a feasible request")
    # D.21: the constraints hold for disturbances of energy ≤ ρ/η.
    return _result(pb, "finite", Kt, gamma_s, var, info, rho, eps, (lo, hi), rho / max(float(var["eta"]), 1e-300))


@dataclass(frozen=True)
class NormCertificate:
    """An LMI certificate of a fixed gain's closed-loop norm (:func:`certified_norm`).

    Attributes
    ----------
    gamma : float
        Certified bound on ‖T_z1w‖∞ (``band_hz`` None) or on the band's max σ(T_z1w(j2πf)) [(m/s²)/(m/s)].
    gamma_minimised : float
        The minimising solve's γ (the certified one is at most ``relaxation`` above).
    band_hz : tuple[float, float] or None
    status, solver : str
        Of the certifying solve (status always 'optimal').
    relaxation, lmi_max_eigenvalue : float
        δ of the certifying solve (0: the minimising solve certified); largest eigenvalue of
        the analysis LMIs at the certificate, numpy (scaled units).
    """

    gamma: float
    gamma_minimised: float
    band_hz: tuple[float, float] | None
    status: str
    solver: str
    relaxation: float
    lmi_max_eigenvalue: float


def certified_norm(
    pb: HinfProblem,
    K: np.ndarray,
    *,
    band_hz: tuple[float, float] | None = None,
    eps: float = 1e-7,
    solvers: tuple[str, ...] = ("CLARABEL",),
    sweep_peak: float | None = None,
) -> NormCertificate:
    """Certify the closed-loop norm of u = −K x by the KYP lemma (analysis, no synthesis).

    ``band_hz`` None: the bounded-real lemma, P = Pᵀ > 0 and
    [[ĀᵀP + PĀ, PG, C̄ᵀ], [*, −γ²I, 0], [*, *, −I]] < 0 (certifies stability too).
    Otherwise the generalised KYP lemma of Eq 5.25–5.26 with Θ = diag(C̄ᵀC̄, −γ²I): Hermitian
    P, Q > 0, [[Tᴴ Ξ T + diag(0, −γ²I), [C̄ 0]ᵀ], [*, −I]] < 0, T = [[Ā, G], [I, 0]],
    Ξ = [[−Q, P + jω_c Q], [P − jω_c Q, −ω₁ω₂ Q]], Ā = A − BK, C̄ = C1 − D1K; no stability
    claim (:func:`verify` checks that). Both are lossless for a fixed gain: the certificate
    (upper) and the sweep peak (``sweep_peak``, lower) bracket the norm. Raises
    :class:`HinfError` where it cannot certify (e.g. a band decades below wheel hop).
    """
    import cvxpy as cp

    ts = SCALES["t"]
    if band_hz is not None:
        lo, hi = band_hz
        if not (0 < lo < hi):
            raise InputError("band_hz", band_hz, "0 < f_low < f_high")
        # Time unit at the band's geometric centre: ω₁ω₂ = 1 and ω_c = O(1) in the LMI (with a
        # fixed 5 Hz unit, a 0.01–0.05 Hz band has ω₁ω₂ ≈ 2e-5 and the solves fail).
        ts = 1.0 / (2 * np.pi * np.sqrt(lo * hi))
        w1, w2 = 2 * np.pi * lo * ts, 2 * np.pi * hi * ts
        wc = 0.5 * (w1 + w2)
    A, B, G, C1, D1, _, _, _, _ = _scaled(pb, ts)
    n, m, p1 = 8, G.shape[1], C1.shape[0]
    Kt = -np.asarray(K, float).reshape(1, -1) * SCALES["x"] / SCALES["u"]  # ũ = K̃ x̃
    Acl, Ccl = A + B @ Kt, C1 + D1 @ Kt
    # The sweep peak is a lower bound: the certifying solve starts from it where phase 1 fails.
    if sweep_peak is None:
        ev = np.linalg.eigvals(pb.A - pb.B @ np.asarray(K, float).reshape(1, -1))
        sweep_peak, _ = hinf_norm(pb, K, _dense_grid(band_hz, ev))
    peak = float(sweep_peak)
    g_floor = (peak * SCALES["w"] / np.max(SCALES["z1"])) ** 2
    T = np.hstack([Acl, G])
    E = np.hstack([np.eye(n), np.zeros((n, m))])
    Cb = np.hstack([Ccl, np.zeros((p1, m))])
    Jg = np.zeros((n + m, n + m))
    Jg[n:, n:] = np.eye(m)

    def lmi(P, Q, g, mod):
        # mod: cvxpy (expressions) or numpy (re-evaluation at the solution)
        bmat = mod.bmat if mod is not np else np.block
        if band_hz is None:
            PA = P @ Acl
            L = bmat([[PA + PA.T, P @ G, Ccl.T], [G.T @ P, -g * np.eye(m), np.zeros((m, p1))],
                          [Ccl, np.zeros((p1, m)), -np.eye(p1)]])
            return L, [P]
        X = P + 1j * wc * Q
        top = -T.T @ Q @ T + T.T @ X @ E + E.T @ (X.conj().T if mod is np else X.H) @ T - w1 * w2 * (E.T @ Q @ E) - g * Jg
        L = bmat([[top, Cb.T], [Cb, -np.eye(p1)]])
        return L, [Q]

    def build(g_fixed):
        herm = band_hz is not None
        P = cp.Variable((n, n), hermitian=True) if herm else cp.Variable((n, n), symmetric=True)
        Q = cp.Variable((n, n), hermitian=True) if herm else None
        g = cp.Variable(nonneg=True) if g_fixed is None else g_fixed
        L, pos = lmi(P, Q, g, cp)
        cons = [0.5 * (L + L.H) << -eps * np.eye(L.shape[0])] + [0.5 * (X + X.H) >> eps * np.eye(n) for X in pos]
        prob = cp.Problem(cp.Minimize(g if g_fixed is None else 0), cons)
        return prob, lambda: {"P": P.value, "Q": None if Q is None else Q.value,
                              "g": g.value if g_fixed is None else g_fixed}

    def lmax(var) -> float:
        L, pos = lmi(var["P"], var["Q"], float(var["g"]), np)
        e = [np.max(np.linalg.eigvalsh(0.5 * (L + L.conj().T)))] + [np.max(np.linalg.eigvalsh(-0.5 * (X + X.conj().T))) for X in pos]
        return float(max(e))

    var, info = _minimise_gamma(build, lambda v: lmax(v) < 0, solvers, g_floor=g_floor)
    return NormCertificate(
        gamma=_gamma_si(float(np.sqrt(var["g"]))), gamma_minimised=_gamma_si(info["gamma_minimised_scaled"]),
        band_hz=None if band_hz is None else (float(band_hz[0]), float(band_hz[1])),
        status=info["status"], solver=info["solver"], relaxation=info["relaxation"], lmi_max_eigenvalue=lmax(var),
    )


def hinf_norm(pb: HinfProblem, K: np.ndarray, freq_hz: np.ndarray) -> tuple[float, float]:
    """Peak over ``freq_hz`` of σ_max(T_z1w(j2πf)) for u = −K x [(m/s²)/(m/s)], and its frequency [Hz]."""
    K = np.asarray(K, float).reshape(1, -1)
    Acl = pb.A - pb.B @ K
    Ccl = pb.C1 - pb.D1 @ K
    om = 2 * np.pi * np.asarray(freq_hz, float)
    M = 1j * om[:, None, None] * np.eye(8)[None] - Acl[None]
    X = np.linalg.solve(M, np.broadcast_to(pb.G, (om.size, 8, pb.G.shape[1])))
    T = Ccl[None] @ X
    sv = np.linalg.svd(T, compute_uv=False)[:, 0]
    i = int(np.argmax(sv))
    return float(sv[i]), float(freq_hz[i])


def _dense_grid(band: tuple[float, float] | None, poles: np.ndarray) -> np.ndarray:
    lo, hi = (1e-3, 1e3) if band is None else band
    f = [np.geomspace(lo, hi, 20001)]
    # add points at every lightly damped pole's frequency
    fp = np.abs(poles.imag) / (2 * np.pi)
    fp = fp[(fp >= lo) & (fp <= hi)]
    for x in fp:
        f.append(x * (1 + np.linspace(-0.02, 0.02, 401)))
    g = np.unique(np.concatenate(f))
    return g[(g >= lo) & (g <= hi)]


def verify(pb: HinfProblem, res: HinfResult, *, lmi=None, margin: float = 0.0) -> dict:
    """Independent checks of an H∞ design; each raises :class:`HinfError` when it fails.

    The closed loop is stable; the dense-sweep norm (entire) or band peak (finite) is
    ≤ γ(1 + 1e-3); with ``lmi`` given, the LMIs re-evaluated with numpy at the solver's
    variables have all eigenvalues < −margin; and the KYP analysis of the delivered gain
    (:func:`certified_norm`) certifies a norm between the sweep peak and γ(1 + 1e-3 + δ).
    """
    K = res.K
    ev = np.linalg.eigvals(pb.A - pb.B @ K.reshape(1, -1))
    stable = bool(np.all(ev.real < 0))
    grid = _dense_grid(res.band_hz, ev)
    peak, f_peak = hinf_norm(pb, K, grid)
    out = {"stable": stable, "sweep_peak": peak, "sweep_peak_hz": f_peak, "sweep_points": int(grid.size),
           "sweep_ratio_to_gamma": peak / res.gamma}
    if lmi is not None:
        kind, var, rho, eps = lmi
        out["lmi_max_eigenvalues"] = _lmi_eigs(pb, kind, var, rho, res.band_hz)
        out["lmi_margin"] = eps
    problems = []
    if not stable:
        problems.append("closed loop unstable")
    if peak > res.gamma * (1 + 1e-3):
        problems.append(f"sweep peak {peak:.6g} exceeds gamma {res.gamma:.6g}")
    if lmi is not None and max(out["lmi_max_eigenvalues"].values()) >= -margin:
        problems.append(f"an LMI is not negative definite at the solution ({out['lmi_max_eigenvalues']})")
    if stable:
        kyp = certified_norm(pb, K, band_hz=res.band_hz, sweep_peak=peak)
        out["kyp_norm"] = kyp.gamma
        out["kyp_norm_minimised"] = kyp.gamma_minimised
        out["kyp_relaxation"] = kyp.relaxation
        out["kyp_status"] = kyp.status
        if peak > kyp.gamma:
            problems.append(f"sweep peak {peak:.6g} above the KYP certificate {kyp.gamma:.6g}")
        if kyp.gamma > res.gamma * (1 + 1e-3 + kyp.relaxation):
            problems.append(f"KYP-certified norm {kyp.gamma:.6g} exceeds gamma {res.gamma:.6g}")
    out["passed"] = not problems
    if problems:
        raise HinfError("H-infinity verification", "; ".join(problems), "a certified design")
    return out


def _lmi_eigs(pb: HinfProblem, kind: str, var: dict, rho: float, band) -> dict[str, float]:
    """Max eigenvalue of each LMI at the solution, recomputed with numpy (scaled units)."""
    A, B, G, C1, D1, C2, D2, fmax, wmax_s = _scaled(pb)
    n, m, p1 = 8, G.shape[1], C1.shape[0]
    sr = np.sqrt(rho)

    def lmax(M: np.ndarray) -> float:
        return float(np.max(np.linalg.eigvalsh(0.5 * (M + M.conj().T))))

    out: dict[str, float] = {}
    if kind == "entire":
        Q, Y, g = var["Q"], var["Y"], float(var["g"])
        AQ = A @ Q + B @ Y
        M1 = np.block([[AQ + AQ.T, G, (C1 @ Q + D1 @ Y).T],
                       [G.T, -g * np.eye(m), np.zeros((m, p1))],
                       [C1 @ Q + D1 @ Y, np.zeros((p1, m)), -np.eye(p1)]])
        out["performance"] = lmax(M1)
        out["Q_positive"] = lmax(-Q)
        P1, Kb = Q, Y
    else:
        F, Kb, P1, Pc, Qc, eta, g = (var[k] for k in ("F", "Kb", "P1", "P", "Q", "eta", "g"))
        g, eta = float(g), float(eta)
        w1, w2 = 2 * np.pi * band[0] * SCALES["t"], 2 * np.pi * band[1] * SCALES["t"]
        wc = 0.5 * (w1 + w2)
        AF = A @ F + B @ Kb
        Z = np.zeros
        L1 = np.block([[-(F + F.T), AF + P1, F, G], [(AF + P1).T, -P1, Z((n, n)), Z((n, m))],
                       [F.T, Z((n, n)), -P1, Z((n, m))], [G.T, Z((m, n)), Z((m, n)), -eta * np.eye(m)]])
        X12 = Pc + 1j * wc * Qc - F.T
        CF = (C1 @ F + D1 @ Kb).T
        L2 = np.block([[-Qc, X12, Z((n, m)), Z((n, p1))], [X12.conj().T, -w1 * w2 * Qc + AF + AF.T, G, CF],
                       [Z((m, n)), G.T, -g * np.eye(m), Z((m, p1))], [Z((p1, n)), CF.T, Z((p1, m)), -np.eye(p1)]])
        out["stability_energy"] = lmax(L1)
        out["gkyp_band"] = lmax(L2)
        out["Q_positive"] = lmax(-Qc)
        out["P1_positive"] = lmax(-P1)
    for i in range(C2.shape[0]):
        row = C2[i : i + 1] @ (P1 if kind == "entire" else var["F"]) + D2[i : i + 1] @ Kb
        out[f"z2_{i}"] = lmax(np.block([[-np.eye(1), sr * row], [sr * row.T, -P1]]))
    out["force"] = lmax(np.block([[-np.eye(1), (sr / fmax) * Kb], [(sr / fmax) * Kb.T, -P1]]))
    return out


def road_velocity_energy(spectrum, speed_mps: float, *, duration_s: float, f_min_hz: float, f_max_hz: float) -> float:
    """Expected energy ‖w‖₂² of both wheels' road velocities over ``duration_s`` [m²/s].

    2 × duration × ∫ S_ż0(f) df over the band: the w_max the constraint LMIs must cover.
    """
    f = np.linspace(f_min_hz, f_max_hz, 20001)
    return float(2.0 * duration_s * np.trapezoid(spectrum.velocity_psd(f, speed_mps), f))


def design_record(
    params,
    *,
    params_name: str,
    kind: str,
    speed_mps: float,
    coupling: str,
    road_spec: str,
    command: str,
    duration_s: float = 20.0,
) -> dict:
    """Design ``hinf-k1`` (entire frequency) or ``hinf-k2`` (4–8 Hz) and its record."""
    spec = road.parse_spec(road_spec)
    spectrum = spec.iso_spectrum()
    if spectrum is None:
        raise InputError("road", road_spec, "an iso:<class> road (the design needs its spectrum)")
    P = plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
    f_lo, f_hi = spectrum.n_min * speed_mps, spectrum.n_max * speed_mps
    w_max = road_velocity_energy(spectrum, speed_mps, duration_s=duration_s, f_min_hz=f_lo, f_max_hz=f_hi)
    pb = problem_from_plant(P, w_max=w_max)
    entire = design_entire(pb)
    res = entire if kind == "hinf-k1" else design_finite(pb, rho=entire.rho)
    ev = analysis.poles(P, res.K)
    v = res.verification
    return {
        "controller": kind,
        "K": [float(k) for k in res.K],
        "K_convention": "u = -K x, x = thesis states x1..x8 (SI), u = total rear force [N]",
        "gamma": res.gamma,
        "gamma_meaning": ("certified bound on ||T_z1w||_inf over all frequencies" if res.band_hz is None else
                          f"certified bound on max sigma(T_z1w(j2pi f)) for f in [{res.band_hz[0]}, {res.band_hz[1]}] Hz"),
        "band_hz": list(res.band_hz) if res.band_hz else None,
        "performance_channel": {"w": pb.description["w"], "z1": pb.description["z1"],
                                "z1_weights": pb.description["z1_weights"],
                                "C1": pb.C1.tolist(), "D1": pb.D1[:, 0].tolist(), "G": pb.G.tolist()},
        "params": params_name,
        "params_values": params.to_dict(),
        "coupling": coupling,
        "speed_kmh": speed_mps * 3.6,
        "road": spec.canonical(),
        "constraints": {
            "z2": pb.description["z2"], "force_max_N": pb.force_max,
            "rho": res.rho, "w_max_requested_m2_per_s": w_max, "w_max_duration_s": duration_s,
            "certified_energy_m2_per_s": v["certified_energy_m2_per_s"], "rho_consistent": v["rho_consistent"],
            "meaning": "|z2_i| <= 1 and |u| <= force_max hold for every road-velocity disturbance of energy "
                       "<= certified_energy (energy-to-peak bound, V(0) = 0)",
        },
        "verification": {k: v[k] for k in ("stable", "sweep_peak", "sweep_peak_hz", "sweep_points",
                                             "sweep_ratio_to_gamma", "kyp_norm", "kyp_norm_minimised",
                                             "kyp_relaxation", "kyp_status", "passed")}
                        | {"lmi_max_eigenvalues": v["lmi_max_eigenvalues"]},
        "poles": [[float(z.real), float(z.imag)] for z in ev],
        "gamma_minimised": res.gamma_minimised,
        "solver": {"name": res.solver, "status": res.status, "phase1_status": res.phase1_status,
                   "gamma_relaxation": res.gamma_relaxation, "modeling": "cvxpy", "scales": {k: np.atleast_1d(s).tolist() for k, s in SCALES.items()}},
        "corrections": "see linear_design/hinf.py module docstring (D1, D2, C2, Eq C.11, rho, Eq 5.27 force LMI)",
        "command": command,
        "halfcar_mj": __version__,
        "versions": library_versions(),  # the libraries that made these numbers
    }
