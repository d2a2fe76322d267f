"""Vectorised runtime controllers for :func:`halfcar_mj.batch.run_batch`.

:class:`BatchStateFeedback` is B copies of :class:`linear_design.controllers.StateFeedback`
with their Kalman filters (:class:`linear_design.kalman.KalmanEstimator`) advanced as
arrays: the gains of the filter do not depend on the data, so all B filters share one
gain schedule and every tick is a few (B, 8) matrix products. The same equations as
the single estimator; the results agree to rounding (a test: 1e-12).
"""

from __future__ import annotations

import numpy as np

from halfcar_mj.errors import InputError
from linear_design.kalman import KalmanDesign

__all__ = ["BatchStateFeedback"]


class BatchStateFeedback:
    """u = −K x̂ for B runs, x̂ from B Kalman filters of one design.

    Parameters
    ----------
    K : ndarray, shape (8,) or (B, 8)
        Gain for u = −K x: one for all runs, or one per run (a population).
    design : KalmanDesign
        The filter (its model, noise, P0); shared by every run.
    batch : int
        B.
    """

    active = True

    def __init__(self, K: np.ndarray, design: KalmanDesign, batch: int) -> None:
        if batch < 1:
            raise InputError("batch", batch, "an integer >= 1")
        self.B = int(batch)
        K = np.asarray(K, dtype=float)
        if K.shape not in ((8,), (self.B, 8)) or not np.all(np.isfinite(K)):
            raise InputError("K", K.shape, f"8 finite gains, or ({self.B}, 8)")
        self.K = K
        self._Ad = design.Ad
        self._Bd1 = np.ascontiguousarray(design.Bd[:, 0])
        self._C = design.C
        self._D1 = np.ascontiguousarray(design.D[:, 0])
        self._design = design
        self._gains = np.empty((0, 8, 3))
        self.reset()

    def reset(self) -> None:
        """Zero every estimate (x̂(0|0) = 0, Section 3.2.1)."""
        self.x_hat = np.zeros((self.B, 8))
        self._k = 0

    def _gain(self, k: int) -> np.ndarray:
        if k >= self._gains.shape[0]:
            self._gains, _ = self._design.gain_sequence(max(2 * k + 1, 512))
        return self._gains[k]

    def tick(self, k: int, y: np.ndarray, u_applied_prev: np.ndarray) -> np.ndarray:
        """Commands (B,) [N] from readings (B, 3) and last period's applied force (B,)."""
        y = np.asarray(y, dtype=float)
        u = np.asarray(u_applied_prev, dtype=float)
        Kk = self._gain(self._k)
        if self._k:
            xp = self.x_hat @ self._Ad.T + u[:, None] * self._Bd1[None, :]
        else:
            xp = self.x_hat  # the first reading updates the prior x̂(0|0) directly
        innov = (y - u[:, None] * self._D1[None, :]) - xp @ self._C.T
        self.x_hat = xp + innov @ Kk.T
        self._k += 1
        if self.K.ndim == 1:
            return -(self.x_hat @ self.K)
        return -np.einsum("bi,bi->b", self.x_hat, self.K)
