"""Constrained model predictive control with wheelbase preview, its QP solved to its optimum at every tick.

Each tick: a quadratic cost on the Eq 2.9 plant over a short horizon, with the motor
limits and the strut travel as constraints; the rear road is previewed from the front
wheel's estimate a wheelbase earlier. The condensed QP is solved by DAQP (active set,
warm-started), relaxing the travel rows when they cannot all be met. Formulation:
docs/controllers.md.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import daqp
import numpy as np
import scipy.linalg

from halfcar_mj import jit
from halfcar_mj.laws import FeedbackLaw, PreviewQPLaw, qp_vectors
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import WHEELS_PER_AXLE
from linear_design.engine import discretize
from linear_design.estimating import EstimatingController
from linear_design.frontier import output_map
from linear_design.plant import Plant

__all__ = ["PreviewMPC", "HORIZON"]

#: Horizon [ticks]: 0.2 s at 10 ms, inside the wheelbase delay at up to 48 km/h.
HORIZON = 20


@dataclass
class PreviewMPC(EstimatingController):
    """The controller of the module doc.

    Parameters
    ----------
    plant : Plant
        Design plant (Eq 2.9), active.
    estimator : kalman.KalmanEstimator or None
    force_limit_per_motor, rho, dt, travel_limit : float
        [N], force weight [1/N²], tick [s], [m].
    weights : (float, float, float)
        Output weights of pitch, rear travel, rear tire load (heave 1).
    horizon : int
    preview : bool
        Use the rear road from the front's estimate; False: the rear road is 0 too.
    """

    plant: Plant
    estimator: Any
    force_limit_per_motor: float
    weights: tuple[float, float, float]
    rho: float
    dt: float = 0.01
    horizon: int = HORIZON
    travel_limit: float = THESIS_LIMITS.travel_m
    preview: bool = True
    name: str = "mpc-preview"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    x_hat_log: list[np.ndarray] = field(default_factory=list, repr=False)
    solve_s: list[float] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        N = int(self.horizon)
        if N < 1 or N > 200:
            raise InputError("horizon", self.horizon, "an integer in [1, 200]")
        P_ = self.plant
        disc = discretize(P_, self.dt)
        Ad, Bd, Gd = disc.Ad, disc.Bd[:, 0], disc.Gd
        n = Ad.shape[0]
        C, D = output_map(P_)
        W = np.diag([1.0, *self.weights])
        Q = C.T @ W @ C * self.dt
        S = (C.T @ W @ D)[:, None] * self.dt
        R = np.array([[float(D @ W @ D) + self.rho]]) * self.dt
        Pn = scipy.linalg.solve_discrete_are(Ad, Bd[:, None], 0.5 * (Q + Q.T), R, s=S)
        # Predictions: X_j = Sx_j x0 + Su_j U + Sw_j Wr (j = 0 … N), Wr the rear road velocities.
        Sx = np.zeros((N + 1, n, n))
        Su = np.zeros((N + 1, n, N))
        Sw = np.zeros((N + 1, n, N))
        Sx[0] = np.eye(n)
        for j in range(N):
            Sx[j + 1] = Ad @ Sx[j]
            Su[j + 1] = Ad @ Su[j]
            Su[j + 1][:, j] += Bd
            Sw[j + 1] = Ad @ Sw[j]
            Sw[j + 1][:, j] += Gd[:, 1]
        # Stage cost Σ_j [x_j; u_j]ᵀ [[Q, S], [Sᵀ, R]] [x_j; u_j] + terminal x_Nᵀ Pn x_N.
        H = np.zeros((N, N))
        self._fx = np.zeros((N, n))
        self._fw = np.zeros((N, N))
        for j in range(N):
            E_u = np.zeros((1, N))
            E_u[0, j] = 1.0
            Mx, Mu, Mw = Sx[j], Su[j], Sw[j]
            H += Mu.T @ Q @ Mu + Mu.T @ S @ E_u + E_u.T @ S.T @ Mu + E_u.T @ R @ E_u
            self._fx += Mu.T @ Q @ Mx + E_u.T @ S.T @ Mx
            self._fw += Mu.T @ Q @ Mw + E_u.T @ S.T @ Mw
        H += Su[N].T @ Pn @ Su[N]
        self._fx += Su[N].T @ Pn @ Sx[N]
        self._fw += Su[N].T @ Pn @ Sw[N]
        H = 0.5 * (H + H.T)
        # Constraints: forces, then x3 and x4 at j = 1 … N.
        travel_rows = np.vstack([Su[j][[2, 3]] for j in range(1, N + 1)])  # (2N, N)
        self._tx = np.vstack([Sx[j][[2, 3]] for j in range(1, N + 1)])
        self._tw = np.vstack([Sw[j][[2, 3]] for j in range(1, N + 1)])
        self._N, self._n = N, n
        self._u_max = WHEELS_PER_AXLE * self.force_limit_per_motor
        # Scaled v = u / u_max ∈ [−1, 1], travels in units of the limit (one tolerance for all rows).
        su, st = self._u_max, self.travel_limit
        self._scale = su
        H = H * su * su
        self._fx, self._fw = self._fx * su, self._fw * su
        self._tx, self._tw = self._tx / st, self._tw / st
        # DAQP's form: N simple bounds on v, then the 2N travel rows.
        travel = np.ascontiguousarray(travel_rows * (su / st))
        self._l0 = -np.ones(3 * N)
        self._u0 = np.ones(3 * N)
        # Bounds rewritten each tick (a tick's relaxed rows do not outlive it).
        self._l, self._u = self._l0.copy(), self._u0.copy()
        self._zeros = np.zeros(N)
        self._q = np.zeros(N)  # the linear term, rewritten each tick by the compiled call
        self._qp = _QP(np.ascontiguousarray(H), travel, self._l0, self._u0)
        self._relaxed = None
        self._delay_ticks = P_.params.wheelbase / P_.speed_mps / self.dt
        self._history_arrays()
        self._reset_history()

    def _history_arrays(self) -> None:
        """The front road history and its interpolation points, made once: the compiled
        loop holds their addresses (:meth:`compiled_law`), so a reset zeroes them in place."""
        m = int(math.ceil(self._delay_ticks)) + self._N + 2
        self._front = np.zeros(m)  # estimated front road velocity of the last m ticks, newest last
        # rear_preview's interpolation points (fixed: the delay and the history's length are).
        self._front_ticks = np.arange(m)
        self._preview_at = m - 1 - (self._delay_ticks - np.arange(self._N))
        # np.interp's interpolation, for the compiled tick (halfcar_mj.laws.qp_vectors).
        at = self._preview_at
        j = np.clip(np.floor(at), 0, m - 2).astype(np.int64)  # 0 before the first sample
        kind = ((at == j) | (at < 0) | (at >= m - 1)).astype(np.int64)
        j[at >= m - 1] = m - 1
        self._at = (j, at - j, at - (j + 1), kind)

    def _reset_history(self) -> None:
        self._front[:] = 0.0
        self._x1_prev = None
        self._u_applied = 0.0

    def reset(self) -> None:
        self._reset_estimation()
        self.solve_s.clear()
        self._reset_history()
        self._qp.reset()  # a run's first tick starts from no active set, whatever ran before

    def rear_preview(self) -> np.ndarray:
        """The rear road velocity over the horizon [m/s]: the front's, a wheelbase earlier (interpolated)."""
        if not self.preview:
            return np.zeros(self._N)
        # Tick j of the horizon sees the front road of (delay − j) ticks before now (newest last).
        return np.interp(self._preview_at, self._front_ticks, self._front)

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        return self._command(t, self._estimate(y, x_true))

    def compiled_law(self) -> FeedbackLaw | None:
        """For :mod:`halfcar_mj.compiled`: the filter and the QP's vectors in the kernel
        (:class:`halfcar_mj.laws.PreviewQPLaw`), DAQP's solve here; for a subclass
        that commands or solves otherwise, the filter in the kernel and its law here
        (None: a subclass with its own tick, estimate or applied force, or a filterpy
        filter)."""
        cls = type(self)
        if cls.tick is not PreviewMPC.tick:
            return None
        fb = self._command_law(lambda t, y, x_hat: self._command(t, x_hat))
        if fb is None or any(getattr(cls, name) is not getattr(PreviewMPC, name) for name in ("_command", "_solve")):
            return fb
        arrays = dict(front=self._front, fx=self._fx, fw=self._fw, tx=self._tx, tw=self._tw, l0=self._l0,
                      u0=self._u0, q=self._q, l=self._l, u=self._u, at_j=self._at[0], at_frac=self._at[1],
                      at_frac_right=self._at[2], at_kind=self._at[3])

        def commit(x1_prev: float | None) -> None:
            self._x1_prev = x1_prev

        return dataclasses.replace(fb, preview_qp=PreviewQPLaw(
            dt=float(self.dt), arrays=arrays, preview=bool(self.preview), solve=self._solve,
            state=lambda: self._x1_prev, commit=commit))

    def _command(self, t: float, x: np.ndarray) -> float:
        """The tick's force [N] from its estimate ``x`` (8,)."""
        # Front road velocity from the front estimate: ż0f = ẋ1 + ż_uf.
        x0 = float(x[0])
        v_front = 0.0 if self._x1_prev is None else (x0 - self._x1_prev) / self.dt + float(x[4])
        self._x1_prev = x0
        q = self._q
        jit.fast(qp_vectors)(np.ascontiguousarray(x, dtype=np.float64), v_front, self._front, *self._at,
                                 self.preview, self._fx, self._fw, self._tx, self._tw, self._l0, self._u0, q, self._l,
                                 self._u)
        return self._remember(self._solve(t, q))

    def _solve(self, t: float, q: np.ndarray | None = None) -> float:
        """The tick's force [N] from the QP whose linear term (``q``, default the kept
        one) and bounds (``self._l``, ``self._u``) are written: DAQP's solve, its
        relaxations and their events, the solve time kept."""
        q = self._q if q is None else q
        l, u = self._l, self._u
        qp = self._qp
        t0 = time.perf_counter()
        qp.update(q, l, u)
        solved, x_opt = qp.solve()
        if not solved:
            # Travel constraints infeasible: drop the front strut's rows first, then the rear's.
            front_rows = self._N + 2 * np.arange(self._N)
            l[front_rows], u[front_rows] = -1e30, 1e30
            qp.update(None, l, u)
            solved, x_opt = qp.solve()
            what = "front travel constraint dropped"
            if not solved:
                l[self._N:], u[self._N:] = -1e30, 1e30
                qp.update(None, l, u)
                solved, x_opt = qp.solve()
                what = "travel constraints infeasible, force limits only"
            self.events.append({"t": float(t), "event": f"mpc: {what}"})
        self.solve_s.append(time.perf_counter() - t0)
        # x·0 is NaN exactly when an entry is not finite (np.isfinite(x).all(), in one call).
        if not solved or not math.isfinite(x_opt.dot(self._zeros)):
            u0 = 0.0
            self.events.append({"t": float(t), "event": f"mpc: solver failed ({qp.status()}), zero force"})
        else:
            # np.clip's value for a finite number, without its dispatch.
            u0 = min(max(float(x_opt[0] * self._scale), -self._u_max), self._u_max)
        return u0


#: DAQP's exit flags (its ``constants.h``); a positive one is a solution.
DAQP_EXIT = {2: "soft optimal", 1: "optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
             -4: "iteration limit", -5: "nonconvex", -6: "overdetermined initial active set", -7: "time limit",
             -8: "unsupported"}


class _QP:
    """The tick's QP, min ½ vᵀHv + qᵀv s.t. l ≤ [v; T v] ≤ u, in one DAQP workspace.

    Parameters
    ----------
    H, T : ndarray, shapes (N, N), (2N, N)
        The condensed Hessian (scaled forces, positive definite), the travel rows (in
        units of the travel limit).
    l, u : ndarray, shape (3N,)
        The bounds it is set up with: the N forces' (simple bounds), then the travel rows'.
        ±1e30 (DAQP's infinity) leaves a row free.

    Warm-started from the previous solve's working set (:meth:`reset` forgets it).
    """

    def __init__(self, H: np.ndarray, T: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        self._setup = (H, T, l.copy(), u.copy())
        self.reset()

    def reset(self) -> None:
        """A fresh workspace: no active set carried over."""
        H, T, l, u = self._setup
        self.model = daqp.Model()
        self.model.setup(H, np.zeros(H.shape[0]), T, u.copy(), l.copy(), np.zeros(l.size, dtype=np.intc))
        self.flag = 0

    def update(self, q: np.ndarray | None, l: np.ndarray, u: np.ndarray) -> None:
        """New bounds, and a new linear term unless ``q`` is None."""
        if q is None:
            self.model.update(bupper=u, blower=l)
        else:
            self.model.update(f=q, bupper=u, blower=l)

    def solve(self) -> tuple[bool, np.ndarray]:
        """(solved, v): v the optimum where solved."""
        x, _, flag, _ = self.model.solve()
        self.flag = int(flag)
        return self.flag > 0, x

    def status(self) -> str:
        """The last solve's exit, in words."""
        return DAQP_EXIT.get(self.flag, f"exit flag {self.flag}")
