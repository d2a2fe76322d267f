"""The loop a real car closes, as a design plant, and what linear feedback can buy in it.

The 8-state half car (Eq 2.9) knows nothing of what stands between a controller and the
car: the motor's lag, the sensors' anti-aliasing filter and latency, the accelerometers'
and gyro's bias. This module puts them in the design model, at the physics step where
the car's sensor chain runs them (:func:`halfcar_mj.sensors.chain_step`), then lifts
that model to the controller's tick (Åström & Wittenmark, *Computer-Controlled Systems*,
sampling with delay), so a Kalman filter and an LQ gain designed on it see the loop the
car has. State at a tick t_k, before the sample of t_k enters the filter::

    X = [x (8, Eq 2.5), f (motor force) | z (filter, 2 a channel) | line (d a channel) | b (bias)]

* ``f``: ḟ = (u − f)/τ (``motor_time_constant``); with τ = 0, f is the force of the last
  physics step (the reading at t_k sees u_{k−1}: the loop samples before it commands).
* ``z``: the second-order Butterworth of ``sensor_filter_cutoff`` at the physics rate, on
  the chained channels (the first three); ``line``: ``sensor_latency`` in physics steps.
* ``b``: the turn-on bias (prior σ² from ``sensor_acc_bias``, ``sensor_gyro_bias``) and
  its random walk at the tick.

The motors' force–velocity envelope is not in the model: around zero force it does not
bind, so its linearisation is the unconstrained motor. The road (``road``) is the Kalman
filter's, each wheel's road velocity white with intensity ``q`` (``"independent"``: the
wheelbase correlation left out), or the road the car drives (``"wheelbase"``): the front
wheel's road velocity white, the rear's the same a wheelbase later, the delay as cascaded
Padé sections (:func:`linear_design.frontier.delay_model`) whose states join the vehicle's.
On that road the filter estimates the front road's recent past from the readings and the
LQ gain feeds it forward: the loop's frontier on the road it drives.

:func:`lq_gain` is the sampled LQ design on the vehicle and motor (the cost integrated
over the tick, Van Loan 1978); :func:`loop_rms` the closed loop of this plant, its Kalman
filter and that gain, by one discrete Lyapunov equation: the stationary RMS the loop can
reach. :func:`loop_frontier` reads it at the study's constraints, which makes it the loop's
LQ frontier (:mod:`linear_design.frontier` is the one without the loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from halfcar_mj.errors import InputError
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.sensors import TABLE_3_1, SensorImperfections, SensorNoise, chain_design
from halfcar_mj.timing import PHYSICS_DT_S
from linear_design.frontier import OUTPUTS, SIGMA_FORCE, delay_model, output_map
from linear_design.kalman import van_loan
from linear_design.plant import Plant, plant as make_plant

__all__ = ["LoopPlant", "loop_plant", "ROADS", "LOOP_PADE_ORDER", "lq_gain", "loop_rms", "passive_rms", "LoopPoint", "loop_frontier",
           "CHAINED"]

#: Channels of y that pass the sensor chain (filter, latency, bias): z̈_r, θ̇, z̈_s.
CHAINED = 3


@dataclass(frozen=True, eq=False)
class LoopPlant:
    """The loop's design plant at the controller's tick (module doc).

    Attributes
    ----------
    Phi, Gam : ndarray, shapes (n, n), (n,)
        X_{k+1} = Φ X_k + Γ u_k, u_k the total command [N] held over the tick.
    Qd : ndarray, shape (n, n)
        Process noise over a tick: the road velocity's and the bias walk's.
    C : ndarray, shape (m, n)
        The reading y_k = C X_k + e_k (no feedthrough: the reading is taken before u_k).
    R : ndarray, shape (m, m)
        White noise and quantisation of the readings.
    P_prior, L : ndarray, shapes (n, n), (n, m)
        The steady-state filter: its prior covariance and its measurement update's gain.
    P0 : ndarray, shape (n, n)
        The filter's prior: the steady-state prior with the turn-on bias' variance added.
    n_control : int
        The states the cost and the LQ gain see: the vehicle's 8, with a lag the motor's
        force, and on the ``wheelbase`` road the delay's states (fed forward: preview).
    n_bias : int
        The bias states, last (0 for sensors without bias).
    n_road : int
        The wheelbase delay's states, the last of the ``n_control`` (0 on the independent road).
    cost : ndarray, shape (5, n_control + 1, n_control + 1)
        Over a tick, ∫ ξᵀ Q_i ξ dt of each of :data:`~linear_design.frontier.OUTPUTS` and of
        the command, ξ = [vehicle and motor states; u] at the tick's start (no noise).
    plant : Plant
        The vehicle's linear model (active rear damper).
    dt, physics_dt, q : float
        The tick and the physics step [s]; the road-velocity intensity [m²/s].
    delay_steps : int
    """

    Phi: np.ndarray
    Gam: np.ndarray
    Qd: np.ndarray
    C: np.ndarray
    R: np.ndarray
    P_prior: np.ndarray
    L: np.ndarray
    P0: np.ndarray
    n_control: int
    n_bias: int
    cost: np.ndarray
    plant: Plant = field(repr=False)
    dt: float
    physics_dt: float
    q: float
    delay_steps: int
    n_road: int = 0

    @property
    def n(self) -> int:
        return self.Phi.shape[0]


#: The roads of :func:`loop_plant` (module doc).
ROADS = ("independent", "wheelbase")
#: Order of the wheelbase delay's Padé cascade (8 sections): at 40 km/h on iso:B the loop's
#: frontier is 0.3939 × passive at 16 and 0.3902 at 32 (1 % apart, 16 states against 32).
LOOP_PADE_ORDER = 16


def _with_road(A: np.ndarray, B: np.ndarray, G: np.ndarray, *, delay_s: float, road: str,
               pade_order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """ż = A z + B u + G w on ``road``: as given (``independent``: w the two wheels' road
    velocities), or with the delay's states appended and one input, the front wheel's road
    velocity (``wheelbase``). Returns A, B, G and the number of road states."""
    if road == "independent":
        return A, B, G, 0
    if road != "wheelbase":
        raise InputError("road", road, f"one of {list(ROADS)}")
    Ap, Bp, Cp, Dp = delay_model(delay_s, pade_order)
    n, m = A.shape[0], Ap.shape[0]
    g_f, g_r = G[:, [0]], G[:, [1]]
    A2 = np.block([[A, g_r @ Cp], [np.zeros((m, n)), Ap]])
    return A2, np.concatenate([B, np.zeros(m)]), np.vstack([g_f + g_r @ Dp, Bp]), m


def _lagged(P: Plant, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vehicle and motor, ż = A z + B u + G w with z = [x; f] (τ > 0) or z = x (τ = 0)."""
    n = P.A.shape[0]
    if tau == 0.0:
        return P.A, P.B[:, 0], P.G
    A = np.zeros((n + 1, n + 1))
    A[:n, :n], A[:n, n] = P.A, P.B[:, 0]
    A[n, n] = -1.0 / tau
    B = np.zeros(n + 1)
    B[n] = 1.0 / tau
    return A, B, np.vstack([P.G, np.zeros((1, P.G.shape[1]))])


def _sampled_cost(A: np.ndarray, B: np.ndarray, H: np.ndarray, T: float) -> np.ndarray:
    """∫₀^T ξ(t)ᵀ Hᵀ H ξ(t) dt as a quadratic form of ξ(0) = [z; u], u held (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    k = n + 1
    V = np.zeros((2 * k, 2 * k))
    V[:k, :k] = -M.T * T
    V[:k, k:] = (H.T @ H) * T
    V[k:, k:] = M * T
    E = scipy.linalg.expm(V)
    Q = E[k:, k:].T @ E[:k, k:]
    return 0.5 * (Q + Q.T)


def loop_plant(params: VehicleParams, *, speed_mps: float, q: float, coupling: str = "physical",
               noise: SensorNoise = TABLE_3_1, physics_dt_s: float = PHYSICS_DT_S, road: str = "independent",
               pade_order: int = LOOP_PADE_ORDER) -> LoopPlant:
    """The design plant of the loop ``params`` closes (module doc).

    Parameters
    ----------
    params : VehicleParams
        The car: its vehicle numbers, ``motor_time_constant`` and ``sensor_*`` fields.
    speed_mps, q : float
        Forward speed [m/s]; the road-velocity intensity of each wheel [m²/s].
    coupling : str
    noise : SensorNoise
        The readings' channels, variances and period (the tick).
    physics_dt_s : float
        The step the sensor chain runs at [s].
    road : {"independent", "wheelbase"}
        The road model (module doc).
    pade_order : int
        ``wheelbase``: the delay's order (even; 16 sections' states join the state).
    """
    if not (isinstance(q, (int, float)) and math.isfinite(q) and q > 0.0):
        raise InputError("q", q, "a road-velocity intensity > 0 m^2/s")
    T, h = noise.period_s, physics_dt_s
    N = int(round(T / h))
    if N < 1 or abs(N * h - T) > 1e-9 * T:
        raise InputError("physics_dt_s", h, f"a step that divides the tick {T:g} s")
    P = make_plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
    imperfect = SensorImperfections.of(params)
    chain = chain_design(imperfect, dt=h, period=T)
    tau = params.motor_time_constant
    # State: [x (8), f (with a lag), road (m_r), f (without), filter, line, bias]: the
    # states the cost and the LQ gain see first, contiguous.
    Az, Bz, Gz, m_r = _with_road(*_lagged(P, tau), delay_s=params.wheelbase / speed_mps, road=road,
                                 pade_order=pade_order)
    nz = Az.shape[0]
    m = len(noise.channels)
    Cy, Dy = (np.asarray(a, float) for a in P.outputs(noise.channels))
    # The per-step blocks: filter (per chained channel), delay line, bias.
    if chain.sos is not None:
        from scipy.signal import sos2zpk, zpk2ss

        Af, Bf, Cf, Df = zpk2ss(*sos2zpk(chain.sos))
        nf = Af.shape[0]
    else:
        Af = Bf = Cf = None
        nf = 0
    d, c3 = chain.delay, CHAINED
    biased = bool(np.any(chain.sigma0 > 0.0) or np.any(chain.walk > 0.0))
    n_fz, n_line, n_b = nf * c3, d * c3, (c3 if biased else 0)
    n = 9 + m_r + n_fz + n_line + n_b  # [x, f] always: with τ = 0 f is the last step's force
    i_f = 8 if tau > 0.0 else nz
    i_z = 9 + m_r
    i_l, i_b = i_z + n_fz, i_z + n_fz + n_line
    F = np.zeros((n, n))
    G_u = np.zeros(n)
    # The vehicle (and motor) over one physics step, exact (ZOH on the command).
    M = np.zeros((nz + 1, nz + 1))
    M[:nz, :nz], M[:nz, nz] = Az * h, Bz * h
    E = scipy.linalg.expm(M)
    F[:nz, :nz], G_u[:nz] = E[:nz, :nz], E[:nz, nz]
    if tau == 0.0:
        G_u[i_f] = 1.0  # f becomes this step's force
    # The sample of this step, s = Cy x + Dy f, for the chained channels.
    S = np.zeros((m, n))
    S[:, :8], S[:, i_f] = Cy, Dy[:, 0]
    o = np.zeros((c3, n))  # the filter's output this step
    for c in range(c3):
        if nf:
            zc = slice(i_z + nf * c, i_z + nf * (c + 1))
            F[zc, zc] += Af
            F[zc] += Bf @ S[[c]]
            o[c, zc] = Cf[0]
            o[c] += Df[0, 0] * S[c]
        else:
            o[c] = S[c]
        if d:
            F[i_l + c * d] = o[c]  # the line's newest, then each older one moves down
            for k in range(1, d):
                F[i_l + c * d + k, i_l + c * d + k - 1] = 1.0
    for c in range(n_b):
        F[i_b + c, i_b + c] = 1.0
    # The reading: the chained channels d steps back plus the bias, the rest this step's.
    C = S.copy()
    for c in range(c3):
        C[c] = np.eye(n)[i_l + c * d + d - 1] if d else o[c]
        if n_b:
            C[c, i_b + c] += 1.0
    # Road noise over one step (Van Loan), then the lift to the tick.
    _, Qz = van_loan(Az, Gz, q, h)
    Qs = np.zeros((n, n))
    Qs[:nz, :nz] = Qz
    Phi, Gam, Qd = np.eye(n), np.zeros(n), np.zeros((n, n))
    for _ in range(N):
        Gam = F @ Gam + G_u
        Qd = F @ Qd @ F.T + Qs
        Phi = F @ Phi
    if n_b:
        # A constant bias (no walk) as a walk of a thousandth of its spread a tick, which
        # leaves the filter's Riccati equation a stabilising solution.
        Qd[i_b:, i_b:] += np.diag(np.maximum(chain.walk ** 2, (1e-3 * chain.sigma0) ** 2))
    Qd = 0.5 * (Qd + Qd.T)
    R = np.array(noise.R, dtype=float)
    lsb = imperfect.lsb
    if lsb is not None:
        R[:c3, :c3] += np.diag(lsb ** 2 / 12.0)  # quantisation as white noise
    P_prior = scipy.linalg.solve_discrete_are(Phi.T, C.T, Qd, R)
    P_prior = 0.5 * (P_prior + P_prior.T)
    L = np.linalg.solve(C @ P_prior @ C.T + R, C @ P_prior).T  # the steady measurement update's gain
    P0 = P_prior.copy()
    if n_b:
        P0[i_b:, i_b:] += np.diag(chain.sigma0 ** 2)
    # The sampled cost of each output and of the command, over [vehicle, motor; u].
    nc = nz
    C8, D8 = output_map(P)
    H = np.zeros((len(OUTPUTS) + 1, nc + 1))
    H[:len(OUTPUTS), :8] = C8
    H[:len(OUTPUTS), 8 if tau > 0.0 else nc] = D8  # on f with a lag, on u without
    H[len(OUTPUTS), nc] = 1.0
    cost = np.array([_sampled_cost(Az, Bz, H[[i]], T) for i in range(H.shape[0])])
    return LoopPlant(Phi=Phi, Gam=Gam, Qd=Qd, C=C, R=R, P_prior=P_prior, L=L, P0=P0, n_control=nc, n_bias=n_b, cost=cost, plant=P, dt=T,
                     physics_dt=h, q=float(q), delay_steps=d, n_road=m_r)


def lq_gain(lp: LoopPlant, weights: tuple[float, float, float], rho: float) -> np.ndarray:
    """The sampled LQ gain u = −K X minimising ∫ (z̈_s² + Σ wᵢ zᵢ² + ρ u²) dt (z: the
    :data:`~linear_design.frontier.OUTPUTS` after heave), over the whole state (zeros
    on the sensor chain's states, which the vehicle does not feel). Shape (n,)."""
    w = np.array([1.0, *weights, rho])
    Q = np.tensordot(w, lp.cost, axes=1)
    nc, nr = lp.n_control, lp.n_road
    n1 = nc - nr  # the controlled states; the road's after them are exogenous
    A, B = lp.Phi[:n1, :n1], lp.Gam[:n1, None]
    Qx, N, Ru = Q[:n1, :n1], Q[:n1, nc:], Q[nc:, nc:]
    P = scipy.linalg.solve_discrete_are(A, B, Qx, Ru, s=N)
    S = Ru + B.T @ P @ B
    K1 = np.linalg.solve(S, B.T @ P @ A + N.T)
    out = np.zeros(lp.n)
    out[:n1] = K1.reshape(n1)
    if nr:
        # The road's states are exogenous (x2' = A22 x2), so the full Riccati equation splits:
        # P11 the one above, and the cross term P12 of the Stein equation
        # P12 − (A11 − B K1)ᵀ P12 A22 = Q12 − K1ᵀ N2ᵀ + (A11 − B K1)ᵀ P11 A12 (unique: both
        # stable); the preview gain K2 = S⁻¹ (Bᵀ (P11 A12 + P12 A22) + N2ᵀ). One 9-state
        # Riccati solve where the augmented one is ill-conditioned (the road uncontrollable).
        A12, A22 = lp.Phi[:n1, n1:nc], lp.Phi[n1:nc, n1:nc]
        Q12, N2 = Q[:n1, n1:nc], Q[n1:nc, nc:]
        M = A - B @ K1
        rhs = Q12 - K1.T @ N2.T + M.T @ P @ A12
        # vec(Mᵀ X A22) = (A22ᵀ ⊗ Mᵀ) vec X, column-major vec.
        lhs = np.eye(n1 * nr) - np.kron(A22.T, M.T)
        P12 = np.linalg.solve(lhs, rhs.reshape(-1, order="F")).reshape((n1, nr), order="F")
        K2 = np.linalg.solve(S, B.T @ (P @ A12 + P12 @ A22) + N2.T)
        out[n1:nc] = K2.reshape(nr)
    return out


def loop_rms(lp: LoopPlant, K: np.ndarray, L: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Stationary RMS of the :data:`~linear_design.frontier.OUTPUTS` (over the tick) and of
    the command, with the steady-state filter ``L`` (default: the plant's own, ``lp.L``) and
    u = −K X̂; inf where the loop is not stable.

    The closed loop in the states and the estimate's error e = X − X̂ (the true bias, a
    random walk the loop neither feels nor needs, left out of X)::

        X_k = (Φ − Γ K) X_{k−1} + Γ K e_{k−1} + v
        e_k = (I − L C) Φ e_{k−1} + (I − L C) v − L ε

    and its covariance from one discrete Lyapunov equation; each output's mean square is
    the tick's sampled cost of that covariance over T (the road's noise within a tick left out).
    """
    L = lp.L if L is None else L
    n = lp.n
    keep = np.arange(n - lp.n_bias)
    Phi, Gam, C = lp.Phi, lp.Gam[:, None], lp.C
    Kr = K[None, :]
    I_LC = np.eye(n) - L @ C
    nk = keep.size
    A = np.block([[(Phi - Gam @ Kr)[np.ix_(keep, keep)], (Gam @ Kr)[keep]],
                  [np.zeros((n, nk)), I_LC @ Phi]])
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return np.full(len(OUTPUTS), np.inf), math.inf
    Bv = np.vstack([np.eye(n)[keep], I_LC])
    Be = np.vstack([np.zeros((nk, C.shape[0])), -L])
    W = Bv @ lp.Qd @ Bv.T + Be @ lp.R @ Be.T
    X = scipy.linalg.solve_discrete_lyapunov(A, 0.5 * (W + W.T))
    nc = lp.n_control
    Mx = np.zeros((nc + 1, nk + n))  # ξ = [vehicle, motor; u], u = −K X + K e
    Mx[:nc, :nc] = np.eye(nc)
    Mx[nc, :nk] = -K[keep]
    Mx[nc, nk:] = K
    Xi = Mx @ X @ Mx.T
    ms = np.einsum("ijk,jk->i", lp.cost, Xi) / lp.dt
    rms = np.sqrt(np.maximum(ms, 0.0))
    return rms[:len(OUTPUTS)], float(math.sqrt(max(float(Xi[nc, nc]), 0.0)))


def passive_rms(params: VehicleParams, *, speed_mps: float, q: float, coupling: str = "physical",
                noise: SensorNoise = TABLE_3_1, road: str = "independent", pade_order: int = LOOP_PADE_ORDER) -> np.ndarray:
    """The passive car's RMS of the :data:`~linear_design.frontier.OUTPUTS` on the same
    road and by the same sampled computation as :func:`loop_rms`."""
    P = make_plant(params, speed_mps=speed_mps, coupling=coupling, active=False)
    A, B, G, _ = _with_road(P.A, P.B[:, 0], P.G, delay_s=params.wheelbase / speed_mps, road=road,
                            pade_order=pade_order)
    Phi, Qd = van_loan(A, G, q, noise.period_s)
    X = scipy.linalg.solve_discrete_lyapunov(Phi, Qd)
    k = A.shape[0]
    C8, _ = output_map(P)
    H = np.zeros((len(OUTPUTS), k + 1))
    H[:, :8] = C8
    ms = [np.trace(_sampled_cost(A, B, H[[i]], noise.period_s)[:k, :k] @ X) for i in range(len(OUTPUTS))]
    return np.sqrt(np.array(ms) / noise.period_s)


@dataclass(frozen=True)
class LoopPoint:
    """One design of the loop: its weights (pitch, rear travel, rear tire), ρ [1/N²], gain
    (n,), and the RMS of the outputs and of the command :func:`loop_rms` gives."""

    weights: tuple[float, float, float]
    rho: float
    K: np.ndarray
    rms: tuple[float, float, float, float]
    rms_force: float


def _point(lp: LoopPlant, L: np.ndarray, weights, force_limit: float) -> LoopPoint | None:
    """The design of ``weights`` with the least ρ whose 3σ command is within the limit."""
    lo, hi = -16.0, -2.0  # log10 ρ: [1/N²]; the force limit binds in between on the study's roads

    def at(log_rho: float):
        K = lq_gain(lp, weights, 10.0 ** log_rho)
        rms, su = loop_rms(lp, K, L)
        return K, rms, su

    K, rms, su = at(lo)
    if not SIGMA_FORCE * su > force_limit:
        return LoopPoint(tuple(weights), 10.0 ** lo, K, tuple(rms), su)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        _, _, su = at(mid)
        lo, hi = (mid, hi) if SIGMA_FORCE * su > force_limit else (lo, mid)
        if hi - lo < 1e-3:
            break
    K, rms, su = at(hi)
    if not math.isfinite(su):
        return None
    return LoopPoint(tuple(float(w) for w in weights), 10.0 ** hi, K, tuple(float(r) for r in rms), su)


def loop_frontier(lp: LoopPlant, params: VehicleParams, *, pitch_max: float, travel_max_m: float,
                  passive: np.ndarray, log_pitch: np.ndarray = np.linspace(-3.0, 2.0, 11),
                  log_travel: np.ndarray = np.linspace(-2.0, 6.0, 17)) -> tuple[LoopPoint, list[LoopPoint]]:
    """The least-heave design of the loop with RMS pitch ≤ ``pitch_max`` × passive and 3σ of
    the rear travel ≤ ``travel_max_m``, the 3σ command at the motors' limit, over a grid
    of log10 weights (no tire weight); and every design of the grid. InputError where no
    design of the grid meets the constraints."""
    L = lp.L
    limit = WHEELS_PER_AXLE * params.motor_force_max
    points = []
    for lp_w in log_pitch:
        for lt_w in log_travel:
            pt = _point(lp, L, (10.0 ** lp_w, 10.0 ** lt_w, 0.0), limit)
            if pt is not None:
                points.append(pt)
    def meets(p: LoopPoint | None) -> bool:
        return p is not None and p.rms[1] <= pitch_max * passive[1] and SIGMA_FORCE * p.rms[2] <= travel_max_m

    ok = [p for p in points if meets(p)]
    if not ok:
        raise InputError("loop_frontier", f"pitch <= {pitch_max} x passive, 3 sigma travel <= {travel_max_m} m",
                         "constraints some design of the weight grid meets")
    best = min(ok, key=lambda p: p.rms[0])
    # The grid's best is refined on the constraints' boundary, where the frontier's best lies:
    # Nelder–Mead on the log weights, a design that misses a constraint costing its heave
    # plus the passive heave times its relative excess.
    def cost(z: np.ndarray) -> float:
        p = _point(lp, L, (10.0 ** z[0], 10.0 ** z[1], 0.0), limit)
        if p is None:
            return math.inf
        excess = max(0.0, p.rms[1] / (pitch_max * passive[1]) - 1.0) + max(0.0, SIGMA_FORCE * p.rms[2] / travel_max_m - 1.0)
        return p.rms[0] + passive[0] * 10.0 * excess

    z0 = np.log10(best.weights[:2])
    res = scipy.optimize.minimize(cost, z0, method="Nelder-Mead", options=dict(xatol=1e-3, fatol=1e-6, maxiter=200))
    refined = _point(lp, L, (10.0 ** res.x[0], 10.0 ** res.x[1], 0.0), limit)
    if meets(refined) and refined.rms[0] < best.rms[0]:
        best = refined
    return best, points
