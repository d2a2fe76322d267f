"""What every runtime controller with a Kalman filter shares.

A controller ticked every 10 ms estimates the state from the noisy measurements (or
takes the true state, ``estimator=None``: oracle), and must tell its filter the force
the motors really delivered last period, which is the command after the per-motor
clip (:func:`halfcar_mj.protocol.applied_force`). Subclasses (dataclasses) declare
``estimator``, ``force_limit_per_motor``, ``events`` and ``x_hat_log`` and call
:meth:`_estimate`, :meth:`_remember` and :meth:`_reset_estimation`.
"""

from __future__ import annotations

import numpy as np

from halfcar_mj.protocol import applied_force

__all__ = ["EstimatingController"]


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
