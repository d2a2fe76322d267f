"""The small interface both simulators drive (mujoco-free, so linear_design can use it).

A controller is ticked once per sensor/controller period with the noisy measurements
y = [z̈_r, θ̇, z̈_s] (Eq 2.6) and returns the total rear force command [N]; the
simulator splits it between the two motors, clips each to its limit and holds it
(zero-order hold) until the next tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "Passive", "applied_force", "MOTORS"]

#: Two linear motors at the rear (DESIGN.md: the rear "wheel" stands for two wheels).
MOTORS = 2


def applied_force(u_cmd: float, force_limit_per_motor: float) -> float:
    """Total force two motors deliver for a total command [N].

    The command is split equally and each motor clipped to ±``force_limit_per_motor``:
    the one actuator model of both simulators and of every controller that has to
    know what was applied (its Kalman filter does).
    """
    f = force_limit_per_motor
    return MOTORS * min(max(u_cmd / MOTORS, -f), f)


@runtime_checkable
class Controller(Protocol):
    """What a simulator drives.

    Attributes
    ----------
    active : bool
        Whether the car has motors (and the active rear damper c_r_active).
    events : list of dict
        Notable moments the controller wants logged (gain switches, ...); may be empty.
    """

    active: bool
    events: list[dict[str, Any]]

    def reset(self) -> None:
        """Return to the initial state (estimates, integrators, switching logic)."""

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        """Total rear force command [N].

        Parameters
        ----------
        t : float
            Time [s].
        y : ndarray, shape (3,)
            Noisy [z̈_r, θ̇, z̈_s] sampled now, with the previous command still applied.
        x_true : ndarray, shape (8,)
            True states x1..x8, for oracle controllers only (separating estimation
            error from model error); a real controller must not use it.
        """


@dataclass
class Passive:
    """No motors; the passive rear damper is fitted."""

    active: bool = False
    events: list[dict[str, Any]] = field(default_factory=list)

    def reset(self) -> None:  # noqa: D102
        pass

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:  # noqa: D102
        return 0.0
