"""What every runtime controller with a Kalman filter shares.

The state from the noisy measurements (or the true state, ``estimator=None``), the
filter told the force really delivered last period
(:func:`halfcar_mj.protocol.applied_force`). Subclasses (dataclasses) declare
``estimator``, ``force_limit_per_motor``, ``events`` and ``x_hat_log`` and call
:meth:`_estimate`, :meth:`_remember` and :meth:`_reset_estimation`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from halfcar_mj.laws import FeedbackLaw, SlidingLaw
from halfcar_mj.protocol import applied_force
from linear_design.kalman import KalmanEstimator

__all__ = ["EstimatingController", "kernel_filter"]


def kernel_filter(est: object | None) -> bool:
    """Whether :mod:`halfcar_mj.compiled` can run this estimator: none (the true state)
    or the numpy Kalman filter; a filterpy one is its controller's own tick's."""
    return est is None or (isinstance(est, KalmanEstimator) and est.backend == "numpy")


class EstimatingController:
    """Mixin: state estimate in, applied force remembered (see module doc)."""

    estimator: object | None
    force_limit_per_motor: float
    events: list
    x_hat_log: list

    @property
    def oracle(self) -> bool:
        """True when the controller uses the true states."""
        return self.estimator is None

    def applied(self, u_cmd: float) -> float:
        """The force the two motors deliver for a total command [N]."""
        return applied_force(u_cmd, self.force_limit_per_motor)

    def _reset_estimation(self) -> None:
        self._u_applied = 0.0
        self.events.clear()
        self.x_hat_log.clear()
        if self.estimator is not None:
            self.estimator.reset()

    def _estimate(self, y: np.ndarray, x_true: np.ndarray) -> np.ndarray:
        """x̂ for this tick (logged), from the filter fed the last applied force."""
        x_hat = np.asarray(x_true, float) if self.estimator is None else self.estimator.step(y, self._u_applied)
        x_hat = np.array(x_hat, dtype=float)
        self.x_hat_log.append(x_hat)
        return x_hat

    def _remember(self, u_cmd: float) -> float:
        """Store what the motors will deliver for ``u_cmd``; returns ``u_cmd``."""
        self._u_applied = self.applied(u_cmd)
        return u_cmd

    def _feedback_law(self, K: np.ndarray, sliding: SlidingLaw | None = None) -> FeedbackLaw | None:
        """The controller for :mod:`halfcar_mj.compiled`: its gain or law and its filter
        (None: a filterpy filter, or a subclass with its own estimate or applied force,
        whose own tick the kernel calls)."""
        est = self.estimator
        if not kernel_filter(est):
            return None
        cls = type(self)
        if (cls._estimate is not EstimatingController._estimate or cls._remember is not EstimatingController._remember
                or cls.applied is not EstimatingController.applied):
            return None  # a subclass that estimates or remembers otherwise: the kernel's filter is not its
        return FeedbackLaw(
            K=K,
            filter=None if est is None else est.matrices,
            gains=None if est is None else est.gains_through,
            state=lambda: (np.zeros(8) if est is None else est.x_hat, 0 if est is None else est.k, self._u_applied),
            commit=self._commit_compiled,
            sliding=sliding,
            force_limit_per_motor=float(self.force_limit_per_motor),
        )

    def _command_law(self, command) -> FeedbackLaw | None:
        """The controller for :mod:`halfcar_mj.compiled` when its law of the estimate is
        Python, ``command(t, y, x_hat)``: the kernel runs the filter (None: a filterpy
        filter, whose own tick the kernel calls)."""
        fb = self._feedback_law(np.zeros(8))
        return None if fb is None else dataclasses.replace(fb, command=command)

    def _commit_compiled(self, x_hat_rows: np.ndarray, s_rows: np.ndarray, k: int, u_applied: float) -> None:
        """What ``nb`` ticks of ``tick`` leave behind, from the compiled loop."""
        self.x_hat_log.extend(x_hat_rows)
        self._u_applied = u_applied
        if self.estimator is not None:
            self.estimator.set_state(x_hat_rows[-1], k)
