"""Optimal sliding mode control of the half car (thesis Section 5.4, Eq 5.29–5.43).

The surface S = K_a x (Eq 5.30–5.34) is an LQ design on the reduced system with x8 as its
input; K_a(8) = 1, so S is in m/s. The law is the matrix form u = −(K_a B)⁻¹ (K_a A x̂ +
η ψ(S)), ψ = sign or sat(S/φ), η from Eq 5.42's bound with absolute values. The thesis'
transformation is I₈, but the plant is not in regular form: :attr:`SlidingSurface.reduced_poles`
are the design loop's, :attr:`SlidingSurface.sliding_poles` the motion on S = 0. Eq 5.38–5.40
are transcribed literally against the matrix form (:func:`compare_with_thesis`).
Derivation and findings: docs/controllers.md.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from halfcar_mj.provenance import library_versions
from halfcar_mj import __version__, road
from halfcar_mj import jit
from halfcar_mj.laws import FeedbackLaw, SlidingLaw, sliding_command
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.params import VehicleParams
from halfcar_mj.sensors import TABLE_3_1
from linear_design.engine import discretize
from linear_design.estimating import EstimatingController
from linear_design.plant import Plant, plant

__all__ = [
    "TABLE_5_3_DELTAS",
    "SlidingSurface",
    "sliding_surface",
    "weight_matrix",
    "reaching_gain",
    "reaching_law",
    "sampled_layer_radius",
    "SlidingMode",
    "total_variation",
    "total_variation_rate",
    "PrintedRows",
    "printed_state_rows",
    "PrintedReaching",
    "printed_reaching_coefficients",
    "printed_control_eq_5_40",
    "EntryComparison",
    "ThesisComparison",
    "compare_with_thesis",
]

#: Table 5.3 weights (δ1 wheel travel, δ2 suspension deflection, δ3 pitch rate, δ4 sprung velocity). **Paper**.
TABLE_5_3_DELTAS: tuple[float, float, float, float] = (30.0, 30.0, 100.0, 5.0)

_STATE_LABELS = tuple(f"x{i}" for i in range(1, 9))


def weight_matrix(deltas: tuple[float, float, float, float] = TABLE_5_3_DELTAS) -> np.ndarray:
    """Q of Eq 5.31: diag(δ1, δ1, δ2, δ2, 0, 0, δ3, δ4), shape (8, 8).

    Parameters
    ----------
    deltas : tuple of 4 float
        δ1 (wheel travel), δ2 (suspension deflection), δ3 (pitch rate), δ4 (sprung
        velocity), plain numbers as in Table 5.3 (applied to SI states); each ≥ 0 and
        δ4 > 0 (it is the "R" of the reduced LQR problem, inverted in Eq 5.34).
    """
    d = tuple(deltas)
    if len(d) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in d):
        raise InputError("deltas", deltas, "four finite numbers (δ1, δ2, δ3, δ4)")
    if min(d) < 0.0 or d[3] <= 0.0:
        raise InputError("deltas", deltas, "δ1, δ2, δ3 >= 0 and δ4 > 0")
    d1, d2, d3, d4 = (float(v) for v in d)
    return np.diag([d1, d1, d2, d2, 0.0, 0.0, d3, d4])


@dataclass(frozen=True, eq=False)
class SlidingSurface:
    """The optimal sliding surface S = K_a x of Eq 5.30–5.34 on a plant.

    Attributes
    ----------
    Ka : ndarray, shape (8,)
        Surface coefficients, K_a[7] = 1 [1/s ×4, 1 ×2, m/rad, 1]; S = Ka @ x [m/s].
    P, Q : ndarray, shapes (7, 7), (8, 8)
        Stabilising solution of Eq 5.33 (symmetric); Eq 5.31 weight.
    deltas : tuple of 4 float
        Table 5.3 weights used.
    plant : Plant
        The plant the surface and the reaching law are computed on.
    """

    Ka: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    deltas: tuple[float, float, float, float]
    plant: Plant

    @property
    def A11(self) -> np.ndarray:
        """A[0:7, 0:7] (Eq 5.32), shape (7, 7)."""
        return self.plant.A[:7, :7]

    @property
    def A12(self) -> np.ndarray:
        """A[0:7, 7] as a column (Eq 5.32), shape (7, 1)."""
        return self.plant.A[:7, 7:8]

    @property
    def KaA(self) -> np.ndarray:
        """K_a A, shape (8,): Ṡ's state coefficients."""
        return self.Ka @ self.plant.A

    @property
    def KaB(self) -> float:
        """K_a B [m/s² per N]: Ṡ's input coefficient (must be nonzero)."""
        return float(self.Ka @ self.plant.B[:, 0])

    @property
    def KaG(self) -> np.ndarray:
        """K_a G, shape (2,): Ṡ per road velocity [ż0f, ż0r] [1/s]."""
        return self.Ka @ self.plant.G

    def riccati_residual(self) -> float:
        """max |LHS of Eq 5.33| at :attr:`P` (its own units, m²/s²-scaled weights)."""
        Q11, Q12, Q22 = self.Q[:7, :7], self.Q[:7, 7:8], self.Q[7, 7]
        PA = self.P @ self.A11
        M = self.P @ self.A12 + Q12
        R = PA.T + PA + Q11 - (M @ M.T) / Q22  # printed form (P A11)ᵀ + P A11
        return float(np.max(np.abs(R)))

    @property
    def reduced_poles(self) -> np.ndarray:
        """Eigenvalues of A11 − A12 K_a[0:7] (the thesis' reduced design loop), shape (7,) [1/s]."""
        ev = np.linalg.eigvals(self.A11 - self.A12 @ self.Ka[None, :7])
        return ev[np.lexsort((ev.imag, ev.real))]

    @property
    def equivalent_control_A(self) -> np.ndarray:
        """(I − B (K_a B)⁻¹ K_a) A: the dynamics under the equivalent control, shape (8, 8)."""
        B = self.plant.B[:, 0]
        return (np.eye(8) - np.outer(B, self.Ka) / self.KaB) @ self.plant.A

    @property
    def sliding_poles(self) -> np.ndarray:
        """The seven poles of the motion on S = 0 under the equivalent control [1/s].

        The equivalent-control dynamics map every state into null(K_a) (K_a times the
        matrix is 0), so they are the restriction to an orthonormal basis N of the
        manifold: eig(Nᵀ A_eq N). These are the invariant zeros of (A, B, K_a, 0).
        """
        N = scipy.linalg.null_space(self.Ka[None, :])  # (8, 7)
        ev = np.linalg.eigvals(N.T @ self.equivalent_control_A @ N)
        return ev[np.lexsort((ev.imag, ev.real))]

    def S(self, x: np.ndarray) -> np.ndarray | float:
        """Sliding variable K_a x [m/s] for x of shape (8,) or (n, 8)."""
        return np.asarray(x, float) @ self.Ka


def sliding_surface(plant: Plant, *, deltas: tuple[float, float, float, float] = TABLE_5_3_DELTAS) -> SlidingSurface:
    """Design the optimal sliding surface of Eq 5.31–5.34 on a plant.

    Parameters
    ----------
    plant : Plant
        Usually the active plant (c_r_active). Rows 1–7 of A do not contain the
        thesis' V_x coupling, so K_a does not depend on ``coupling``; K_a A does.
    deltas : tuple of 4 float, keyword-only
        (δ1, δ2, δ3, δ4), Table 5.3 by default.

    Returns
    -------
    SlidingSurface
        InputError if Eq 5.33 has no stabilising solution for these weights, or K_a B = 0.
    """
    Q = weight_matrix(deltas)
    A = plant.A
    A11, A12 = A[:7, :7], A[:7, 7:8]
    Q11, Q12, Q22 = Q[:7, :7], Q[:7, 7:8], Q[7:, 7:]
    try:
        P = scipy.linalg.solve_continuous_are(A11, A12, Q11, Q22, s=Q12)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError("deltas", deltas, f"weights for which Eq 5.33 has a stabilising solution ({exc})") from None
    P = 0.5 * (P + P.T)  # symmetric by construction; remove rounding asymmetry
    Kr = np.linalg.solve(Q22, A12.T @ P + Q12.T)[0]  # Eq 5.34
    Ka = np.concatenate([Kr, [1.0]])
    d = tuple(float(v) for v in deltas)
    for arr in (Ka, P, Q):  # the dataclass is frozen; keep its arrays so too
        arr.flags.writeable = False
    surf = SlidingSurface(Ka=Ka, P=P, Q=Q, deltas=d, plant=plant)  # type: ignore[arg-type]
    if not np.all(surf.reduced_poles.real < 0):
        raise InputError("deltas", deltas, "weights giving a stable reduced loop A11 − A12 K_a")
    if not abs(surf.KaB) > 0.0:
        raise InputError("plant", "K_a B = 0", "a plant whose input moves the sliding variable")
    return surf


def reaching_gain(surface: SlidingSurface, *, road_velocity_max: float, margin: float = 1.1) -> float:
    """Switching gain η [m/s²] from the disturbance bound of Eq 5.42.

    η = margin · (|K_a G₁| + |K_a G₂|) · ż0_max (``margin`` > 1: Eq 5.42 strict),
    ignoring the estimation error x − x̂ as the thesis does after Eq 5.41.

    Parameters
    ----------
    surface : SlidingSurface
    road_velocity_max, margin : float, keyword-only
        Bound on |ż0| under either wheel [m/s], > 0; factor > 1.
    """
    v = check_range("road_velocity_max", road_velocity_max, 0.0, 1e3, low_inclusive=False, unit="m/s")
    k = check_range("margin", margin, 1.0, 1e6, low_inclusive=False)
    return float(k * np.sum(np.abs(surface.KaG)) * v)


def reaching_law(surface: SlidingSurface, x: np.ndarray, *, eta: float, boundary_layer: float | None = None) -> float:
    """u = −(K_a B)⁻¹ (K_a A x + η ψ(S)) [N], ψ = sign or sat(S/φ), before any motor limit.

    Parameters
    ----------
    surface : SlidingSurface
    x : ndarray, shape (8,)
        State (or estimate) [SI].
    eta, boundary_layer : float, keyword-only
        Reaching gain η ≥ 0 [m/s²]; φ > 0 [m/s], or None for sign(S).
    """
    return _sliding(surface, x, eta, boundary_layer)[0]


def _sliding(surface: SlidingSurface, x: np.ndarray, eta: float, boundary_layer: float | None) -> tuple[float, float]:
    """(u [N], S [m/s]) by :func:`halfcar_mj.laws.sliding_command`, the compiled loop's own step."""
    u, S = jit.fast(sliding_command)(np.ascontiguousarray(surface.Ka, dtype=float),
                                         np.ascontiguousarray(surface.KaA, dtype=float), float(surface.KaB),
                                         float(eta), 0.0 if boundary_layer is None else float(boundary_layer),
                                         np.ascontiguousarray(x, dtype=float))
    return float(u), float(S)


def sampled_layer_radius(surface: SlidingSurface, *, eta: float, boundary_layer: float,
                         dt: float = TABLE_3_1.period_s) -> float:
    """Spectral radius of the sampled loop inside the boundary layer (true states).

    Inside |S| < φ, u = −K_lin x, K_lin = (K_a A + (η/φ) K_a)/(K_a B); held over ``dt``
    (ZOH, as both engines) the loop is x_{k+1} = (Φ − Γ K_lin) x_k. A radius < 1: stable
    when sampled (continuous-time it is stable for any η/φ > 0).
    """
    check_range("boundary_layer", boundary_layer, 0.0, 1e6, low_inclusive=False, unit="m/s")
    d = discretize(surface.plant, dt)
    K_lin = (surface.KaA + (eta / boundary_layer) * surface.Ka) / surface.KaB
    return float(np.max(np.abs(np.linalg.eigvals(d.Ad - d.Bd @ K_lin[None, :]))))


@dataclass
class SlidingMode(EstimatingController):
    """Runtime optimal SMC: u = −(K_a B)⁻¹ (K_a A x̂ + η ψ(K_a x̂)).

    A :class:`halfcar_mj.protocol.Controller`; x̂ from a Kalman estimator or the true state
    (``estimator=None``), the filter fed the force really delivered, as in
    :class:`linear_design.controllers.StateFeedback`.

    Parameters
    ----------
    surface : SlidingSurface
    estimator : kalman.KalmanEstimator or None
    eta, boundary_layer : float, float or None, keyword-only
        Reaching gain η ≥ 0 [m/s²] (:func:`reaching_gain`); φ > 0 [m/s] (ψ = sat(S/φ)),
        None for pure sign(S).
    force_limit_per_motor : float, keyword-only
        Each motor's limit [N].
    name : str, keyword-only

    Attributes
    ----------
    x_hat_log, s_log : list of ndarray (8,), list of float
        The state used and S = K_a x̂ [m/s] at each tick.
    """

    surface: SlidingSurface
    estimator: Any
    _: KW_ONLY
    eta: float
    force_limit_per_motor: float
    boundary_layer: float | None = None
    name: str = "smc"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    x_hat_log: list[np.ndarray] = field(default_factory=list, repr=False)
    s_log: list[float] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        check_range("eta", self.eta, 0.0, 1e9, unit="m/s^2")
        check_range("force_limit_per_motor", self.force_limit_per_motor, 0.0, math.inf, unit="N")
        if self.boundary_layer is not None:
            check_range("boundary_layer", self.boundary_layer, 0.0, 1e6, low_inclusive=False, unit="m/s")
        self._u_applied = 0.0

    def reset(self) -> None:
        """Zero the estimate, the remembered force and the logs."""
        self._reset_estimation()
        self.s_log.clear()

    def compiled_law(self) -> FeedbackLaw | None:
        """This controller as :mod:`halfcar_mj.compiled` runs it (None: a filterpy filter, or
        a subclass with a law of its own)."""
        if type(self).tick is not SlidingMode.tick:
            return None
        sf = self.surface
        return self._feedback_law(np.zeros(8), SlidingLaw(
            Ka=np.asarray(sf.Ka, dtype=float), KaA=np.asarray(sf.KaA, dtype=float), KaB=float(sf.KaB),
            eta=float(self.eta), boundary_layer=None if self.boundary_layer is None else float(self.boundary_layer)))

    def _commit_compiled(self, x_hat_rows: np.ndarray, s_rows: np.ndarray, k: int, u_applied: float) -> None:
        super()._commit_compiled(x_hat_rows, s_rows, k, u_applied)
        self.s_log.extend(s_rows.tolist())

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        """Total force command [N] (see :class:`halfcar_mj.protocol.Controller`)."""
        u, S = _sliding(self.surface, self._estimate(y, x_true), self.eta, self.boundary_layer)
        self.s_log.append(S)
        return self._remember(u)


def total_variation(u: np.ndarray) -> float:
    """Chattering metric Σ_k |u_{k+1} − u_k| of a force sequence ``u``, shape (n,), per tick [N]."""
    uu = np.asarray(u, float).reshape(-1)
    if uu.size < 1 or not np.all(np.isfinite(uu)):
        raise InputError("u", "empty or non-finite", "a non-empty finite force sequence")
    return float(np.sum(np.abs(np.diff(uu))))


def total_variation_rate(u: np.ndarray, dt: float) -> float:
    """Total variation per second [N/s]: :func:`total_variation` / ((n − 1)·dt)."""
    uu = np.asarray(u, float).reshape(-1)
    check_range("dt", dt, 0.0, math.inf, low_inclusive=False, unit="s")
    if uu.size < 2:
        raise InputError("u", uu.size, "at least two samples")
    return total_variation(uu) / ((uu.size - 1) * dt)


# ------------------------------------- The printed derivation, transcribed literally (symbols
# as in the thesis: m = m_u of one wheel, M_s, I_yy, k_sf, k_sr, c_f, c_r, k_t, a, b, V_x).


@dataclass(frozen=True)
class PrintedRows:
    """The state equations as substituted in Eq 5.38 (the bracket of each K_a(i)).

    ẋ_i = A[i] x + B[i] u + G[i] [ż0f, ż0r], rows as printed: A (8, 8), B (8,), G (8, 2).
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray


def _syms(params: VehicleParams, active: bool) -> dict[str, float]:
    p = params
    return dict(m=p.unsprung_mass, Ms=p.sprung_mass, I=p.pitch_inertia, ksf=p.k_sf, ksr=p.k_sr, cf=p.c_f,
                cr=p.c_r(active=active), kt=p.k_t, a=p.a, b=p.b)


def printed_state_rows(params: VehicleParams, *, speed_mps: float, active: bool = True) -> PrintedRows:
    """Eq 5.38 transcribed: the rows of ẋ as the thesis substitutes them.

    Literal, including what looks wrong (see :func:`compare_with_thesis`): the
    K_a(1) term reads (−x5 + ż0r); the K_a(6) row carries front quantities
    (+k_sf/m x3, +c_f/m x5, −c_f/m x8) and (a c_f/m + M_s V_x/(2m)) x7; the K_a(7) row
    has (a+b) factors and b M_s V_x/I_yy; the K_a(8) row has 2 c_f (a − b)/M_s + V_x.
    """
    V = check_range("speed", speed_mps, 0.0, 1e3, low_inclusive=False, unit="m/s")
    s = _syms(params, active)
    m, Ms, I, ksf, ksr, cf, cr, kt, a, b = (s[k] for k in ("m", "Ms", "I", "ksf", "ksr", "cf", "cr", "kt", "a", "b"))
    A = np.zeros((8, 8))
    B = np.zeros(8)
    G = np.zeros((8, 2))
    # K_a(1)(−x5 + ż0r), K_a(2)(−x6 + ż0r)
    A[0, 4] = -1.0
    G[0, 1] = 1.0
    A[1, 5] = -1.0
    G[1, 1] = 1.0
    # K_a(3)(x5 + a x7 − x8), K_a(4)(x6 − b x7 − x8)
    A[2, [4, 6, 7]] = [1.0, a, -1.0]
    A[3, [5, 6, 7]] = [1.0, -b, -1.0]
    # K_a(5)(k_t/m x1 − k_sf/m x3 − c_f/m x5 − a c_f/m x7 + c_f/m x8)
    A[4, [0, 2, 4, 6, 7]] = [kt / m, -ksf / m, -cf / m, -a * cf / m, cf / m]
    # K_a(6)(k_t/m x2 + k_sf/m x3 + c_f/m x5 + (a c_f/m + M_s V_x/(2m)) x7 − c_f/m x8 − u/(2m))
    A[5, [1, 2, 4, 6, 7]] = [kt / m, ksf / m, cf / m, a * cf / m + Ms * V / (2 * m), -cf / m]
    B[5] = -1.0 / (2 * m)
    # K_a(7)(−2k_sf(a+b)/I x3 − 2c_f(a+b)/I x5 − (2a c_f(a+b)/I + b M_s V_x/I) x7 + 2c_f(a+b)/I x8 + b/I u)
    A[6, [2, 4, 6, 7]] = [-2 * ksf * (a + b) / I, -2 * cf * (a + b) / I,
                          -(2 * a * cf * (a + b) / I + b * Ms * V / I), 2 * cf * (a + b) / I]
    B[6] = b / I
    # K_a(8)(2k_sf/M_s x3 + 2k_sr/M_s x4 + 2c_f/M_s x5 + 2c_r/M_s x6 + (2c_f(a−b)/M_s + V_x) x7
    #        − 2(c_f+c_r)/M_s x8 + u/M_s)
    A[7, [2, 3, 4, 5, 6, 7]] = [2 * ksf / Ms, 2 * ksr / Ms, 2 * cf / Ms, 2 * cr / Ms,
                                2 * cf * (a - b) / Ms + V, -2 * (cf + cr) / Ms]
    B[7] = 1.0 / Ms
    return PrintedRows(A=A, B=B, G=G)


@dataclass(frozen=True)
class PrintedReaching:
    """Eq 5.39 transcribed: V̇ = S (alpha · x + beta · u), road terms omitted.

    Attributes
    ----------
    alpha : ndarray, shape (8,)
        Printed coefficient of x1..x8 (x5 has none in the print).
    beta : float
        Printed coefficient of u: 1/M_s + b/I_yy − 1/(2m) (mixed units as printed:
        the K_a factors that would make them consistent are missing).
    """

    alpha: np.ndarray
    beta: float


def printed_reaching_coefficients(params: VehicleParams, Ka: np.ndarray, *, speed_mps: float,
                                  active: bool = True) -> PrintedReaching:
    """Eq 5.39 (and the bracket of Eq 5.40) transcribed literally.

    Term by term the print's (x5 none; the x4 bracket is the one Eq 5.40 and 5.41 put on
    x̂5 / x5; u: 1/M_s + b/I_yy − 1/(2m)). ``Ka``: K_a(1..8), shape (8,) (K_a(8) is not in
    the printed x coefficients); ``active`` is unused by the print (no c_r), kept for symmetry.
    """
    V = check_range("speed", speed_mps, 0.0, 1e3, low_inclusive=False, unit="m/s")
    k = np.asarray(Ka, float).reshape(8)
    K1, K2, K3, K4, K5, K6, K7, _K8 = k
    s = _syms(params, active)
    m, Ms, I, ksf, cf, kt, a, b = (s[n] for n in ("m", "Ms", "I", "ksf", "cf", "kt", "a", "b"))
    al = np.zeros(8)
    al[0] = -K5 * kt / m
    al[1] = -K6 * kt / m
    al[2] = -(-K5 * ksf / m + K6 * ksf / m - 2 * K7 * ksf * (a + b) / I)
    al[3] = -(-K1 + K3 - K5 * cf / m + K6 * cf / m - 2 * K7 * cf * (a + b) / I)
    al[4] = 0.0
    al[5] = -(-K2 + K4)
    al[6] = -(a * K3 - b * K4 - a * K5 * cf / m + a * K6 * cf / m + K6 * Ms * V / (2 * m)
              - 2 * a * K7 * cf * (a + b) / I - K7 * b * Ms * V / I)
    al[7] = -(-K3 - K4 + K5 * cf / m - K6 * cf / m + 2 * K7 * cf * (a + b) / I)
    beta = 1.0 / Ms + b / I - 1.0 / (2 * m)
    return PrintedReaching(alpha=al, beta=float(beta))


def printed_control_eq_5_40(pr: PrintedReaching, x_hat: np.ndarray, S: float, gain: float) -> float:
    """Eq 5.40 as printed: u = −K/β · (sign(S) + alpha · x̂) [N].

    As printed, K multiplies the state terms too (the correct law has K only on sign(S)).
    """
    return float(-gain / pr.beta * (np.sign(S) + pr.alpha @ np.asarray(x_hat, float)))


@dataclass(frozen=True)
class EntryComparison:
    """One printed coefficient against the matrix form.

    Attributes
    ----------
    name : str
        "Eq5.38 A[6,x3]", "Eq5.39 x1", "Eq5.39 u", ...
    printed, matrix : float
    agrees : bool
        |printed − matrix| ≤ 1e-9·max(1, |matrix|, |printed|) (rounding only).
    """

    name: str
    printed: float
    matrix: float
    agrees: bool


@dataclass(frozen=True)
class ThesisComparison:
    """Printed Eq 5.38/5.39 against A, B, G and K_a A, K_a B.

    ``rows``, ``reaching`` (tuple of EntryComparison): Eq 5.38, every entry of A (8×8),
    B (8), G (8×2); Eq 5.39, the 8 x and the u coefficients.
    """

    rows: tuple[EntryComparison, ...]
    reaching: tuple[EntryComparison, ...]

    def disagreeing(self, which: str = "all") -> list[str]:
        """Names of the entries that differ ("rows", "reaching" or "all")."""
        src = {"rows": self.rows, "reaching": self.reaching, "all": self.rows + self.reaching}[which]
        return [e.name for e in src if not e.agrees]


def _cmp(name: str, printed: float, matrix: float) -> EntryComparison:
    tol = 1e-9 * max(1.0, abs(matrix), abs(printed))
    return EntryComparison(name=name, printed=float(printed), matrix=float(matrix), agrees=bool(abs(printed - matrix) <= tol))


def compare_with_thesis(surface: SlidingSurface) -> ThesisComparison:
    """Set the printed Eq 5.38 and 5.39 against the matrix form on the surface's plant.

    Use a plant with ``coupling="thesis"`` (Eq 5.38's row 8 carries V_x) and
    ``active=True`` to compare like for like. Eq 5.38 differs from A, G in rows 1, 6, 7
    and 8; no entry of Eq 5.39 agrees with K_a A, K_a B (docs/controllers.md).
    """
    P = surface.plant
    pr = printed_state_rows(P.params, speed_mps=P.speed_mps, active=P.active)
    rows: list[EntryComparison] = []
    for i in range(8):
        for j in range(8):
            rows.append(_cmp(f"Eq5.38 A[{i + 1},x{j + 1}]", pr.A[i, j], P.A[i, j]))
    for i in range(8):
        rows.append(_cmp(f"Eq5.38 B[{i + 1}]", pr.B[i], P.B[i, 0]))
    for i in range(8):
        for j, w in enumerate(("z0f_dot", "z0r_dot")):
            rows.append(_cmp(f"Eq5.38 G[{i + 1},{w}]", pr.G[i, j], P.G[i, j]))
    rc = printed_reaching_coefficients(P.params, surface.Ka, speed_mps=P.speed_mps, active=P.active)
    KaA = surface.KaA
    reaching = [_cmp(f"Eq5.39 {_STATE_LABELS[j]}", rc.alpha[j], KaA[j]) for j in range(8)]
    reaching.append(_cmp("Eq5.39 u", rc.beta, surface.KaB))
    return ThesisComparison(rows=tuple(rows), reaching=tuple(reaching))


def design_record(params, *, params_name: str, speed_mps: float, coupling: str, road_spec: str, command: str,
                  deltas: tuple[float, float, float, float] = TABLE_5_3_DELTAS, peak_factor: float = 3.0,
                  layer_ratio: float = 10.0) -> dict:
    """The ``smc`` design record: sliding surface (Table 5.3 weights) and reaching law.

    ż0_max = ``peak_factor`` × the design road's RMS road velocity (Eq 5.42's bound; a
    Gaussian road exceeds 3σ 0.27% of the time); boundary layer φ = η / ``layer_ratio``
    [m/s] (pure sign(S) chatters).
    """
    spec = road.parse_spec(road_spec)
    spectrum = spec.iso_spectrum()
    if spectrum is None:
        raise InputError("road", road_spec, "an iso:<class> road (the design needs its spectrum)")
    P = plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
    f = np.linspace(spectrum.n_min * speed_mps, spectrum.n_max * speed_mps, 20001)
    v_rms = float(np.sqrt(np.trapezoid(spectrum.velocity_psd(f, speed_mps), f)))
    surf = sliding_surface(P, deltas=deltas)
    eta = reaching_gain(surf, road_velocity_max=peak_factor * v_rms)
    phi = eta / layer_ratio
    # Inside the boundary layer (|S| < φ) the law is linear, u = −K x with
    # K = (K_a A + (η/φ) K_a) / (K_a B): recorded as "K" (the design-file contract).
    K_layer = (surf.KaA + (eta / phi) * surf.Ka) / surf.KaB
    return {
        "controller": "smc",
        "K": [float(v) for v in K_layer],
        "K_meaning": "linear law inside the boundary layer, u = -K x (outside: u = -(KaA x + eta sign(S))/(KaB))",
        "Ka": [float(v) for v in surf.Ka],
        "Ka_convention": "S = Ka x [m/s], x = thesis states x1..x8 (SI), Ka[7] = 1",
        "eta": eta,
        "boundary_layer": phi,
        "reaching_law": "u = -(Ka B)^-1 (Ka A x_hat + eta sat(S/boundary_layer))",
        "deltas": list(deltas),
        "road_velocity_max": peak_factor * v_rms,
        "sliding_poles": [[float(z.real), float(z.imag)] for z in surf.sliding_poles],
        "params": params_name,
        "params_values": params.to_dict(),
        "coupling": coupling,
        "speed_kmh": speed_mps * 3.6,
        "road": spec.canonical(),
        "constraints": {"note": "none imposed by the synthesis (Section 5.4); checked in simulation"},
        "solver": {"riccati": "scipy.linalg.solve_continuous_are (Eq 5.33)", "residual": surf.riccati_residual()},
        "command": command,
        "halfcar_mj": __version__,
        "versions": library_versions(),  # the libraries that made these numbers
    }
