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


def run_sampled(
    plant: Plant,
    t: np.ndarray,
    z0f: np.ndarray,
    z0r: np.ndarray,
    controller,
    *,
    rng: np.random.Generator,
    noise,
    control_dt: float,
    force_limit_per_motor: float,
    tire_static: tuple[float, float],
):
    """The sampled closed loop on the continuous plant, like for like with MuJoCo.

    Every ``control_dt`` the measurements y = C x + D u (the force still held from the
    previous tick) get Table 3.1 noise, the controller returns a total command, which is
    split between the two motors, clipped per motor and held (zero-order hold) for the
    next period; the plant is propagated exactly in between (road velocity piecewise
    constant per physics step, force constant over the period).

    Parameters
    ----------
    plant : Plant
        The simulated plant (its coupling and rear damping are the run's).
    t : ndarray, shape (n,)
        Physics time grid [s], a whole number of control periods.
    z0f, z0r : ndarray, shape (n,)
        Road heights under the wheels at ``t`` [m].
    controller : halfcar_mj.protocol.Controller
    rng : numpy.random.Generator
        Sensor noise.
    noise : halfcar_mj.sensors.SensorNoise
    control_dt : float
        [s]
    force_limit_per_motor : float
        [N]
    tire_static : (float, float)
        Static axle loads [N], for the tire forces.

    Returns
    -------
    series : halfcar_mj.runio.RunSeries
    y_meas : ndarray, shape (n_ticks + 1, 3)
    """
    from halfcar_mj.protocol import applied_force
    from halfcar_mj.runio import RunSeries
    from halfcar_mj.sensors import NoisySensors

    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0])
    n_sub = int(round(control_dt / dt))
    if n_sub < 1 or abs(n_sub * dt - control_dt) > 1e-12 or (t.size - 1) % n_sub:
        raise InputError("control_dt", control_dt, f"a whole multiple of dt = {dt} s dividing the run")
    n_ticks = (t.size - 1) // n_sub
    disc = discretize(plant, dt)
    w = np.stack([np.diff(z0f), np.diff(z0r)], axis=1) / dt  # (n-1, 2)
    # Over one period: x_{k+1} = Φ x_k + Γ u_k + r_k, with the road term r_k summed exactly.
    Phi = np.linalg.matrix_power(disc.Ad, n_sub)
    powers = [np.eye(plant.n_states)]
    for _ in range(n_sub - 1):
        powers.append(disc.Ad @ powers[-1])
    Gam = sum(powers) @ disc.Bd  # (8, 1)
    Mj = np.stack([powers[n_sub - 1 - j] @ disc.Gd for j in range(n_sub)])  # (n_sub, 8, 2)
    W = w[: n_ticks * n_sub].reshape(n_ticks, n_sub, 2)
    r = np.einsum("kjw,jiw->ki", W, Mj)  # (n_ticks, 8)

    sensors = NoisySensors(rng, noise)
    controller.reset()
    C, D = plant.C, plant.D[:, 0]
    c_sma, d_sma = plant.output("sma")
    f_lim = force_limit_per_motor
    x = np.zeros(plant.n_states)
    u_held = 0.0
    n = n_ticks + 1
    X = np.empty((n, plant.n_states))
    y_log = np.empty((n, 3))
    u_cmd_log = np.zeros(n)
    u_log = np.zeros(n)
    gam = Gam[:, 0]
    for k in range(n):
        y = sensors.measure(C @ x + D * u_held)
        if controller.active:
            u_cmd = float(controller.tick(k * control_dt, y, x))
            if not np.isfinite(u_cmd):
                raise InputError("controller", u_cmd, f"a finite force command (tick {k}, t = {k * control_dt:.4f} s)")
            u_held = applied_force(u_cmd, f_lim)
            u_cmd_log[k] = u_cmd
        X[k] = x
        y_log[k] = y
        u_log[k] = u_held
        if k < n_ticks:
            x = Phi @ x + gam * u_held + r[k]
    sl = slice(0, n_ticks * n_sub + 1, n_sub)
    series = RunSeries(
        t=t[sl], z0f=np.asarray(z0f)[sl], z0r=np.asarray(z0r)[sl], x=X, sma=X @ c_sma + d_sma * u_log,
        u_cmd=u_cmd_log, u=u_log,
        tire_force_front=tire_static[0] + X @ plant.output("tire_load_front")[0],
        tire_force_rear=tire_static[1] + X @ plant.output("tire_load_rear")[0],
        bilateral_tire=True,
    )
    return series, y_log
