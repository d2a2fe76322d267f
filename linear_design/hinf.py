"""Constrained H∞ state feedback by LMIs: entire frequency (Eq 5.24) and 4–8 Hz (Eq 5.27).

Problem (Section 5.3, Eq 5.18–5.23), in the thesis' convention u = +K x (converted to
the project's u = −K x on output):

    ẋ = A x + B u + G w,  w = [ż0f, ż0r] (road velocities)
    z1 = C1 x + D1 u = [z̈_s, θ̈]                      performance: ‖T_z1w‖∞ < γ
    z2 = C2 x + D2 u, |z2_i| ≤ 1                        constraints (Eq 5.20–5.22)

with z2 = [2k_t x1 / F_static,f,  2k_t x2 / F_static,r,  x3 / x_max,  x4 / x_max,
x7 / θ̇_max] and the force |u| ≤ F_max (both motors).

Corrections to the printed equations (each checked against the proof in Appendices C, D
or against the plant; the code uses the corrected form):

1. D1 (Eq 5.19) is printed as [1; M_s/b; I_yy]: garbled. z1's feedthrough from u is
   the B rows of z̈_s and θ̈: D1 = [1/M_s; b/I_yy].
2. D2 (Eq 5.21) has six entries ([0 0 0 0 1 1/(M_s a_zmax)]) for five constrained
   outputs, and none of tire load, deflection or pitch rate responds to u directly:
   D2 = 0.
3. C2 rows 1–2 (Eq 5.21) use k_t / (M_s g b/l + m g): per-tire stiffness over an axle's
   sprung share plus one unsprung mass. The axle's dynamic load is 2 k_t x1 and its
   static load M_s g b/l + 2 m_u g (front; a for the rear), as in
   :meth:`VehicleParams.static_axle_load`.
4. Eq C.11 states (ρ/F²)(P^{-½} Kᵀ K P^{-½}) < 0; it must be < I (a PSD matrix cannot be
   negative definite), which is what the printed third LMI of Eq 5.24 encodes.
5. The constraint LMIs carry √ρ with ρ = γ² w_max (Eq C.6, V(0) = 0), which makes them
   bilinear in γ. Here ρ is fixed per solve and searched (:func:`design_entire`): the
   design records ρ and the disturbance energy ρ/γ² for which the constraints are
   certified, and whether that covers the requested w_max.
6. Eq 5.27 (finite frequency) has no force constraint although the text says both
   designs limit the actuator force, and its z2 LMI omits D2 K̄. The force LMI
   [[−I, (√ρ/F_max) K̄], [*, −P̄1]] < 0 is added (same derivation as D.22–D.24 with
   u = K x); with D2 = 0 the second omission is immaterial. The energy bound of D.21
   gives ρ = η w_max: with ρ fixed, the certified energy is ρ/η (recorded).

Numerics: the LMIs are solved in scaled coordinates (states, force, disturbance and
outputs divided by typical magnitudes, :data:`SCALES`): in SI the entries span ~10
decades and Clarabel fails (``DESIGN.md``). Every result is verified independently
(:func:`verify`): the LMIs re-evaluated with numpy at the solution must have all
eigenvalues below −margin, the closed loop must be stable, and the H∞ norm from a dense
frequency sweep (over 4–8 Hz for the finite-frequency design) must not exceed γ by more
than 1e-3 relative. A request the LMIs cannot meet raises :class:`HinfError`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from halfcar_mj.errors import InputError
from halfcar_mj.params import WHEELS_PER_AXLE
from linear_design.plant import Plant

__all__ = [
    "HinfProblem",
    "HinfResult",
    "HinfError",
    "problem_from_plant",
    "design_entire",
    "design_finite",
    "verify",
    "hinf_norm",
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
    force_max : float
        Total force limit [N].
    w_max : float
        Disturbance energy bound ‖w‖₂² [m²/s].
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
    susp_defl_max: float = 0.05,
    pitch_rate_max: float = 0.2,
    w_max: float,
) -> HinfProblem:
    """Build Eq 5.18–5.22 (corrected, see module doc) from a plant.

    Parameters
    ----------
    plant : Plant
        Active design plant.
    susp_defl_max : float
        x_{3,4 max} [m] (Section 7.2: 0.05).
    pitch_rate_max : float
        x_{7 max} [rad/s] (0.2).
    w_max : float
        Energy bound of the road-velocity disturbance ‖w‖₂² [m²/s], > 0.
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
        Certified bound on ‖T_z1w‖∞ (entire) or on its peak over the band (finite)
        [(m/s²) / (m/s)].
    band_hz : tuple[float, float] or None
        The finite-frequency band, None for the entire-frequency design.
    rho : float
        The ρ the constraint LMIs used.
    solver : str
    status : str
    solve_s : float
        Wall time of the final solve [s].
    verification : dict
        What :func:`verify` measured.
    """

    K: np.ndarray
    gamma: float
    band_hz: tuple[float, float] | None
    rho: float
    solver: str
    status: str
    solve_s: float
    verification: dict


def _scaled(pb: HinfProblem):
    S = np.diag(SCALES["x"])
    Si = np.diag(1.0 / SCALES["x"])
    su, sw, ts = SCALES["u"], SCALES["w"], SCALES["t"]
    sz = np.diag(1.0 / SCALES["z1"])
    # Time in units of ts: d/dt̃ = ts d/dt scales A, B, G; outputs are algebraic. The
    # transfer function is only re-parametrised in frequency (same norm); energies of w
    # scale by 1/ts (∫ w² dt̃ = ∫ w² dt / ts).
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


def _solve(prob, solvers: tuple[str, ...]) -> tuple[str, str]:
    import cvxpy as cp

    last = ""
    for name in solvers:
        try:
            prob.solve(solver=getattr(cp, name))
        except cp.error.SolverError as exc:  # try the next solver
            last = f"{name}: {exc}"
            continue
        # SCS reports "optimal" and "optimal_inaccurate" for solutions that violate the
        # LMIs (seen here), so its inaccurate answers are refused. Clarabel's
        # "optimal_inaccurate" on the finite-frequency LMIs (it stops short of its own
        # tolerance at the optimum) is passed on with its status recorded; verify()
        # then re-checks every LMI with numpy and refuses any violation.
        if prob.status == "optimal" or (prob.status == "optimal_inaccurate" and name == "CLARABEL"):
            return name, prob.status
        last = f"{name}: {prob.status}"
    raise HinfError("H-infinity LMIs", last or "no solver", "a feasible request (status 'optimal')")


def _peak_lmis(C2, D2, X, Kx, Pm, rho: float, fmax: float, eps: float) -> list:
    """The energy-to-peak constraint LMIs shared by both designs (scaled units).

    One per constrained output, [[−1, √ρ (C2_i X + D2_i Kx)], [*, −Pm]] < 0 (|z2_i| ≤ 1),
    and the force, [[−1, (√ρ/F_max) Kx], [*, −Pm]] < 0. Entire frequency: X = Pm = Q,
    Kx = Y; finite frequency: X = F̄, Kx = K̄, Pm = P̄1.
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
    import cvxpy as cp

    A, B, G, C1, D1, C2, D2, fmax, _ = _scaled(pb)
    n, m, p1 = 8, G.shape[1], C1.shape[0]
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((1, n))
    g = cp.Variable(nonneg=True)  # γ̃²
    AQBY = A @ Q + B @ Y
    M1 = cp.bmat([
        [AQBY + AQBY.T, G, (C1 @ Q + D1 @ Y).T],
        [G.T, -g * np.eye(m), np.zeros((m, p1))],
        [C1 @ Q + D1 @ Y, np.zeros((p1, m)), -np.eye(p1)],
    ])
    cons = [Q >> eps * np.eye(n), 0.5 * (M1 + M1.T) << -eps * np.eye(n + m + p1)]
    cons += _peak_lmis(C2, D2, Q, Y, Q, rho, fmax, eps)
    prob = cp.Problem(cp.Minimize(g), cons)
    t0 = time.perf_counter()
    solver, status = _solve(prob, solvers)
    dt = time.perf_counter() - t0
    Kt = Y.value @ np.linalg.inv(Q.value)
    return Kt, float(np.sqrt(g.value)), solver, status, dt, {"Q": Q.value, "Y": Y.value, "g": g.value}


def _choose_rho(pb: HinfProblem, eps: float, solvers: tuple[str, ...], wmax_s: float, gamma_slack: float) -> float:
    """ρ policy (see :func:`design_entire`): verified solves on a log grid of ρ."""
    results = []
    for r in np.geomspace(1e-3, 1e4, 22):
        try:
            out = _entire_once(pb, float(r), eps, solvers[:1])
        except HinfError:
            break  # larger ρ only tightens the constraints
        if max(_lmi_eigs(pb, "entire", out[5], float(r), None).values()) >= 0:
            break  # the solver's claim does not verify: the feasible edge is reached
        results.append((float(r), out[1]))
        if r / out[1] ** 2 >= wmax_s:
            return float(r)  # constraints certified for the requested energy
    if not results:
        raise HinfError("H-infinity LMIs", "infeasible for every rho in [1e-3, 1e4]", "a feasible request")
    g0 = results[0][1]
    ok = [r for r, g in results if g <= (1.0 + gamma_slack) * g0]
    return max(ok)


def design_entire(
    pb: HinfProblem,
    *,
    rho: float | None = None,
    gamma_slack: float = 0.1,
    eps: float = 1e-7,
    solvers: tuple[str, ...] = ("CLARABEL", "SCS"),
) -> HinfResult:
    """Entire-frequency H∞ (Eq 5.24, corrected): minimise γ subject to the constraints.

    The constraint LMIs certify |z2| ≤ 1 and |u| ≤ F_max for every disturbance of
    energy ‖w‖₂² ≤ ρ/γ² (Eq C.6 with V(0) = 0). With ``rho=None`` ρ is searched on a
    log grid: the smallest ρ whose certified energy ρ/γ(ρ)² covers ``pb.w_max`` if one
    exists (``rho_consistent`` true). Otherwise — the usual case for a 20 s random
    road, whose energy no energy-to-peak bound can cover at these limits — the largest
    ρ whose γ stays within ``gamma_slack`` (10%) of the unconstrained γ: the strongest
    certified constraints that cost little performance (``rho_consistent`` false; the
    certified energy is recorded). The thesis gives no ρ.
    """
    _, _, _, _, _, _, _, _, wmax_s = _scaled(pb)
    if rho is None:
        rho = _choose_rho(pb, eps, solvers, wmax_s, gamma_slack)
    out = _entire_once(pb, float(rho), eps, solvers)
    Kt, gamma_s, solver, status, dt, var = out
    res = HinfResult(
        K=_unscale_gain(Kt), gamma=_gamma_si(gamma_s), band_hz=None, rho=float(rho),
        solver=solver, status=status, solve_s=dt, verification={},
    )
    ver = verify(pb, res, lmi=("entire", var, rho, eps))
    energy_s = rho / gamma_s**2
    ver["certified_energy_m2_per_s"] = float(energy_s * SCALES["w"] ** 2 * SCALES["t"])
    ver["rho_consistent"] = bool(energy_s >= wmax_s)
    return HinfResult(**{**res.__dict__, "verification": ver})


def _finite_once(pb: HinfProblem, band: tuple[float, float], rho: float, eps: float, solvers: tuple[str, ...]):
    import cvxpy as cp

    A, B, G, C1, D1, C2, D2, fmax, wmax_s = _scaled(pb)
    n, m, p1 = 8, G.shape[1], C1.shape[0]
    w1, w2 = 2 * np.pi * band[0] * SCALES["t"], 2 * np.pi * band[1] * SCALES["t"]
    wc = 0.5 * (w1 + w2)
    F = cp.Variable((n, n))
    Kb = cp.Variable((1, n))
    P1 = cp.Variable((n, n), symmetric=True)
    # Hermitian P, Q as real symmetric + real skew-symmetric parts; the Hermitian LMI
    # H = Hr + j·Hi < 0 is imposed through its real embedding [[Hr, −Hi], [Hi, Hr]] < 0
    # (equivalent, and what the conic solvers take).
    Pr = cp.Variable((n, n), symmetric=True)
    Qr = cp.Variable((n, n), symmetric=True)
    Pi = cp.Variable((n, n))
    Qi = cp.Variable((n, n))
    eta = cp.Variable(nonneg=True)
    g = cp.Variable(nonneg=True)
    AF = A @ F + B @ Kb
    Z = np.zeros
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
        # η only enters LMI1; left free it runs off to infinity and the solver loses
        # accuracy. The cap keeps the certified energy ρ/η meaningful (scaled units).
        eta <= 1e3,
    ]
    cons += _peak_lmis(C2, D2, F, Kb, P1, rho, fmax, eps)  # the force LMI is correction 6
    prob = cp.Problem(cp.Minimize(g), cons)
    t0 = time.perf_counter()
    solver, status = _solve(prob, solvers)
    dt = time.perf_counter() - t0
    Kt = Kb.value @ np.linalg.inv(F.value)
    var = {"F": F.value, "Kb": Kb.value, "P1": P1.value, "P": Pr.value + 1j * Pi.value, "Q": Qr.value + 1j * Qi.value,
           "eta": eta.value, "g": g.value}
    return Kt, float(np.sqrt(g.value)), solver, status, dt, var


def design_finite(
    pb: HinfProblem,
    *,
    band_hz: tuple[float, float] = (4.0, 8.0),
    rho: float | None = None,
    eps: float = 1e-7,
    solvers: tuple[str, ...] = ("CLARABEL", "SCS"),
) -> HinfResult:
    """Finite-frequency H∞ over ``band_hz`` by the generalised KYP lemma (Eq 5.27, corrected).

    ``rho`` defaults to the entire-frequency design's consistent ρ (both designs then
    certify their constraints for the same disturbance energy).
    """
    lo, hi = band_hz
    if not (0 < lo < hi):
        raise InputError("band_hz", band_hz, "0 < f_low < f_high")
    if rho is None:
        rho = design_entire(pb, eps=eps, solvers=solvers).rho
    err: HinfError | None = None
    for _ in range(8):  # if the finite-frequency LMIs fail at ρ, relax ρ by decades
        try:
            Kt, gamma_s, solver, status, dt, var = _finite_once(pb, (lo, hi), rho, eps, solvers[:1])
            if max(_lmi_eigs(pb, "finite", var, rho, (lo, hi)).values()) < 0:
                break
            err = HinfError("H-infinity LMIs", f"solution violates the LMIs at rho={rho:g}", "a feasible request")
        except HinfError as exc:
            err = exc
        rho = rho / 10.0
    else:
        raise err if err is not None else HinfError("H-infinity LMIs", "no solution", "a feasible request")
    res = HinfResult(
        K=_unscale_gain(Kt), gamma=_gamma_si(gamma_s), band_hz=(lo, hi), rho=float(rho),
        solver=solver, status=status, solve_s=dt, verification={},
    )
    ver = verify(pb, res, lmi=("finite", var, rho, eps))
    # D.21: the constraints hold for disturbances of energy ≤ ρ/η.
    ver["certified_energy_m2_per_s"] = float(rho / max(float(var["eta"]), 1e-300) * SCALES["w"] ** 2 * SCALES["t"])
    ver["rho_consistent"] = bool(rho / max(float(var["eta"]), 1e-300) >= _scaled(pb)[-1])
    return HinfResult(**{**res.__dict__, "verification": ver})


def hinf_norm(pb: HinfProblem, K: np.ndarray, freq_hz: np.ndarray) -> tuple[float, float]:
    """Peak over ``freq_hz`` of σ_max(T_z1w(j2πf)) for u = −K x, and where it occurs.

    Returns
    -------
    peak : float
        [(m/s²)/(m/s)]
    f_peak : float
        [Hz]
    """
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
    """Independent checks of an H∞ design (numpy only).

    Checks: closed-loop stability; the H∞ norm (entire) or band peak (finite) from a
    dense frequency sweep ≤ γ(1 + 1e-3); the LMIs re-evaluated at the solver's
    variables have all eigenvalues < −margin. Raises :class:`HinfError` if any fails.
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

    2 × duration × ∫ S_ż0(f) df over the band: the w_max a design on that road asks
    the constraint LMIs to cover.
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
    from halfcar_mj import __version__, road
    from linear_design import analysis
    from linear_design.plant import plant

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
                                             "sweep_ratio_to_gamma", "passed")}
                        | {"lmi_max_eigenvalues": v["lmi_max_eigenvalues"]},
        "poles": [[float(z.real), float(z.imag)] for z in ev],
        "solver": {"name": res.solver, "status": res.status, "modeling": "cvxpy", "scales": {k: np.atleast_1d(s).tolist() for k, s in SCALES.items()}},
        "corrections": "see linear_design/hinf.py module docstring (D1, D2, C2, Eq C.11, rho, Eq 5.27 force LMI)",
        "command": command,
        "halfcar_mj": __version__,
    }
