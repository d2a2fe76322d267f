"""The linear engine: the Eq 2.9 plant driven through time by the wheels' road inputs.

The road is piecewise linear in time between physics steps, so ż0 is piecewise constant and
the ZOH discretisation of (A, [B G]) is exact (x1 = z0f − zf holds without drift). No stops
and no lift-off: a run whose x1 … x4 passes :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`
stops with a one-line :class:`~halfcar_mj.errors.SimulationError` naming tick, time, state, value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg

from halfcar_mj import compiled, jit
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.laws import sampled_reading, sampled_step
from halfcar_mj.limits import DIVERGENCE_BOUND_M
from halfcar_mj.loop import BLOCK_TICKS, Block, NoiseStream, diverged, first_beyond, run_ticks
from halfcar_mj.params import WHEELS_PER_AXLE
from halfcar_mj.runio import MemorySink, RunSeries
from halfcar_mj.sensors import SensorNoise
from linear_design.plant import Plant

__all__ = ["body_columns", "Discrete", "discretize", "LinearSeries", "simulate_open_loop", "run_sampled", "run_sampled_blocks",
           "run_continuous"]


@dataclass(frozen=True)
class Discrete:
    """Exact ZOH discretisation x[k+1] = Ad x[k] + Bd u[k] + Gd w[k], step ``dt`` [s].

    Attributes ``Ad``, ``Bd``, ``Gd``: shapes (8, 8), (8, 1), (8, 2).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Gd: np.ndarray
    dt: float


def discretize(plant: Plant, dt: float, *, A: np.ndarray | None = None) -> Discrete:
    """Zero-order-hold discretisation of the plant (inputs u and w held over dt [s]).

    ``A`` (8, 8), optional: used instead of ``plant.A`` (e.g. a closed loop A − B K).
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
    """States and outputs of a linear run at every physics step: ``t`` (n,) [s], ``x``
    (n, 8) states x1..x8 (SI), ``u`` (n,) applied total rear force [N]."""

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
        Continuous state feedback u = −K x folded into the dynamics (no sampling).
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


class _SampledPlant:
    """The Eq 2.9 plant as :func:`halfcar_mj.loop.run_ticks` drives it.

    Between ticks x_{k+1} = Φ x_k + Γ u_k + r_k exactly (Φ = Ad^{n_sub}, Γ the held force's
    response, r_k the road's, summed per physics step), held a block of ticks at a time. A
    tick whose x1 … x4 exceeds ``bound`` [m] stops the run (:func:`halfcar_mj.loop.diverged`).
    """

    def __init__(self, plant: Plant, Phi: np.ndarray, gam: np.ndarray, road_terms, n: int,
                 channels: tuple[str, ...], *, bound: float, period_s: float) -> None:
        self.Phi, self.gam, self.road_terms = np.ascontiguousarray(Phi), np.ascontiguousarray(gam), road_terms
        self.bound, self.period = bound, period_s
        # The measured outputs: Table 3.1's three (Eq 2.6), or the ride-height preset's six.
        C, D = plant.outputs(channels)
        self.C, self.D = np.ascontiguousarray(C), np.ascontiguousarray(D[:, 0])
        self.x = np.zeros(plant.n_states)
        self.u_held = 0.0
        nb = min(BLOCK_TICKS, n)
        self.X = np.empty((nb, plant.n_states))
        self.u = np.zeros(nb)
        self.n = n
        self.k = 0
        self.k0 = 0
        self.r = road_terms(0, min(BLOCK_TICKS, n - 1))

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        if self.k - self.k0 == BLOCK_TICKS:  # the previous block has been handed on
            self.k0 = self.k
            self.r = self.road_terms(self.k, min(self.k + BLOCK_TICKS, self.n - 1))
        x, b = self.x, self.bound
        if abs(x[0]) > b or abs(x[1]) > b or abs(x[2]) > b or abs(x[3]) > b:  # the kernel's test, in its order
            raise self.divergence(self.k, x)
        return x, jit.fast(sampled_reading)(self.C, self.D, x, self.u_held)

    def divergence(self, k: int, x: np.ndarray) -> Exception:
        """The error of tick k, whose state x is beyond the bound."""
        _, i = first_beyond(x[None, :4], self.bound)
        return diverged(f"tick {k}", k * self.period, i, float(x[i]), self.bound)

    def act(self, u_applied: float | None) -> None:
        if u_applied is not None:
            self.u_held = u_applied
        j = self.k - self.k0
        self.X[j] = self.x
        self.u[j] = self.u_held

    def advance(self) -> None:
        self.x = jit.fast(sampled_step)(self.Phi, self.gam, self.x, self.u_held, self.r[self.k - self.k0])
        self.k += 1


def run_sampled(
    plant: Plant,
    t: np.ndarray,
    z0f: np.ndarray,
    z0r: np.ndarray,
    controller,
    *,
    rng: np.random.Generator,
    noise: SensorNoise,
    force_limit_per_motor: float,
    tire_static: tuple[float, float],
    control_dt: float | None = None,
    compiled_loop: bool = True,
    divergence_bound_m: float = DIVERGENCE_BOUND_M,
) -> tuple[RunSeries, np.ndarray]:
    """The sampled closed loop on the continuous plant, like for like with MuJoCo.

    Each period: noisy y = C x + D u (the previous force still held), a total command
    split between the motors, clipped and held (:func:`halfcar_mj.loop.run_ticks`, the
    MuJoCo engine's tick too); the plant propagated exactly in between.

    Parameters
    ----------
    plant : Plant
        The simulated plant (its coupling and rear damping are the run's).
    t : ndarray, shape (n,)
        Physics time grid [s], a whole number of control periods.
    z0f, z0r : ndarray, shape (n,)
        Road heights under the wheels at ``t`` [m].
    controller : halfcar_mj.protocol.Controller
    rng, noise : numpy.random.Generator, halfcar_mj.sensors.SensorNoise
        Sensor noise.
    force_limit_per_motor : float
        [N]
    tire_static : (float, float)
        Static axle loads [N], for the tire forces.
    control_dt : float, optional
        Controller period [s]; ``noise.period_s`` by default.
    compiled_loop : bool, keyword-only
        Run the loop compiled (:mod:`halfcar_mj.compiled`) where available (default), else
        in Python; the same numbers.
    divergence_bound_m : float, keyword-only
        [m] A run whose x1 … x4 passes it has diverged (default
        :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`).

    Returns
    -------
    series : halfcar_mj.runio.RunSeries
    y_meas : ndarray, shape (n_ticks + 1, 3)

    Raises
    ------
    SimulationError
        A non-finite reading or command, or a state beyond the divergence bound.
    """
    t = np.asarray(t, dtype=float)
    z0f, z0r = np.asarray(z0f, dtype=float), np.asarray(z0r, dtype=float)
    dt = float(t[1] - t[0])
    sink = MemorySink()
    run_sampled_blocks(plant, lambda i0, i1: (z0f[i0:i1], z0r[i0:i1]), controller, n_steps=t.size - 1, dt=dt,
                       rng=rng, noise=noise, force_limit_per_motor=force_limit_per_motor, tire_static=tire_static,
                       control_dt=control_dt, sink=sink, compiled_loop=compiled_loop,
                       divergence_bound_m=divergence_bound_m)
    return sink.result()


def _bound(divergence_bound_m: float) -> float:
    """The divergence bound [m], checked: > 0 and finite (NaN would switch the test off)."""
    return check_range("divergence_bound_m", divergence_bound_m, 0.0, math.inf, low_inclusive=False,
                       high_inclusive=False, unit="m")


def run_sampled_blocks(
    plant: Plant,
    wheel_inputs: Callable[[int, int], tuple[np.ndarray, np.ndarray]],
    controller,
    *,
    n_steps: int,
    dt: float,
    rng: np.random.Generator,
    noise: SensorNoise,
    force_limit_per_motor: float,
    tire_static: tuple[float, float],
    sink,
    control_dt: float | None = None,
    compiled_loop: bool = True,
    divergence_bound_m: float = DIVERGENCE_BOUND_M,
) -> None:
    """:func:`run_sampled` with the road given per block and the series handed on per block.

    Parameters
    ----------
    wheel_inputs : callable (i0, i1) -> (z0f, z0r)
        Road heights under the wheels at physics steps i0 … i1 − 1 (t = i·dt) [m].
    n_steps, dt : int, float
        Physics steps of the run (a whole number of control periods); physics step [s].
    sink : halfcar_mj.runio.RunSink
        Receives each block (series, readings, controller).

    The other parameters are :func:`run_sampled`'s.
    """
    control_dt = noise.period_s if control_dt is None else control_dt
    bound = _bound(divergence_bound_m)
    n_sub = int(round(control_dt / dt))
    if n_sub < 1 or abs(n_sub * dt - control_dt) > 1e-12 or n_steps % n_sub:
        raise InputError("control_dt", control_dt, f"a whole multiple of dt = {dt} s dividing the run")
    n_ticks = n_steps // n_sub
    disc = discretize(plant, dt)
    # Over one period: x_{k+1} = Φ x_k + Γ u_k + r_k, with the road term r_k summed exactly.
    Phi = np.linalg.matrix_power(disc.Ad, n_sub)
    powers = [np.eye(plant.n_states)]
    for _ in range(n_sub - 1):
        powers.append(disc.Ad @ powers[-1])
    Gam = sum(powers) @ disc.Bd  # (8, 1)
    Mj = np.stack([powers[n_sub - 1 - j] @ disc.Gd for j in range(n_sub)])  # (n_sub, 8, 2)

    def road_terms(k0: int, k1: int) -> np.ndarray:
        """r_k of ticks k0 … k1 − 1, from the road velocity of their physics steps."""
        zf, zr = wheel_inputs(k0 * n_sub, k1 * n_sub + 1)
        w = np.stack([np.diff(zf), np.diff(zr)], axis=1) / dt  # piecewise-constant ż0 per step
        return np.einsum("kjw,jiw->ki", w.reshape(k1 - k0, n_sub, 2), Mj)

    n = n_ticks + 1
    controller.reset()
    lin = _SampledPlant(plant, Phi, Gam[:, 0], road_terms, n, channels=noise.channels, bound=bound,
                        period_s=control_dt)
    c_sma, d_sma = plant.output("sma")
    c_tf, c_tr = plant.output("tire_load_front")[0], plant.output("tire_load_rear")[0]

    def on_block(b: Block) -> None:
        nb = b.k1 - b.k0
        X, u = lin.X[:nb], lin.u[:nb]
        zf, zr = wheel_inputs(b.k0 * n_sub, (b.k1 - 1) * n_sub + 1)
        series = RunSeries(
            t=np.arange(b.k0, b.k1) * n_sub * dt, z0f=zf[::n_sub], z0r=zr[::n_sub], x=X.copy(),
            sma=X @ c_sma + d_sma * u, u_cmd=b.u_cmd, u=u.copy(),
            tire_force_front=tire_static[0] + X @ c_tf, tire_force_rear=tire_static[1] + X @ c_tr,
            bilateral_tire=True, extra=body_columns(plant, X, u),
        )
        sink.add(series, b.y_meas, controller)

    stream = NoiseStream(rng, noise)
    fast, fb = compiled.plan(controller, stream, force_limit_per_motor) if compiled_loop else (False, None)
    if fast:
        _run_compiled(lin, fb, stream, n=n, period_s=control_dt, force_limit_per_motor=force_limit_per_motor,
                      on_block=on_block)
    else:
        run_ticks(lin, controller, stream, n=n, period_s=control_dt, force_limit_per_motor=force_limit_per_motor,
                  on_block=on_block)


def _run_compiled(lin: _SampledPlant, fb, noise: NoiseStream, *, n: int, period_s: float,
                  force_limit_per_motor: float, on_block: Callable[[Block], None]) -> None:
    """:func:`halfcar_mj.loop.run_ticks` on the sampled plant for a compiled law ``fb`` (or
    None), a block at a time (:func:`halfcar_mj.tick_kernel.linear_block`): the same ticks,
    noise draws and failures as the Python loop."""
    kernel = compiled.kernel()
    plant = kernel.LinearPlant(*(np.ascontiguousarray(a, dtype=float) for a in (lin.Phi, lin.gam, lin.C, lin.D)),
                               bound=float(lin.bound), xu=np.append(lin.x, lin.u_held))
    lsb = np.zeros(3) if noise.lsb is None else np.array(noise.lsb, dtype=float)
    where = np.zeros(1, dtype=np.int64)
    law = compiled.LawState(fb, period_s=period_s, force_limit_per_motor=force_limit_per_motor)
    try:  # the law is released below, whatever happens
        for k0 in range(0, n, BLOCK_TICKS):
            nb = min(BLOCK_TICKS, n - k0)
            if k0:  # the block's road terms (block 0's: the plant's own), as _SampledPlant.sample takes them
                lin.k0, lin.r = k0, lin.road_terms(k0, min(k0 + BLOCK_TICKS, n - 1))
            eps = noise.draw(nb)
            rd = compiled.Readings(eps=eps, quantised=noise.lsb is not None, lsb=lsb, log=np.empty(eps.shape))
            log = kernel.LinearLog(u_cmd=np.zeros(nb), x_hat=np.empty((nb, 8)), law=np.empty((nb, 3)), X=lin.X[:nb],
                                   u=lin.u[:nb])
            with jit.first_call("the linear engine's closed loop", kernel.linear_block):
                status = kernel.linear_block(plant, law.controller(nb), rd, log,
                                             np.ascontiguousarray(lin.r, dtype=float), k0, nb, n, where)
            if status == compiled.DIVERGED:
                raise lin.divergence(int(where[0]), plant.xu[:8].copy())
            if status != compiled.OK:
                raise law.failure(status, int(where[0]), period_s)
            law.commit(log.x_hat, log.law)
            lin.x, lin.u_held = plant.xu[:8].copy(), float(plant.xu[8])
            lin.k = min(k0 + nb, n - 1)
            on_block(Block(k0=k0, k1=k0 + nb, y_meas=rd.log, u_cmd=log.u_cmd))
    finally:
        law.release()


def run_continuous(plant: Plant, t: np.ndarray, z0f: np.ndarray, z0r: np.ndarray, K: np.ndarray, *,
                   tire_static: tuple[float, float], sample_every: int,
                   divergence_bound_m: float = DIVERGENCE_BOUND_M) -> RunSeries:
    """u = −K x with true states folded into the continuous dynamics: no sampling, no limit.

    Separates what sampling, noise and the motor limit cost from what the gain does.

    Parameters
    ----------
    plant : Plant
        Active plant.
    t, z0f, z0r, tire_static : as :func:`run_sampled`'s
    K : ndarray, shape (8,)
        Gain for u = −K x.
    sample_every : int
        Physics steps per logged sample (the controller period of the other engines).
    divergence_bound_m : float, keyword-only
        [m], as :func:`run_sampled`'s, checked at every physics step: SimulationError
        naming the first step beyond it.
    """
    bound = _bound(divergence_bound_m)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's overflow is reported below, once
        ls = simulate_open_loop(plant, t, z0f, z0r, K=K)
    hit = first_beyond(ls.x[:, :4], bound)
    if hit is not None:
        i, s = hit
        raise diverged(f"step {i}", float(ls.t[i]), s, float(ls.x[i, s]), bound)
    c, d = plant.output("sma")
    sma = ls.x @ c + d * ls.u
    sl = slice(0, None, sample_every)
    kt2 = WHEELS_PER_AXLE * plant.params.k_t
    return RunSeries(t=ls.t[sl], z0f=np.asarray(z0f)[sl], z0r=np.asarray(z0r)[sl], x=ls.x[sl], sma=sma[sl],
                     u_cmd=ls.u[sl], u=ls.u[sl],
                     tire_force_front=kt2 * ls.x[sl, 0] + tire_static[0],
                     tire_force_rear=kt2 * ls.x[sl, 1] + tire_static[1], bilateral_tire=True,
                     extra=body_columns(plant, ls.x[sl], ls.u[sl]))


def body_columns(plant: Plant, X: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
    """The series' body columns (:data:`halfcar_mj.runio.BODY_COLUMNS`) of the linear plant.

    θ̈ and z̈_s are the plant's outputs; a body point x_p forward of the CG moves by z_s − x_p·θ
    to first order (θ > 0 nose-down), so accelerates by z̈_s − x_p·θ̈; strut extension rates
    are −ẋ3, −ẋ4 (compressions, no input in those rows). Shapes: X (n, 8), u (n,).
    """
    p = plant.params
    c_s, d_s = plant.output("sma")
    c_p, d_p = plant.output("pitch_acc")
    sma = X @ c_s + d_s * u
    pitch = X @ c_p + d_p * u
    return {
        "pitch_acc": pitch,
        "acc_front_body": sma - p.a * pitch,
        "acc_rear_body": sma + p.b * pitch,
        "acc_driver_seat": sma - p.driver_seat_x * pitch,
        "acc_rear_seat": sma - p.rear_seat_x * pitch,
        "strut_vel_front": -(X @ plant.A[2]),
        "strut_vel_rear": -(X @ plant.A[3]),
    }
