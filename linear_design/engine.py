"""The linear engine: the Eq 2.9 plant driven through time by the wheels' road inputs.

The road heights z0f, z0r are given at the physics step dt; between samples the road
is taken as piecewise linear in time (which is what a piecewise-linear profile h(x)
gives at constant speed, up to the grid of the profile), so the road velocity
w = ż0 is piecewise constant and the zero-order-hold discretisation of (A, [B G]) is
exact for it. The plant states then stay consistent with the sampled road:
x1 = z0f − zf holds at every sample without drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from halfcar_mj.errors import InputError
from linear_design.plant import Plant

__all__ = ["Discrete", "discretize", "LinearSeries", "simulate_open_loop"]


@dataclass(frozen=True)
class Discrete:
    """Exact ZOH discretisation x[k+1] = Ad x[k] + Bd u[k] + Gd w[k].

    Attributes
    ----------
    Ad : ndarray, shape (8, 8)
    Bd : ndarray, shape (8, 1)
    Gd : ndarray, shape (8, 2)
    dt : float
        Step [s].
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Gd: np.ndarray
    dt: float


def discretize(plant: Plant, dt: float, *, A: np.ndarray | None = None) -> Discrete:
    """Zero-order-hold discretisation of the plant (inputs u and w held over dt).

    Parameters
    ----------
    plant : Plant
    dt : float
        Step [s].
    A : ndarray, shape (8, 8), optional
        Use this dynamics matrix instead of ``plant.A`` (e.g. a closed loop A − B K).
    """
    if not dt > 0:
        raise InputError("dt", dt, "a step > 0 s")
    A = plant.A if A is None else A
    n = A.shape[0]
    BG = np.hstack([plant.B, plant.G])
    m = BG.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = BG * dt
    E = scipy.linalg.expm(M)
    return Discrete(Ad=E[:n, :n], Bd=E[:n, n : n + 1], Gd=E[:n, n + 1 :], dt=dt)


@dataclass(frozen=True)
class LinearSeries:
    """States and outputs of a linear run at every physics step.

    Attributes
    ----------
    t : ndarray, shape (n,)
        [s]
    x : ndarray, shape (n, 8)
        States x1..x8 (SI).
    u : ndarray, shape (n,)
        Applied total rear force [N].
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray


def simulate_open_loop(
    plant: Plant,
    t: np.ndarray,
    z0f: np.ndarray,
    z0r: np.ndarray,
    *,
    u: np.ndarray | None = None,
    K: np.ndarray | None = None,
    x0: np.ndarray | None = None,
) -> LinearSeries:
    """Simulate from equilibrium with a known force sequence or a true-state feedback.

    Parameters
    ----------
    plant : Plant
    t : ndarray, shape (n,)
        Uniform time grid [s].
    z0f, z0r : ndarray, shape (n,)
        Road heights under the front and rear wheels at ``t`` [m].
    u : ndarray, shape (n,), optional
        Total rear force held over each step [N]; zero when omitted.
    K : ndarray, shape (8,), optional
        Continuous state feedback u = −K x folded into the dynamics (no sampling; the
        sampled controller path is the closed-loop runner's job).
    x0 : ndarray, shape (8,), optional
        Initial deviation state; equilibrium when omitted.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError("t", t.shape, "a 1-D time grid with at least two samples")
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-9, atol=1e-12):
        raise InputError("t", "non-uniform", "a uniform time grid")
    disc = discretize(plant, dt, A=plant.closed_loop_A(K))
    w = np.stack([np.diff(z0f), np.diff(z0r)], axis=1) / dt  # (n-1, 2) piecewise-constant ż0
    uu = np.zeros(t.size) if u is None else np.asarray(u, dtype=float)
    x = np.zeros((t.size, plant.n_states))
    if x0 is not None:
        x[0] = x0
    Ad, Bd, Gd = disc.Ad, disc.Bd[:, 0], disc.Gd
    forced = w @ Gd.T + (uu[:-1, None] * Bd[None, :] if K is None else 0.0)
    for k in range(t.size - 1):
        x[k + 1] = Ad @ x[k] + forced[k]
    if K is not None:
        uu = -(x @ np.asarray(K, dtype=float).reshape(-1))
    return LinearSeries(t=t, x=x, u=uu)
