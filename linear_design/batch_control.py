"""Vectorised runtime controllers for :func:`halfcar_mj.batch.run_batch`.

:class:`BatchStateFeedback` is B copies of :class:`linear_design.controllers.StateFeedback`
with their Kalman filters (:class:`linear_design.kalman.KalmanEstimator`): the gains of
the filter do not depend on the data, so all B filters share one gain schedule, and each
run's update is :func:`halfcar_mj.laws.kalman_update`, the single estimator's own.
"""

from __future__ import annotations

import numpy as np

from halfcar_mj import compiled
from halfcar_mj.errors import InputError
from halfcar_mj.laws import kalman_update
from halfcar_mj.protocol import applied_force
from linear_design.kalman import KalmanDesign

__all__ = ["BatchStateFeedback", "BatchKalman"]


class BatchStateFeedback:
    """u = −K x̂ for B runs, x̂ from B Kalman filters of one design.

    Parameters
    ----------
    K : ndarray, shape (8,) or (B, 8)
        Gain for u = −K x: one for all runs, or one per run (a population).
    design : KalmanDesign
        The filter, shared by every run.
    batch : int
        B.
    force_limit_per_motor : float
        Each motor's limit [N] (what the motors delivered is the filters' input).
    name : str
    """

    active = True

    def __init__(self, K: np.ndarray, design: KalmanDesign, batch: int, *, force_limit_per_motor: float,
                 name: str = "state-feedback") -> None:
        if batch < 1:
            raise InputError("batch", batch, "an integer >= 1")
        self.B = int(batch)
        K = np.asarray(K, dtype=float)
        if K.shape not in ((8,), (self.B, 8)) or not np.all(np.isfinite(K)):
            raise InputError("K", K.shape, f"8 finite gains, or ({self.B}, 8)")
        self.K = K
        self.name = name
        self.events: list[dict] = []
        self.force_limit_per_motor = float(force_limit_per_motor)
        self.filters = BatchKalman(design, self.B)
        self.reset()

    def reset(self) -> None:
        """Zero every estimate (x̂(0|0) = 0, Section 3.2.1) and the remembered forces."""
        self.filters.reset()
        self._u_applied = np.zeros(self.B)
        self.x_hat_log: list[np.ndarray] = []

    @property
    def x_hat(self) -> np.ndarray:
        """The B estimates, (B, 8)."""
        return self.filters.x_hat

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> np.ndarray:
        """Commands (B,) [N] from readings (B, 3) (the ``Controller`` protocol, batched).

        ``x_true`` is not used: the filters estimate the states. Each filter is fed the
        force its motors delivered last period (the command after the per-motor clip).
        """
        self.x_hat_log.append(self.filters.update(y, self._u_applied))
        if self.K.ndim == 1:
            cmd = -(self.x_hat @ self.K)
        else:
            cmd = -np.einsum("bi,bi->b", self.x_hat, self.K)
        self._u_applied = applied_force(cmd, self.force_limit_per_motor)
        return cmd


class BatchKalman:
    """B Kalman filters of one design: one gain schedule, each run's update
    :func:`halfcar_mj.laws.kalman_update` (all B in one compiled call where Numba is).

    Parameters
    ----------
    design : KalmanDesign
    batch : int
        B.
    """

    def __init__(self, design: KalmanDesign, batch: int) -> None:
        self.B = int(batch)
        self._Ad = design.Ad
        self._Bd1 = np.ascontiguousarray(design.Bd[:, 0])
        self._C = design.C
        self._D1 = np.ascontiguousarray(design.D[:, 0])
        self._design = design
        self._gains = np.empty((0, 8, design.C.shape[0]))
        self.reset()

    def reset(self) -> None:
        """x̂(0|0) = 0 for every run (Section 3.2.1)."""
        self.x_hat = np.zeros((self.B, 8))
        self.k = 0

    def _gain(self, k: int) -> np.ndarray:
        if k >= self._gains.shape[0]:
            self._gains, _ = self._design.gain_sequence(max(2 * k + 1, 512), covariances=False)
        return self._gains[k]

    def update(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The estimates (B, 8) from readings ``y`` (B, m) and the forces [N] (B,) applied
        since the last readings; a new array each call."""
        y = np.ascontiguousarray(y, dtype=float)
        u = np.ascontiguousarray(u, dtype=float)
        Kk, predict = self._gain(self.k), self.k > 0
        x_hat = np.empty_like(self.x_hat)
        if compiled.available():  # the rows in one compiled call
            compiled.kernel().kalman_rows(self._Ad, self._Bd1, self._C, self._D1, Kk, self.x_hat, y, u, predict,
                                          x_hat)
        else:
            for b in range(self.B):
                x_hat[b] = kalman_update(self._Ad, self._Bd1, self._C, self._D1, Kk, self.x_hat[b], y[b], float(u[b]),
                                         predict)
        self.x_hat = x_hat
        self.k += 1
        return x_hat
