"""PID control of the sprung mass acceleration (thesis Section 5.1), re-examined.

The thesis closes u = −C(s)·SMA (SMA = z̈_s, u the total rear motor force) with the PID of
Eq 5.1, C(s) = K_p + K_i/s + K_d·s/(τ_d·s + 1) (printed "τ_d + 1"), draws the root loci of
G_P, G_P/s and G_D (Figures 5.2–5.4) and concludes that PID is "not a sufficient control
method". This module rebuilds the loci and tests the claim on a (K_p, K_i, K_d) grid of
both signs, exactly in state space. Units: K_p [kg], K_i [N·s/m], K_d [N·s³/m], τ_d [s].

Three facts of G_P(s) = c(sI − A)⁻¹B + d decide the answer; the code computes each:

* **Feedthrough** d = 1/M_s > 0: a static gain closes an algebraic loop,
  A − B k c/(1 + k d), ill-posed at k·d = −1 and fragile for 1 + k·d < 0 (any actuator
  lag adds a right-half-plane pole; :attr:`StabilityMap.lag_robust`).
* **Double zero at the origin** (G_P = s²·H(s)): with K_i ≠ 0 one closed-loop pole sits
  exactly at s = 0. The integral of SMA is v·x + const (v = c A⁻¹ = e_8), so K_i on SMA
  is a skyhook damper on the sprung velocity plus a conserved, uncontrollable mode;
  :func:`stability_map` removes that pole analytically (:attr:`StabilityMap.origin_pole`).
* **Zeros on the imaginary axis** (s = 0 and ±j√(k_t/m_u)): G_P is biproper, so high
  gain drives the branches onto them, and the side a branch arrives from decides
  whether P control can stabilise.

:func:`pid_claim` evaluates the claim per coupling and builds its ``reason`` from the
numbers (``coupling="physical"``: the open loop is stable, the claim is false;
``"thesis"``: no P gain stabilises, a large enough K_i does).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from halfcar_mj import atomic
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.params import VehicleParams
from linear_design.analysis import match_poles, pade_road_model
from linear_design.plant import COUPLINGS, Plant, check_coupling, plant as build_plant

__all__ = [
    "DEFAULT_TAU_D",
    "DEFAULT_PADE_ORDER",
    "default_gain_grid",
    "sma_transfer_functions",
    "RootLocus",
    "root_locus_data",
    "plot_root_loci",
    "StabilityMap",
    "stability_map",
    "PidClaim",
    "pid_claim",
]

#: Derivative filter time constant [s]: corner at 1000 rad/s, 15 times above wheel hop
#: (≈ 66 rad/s), so in the plant's band it is the ideal K_d·s of Eq 5.2, loop proper. Its
#: feedthrough K_d/τ_d (1000 N/(m/s²) for K_d = 1 N·s³/m) makes the map depend on τ_d.
DEFAULT_TAU_D = 1e-3

#: Padé order for the rear-wheel delay τ = (a + b)/V_x ≈ 0.243 s in G_D: the phase of
#: e^{−sτ} to a few degrees up to ωτ ≈ 6 (≈ 4 Hz at 40 km/h). Its zeros mirror its poles
#: in the right half-plane: G_D locus branches ending there belong to the delay model.
DEFAULT_PADE_ORDER = 6

Which = Literal["plant", "disturbance", "plant_integral"]
WHICH: tuple[str, ...] = ("plant", "disturbance", "plant_integral")

# |Re z| <= _AXIS_RTOL·(1 + |z|) counts as on the imaginary axis: solver noise is ~1e-14 at
# the origin and ~1e-12 at ±62.55j, far below 1e-6, itself far below physical damping.
_AXIS_RTOL = 1e-6


def default_gain_grid() -> np.ndarray:
    """Gains of both signs over five decades plus zero: ±[1, 10, …, 1e5] ∪ {0}, sorted,
    shape (13,). The sign that helps is not obvious (a positive gain in u = −C·SMA resists
    acceleration), so both are searched.
    """
    pos = np.logspace(0, 5, 6)
    return np.concatenate([-pos[::-1], [0.0], pos])


# --------------------------------------------------------------------------- helpers
@dataclass(frozen=True)
class _SmaLoop:
    """The SISO path u → SMA: ẋ = A x + b u, SMA = c·x + d·u."""

    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: float
    # v with v·A = c when G_P(0) = d − v·b = 0: then ∫SMA dt = v·x + const exactly.
    v: np.ndarray | None


def _sma_loop(plant: Plant) -> _SmaLoop:
    A = np.asarray(plant.A, float)
    b = np.asarray(plant.B, float)[:, 0]
    c, d = plant.output("sma")
    v: np.ndarray | None
    try:
        v = np.linalg.solve(A.T, c)
    except np.linalg.LinAlgError:
        v = None
    # G_P(0) = d − c A⁻¹ b; relative to d so the test is scale-free.
    if v is not None and abs(d - v @ b) > 1e-9 * max(abs(d), 1e-300):
        v = None
    return _SmaLoop(A=A, b=b, c=c, d=float(d), v=v)


def _check_gains(name: str, values: object) -> np.ndarray:
    try:
        arr = None if isinstance(values, str) else np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise InputError(name, values, "a non-empty 1-D sequence of finite numbers")
    return arr


def _check_which(which: str) -> str:
    if which not in WHICH:
        raise InputError("which", which, f"one of {list(WHICH)}")
    return which


def _static_loop_poles(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float, gains: np.ndarray) -> np.ndarray:
    """Poles of a SISO loop closed by u = −k·y, exactly: eig(A − B k C/(1 + k D)).

    Returns
    -------
    ndarray, shape (ng, n), complex
        NaN rows where 1 + k·D = 0 (ill-posed algebraic loop).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(-1)
    C = np.asarray(C, float).reshape(-1)
    k = np.asarray(gains, float)
    h = 1.0 + k * D
    ok = np.abs(h) > 1e-12
    scale = np.where(ok, k / np.where(ok, h, 1.0), 0.0)
    M = A[None] - scale[:, None, None] * np.outer(B, C)[None]
    ev = np.linalg.eigvals(M).astype(complex)
    ev[~ok] = np.nan
    return ev


def _sort_branches(ev: np.ndarray) -> np.ndarray:
    """Reorder each row so column j follows one continuous branch of the locus."""
    out = ev.copy()
    prev = None
    for i in range(out.shape[0]):
        if np.any(~np.isfinite(out[i])):
            continue
        if prev is not None:
            out[i] = match_poles(out[i], prev)
        prev = out[i]
    return out


def _sma_zeros(loop: _SmaLoop) -> np.ndarray:
    """Zeros of G_P. With d ≠ 0 they are exactly eig(A − b c/d): the poles of the
    inverse system, where an input can hold SMA ≡ 0."""
    import control

    if loop.d != 0.0:
        z = np.linalg.eigvals(loop.A - np.outer(loop.b, loop.c) / loop.d)
    else:  # pragma: no cover - SMA always has feedthrough in this plant
        z = control.zeros(control.ss(loop.A, loop.b[:, None], loop.c[None, :], [[0.0]]))
    z = np.asarray(z, complex)
    return z[np.lexsort((z.imag, z.real))]


# --------------------------------------------------------------- transfer functions
def sma_transfer_functions(
    plant: Plant,
    *,
    delay: Literal["pade", "none"] = "pade",
    pade_order: int = DEFAULT_PADE_ORDER,
) -> tuple[control.StateSpace, control.StateSpace]:
    """G_P (Eq 5.4) and G_D (Eq 5.5): force and road velocity to SMA, in state space (an
    8th-order polynomial would lose digits).

    Parameters
    ----------
    plant : Plant
        Normally the active plant (c_r = ``c_r_active``).
    delay : {"pade", "none"}, keyword-only
        ``"pade"``: one input ż0f [m/s], the rear's delay (a + b)/V_x by a Padé approximant
        of order ``pade_order`` >= 1 (states after x1..x8,
        :func:`linear_design.analysis.pade_road_model`). ``"none"``: inputs [ż0f, ż0r] [m/s].

    Returns
    -------
    G_P, G_D : control.StateSpace
        u [N] → SMA [m/s²], 8 states, D = 1/M_s; road velocity [m/s] → SMA [m/s²], D = 0.
    """
    import control

    loop = _sma_loop(plant)
    G_P = control.ss(loop.A, loop.b[:, None], loop.c[None, :], [[loop.d]])
    if delay == "pade":
        A_aug, G_aug = pade_road_model(plant, pade_order)
        c_aug = np.concatenate([loop.c, np.zeros(A_aug.shape[0] - loop.c.size)])
        G_D = control.ss(A_aug, G_aug, c_aug[None, :], [[0.0]])
    elif delay == "none":
        G_D = control.ss(loop.A, np.asarray(plant.G, float), loop.c[None, :], np.zeros((1, 2)))
    else:
        raise InputError("delay", delay, "one of ['pade', 'none']")
    return G_P, G_D


# ---------------------------------------------------------------------- root loci
@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles of 1 + k·L(s) = 0 (loop u = −k·y) over a range of gains.

    Attributes
    ----------
    which : {"plant", "disturbance", "plant_integral"}
        L = G_P (Figure 5.3), G_D with the Padé rear delay (Figure 5.2), or G_P/s
        (Figure 5.4: k is then K_i of a pure integral controller).
    gains : ndarray, shape (ng,)
        k [N/(m/s²)] for "plant", [N/(m/s)] for "plant_integral", [(m/s)/(m/s²)] for
        "disturbance".
    poles : ndarray, shape (ng, n), complex
        Closed-loop poles [1/s], column j one branch; NaN rows where 1 + k·d = 0 (ill-posed).
    open_loop_poles, open_loop_zeros : ndarray, complex
        Of L [1/s]. For "plant_integral" the integrator's pole at 0 is included, and the
        loci keep a pole at 0 for every k (it cancels a zero of G_P at the origin).
    system : control.StateSpace
        The realisation of L used.
    """

    which: str
    gains: np.ndarray
    poles: np.ndarray
    open_loop_poles: np.ndarray
    open_loop_zeros: np.ndarray
    system: control.StateSpace = field(repr=False)


def _loop_system(plant: Plant, which: str, pade_order: int) -> control.StateSpace:
    import control

    loop = _sma_loop(plant)
    if which == "plant":
        return control.ss(loop.A, loop.b[:, None], loop.c[None, :], [[loop.d]])
    if which == "disturbance":
        return sma_transfer_functions(plant, delay="pade", pade_order=pade_order)[1]
    # G_P/s, integrator as a state (ξ̇ = c x + d u): strictly proper, the integrator pole kept.
    n = loop.A.shape[0]
    Ai = np.zeros((n + 1, n + 1))
    Ai[:n, :n] = loop.A
    Ai[n, :n] = loop.c
    Bi = np.concatenate([loop.b, [loop.d]])[:, None]
    Ci = np.zeros((1, n + 1))
    Ci[0, n] = 1.0
    return control.ss(Ai, Bi, Ci, [[0.0]])


def root_locus_data(
    plant: Plant,
    *,
    which: Which = "plant",
    gains: np.ndarray | None = None,
    pade_order: int = DEFAULT_PADE_ORDER,
) -> RootLocus:
    """Closed-loop pole loci of the negative-feedback loop u = −k·y (Figures 5.2–5.4).

    Eigenvalues of the exactly closed loop A − B k C/(1 + k D), feedthrough included (they
    agree with ``control.root_locus_map`` where its polynomials are accurate).

    Parameters
    ----------
    plant : Plant
    which : {"plant", "disturbance", "plant_integral"}, keyword-only
        L = G_P, G_D (Padé rear delay) or G_P/s.
    gains : ndarray, shape (ng,), optional, keyword-only
        Gains k, finite. Default: 0 and 500 log-spaced values over [1e-3, 1e7].
    pade_order : int, keyword-only
        Padé order of the rear delay for ``which="disturbance"``.
    """
    import control

    _check_which(which)
    k = (
        np.concatenate([[0.0], np.logspace(-3, 7, 500)])
        if gains is None
        else _check_gains("gains", gains)
    )
    sys = _loop_system(plant, which, pade_order)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    ev = _static_loop_poles(A, B, C, float(D[0, 0]), k)
    if which == "plant":
        zeros = _sma_zeros(_sma_loop(plant))
    else:
        zeros = np.asarray(control.zeros(sys), complex)
    return RootLocus(
        which=which,
        gains=k,
        poles=_sort_branches(ev),
        open_loop_poles=np.linalg.eigvals(A).astype(complex),
        open_loop_zeros=zeros,
        system=sys,
    )


_TITLES = {
    "disturbance": "G_D: road velocity → SMA (cf. Fig 5.2)",
    "plant": "G_P: force → SMA (cf. Fig 5.3)",
    "plant_integral": "G_P/s: with integral term (cf. Fig 5.4)",
}


def plot_root_loci(
    plant: Plant,
    path: str | os.PathLike[str],
    *,
    gains: np.ndarray | None = None,
    pade_order: int = DEFAULT_PADE_ORDER,
    xlim: tuple[float, float] = (-20.0, 10.0),
    ylim: tuple[float, float] = (-80.0, 80.0),
) -> Path:
    """Write the three root loci of Figures 5.2–5.4 side by side as a PNG at ``path``
    (atomically; returns it).

    Open-loop poles ×, zeros ○, k > 0 only (the thesis' loci), in the window ``xlim``,
    ``ylim`` [1/s] that shows the body and wheel-hop modes. ``gains`` and ``pade_order`` as
    for :func:`root_locus_data`.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out = Path(path)
    fig = Figure(figsize=(15, 5.2), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    for ax, which in zip(axes, ("disturbance", "plant", "plant_integral")):
        rl = root_locus_data(plant, which=which, gains=gains, pade_order=pade_order)
        for j in range(rl.poles.shape[1]):
            ax.plot(rl.poles[:, j].real, rl.poles[:, j].imag, lw=1.0)
        ax.plot(rl.open_loop_poles.real, rl.open_loop_poles.imag, "kx", ms=7, label="open-loop poles")
        ax.plot(rl.open_loop_zeros.real, rl.open_loop_zeros.imag, "ko", mfc="none", ms=7, label="zeros")
        ax.axvline(0.0, color="0.4", lw=0.8, ls="--")
        ax.axhline(0.0, color="0.8", lw=0.6)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_title(_TITLES[which], fontsize=10)
        ax.set_xlabel("Re s [1/s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("Im s [rad/s]")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"Root loci, u = −k·SMA, k ≥ 0: coupling={plant.coupling}, V = {plant.speed_mps:.3g} m/s, "
        f"c_r = {plant.c_r:g} N·s/m"
    )
    with atomic.staged_file(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return out


# ------------------------------------------------------------------ stability map
@dataclass(frozen=True)
class StabilityMap:
    """Closed-loop stability of u = −C(s)·SMA over a (K_p, K_i, K_d) grid.

    Attributes
    ----------
    kp, ki, kd : ndarray, shapes (nkp,), (nki,), (nkd,)
        [N/(m/s²)], [N/(m/s)], [N/(m/s³)].
    tau_d, margin : float
        Derivative filter time constant [s]; a pole is stable when Re < −margin [1/s].
    max_real_part : ndarray, shape (nkp, nki, nkd)
        Largest real part of the closed-loop poles but the fixed one at s = 0 [1/s]; +inf
        where the loop is ill-posed (1 + d·D_c = 0).
    stable, asymptotically_stable, origin_pole, lag_robust : ndarray of bool, shape (nkp, nki, nkd)
        ``max_real_part < −margin`` (at K = 0: the open loop's stability); and no fixed
        origin pole; K_i ≠ 0 while G_P(0) = 0 (an exact, gain-independent pole at s = 0);
        1 + d·D_c > 0 (D_c = K_p + K_d/τ_d), else any actuator lag adds a RHP pole.
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    tau_d: float
    margin: float
    max_real_part: np.ndarray
    stable: np.ndarray
    asymptotically_stable: np.ndarray
    origin_pole: np.ndarray
    lag_robust: np.ndarray

    def index(self, kp: float, ki: float, kd: float) -> tuple[int, int, int]:
        """Grid index of a gain triple present in the grid (exact match)."""
        try:
            return (
                int(np.flatnonzero(self.kp == kp)[0]),
                int(np.flatnonzero(self.ki == ki)[0]),
                int(np.flatnonzero(self.kd == kd)[0]),
            )
        except IndexError:
            raise InputError("gain", (kp, ki, kd), "a (kp, ki, kd) triple on the map's grid") from None


def _pid_poles(
    loop: _SmaLoop, kp: np.ndarray, ki: np.ndarray, kd: np.ndarray, tau_d: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop poles of u = −C(s)·SMA for flat arrays of gains, exactly.

    The controller has only the states its gains need (ξ̇ = SMA for K_i, ḟ = −f/τ_d + SMA
    for K_d, since K_d s/(τ_d s + 1) = K_d/τ_d − (K_d/τ_d²)/(s + 1/τ_d)); the algebraic loop
    is solved with h = 1 + d·D_c. When G_P(0) = 0 the integrator is replaced by ξ = v·x, which
    removes the fixed pole at 0 (module doc). Returns poles (shape (N,), object: each loop's
    poles, the origin pole excluded), h and origin (bool), shape (N,).
    """
    N = kp.size
    A, b, c, d, v = loop.A, loop.b, loop.c, loop.d, loop.v
    n = A.shape[0]
    has_i, has_f = ki != 0.0, kd != 0.0
    reduce_int = v is not None
    Dc = kp + kd / tau_d
    h = 1.0 + d * Dc
    origin = has_i & reduce_int
    out = np.empty(N, dtype=object)
    for with_i in (False, True):
        for with_f in (False, True):
            sel = (has_i == with_i) & (has_f == with_f) & (np.abs(h) > 1e-12)
            if not np.any(sel):
                continue
            hs, kis, kds = h[sel], ki[sel], kd[sel]
            Kx = -(Dc[sel] / hs)[:, None] * c[None, :]
            zstates: list[tuple[np.ndarray, float]] = []  # (Kz column, Ac diagonal)
            if with_i:
                if reduce_int:
                    Kx = Kx - (kis / hs)[:, None] * v[None, :]
                else:
                    zstates.append((-kis / hs, 0.0))
            if with_f:
                zstates.append(((kds / tau_d**2) / hs, -1.0 / tau_d))
            m = n + len(zstates)
            M = np.zeros((sel.sum(), m, m))
            M[:, :n, :n] = A[None] + b[None, :, None] * Kx[:, None, :]
            y_x = c[None, :] + d * Kx  # SMA in terms of x, per loop
            for a_idx, (Kz, ac) in enumerate(zstates):
                col = n + a_idx
                M[:, :n, col] = b[None, :] * Kz[:, None]
                M[:, col, :n] = y_x
                for b_idx, (Kz2, _) in enumerate(zstates):
                    M[:, col, n + b_idx] = d * Kz2
                M[:, col, col] += ac
            ev = np.linalg.eigvals(M)
            for dst, row in zip(np.flatnonzero(sel), ev):
                out[dst] = row
    for i in range(N):
        if out[i] is None:
            out[i] = np.full(n, np.nan + 0j)
    return out, h, origin


def stability_map(
    plant: Plant,
    kp: np.ndarray | None = None,
    ki: np.ndarray | None = None,
    kd: np.ndarray | None = None,
    *,
    tau_d: float = DEFAULT_TAU_D,
    margin: float = 1e-6,
) -> StabilityMap:
    """Exact closed-loop stability of the PID of Eq 5.1 on SMA over a gain grid.

    Parameters
    ----------
    plant : Plant
    kp, ki, kd : ndarray, shape (nkp,), (nki,), (nkd,), optional
        Gain values [N/(m/s²)], [N/(m/s)], [N/(m/s³)]; default :func:`default_gain_grid`.
    tau_d, margin : float, keyword-only
        Derivative filter time constant > 0 [s] (default :data:`DEFAULT_TAU_D`); stability
        margin >= 0 [1/s]: the loops' eigenvalues are accurate to ~1e-10 1/s, so 1e-6
        separates "decays" from "numerically on the axis".

    Returns
    -------
    StabilityMap
    """
    tau = check_range("tau_d", tau_d, 0.0, 10.0, low_inclusive=False, unit="s")
    mg = check_range("margin", margin, 0.0, 1e3, unit="1/s")
    grids = [
        default_gain_grid() if g is None else _check_gains(name, g)
        for name, g in (("kp", kp), ("ki", ki), ("kd", kd))
    ]
    KP, KI, KD = np.meshgrid(*grids, indexing="ij")
    loop = _sma_loop(plant)
    poles, h, origin = _pid_poles(loop, KP.ravel(), KI.ravel(), KD.ravel(), tau)
    max_re = np.array([np.max(p.real) if np.all(np.isfinite(p)) else np.inf for p in poles])
    shape = KP.shape
    max_re = max_re.reshape(shape)
    origin = origin.reshape(shape)
    stable = max_re < -mg
    return StabilityMap(
        kp=grids[0],
        ki=grids[1],
        kd=grids[2],
        tau_d=tau,
        margin=mg,
        max_real_part=max_re,
        stable=stable,
        asymptotically_stable=stable & ~origin,
        origin_pole=origin,
        lag_robust=(h > 0).reshape(shape),
    )


# ------------------------------------------------------------------- the claim
@dataclass(frozen=True)
class PidClaim:
    """The thesis' Section 5.1 claim evaluated for one coupling.

    "Stabilising": :attr:`StabilityMap.stable` (every pole but an integral loop's fixed
    origin pole has Re < −margin) *and* ``lag_robust`` (1 + d·D_c > 0).

    Attributes
    ----------
    coupling, speed_mps, tau_d : str, float [m/s], float [s]
    open_loop_stable, open_loop_max_real_part : bool, float [1/s]
    unstable_poles, zeros, rhp_zeros, axis_zeros : tuple of complex
        Open-loop poles with Re >= 0, all zeros of G_P (by real part), those in the open
        right half-plane, those on the imaginary axis (|Re| <= 1e-6·(1 + |z|)) [1/s].
    p_stabilises, p_scan_gains, p_best_gain, p_best_max_real_part : bool, int, float, float
        Whether a static gain of a dense scan of both signs (``p_scan_gains`` gains: 0 and
        ±400 log-spaced over [1e-1, 1e7]) stabilises; the scan's best gain and its max Re.
    p_rightmost_pole_at_max_gain : complex
        Rightmost closed-loop pole at the largest positive scan gain [1/s].
    pi_stabilises, pid_stabilises : bool
        Some grid point with K_d = 0 (P or PI), or any grid point, stabilises.
    family_counts : dict
        ``{"P"|"PI"|"PD"|"PID": (n_stabilising, n_points)}``.
    stabilising_fraction, asymptotic_fraction : float
        Fraction of the grid stabilising, and stabilising without a fixed origin pole.
    example_gain, example_max_real_part : (float, float, float) or None, float or None
        The stabilising grid point with the least max real part.
    claim_p_holds, claim_pi_holds, claim_pid_holds : bool
        No stabilising P gain; no stabilising PI point (K_i ≠ 0, K_d = 0); none at all.
    reason, stability : str, StabilityMap
        The explanation, built from the numbers above; the map.
    """

    coupling: str
    speed_mps: float
    tau_d: float
    open_loop_stable: bool
    open_loop_max_real_part: float
    unstable_poles: tuple[complex, ...]
    zeros: tuple[complex, ...]
    rhp_zeros: tuple[complex, ...]
    axis_zeros: tuple[complex, ...]
    p_stabilises: bool
    p_scan_gains: int
    p_best_gain: float
    p_best_max_real_part: float
    p_rightmost_pole_at_max_gain: complex
    pi_stabilises: bool
    pid_stabilises: bool
    family_counts: dict[str, tuple[int, int]]
    stabilising_fraction: float
    asymptotic_fraction: float
    example_gain: tuple[float, float, float] | None
    example_max_real_part: float | None
    claim_p_holds: bool
    claim_pi_holds: bool
    claim_pid_holds: bool
    reason: str
    stability: StabilityMap = field(repr=False)


def _fmt_c(z: complex) -> str:
    if abs(z.imag) < 1e-9 * (1 + abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{z.imag:+.4g}j"


def _fmt_set(zs: tuple[complex, ...]) -> str:
    """Conjugate pairs once, as a ± b j; values near zero shown as 0."""
    parts: list[str] = []
    seen: list[complex] = []
    for z in zs:
        z = complex(0.0 if abs(z.real) < 1e-9 else z.real, 0.0 if abs(z.imag) < 1e-9 else z.imag)
        if any(abs(z - s) < 1e-6 * (1 + abs(z)) for s in seen):
            continue
        seen.extend([z, z.conjugate()])
        if z.imag != 0:
            parts.append(f"{z.real:.4g}±{abs(z.imag):.4g}j")
        else:
            mult = sum(1 for w in zs if abs(w) < 1e-6) if z == 0 else 1
            parts.append("0 (×%d)" % mult if z == 0 and mult > 1 else f"{z.real:.4g}")
    return ", ".join(parts) if parts else "none"


def _claim_one(P: Plant, smap: StabilityMap) -> PidClaim:
    loop = _sma_loop(P)
    ol = np.linalg.eigvals(loop.A)
    ol_max = float(np.max(ol.real))
    unstable = tuple(complex(z) for z in ol[ol.real >= 0])
    zeros = _sma_zeros(loop)
    tol = _AXIS_RTOL * (1.0 + np.abs(zeros))
    rhp = tuple(complex(z) for z in zeros[zeros.real > tol])
    axis = tuple(complex(z) for z in zeros[np.abs(zeros.real) <= tol])

    # Dense static-gain scan (the P root locus of both signs), exact state space.
    pos = np.logspace(-1, 7, 400)
    ks = np.concatenate([-pos[::-1], [0.0], pos])
    ev = _static_loop_poles(loop.A, loop.b, loop.c, loop.d, ks)
    h = 1.0 + ks * loop.d
    mr = np.where(np.all(np.isfinite(ev), axis=1), np.max(ev.real, axis=1), np.inf)
    p_ok = (mr < -smap.margin) & (h > 0)
    ib = int(np.argmin(mr))
    last = ev[-1]
    rightmost = complex(last[np.argmax(last.real)])

    good = smap.stable & smap.lag_robust
    KI0 = (smap.ki == 0.0)[None, :, None]
    KD0 = (smap.kd == 0.0)[None, None, :]
    fam_masks = {
        "P": KI0 & KD0,
        "PI": ~KI0 & KD0,
        "PD": KI0 & ~KD0,
        "PID": ~KI0 & ~KD0,
    }
    counts: dict[str, tuple[int, int]] = {}
    for name, m in fam_masks.items():
        mm = np.broadcast_to(m, good.shape)
        counts[name] = (int(np.sum(good & mm)), int(np.sum(mm)))
    p_grid = counts["P"][0] > 0
    p_stab = bool(np.any(p_ok)) or p_grid
    pi_stab = counts["P"][0] + counts["PI"][0] > 0
    pid_stab = bool(np.any(good))
    claim_pi = counts["PI"][0] == 0

    example = None
    example_re = None
    if pid_stab:
        KP, KI, KD = np.meshgrid(smap.kp, smap.ki, smap.kd, indexing="ij")
        score = np.where(good, smap.max_real_part, np.inf)
        # Least max real part; ties (within 1e-9) broken by the smallest gains.
        best = np.min(score)
        cand = np.flatnonzero(np.abs(score.ravel() - best) <= 1e-9 * (1 + abs(best)))
        norm = (np.abs(KP) + np.abs(KI) + np.abs(KD)).ravel()[cand]
        j = cand[np.argmin(norm)]
        example = (float(KP.ravel()[j]), float(KI.ravel()[j]), float(KD.ravel()[j]))
        example_re = float(score.ravel()[j])

    frac = float(np.mean(good))
    frac_asym = float(np.mean(good & ~smap.origin_pole))

    # ---- the reason, from the numbers
    s: list[str] = []
    if ol_max < 0:
        s.append(
            f"Open loop stable (max Re {ol_max:.3g} 1/s): K = 0 and small gains keep it stable, "
            "so the claim that no P or PI gain stabilises is false for this coupling."
        )
    else:
        s.append(f"Open loop unstable: poles {_fmt_set(unstable)} 1/s.")
    s.append(
        f"G_P zeros in the open RHP: {_fmt_set(rhp)}; on the imaginary axis: {_fmt_set(axis)}."
    )
    if p_stab:
        s.append(
            f"P control: {int(np.sum(p_ok))} of {ks.size} scanned gains stabilise "
            f"(best K_p = {ks[ib]:.3g} N/(m/s²), max Re {mr[ib]:.3g} 1/s)."
        )
    else:
        nearest = complex(zeros[np.argmin(np.abs(zeros - rightmost))])
        on_axis = any(abs(nearest - z) < 1e-12 for z in axis)
        rhp_txt = (
            f" The RHP zeros {_fmt_set(rhp)} attract branches at high gain."
            if rhp
            else " G_P has no RHP zero to blame."
        )
        ax_txt = (
            " G_P is biproper, so at high gain every closed-loop pole tends to a zero of G_P; "
            f"at K_p = {ks[-1]:.3g} the rightmost pole is {_fmt_c(rightmost)}, next to the zero at "
            f"{_fmt_set((nearest,))} on the imaginary axis, which it approaches from the right."
            if on_axis and rightmost.real > 0
            else ""
        )
        s.append(
            f"P control: none of {ks.size} gains in ±[1e-1, 1e7] N/(m/s²) stabilises (least max Re "
            f"{mr[ib]:.3g} 1/s at K_p = {ks[ib]:.3g}); the claim holds for P."
            + rhp_txt + ax_txt
        )
    n_pi, tot_pi = counts["PI"]
    if claim_pi:
        s.append(f"With the integral term no PI grid point (0 of {tot_pi}) stabilises: the claim holds for PI.")
    else:
        v = loop.v
        sky = ""
        if v is not None and np.argmax(np.abs(v)) == 7 and np.allclose(v, np.eye(8)[7], atol=1e-9):
            sky = (
                " The integral of SMA is the sprung velocity x8, so K_i acts as a skyhook damper "
                "of K_i N·s/m."
            )
        s.append(
            f"With the integral term {n_pi} of {tot_pi} PI grid points have every pole but the fixed "
            f"one at s = 0 at Re < -{smap.margin:g} 1/s, so the claim fails for PI.{sky}"
        )
    if pid_stab:
        s.append(
            f"Stabilising fraction of the (K_p, K_i, K_d) grid: {frac:.3g} "
            f"(P {counts['P'][0]}/{counts['P'][1]}, PI {n_pi}/{tot_pi}, PD {counts['PD'][0]}/{counts['PD'][1]}, "
            f"PID {counts['PID'][0]}/{counts['PID'][1]}); example (K_p, K_i, K_d) = "
            f"({example[0]:.3g}, {example[1]:.3g}, {example[2]:.3g}) with max Re {example_re:.3g} 1/s."
        )
    else:
        s.append(f"No point of the {good.size}-point (K_p, K_i, K_d) grid stabilises: the conclusion holds on this grid.")
    if loop.v is not None and (counts["PI"][0] + counts["PID"][0]) > 0:
        s.append(
            "G_P(0) = 0, so every loop with K_i ≠ 0 keeps a fixed, uncontrollable pole at s = 0: "
            f"those are marginally stable only (asymptotically stable fraction {frac_asym:.3g})."
        )
    return PidClaim(
        coupling=P.coupling,
        speed_mps=P.speed_mps,
        tau_d=smap.tau_d,
        open_loop_stable=bool(ol_max < 0),
        open_loop_max_real_part=ol_max,
        unstable_poles=unstable,
        zeros=tuple(complex(z) for z in zeros),
        rhp_zeros=rhp,
        axis_zeros=axis,
        p_stabilises=p_stab,
        p_scan_gains=int(ks.size),
        p_best_gain=float(ks[ib]),
        p_best_max_real_part=float(mr[ib]),
        p_rightmost_pole_at_max_gain=rightmost,
        pi_stabilises=pi_stab,
        pid_stabilises=pid_stab,
        family_counts=counts,
        stabilising_fraction=frac,
        asymptotic_fraction=frac_asym,
        example_gain=example,
        example_max_real_part=example_re,
        claim_p_holds=not p_stab,
        claim_pi_holds=claim_pi,
        claim_pid_holds=not pid_stab,
        reason=" ".join(s),
        stability=smap,
    )


def pid_claim(
    params: VehicleParams,
    *,
    speed_mps: float = 40 / 3.6,
    couplings: tuple[str, ...] = COUPLINGS,
    kp: np.ndarray | None = None,
    ki: np.ndarray | None = None,
    kd: np.ndarray | None = None,
    tau_d: float = DEFAULT_TAU_D,
) -> dict[str, PidClaim]:
    """Evaluate Section 5.1's "not stabilizable with P, PI (or PID)" on the active plant.

    For each coupling: the active plant (c_r = ``c_r_active``), the PID map of
    :func:`stability_map` on the grid and a dense scan of static gains.

    Parameters
    ----------
    params : VehicleParams
    speed_mps, tau_d : float, keyword-only
        Forward speed > 0 [m/s]; derivative filter time constant [s].
    couplings : tuple of str, keyword-only
        Subset of ("physical", "thesis").
    kp, ki, kd : ndarray, optional, keyword-only
        Grids; default :func:`default_gain_grid`.

    Returns
    -------
    dict
        coupling → :class:`PidClaim`.
    """
    if isinstance(couplings, str) or not couplings:
        raise InputError("couplings", couplings, f"a non-empty tuple of {list(COUPLINGS)}")
    out: dict[str, PidClaim] = {}
    for coupling in couplings:
        check_coupling(coupling)
        P = build_plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
        smap = stability_map(P, kp, ki, kd, tau_d=tau_d)
        out[coupling] = _claim_one(P, smap)
    return out
