"""Many closed-loop MuJoCo runs advanced together: ``mujoco.rollout`` chunked at the tick.

The batch shares one compiled car (the tires are fed through their controls, so each
run may have its own road) and advances all runs one controller period per
``mujoco.rollout`` call, in threads. The controller is vectorised over the batch
(:class:`BatchController`: noisy measurements (B, 3) in, total force commands (B,)
out), e.g. :class:`linear_design.batch_control.BatchStateFeedback` with its Kalman
filters.

Same numbers as the single-run path (:func:`halfcar_mj.sim.run`), bitwise — a test
checks it. The single run samples the sensors at t_k with the previous command still
applied, then applies the new one from t_k on. A chunk here is one period plus one
step, all with the new command: its first step's sensors are the values logged at
t_k (new force), its eleventh step's forward pass gives the sensors at t_{k+1} with
that command still applied (the next tick's measurement), and the eleventh step's
integration is discarded: 10 % more physics for no Python per run and step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from halfcar_mj.errors import InputError
from halfcar_mj.model import HalfCar
from halfcar_mj.protocol import MOTORS
from halfcar_mj.runio import RunSeries
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_mj.sim import SimulationError, _from_rows, _indices, _static_strut_lengths, initial_state

__all__ = ["BatchController", "BatchResult", "surface_from_profile", "run_batch"]


class BatchController(Protocol):
    """A controller for B runs at once."""

    active: bool

    def reset(self) -> None: ...

    def tick(self, k: int, y: np.ndarray, u_applied_prev: np.ndarray) -> np.ndarray:
        """Commands (B,) [N] from noisy readings (B, 3) and last period's applied force (B,)."""


@dataclass(frozen=True)
class BatchResult:
    """Per-run series (like :class:`halfcar_mj.sim.SimResult.series`) and readings."""

    series: list[RunSeries]
    y_meas: np.ndarray  # (B, n, 3)
    steps: int


def surface_from_profile(x: np.ndarray, h: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The heightfield surface a car built on (x, h) would have, without compiling it.

    Reproduces :func:`halfcar_mj.model._hfield` (normalised float32 samples, elevation
    scale = range, base at the minimum) and :func:`halfcar_mj.model.road_surface_height`
    (linear interpolation of the samples); a test checks the two agree bitwise.
    """
    h_min, h_max = float(np.min(h)), float(np.max(h))
    span = max(h_max - h_min, 1e-6)
    data = ((h - h_min) / span).astype(np.float32).astype(np.float64)
    half = 0.5 * (x[-1] - x[0])
    x0 = (float(x[0]) + half) - half
    xs = x0 + 2.0 * half * np.arange(x.size) / (x.size - 1)
    return h_min + span * np.interp(positions, xs, data)


def run_batch(
    car: HalfCar,
    roads: list[tuple[np.ndarray, np.ndarray]],
    controller: BatchController,
    *,
    duration_s: float,
    seeds: list[int],
    control_dt: float = 0.01,
    noise: SensorNoise = TABLE_3_1,
    nthread: int = 2,
) -> BatchResult:
    """Run B closed loops together (physical coupling; the car's tire option).

    Parameters
    ----------
    car : HalfCar
        The compiled car (its own road is not used: each run is fed its own).
    roads : list of (x, h)
        One road profile per run.
    controller : BatchController
    duration_s : float
    seeds : list of int
        Sensor-noise seed per run (``numpy.random.default_rng(seed)``, as ``sim.run``).
    nthread : int
        rollout threads.
    """
    from mujoco import rollout

    B = len(roads)
    if B < 1 or len(seeds) != B:
        raise InputError("batch", (len(roads), len(seeds)), "one road and one seed per run, at least one run")
    m = car.model
    p = car.params
    dt = m.opt.timestep
    n_sub = int(round(control_dt / dt))
    n_ticks = int(round(duration_s / control_dt))
    n_steps = n_ticks * n_sub
    ix = _indices(car)
    strut0 = _static_strut_lengths(car)
    V = car.speed_mps
    g = p.gravity
    # One period beyond the end: the last tick's chunk runs a full period (discarded).
    n_pts = n_steps + n_sub + 2
    x_cg = car.x_cg0 + V * dt * np.arange(n_pts)
    x_mid = np.minimum(x_cg + 0.5 * V * dt, x_cg[-1])
    z_road = np.empty((B, n_pts, 2))
    z_feed = np.empty((B, n_pts, 2))
    first_of: dict[tuple[int, int], int] = {}  # runs sharing a road (same arrays) share its work
    for b, (x, h) in enumerate(roads):
        key = (id(x), id(h))
        if key in first_of:
            z_road[b] = z_road[first_of[key]]
            z_feed[b] = z_feed[first_of[key]]
            continue
        first_of[key] = b
        z_road[b, :, 0] = surface_from_profile(x, h, x_cg + p.a)
        z_road[b, :, 1] = surface_from_profile(x, h, x_cg - p.b)
        z_feed[b, :, 0] = surface_from_profile(x, h, x_mid + p.a)
        z_feed[b, :, 1] = surface_from_profile(x, h, x_mid - p.b)
    # Noise: each run's generator drawn as sim.run draws it (one (3,) vector per tick).
    std = np.sqrt(noise.variances)
    eps = np.stack([np.random.default_rng(s).standard_normal((n_ticks + 1, 3)) for s in seeds]) * std

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    d = mujoco.MjData(m)
    state = np.empty((B, nstate))
    sens_now = np.empty((B, m.nsensordata))
    for b, (x, h) in enumerate(roads):
        src = first_of[(id(x), id(h))]
        if src != b:
            state[b] = state[src]
            sens_now[b] = sens_now[src]
            continue
        # Static equilibrium on this run's road (as sim.run does on the car's own).
        initial_state(car, d, (float(z_road[b, 0, 0]), float(z_road[b, 0, 1])))
        d.ctrl[ix.tire_f], d.ctrl[ix.tire_r] = z_feed[b, 0]
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, state[b], spec)
        sens_now[b] = d.sensordata
    datas = [mujoco.MjData(m) for _ in range(max(1, nthread))]
    controller.reset()
    n = n_ticks + 1
    qpos_t = np.empty((B, n, m.nq))
    qvel_t = np.empty((B, n, m.nv))
    sens_t = np.empty((B, n, m.nsensordata))
    y_meas = np.empty((B, n, 3))
    u_cmd = np.zeros((B, n))
    u_applied = np.zeros(B)
    control = np.zeros((B, n_sub + 1, m.nu))
    f = p.motor_force_max
    ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
    st_out = np.empty((B, n_sub + 1, nstate))
    se_out = np.empty((B, n_sub + 1, m.nsensordata))
    with rollout.Rollout(nthread=nthread) as pool:
        for k in range(n):
            i0 = k * n_sub
            y_true = np.stack([sens_now[:, ix.acc_hub_r_z] - g, sens_now[:, ix.gyro_y], sens_now[:, ix.acc_cg_z] - g], axis=1)
            y = y_true + eps[:, k]
            y_meas[:, k] = y
            if controller.active:
                cmd = np.asarray(controller.tick(k, y, u_applied), dtype=float)
                if not np.all(np.isfinite(cmd)):
                    raise SimulationError(f"controller returned a non-finite command at step {i0}, t = {k * control_dt:.4f} s")
                u_cmd[:, k] = cmd
                half = np.clip(cmd / MOTORS, -f, f)
                u_applied = MOTORS * half
            else:
                half = np.zeros(B)
            control[:, :, ix.act_l] = half[:, None]
            control[:, :, ix.act_r] = half[:, None]
            control[:, :, ix.tire_f] = z_feed[:, i0 : i0 + n_sub + 1, 0]
            control[:, :, ix.tire_r] = z_feed[:, i0 : i0 + n_sub + 1, 1]
            pool.rollout(m, datas, state, control, control_spec=ctrl_spec, state=st_out, sensordata=se_out)
            # t_k: the state before the chunk, the sensors of its first step (new force).
            qpos_t[:, k] = state[:, 1 : 1 + m.nq]
            qvel_t[:, k] = state[:, 1 + m.nq : 1 + m.nq + m.nv]
            sens_t[:, k] = se_out[:, 0]
            if k == n - 1:
                break
            np.copyto(state, st_out[:, n_sub - 1])  # after the period's n_sub steps
            np.copyto(sens_now, se_out[:, n_sub])  # forward at t_{k+1}, this command still applied
    for dd in datas:
        for i, w in enumerate(dd.warning):
            if w.number > 0:
                raise SimulationError(f"MuJoCo warning {mujoco.mjtWarning(i).name} in the batch")
    if not (np.isfinite(qpos_t).all() and np.isfinite(qvel_t).all()):
        raise SimulationError("non-finite state in the batch")
    z0_ticks = z_road[:, : n_steps + 1 : n_sub]
    t_log = np.arange(n) * n_sub * dt
    series = []
    for b in range(B):
        lg = _from_rows(ix, qpos_t[b], qvel_t[b], sens_t[b], z0_ticks[b], strut0, g)
        series.append(RunSeries(
            t=t_log, z0f=z0_ticks[b, :, 0], z0r=z0_ticks[b, :, 1], x=lg.x, sma=lg.sma, u_cmd=u_cmd[b], u=lg.u,
            tire_force_front=lg.tire[:, 0], tire_force_rear=lg.tire[:, 1], bilateral_tire=car.options.tire == "linear",
        ))
    return BatchResult(series=series, y_meas=y_meas, steps=n_steps)
