"""Discrete Kalman filter at the sensor rate (thesis Chapter 3, Eq 3.1–3.8, Table 3.1).

Estimates x1..x8 (Eq 2.5) from y = [z̈_r, θ̇, z̈_s] (Eq 2.6) every 10 ms, with the
previous force command still applied when each sample is taken. Qd by Van Loan's
method, P(0|0) = Cᵀ R C (Eq 3.7), no prediction on the first step; the default back
end precomputes the data-independent gain sequence once per design and shares it,
``backend="filterpy"`` runs filterpy's predict/update (same estimates to 1e-12).
:attr:`KalmanDesign.L` is the filtered gain, ``control.dlqe``'s the predictor gain
Ad·L (:func:`dlqe_gain`). Model, units of q, timing and the Table 7.1 "error %"
column: docs/estimation.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg

from halfcar_mj import jit
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.kept import Kept
from halfcar_mj.laws import kalman_update
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_mj.states import STATE_NAMES
from linear_design import thesis
from linear_design.engine import discretize
from linear_design.plant import Plant

__all__ = [
    "KalmanDesign",
    "design",
    "van_loan",
    "KalmanEstimator",
    "DlqeGain",
    "dlqe_gain",
    "iterate_gain_filterpy",
    "RmseRow",
    "rmse_table",
    "format_table_7_1",
    "STATE_UNITS",
    "SCHEDULE_TOL",
    "SCHEDULE_MAX_STEPS",
]

#: SI unit of each of x1..x8.
STATE_UNITS: tuple[str, ...] = ("m", "m", "m", "m", "m/s", "m/s", "rad/s", "m/s")

#: Relative distance ‖K_k − L‖_F / ‖L‖_F below which the stored gain sequence stops.
SCHEDULE_TOL = 1e-12
#: Hard cap on the stored gain sequence [steps] (the gain is frozen afterwards).
SCHEDULE_MAX_STEPS = 40_000

_CHUNK = 512


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


class _GainSchedule:
    """K_k and P(k|k) of the time-varying filter, computed on demand and shared.

    filterpy's formulas in its operation order (equal up to rounding). Extensions hold the
    lock (growing must not lose another thread's gains); reads take none (a gain is written
    before ``n`` counts it). Only every :data:`_CHUNK`-th covariance and the last are kept,
    the others recomputed bitwise.
    """

    def __init__(self, Ad: np.ndarray, C: np.ndarray, Qd: np.ndarray, R: np.ndarray,
                 P0: np.ndarray, L_ss: np.ndarray, tol: float, max_steps: int) -> None:
        self._F, self._H, self._Q, self._R = Ad, C, Qd, R
        self._P0 = np.array(P0)
        self._I = np.eye(Ad.shape[0])
        self._L_ss = L_ss
        self._L_norm = float(np.linalg.norm(L_ss))
        self._tol = tol
        self._max = max_steps
        self._K = np.empty((0, Ad.shape[0], C.shape[0]))
        self._P_check: dict[int, np.ndarray] = {}
        self._P_last: np.ndarray | None = None
        self.n = 0
        self.final = False
        self._lock = threading.Lock()

    @property
    def K(self) -> np.ndarray:
        """K_k for k = 0 … n − 1, shape (n, 8, 3), read-only."""
        view = self._K[: self.n]
        view.flags.writeable = False
        return view

    def _step(self, k: int, P_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """K_k and P(k|k) from P(k−1|k−1) (None at k = 0)."""
        F, H, Q, R, I = self._F, self._H, self._Q, self._R, self._I
        dot, inv = np.dot, np.linalg.inv
        P = self._P0.copy() if k == 0 else 1.0 * dot(dot(F, P_prev), F.T) + Q
        PHT = dot(P, H.T)
        S = dot(H, PHT) + R
        K = dot(PHT, inv(S))
        I_KH = I - dot(K, H)
        P = dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)
        return K, P

    def P_at(self, k: int) -> np.ndarray:
        """P(k|k) for 0 <= k < n (recomputed from the last kept one before it)."""
        if k == self.n - 1 and self._P_last is not None:
            return self._P_last.copy()
        c = (k // _CHUNK) * _CHUNK
        P = self._P_check[c]
        for j in range(c + 1, k + 1):
            P = self._step(j, P)[1]
        return P.copy()

    def extend(self, n_needed: int) -> None:
        """Compute the sequence up to index ``n_needed − 1`` (or until final)."""
        with self._lock:
            if self.n < n_needed and not self.final:  # another thread may have done it meanwhile
                self._extend(n_needed)

    def _extend(self, n_needed: int) -> None:
        target = min(max(n_needed, self.n + _CHUNK), self._max)
        scale = self._L_norm if self._L_norm > 0.0 else 1.0
        if target > self._K.shape[0]:
            grown = np.empty((max(target, 2 * self._K.shape[0]),) + self._K.shape[1:])
            grown[: self.n] = self._K[: self.n]
            self._K = grown
        k = self.n
        P = self._P_last
        while k < target and not self.final:
            K, P = self._step(k, P)
            self._K[k] = K
            if k % _CHUNK == 0:
                self._P_check[k] = P
            self._P_last = P
            k += 1
            self.n = k
            if np.linalg.norm(K - self._L_ss) <= self._tol * scale or k >= self._max:
                self.final = True


#: Gain schedules kept for designs built again (most recently used last).
_SCHEDULES: "OrderedDict[bytes, _GainSchedule]" = OrderedDict()
_SCHEDULES_KEPT = 64
_SCHEDULES_LOCK = threading.Lock()


def _schedule_for(Ad: np.ndarray, C: np.ndarray, Qd: np.ndarray, R: np.ndarray, P0: np.ndarray,
                  L: np.ndarray) -> _GainSchedule:
    """The gain schedule of these matrices, shared by every design built from the same bytes.

    It depends on the matrices alone, so a rebuilt design reuses its gains; at most
    :data:`_SCHEDULES_KEPT` kept.
    """
    # Values, shapes and memory layouts (BLAS may round a product differently by layout).
    key = b"".join(repr((a.shape, a.strides, a.dtype.str)).encode() + np.ascontiguousarray(a).tobytes()
                   for a in (Ad, C, Qd, R, P0, L))
    with _SCHEDULES_LOCK:  # runs on threads share the cache (its order is changed on a hit)
        sched = _SCHEDULES.get(key)
        if sched is None:
            sched = _GainSchedule(Ad, C, Qd, R, P0, L, SCHEDULE_TOL, SCHEDULE_MAX_STEPS)
            _SCHEDULES[key] = sched
            while len(_SCHEDULES) > _SCHEDULES_KEPT:
                _SCHEDULES.popitem(last=False)
        else:
            _SCHEDULES.move_to_end(key)
        return sched


@dataclass(frozen=True, eq=False)
class KalmanDesign:
    """A discrete Kalman filter for the half car at the sensor period.

    Attributes
    ----------
    Ad, Bd : ndarray, shapes (8, 8), (8, 1)
        ZOH state transition and input [state unit / N] over ``dt``.
    C, D : ndarray, shapes (3, 8), (3, 1)
        Output map of y = [z̈_r, θ̇, z̈_s] (Eq 2.6) and force feedthrough [y unit / N].
    G : ndarray, shape (8, 2)
        Continuous road-velocity input [ż0f, ż0r] (into x1, x2).
    Qd : ndarray, shape (8, 8)
        Discrete process-noise covariance (Van Loan), symmetric PSD [SI²].
    R : ndarray, shape (3, 3)
        Measurement covariance [m²/s⁴, rad²/s², m²/s⁴] (Table 3.1).
    dt, q : float
        Sensor / filter period [s]; intensity of each road-velocity white noise [m²/s].
    P0, x0 : ndarray, shapes (8, 8), (8,)
        Cᵀ R C (Eq 3.7, rank 3: the prior of the first reading) and zeros (Section 3.2.1).
    L : ndarray, shape (8, 3)
        Steady-state *filtered* gain (measurement update), from the DARE.
    P, P_prior : ndarray, shape (8, 8)
        Steady-state posterior P(k|k) and prior P(k|k−1) (``control.dlqe``'s P).
    plant : Plant
        The continuous plant the filter was designed on.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    G: np.ndarray
    Qd: np.ndarray
    R: np.ndarray
    dt: float
    q: float
    P0: np.ndarray
    x0: np.ndarray
    L: np.ndarray
    P: np.ndarray
    P_prior: np.ndarray
    plant: Plant = field(repr=False)
    _schedule: _GainSchedule = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # From the fields, so dataclasses.replace() gets a matching schedule.
        object.__setattr__(self, "_schedule", _schedule_for(self.Ad, self.C, self.Qd, self.R, self.P0, self.L))

    @property
    def poles(self) -> np.ndarray:
        """Steady-state estimator poles, eig((I − L C) Ad) = eig(Ad − Ad L C), shape (8,)."""
        n = self.Ad.shape[0]
        return np.linalg.eigvals((np.eye(n) - self.L @ self.C) @ self.Ad)

    def gain_sequence(self, n: int, *, covariances: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Time-varying gains and posterior covariances of the first ``n`` ≥ 1 steps.

        Returns
        -------
        K, P : ndarray, shapes (n, 8, 3), (n, 8, 8) (P None without ``covariances``)
            K_k and P(k|k), k = 0..n−1 (the last values held once the sequence is final).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError("n", n, "an integer >= 1")
        s = self._schedule
        if s.n < n and not s.final:
            s.extend(int(n))
        m = min(int(n), s.n)
        K = np.array(s.K[:m])
        P = np.array([s.P_at(k) for k in range(m)]) if covariances else None
        if m < n:
            K = np.concatenate([K, np.repeat(K[-1:], n - m, axis=0)])
            if P is not None:
                P = np.concatenate([P, np.repeat(P[-1:], n - m, axis=0)])
        return K, P


def van_loan(A: np.ndarray, G: np.ndarray, q: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of ẋ = A x + G w, w white with intensity q·I (Van Loan, 1978).

    With M = [[−A, G q Gᵀ], [0, Aᵀ]]·dt and e^M = [[·, M12], [0, M22]]: Ad = M22ᵀ, Qd = Ad · M12.

    Parameters
    ----------
    A, G : ndarray, shapes (n, n), (n, m)
    q, dt : float
        Intensity of each component of w, ≥ 0 [w unit² · s]; step, > 0 [s].

    Returns
    -------
    Ad, Qd : ndarray, shape (n, n)
        e^{A dt} and ∫₀^dt e^{Aτ} G q Gᵀ e^{Aᵀτ} dτ, symmetrised.
    """
    dt = check_range("dt", dt, 0.0, math.inf, low_inclusive=False, high_inclusive=False, unit="s")
    q = check_range("q", q, 0.0, math.inf, high_inclusive=False, unit="m^2/s")
    A = np.asarray(A, dtype=float)
    G = np.asarray(G, dtype=float)
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * dt
    M[:n, n:] = (G @ G.T) * (q * dt)
    M[n:, n:] = A.T * dt
    E = scipy.linalg.expm(M)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, 0.5 * (Qd + Qd.T)


def design(
    plant: Plant,
    *,
    dt: float | None = None,
    q: float = thesis.ROAD_PROCESS_NOISE_Q,
    noise: SensorNoise = TABLE_3_1,
) -> KalmanDesign:
    """Design the discrete Kalman filter of Chapter 3 for a plant.

    Parameters
    ----------
    plant : Plant
        Continuous half car (:func:`linear_design.plant.plant`): A, B, G, C, D.
    dt : float, keyword-only
        Filter period = sensor period, > 0 [s]; default ``noise.period_s`` (Table 3.1: 10 ms).
    q : float, keyword-only
        Intensity of each road-velocity white noise, ≥ 0 [m²/s] (Table 5.3: 0.076).
    noise : SensorNoise, keyword-only
        Measurement variances, R = ``noise.R`` (Table 3.1: diag(0.4, 1e-4, 1e-3)), and
        the measured channels (``noise.channels``: three, or the ride-height preset's six).

    Returns
    -------
    KalmanDesign
        InputError for a bad dt, q, plant, noise or R, or no stabilising Riccati solution.
    """
    if not isinstance(plant, Plant):
        raise InputError("plant", type(plant).__name__, "a linear_design.plant.Plant")
    if not isinstance(noise, SensorNoise):
        raise InputError("noise", type(noise).__name__, "a halfcar_mj.sensors.SensorNoise")
    dt = noise.period_s if dt is None else dt
    dt = check_range("dt", dt, 0.0, math.inf, low_inclusive=False, high_inclusive=False, unit="s")
    q = check_range("q", q, 0.0, math.inf, high_inclusive=False, unit="m^2/s")
    R = np.array(noise.R, dtype=float)
    if not np.all(np.diag(R) > 0.0):
        raise InputError("noise", noise.variances.tolist(), "measurement variances > 0 (R positive definite)")

    # Every channel the run measures: Table 3.1's three (plant.C, D) or the ride-height preset's six.
    C, D = (np.array(x, dtype=float) for x in plant.outputs(noise.channels))
    key = _design_key(plant, C, D, R, dt, q)
    kept = _DESIGNS.get(key)
    if kept is not None:
        return KalmanDesign(**kept, plant=plant)
    design = _design(plant, C, D, R, dt, q)
    # The fields, not the design: a kept design would keep its gain schedule alive.
    _DESIGNS.put(key, {f.name: getattr(design, f.name) for f in dataclasses.fields(design)
                       if f.init and f.name != "plant"})
    return design


#: Designs kept for plants designed again (most recently used last), as their fields
#: but the plant: a design is a function of the numbers of :func:`_design_key`.
_DESIGNS = Kept(64)


def _design_key(plant: Plant, C: np.ndarray, D: np.ndarray, R: np.ndarray, dt: float, q: float) -> bytes:
    """What :func:`_design` reads: the plant's A, B, G, the measured C, D, R, dt and q."""
    h = hashlib.blake2b(repr((float(dt), float(q))).encode(), digest_size=20)
    for a in (plant.A, plant.B, plant.G, C, D, R):
        a = np.asarray(a, dtype=float)
        h.update(repr(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


def _design(plant: Plant, C: np.ndarray, D: np.ndarray, R: np.ndarray, dt: float, q: float) -> KalmanDesign:
    """:func:`design` from its checked inputs (not kept)."""
    disc = discretize(plant, dt)
    _, Qd = van_loan(plant.A, plant.G, q, dt)  # its Ad equals disc.Ad to rounding (tested)
    Ad, Bd = disc.Ad, disc.Bd
    n = Ad.shape[0]

    try:
        P_prior = scipy.linalg.solve_discrete_are(Ad.T, C.T, Qd, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError("q", q, f"a process noise for which the filter Riccati equation is solvable ({exc})") from None
    P_prior = 0.5 * (P_prior + P_prior.T)
    S = C @ P_prior @ C.T + R
    L = np.linalg.solve(S, C @ P_prior).T  # = P⁻ Cᵀ S⁻¹ (S symmetric)
    I_LC = np.eye(n) - L @ C
    P_post = I_LC @ P_prior @ I_LC.T + L @ R @ L.T
    P_post = 0.5 * (P_post + P_post.T)
    if not (np.all(np.isfinite(L)) and np.max(np.abs(np.linalg.eigvals(I_LC @ Ad))) < 1.0):
        raise InputError("q", q, "a process noise giving a stable steady-state filter")

    P0 = C.T @ R @ C
    return KalmanDesign(
        Ad=_frozen(Ad), Bd=_frozen(Bd), C=_frozen(C), D=_frozen(D), G=_frozen(plant.G), Qd=_frozen(Qd),
        R=_frozen(R), dt=dt, q=q, P0=_frozen(P0), x0=_frozen(np.zeros(n)), L=_frozen(L),
        P=_frozen(P_post), P_prior=_frozen(P_prior), plant=plant,
    )


Backend = Literal["numpy", "filterpy"]


class KalmanEstimator:
    """Runtime time-varying Kalman filter: one ``step`` per sensor sample.

    Parameters
    ----------
    design : KalmanDesign
    backend : {"numpy", "filterpy"}, keyword-only
        ``"numpy"`` (default): precomputed, shared gain sequence. ``"filterpy"``:
        filterpy's ``predict``/``update`` every step. Same estimates (to 1e-12).

    No prediction on the first call (docs/estimation.md).
    """

    def __init__(self, design: KalmanDesign, *, backend: Backend = "numpy") -> None:
        if not isinstance(design, KalmanDesign):
            raise InputError("design", type(design).__name__, "a KalmanDesign (kalman.design(plant))")
        if backend not in ("numpy", "filterpy"):
            raise InputError("backend", backend, "one of ['numpy', 'filterpy']")
        self.design = design
        self.backend = backend
        n = design.Ad.shape[0]
        self._n = n
        self._Ad = design.Ad
        self._Bd1 = np.ascontiguousarray(design.Bd[:, 0])
        self._C = design.C
        self._D1 = np.ascontiguousarray(design.D[:, 0])
        m = design.C.shape[0]
        self._y_shape = (m,)
        self._y_meaning = ("[z̈_r m/s^2, θ̇ rad/s, z̈_s m/s^2]" if m == 3 else
                           "[z̈_r m/s^2, θ̇ rad/s, z̈_s m/s^2, z̈_f m/s^2, x3 m, x4 m]")
        self._sched = design._schedule
        self._kf = None
        if backend == "filterpy":
            from filterpy.kalman import KalmanFilter

            kf = KalmanFilter(dim_x=n, dim_z=design.C.shape[0], dim_u=1)
            kf.F = np.array(design.Ad)
            kf.B = np.array(design.Bd)
            kf.H = np.array(design.C)
            kf.Q = np.array(design.Qd)
            kf.R = np.array(design.R)
            self._kf = kf
            self._u11 = np.zeros((1, 1))
        self.reset()

    def reset(self) -> None:
        """Back to x̂ = 0, P = Cᵀ R C, before the first reading (k = 0)."""
        self._k = 0
        x = np.zeros(self._n)
        x.flags.writeable = False
        self._x = x
        if self._kf is not None:
            self._kf.x = np.zeros((self._n, 1))
            self._kf.P = np.array(self.design.P0)

    @property
    def k(self) -> int:
        """Number of readings processed since the last reset."""
        return self._k

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimate x̂(k−1|k−1) after the last step (0 before any), shape (8,), read-only."""
        return self._x

    @property
    def P(self) -> np.ndarray:
        """Covariance of the current estimate, shape (8, 8) (P0 before any step)."""
        if self._kf is not None:
            return np.array(self._kf.P)
        if self._k == 0:
            return np.array(self.design.P0)
        s = self._sched
        return s.P_at(min(self._k - 1, s.n - 1))

    @property
    def K(self) -> np.ndarray:
        """Gain used in the last step, shape (8, 3) (zeros before any step)."""
        if self._k == 0:
            return np.zeros((self._n, self._C.shape[0]))
        if self._kf is not None:
            return np.array(self._kf.K)
        s = self._sched
        return np.array(s.K[min(self._k - 1, s.n - 1)])

    def gains_through(self, n: int) -> np.ndarray:
        """The numpy backend's gains K_0 … K_{g−1}, shape (g, 8, m), read-only: g >= n, or
        the last one holds from g on."""
        s = self._sched
        if n > s.n and not s.final:
            s.extend(n)
        return s.K

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Ad (8, 8), Bd1 (8,), C (m, 8), D1 (m,)): what :meth:`step` computes with, read-only."""
        return self._Ad, self._Bd1, self._C, self._D1

    def set_state(self, x_hat: np.ndarray, k: int) -> None:
        """Set the estimate and step count as ``k`` calls of :meth:`step` ending at ``x_hat`` would."""
        x = np.array(x_hat, dtype=float)
        x.flags.writeable = False
        self._x, self._k = x, int(k)

    def step(self, y: np.ndarray, u_prev: float = 0.0) -> np.ndarray:
        """Process one reading and return the filtered estimate x̂(k|k) [SI], shape (8,), read-only.

        Parameters
        ----------
        y : array_like, shape (m,)
            This tick's reading of the design's channels: [z̈_r m/s², θ̇ rad/s, z̈_s m/s²]
            (m = 3), then [z̈_f m/s², x3 m, x4 m] with the ride-height preset (m = 6).
        u_prev : float
            Total rear force u_{k−1} [N], applied since the previous tick and while ``y``
            was taken (the prediction and the D·u feedthrough).

        Raises
        ------
        InputError
            ``y`` not of shape (m,) or not finite, ``u_prev`` not a finite number.
        """
        y = np.asarray(y, dtype=float)
        if y.shape != self._y_shape:
            raise InputError("y", y.shape, f"shape {self._y_shape}: {self._y_meaning}")
        if not math.isfinite(y[0] + y[1] + y[2]) or (y.size > 3 and not np.isfinite(y).all()):
            raise InputError("y", y.tolist(), "finite readings")
        try:
            u = float(u_prev)
        except (TypeError, ValueError):
            raise InputError("u_prev", u_prev, "a finite force [N]") from None
        if not math.isfinite(u):
            raise InputError("u_prev", u_prev, "a finite force [N]")
        k = self._k
        kf = self._kf
        if kf is not None:
            if k:
                self._u11[0, 0] = u
                kf.predict(u=self._u11)
            kf.update(y - self._D1 * u)
            x = kf.x[:, 0].copy()
        else:
            s = self._sched
            if k >= s.n and not s.final:
                s.extend(k + 1)
            K = s._K[k] if k < s.n else s._K[s.n - 1]
            x = jit.fast(kalman_update)(self._Ad, self._Bd1, self._C, self._D1, K, self._x, y, u, k > 0)
        x.flags.writeable = False
        self._x = x
        self._k = k + 1
        return x


@dataclass(frozen=True, eq=False)
class DlqeGain:
    """python-control's ``dlqe`` solution for a design's discrete problem.

    Attributes
    ----------
    L_predictor, P_prior : ndarray, shapes (8, 3), (8, 8)
        ``dlqe``'s gain (predictor form, L_p = Ad · K_filtered) and P (prior P(k|k−1)).
    poles : ndarray, shape (8,)
        eig(Ad − L_p C).
    K_filtered : ndarray, shape (8, 3)
        Filtered gain P⁻ Cᵀ (C P⁻ Cᵀ + R)⁻¹, comparable to :attr:`KalmanDesign.L`.
    """

    L_predictor: np.ndarray
    P_prior: np.ndarray
    poles: np.ndarray
    K_filtered: np.ndarray


def dlqe_gain(design: KalmanDesign) -> DlqeGain:
    """``control.dlqe(Ad, I, C, Qd, R)`` for the design's discrete problem.

    The Van Loan Qd is already the whole per-step noise covariance, so G = I and QN = Qd.
    """
    import control

    n = design.Ad.shape[0]
    L, P, E = control.dlqe(np.array(design.Ad), np.eye(n), np.array(design.C), np.array(design.Qd),
                           np.array(design.R))
    L = np.asarray(L, dtype=float)
    P = np.asarray(P, dtype=float)
    C, R = design.C, design.R
    K = np.linalg.solve(C @ P @ C.T + R, C @ P).T
    return DlqeGain(L_predictor=L, P_prior=P, poles=np.asarray(E), K_filtered=K)


def iterate_gain_filterpy(
    design: KalmanDesign, *, tol: float = 1e-12, max_steps: int = 100_000
) -> tuple[np.ndarray, int]:
    """Run filterpy's predict/update covariance recursion from P0 until the gain settles.

    Parameters
    ----------
    design : KalmanDesign
    tol : float, keyword-only
        Stop when ‖K_k − K_{k−1}‖_F ≤ tol·‖K_k‖_F (remaining error ≈ tol/(1 − ρ),
        ρ ≈ 0.9993 the per-step contraction).
    max_steps : int, keyword-only

    Returns
    -------
    K, steps : ndarray (8, 3), int
        Last filtered gain (filterpy's ``K``) and the number of updates run. InputError if
        the gain has not settled after ``max_steps`` updates.
    """
    from filterpy.kalman import KalmanFilter

    check_range("tol", tol, 0.0, 1.0, low_inclusive=False)
    kf = KalmanFilter(dim_x=design.Ad.shape[0], dim_z=design.C.shape[0])
    kf.F = np.array(design.Ad)
    kf.H = np.array(design.C)
    kf.Q = np.array(design.Qd)
    kf.R = np.array(design.R)
    kf.P = np.array(design.P0)
    z = np.zeros(design.C.shape[0])
    kf.update(z)
    K_old = np.array(kf.K)
    for k in range(1, max_steps):
        kf.predict()
        kf.update(z)
        if np.linalg.norm(kf.K - K_old) <= tol * np.linalg.norm(kf.K):
            return np.array(kf.K), k + 1
        K_old = np.array(kf.K)
    raise InputError("max_steps", max_steps, f"enough steps for the gain to settle to {tol:g}")


@dataclass(frozen=True)
class RmseRow:
    """One row of a Table 7.1-like RMSE table.

    Attributes
    ----------
    state, unit : str
        Name from :data:`linear_design.plant.STATE_NAMES`, SI unit.
    rmse, rmse_e3 : float
        RMSE (Eq 3.9) [SI], and × 10³ (Table 7.1's "RMSE (×10⁻³)" column).
    thesis_percent : float
        RMSE × 100 in SI units: what Table 7.1 prints as "Error Percentage (%)".
    rms_true, percent_of_rms : float
        RMS of the true state [SI]; RMSE / RMS(x_true) × 100 (NaN for a state always 0).
    """

    state: str
    unit: str
    rmse: float
    rmse_e3: float
    thesis_percent: float
    rms_true: float
    percent_of_rms: float


def rmse_table(x_true: np.ndarray, x_hat: np.ndarray) -> list[RmseRow]:
    """Per-state RMSE of an estimate (Eq 3.9), with Table 7.1's columns and a real percentage.

    ``x_true``, ``x_hat``: true and estimated states, shape (n, 8), n ≥ 1 [SI]. Returns eight
    :class:`RmseRow`, x1..x8.
    """
    xt = np.asarray(x_true, dtype=float)
    xh = np.asarray(x_hat, dtype=float)
    n_states = len(STATE_NAMES)
    if xt.ndim != 2 or xt.shape[1] != n_states or xt.shape[0] < 1:
        raise InputError("x_true", xt.shape, f"shape (n >= 1, {n_states})")
    if xh.shape != xt.shape:
        raise InputError("x_hat", xh.shape, f"the shape of x_true {xt.shape}")
    if not (np.all(np.isfinite(xt)) and np.all(np.isfinite(xh))):
        raise InputError("x_hat", "non-finite values", "finite states")
    rmse = np.sqrt(np.mean((xt - xh) ** 2, axis=0))
    rms = np.sqrt(np.mean(xt**2, axis=0))
    rows = []
    for i, name in enumerate(STATE_NAMES):
        pct = float(rmse[i] / rms[i] * 100.0) if rms[i] > 0.0 else float("nan")
        rows.append(RmseRow(state=name, unit=STATE_UNITS[i], rmse=float(rmse[i]), rmse_e3=float(rmse[i] * 1e3),
                            thesis_percent=float(rmse[i] * 100.0), rms_true=float(rms[i]), percent_of_rms=pct))
    return rows


def format_table_7_1(rows: list[RmseRow]) -> str:
    """Our RMSE table beside Table 7.1's printed values, as fixed-width text.

    Columns: state, unit, RMSE ×10⁻³ (ours, Table 7.1), "error %" = RMSE × 100 (ours,
    Table 7.1's), and our RMSE / RMS(x_true) × 100.
    """
    ref = thesis.TABLE_7_1_KALMAN_RMSE
    head = (f"{'state':<20} {'unit':<6} {'RMSE e-3':>10} {'T7.1 e-3':>10} "
            f"{'RMSEx100':>9} {'T7.1 %':>7} {'RMSE/RMS %':>10}")
    lines = [head, "-" * len(head)]
    for r in rows:
        t_rmse, t_pct = ref.get(r.state, (float("nan"), float("nan")))
        lines.append(f"{r.state:<20} {r.unit:<6} {r.rmse_e3:>10.4f} {t_rmse:>10.4f} "
                     f"{r.thesis_percent:>9.3f} {t_pct:>7.3f} {r.percent_of_rms:>10.2f}")
    return "\n".join(lines)
