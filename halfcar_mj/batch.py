"""Many closed-loop MuJoCo runs advanced together: ``mujoco.rollout`` chunked at the tick.

One compiled car (tires fed through their controls, so each run has its own road), all
runs advanced one controller period per ``mujoco.rollout`` call, in threads, by
:func:`halfcar_mj.loop.run_ticks` with a leading batch axis and a vectorised controller
(e.g. :class:`linear_design.batch_control.BatchStateFeedback`). Bitwise the numbers of
:func:`halfcar_mj.sim.run`: a chunk is one period plus one step under the new command,
whose extra step's forward pass gives the next tick's sensors and whose integration is
discarded.

:class:`BatchStepper` (an RL environment's B runs) is instead B single-run steppers whose
ticks run in one compiled call, in threads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_mj import jit, seeding
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.loop import Block, NoiseStream, bad_command, run_ticks
from halfcar_mj.model import HalfCar, state_rows
from halfcar_mj.runio import RunSeries
from halfcar_mj.sensors import TABLE_3_1, SensorChain, SensorImperfections, SensorNoise
from halfcar_mj.sim import Stepper, initial_state, logged_from_rows, true_readings
from halfcar_mj.tire import RoadInput

__all__ = ["BatchResult", "surface_from_profile", "run_batch", "BatchStepper"]


@dataclass(frozen=True)
class BatchResult:
    """Per-run series (like :class:`halfcar_mj.sim.SimResult.series`) and readings."""

    series: list[RunSeries]
    y_meas: np.ndarray  # (B, n, 3)
    steps: int


def surface_from_profile(x: np.ndarray, h: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The heightfield surface a car built on (x, h) would have, without compiling it:
    :func:`halfcar_mj.model.build`'s float32 samples and
    :func:`halfcar_mj.model.road_surface_height`'s interpolation, bitwise."""
    h_min, h_max = float(np.min(h)), float(np.max(h))
    span = max(h_max - h_min, 1e-6)
    data = ((h - h_min) / span).astype(np.float32).astype(np.float64)
    half = 0.5 * (x[-1] - x[0])
    x0 = (float(x[0]) + half) - half
    xs = x0 + 2.0 * half * np.arange(x.size) / (x.size - 1)
    return h_min + span * np.interp(positions, xs, data)


class _BatchPlant:
    """B MuJoCo cars as :func:`halfcar_mj.loop.run_ticks` drives them (see module doc)."""

    def __init__(self, car: HalfCar, *, state: np.ndarray, sens_now: np.ndarray, z_road: np.ndarray,
                 z_feed: np.ndarray, n: int, n_sub: int, pool, datas, period: float,
                 sensors: SensorImperfections | None = None, sensor_rngs: list | None = None) -> None:
        m = car.model
        self.car = car
        self.m, self.ix, self.n_sub, self.pool, self.datas = m, car.index, n_sub, pool, datas
        self.strut0, self.g = car.strut0, car.params.gravity
        self.state, self.sens_now = state, sens_now
        self.z_road, self.z_feed = z_road, z_feed
        B = state.shape[0]
        self.qpos = np.empty((B, n, m.nq))
        self.qvel = np.empty((B, n, m.nv))
        self.sens = np.empty((B, n, m.nsensordata))
        self.control = np.zeros((B, n_sub + 1, m.nu))
        self.st_out = np.empty((B, n_sub + 1, state.shape[1]))
        self.se_out = np.empty((B, n_sub + 1, m.nsensordata))
        self.ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        self.k = 0
        self.sensors, self.sensor_rngs, self.period, self.chain = sensors, sensor_rngs, period, None

    def _rows(self) -> tuple[np.ndarray, np.ndarray]:
        nq, nv = self.m.nq, self.m.nv
        return self.state[:, 1: 1 + nq], self.state[:, 1 + nq: 1 + nq + nv]

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        qpos, qvel = self._rows()
        z0 = self.z_road[:, self.k * self.n_sub]
        B = qpos.shape[0]
        x, y_true = np.empty((B, 8)), np.empty((B, 3))  # logged_from_rows' first columns
        jit.fast(state_rows)(self.car.state_map, np.ascontiguousarray(qpos), np.ascontiguousarray(qvel),
                             np.ascontiguousarray(self.sens_now), np.ascontiguousarray(z0), x, y_true)
        if self.sensors is None:
            return x, y_true
        if self.chain is None:
            self.chain = SensorChain(self.sensors, dt=self.m.opt.timestep, period=self.period, rngs=self.sensor_rngs,
                                     y0=y_true)
            return x, self.chain.start()
        if not self.sensors.needs_steps:
            return x, self.chain.tick(y_true[:, None, :])
        # The steps since the last tick: the previous chunk's steps 1 … n_sub (the last
        # is the sensors now), as sim.run collects them.
        n1 = self.n_sub
        rows = true_readings(self.car, self.se_out[:, 1: n1 + 1].reshape(B * n1, -1)).reshape(B, n1, 3)
        return x, self.chain.tick(rows)

    def act(self, u_applied: np.ndarray | None) -> None:
        ix, k, i0, n_sub = self.ix, self.k, self.k * self.n_sub, self.n_sub
        half = np.zeros(self.state.shape[0]) if u_applied is None else 0.5 * u_applied
        control = self.control
        control[:, :, ix.act_l] = half[:, None]
        control[:, :, ix.act_r] = half[:, None]
        for i in ix.envelope_cmd:  # the envelope takes the pair's command
            control[:, :, i] = 2.0 * half[:, None]
        control[:, :, ix.tire_f] = self.z_feed[:, i0: i0 + n_sub + 1, 0]
        control[:, :, ix.tire_r] = self.z_feed[:, i0: i0 + n_sub + 1, 1]
        self.pool.rollout(self.m, self.datas, self.state, control, control_spec=self.ctrl_spec,
                          state=self.st_out, sensordata=self.se_out)
        # t_k: the state before the chunk, the sensors of its first step (new force).
        qpos, qvel = self._rows()
        self.qpos[:, k] = qpos
        self.qvel[:, k] = qvel
        self.sens[:, k] = self.se_out[:, 0]

    def advance(self) -> None:
        np.copyto(self.state, self.st_out[:, self.n_sub - 1])  # after the period's n_sub steps
        np.copyto(self.sens_now, self.se_out[:, self.n_sub])  # forward at t_{k+1}, this command still applied
        self.k += 1


@dataclass
class _Prepared:
    """The arrays of a batch before its first tick (roads fed, states at rest, noise streams)."""

    B: int
    n_ticks: int
    n_sub: int
    n_steps: int
    control_dt: float
    z_road: np.ndarray
    z_feed: np.ndarray
    state: np.ndarray
    sens_now: np.ndarray
    stream: NoiseStream
    real: SensorImperfections | None
    sensor_rngs: list | None


def _prepare(car: HalfCar, roads: list[tuple[np.ndarray, np.ndarray]], *, duration_s: float, seeds: list[int],
             control_dt: float | None, noise: SensorNoise) -> _Prepared:
    B = len(roads)
    if B < 1 or len(seeds) != B:
        raise InputError("batch", (len(roads), len(seeds)), "one road and one seed per run, at least one run")
    if noise.extended:
        raise InputError("sensors", "ride_height", "Table 3.1's sensors on the batched engine (use simulate)")
    m = car.model
    p = car.params
    control_dt = noise.period_s if control_dt is None else control_dt
    dt = m.opt.timestep
    n_sub = int(round(control_dt / dt))
    n_ticks = int(round(duration_s / control_dt))
    n_steps = n_ticks * n_sub
    ix = car.index
    V = car.speed_mps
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
        # The tire's road input over this run's road, as sim.run has it over the car's own.
        tire = RoadInput(p, lambda q, x=x, h=h: surface_from_profile(x, h, q), x_range=(float(x[0]), float(x[-1])),
                         road_step=float(x[1] - x[0]))
        z_road[b, :, 0] = tire.height(x_cg + p.a)
        z_road[b, :, 1] = tire.height(x_cg - p.b)
        z_feed[b, :, 0] = tire.feed(x_mid + p.a, V * dt, dt)
        z_feed[b, :, 1] = tire.feed(x_mid - p.b, V * dt, dt)
    # Each run's noise and sensor-chain streams of its seed, as a single run of
    # validation.experiment draws them (halfcar_mj.seeding).
    rngs = [seeding.stream(s, seeding.SENSOR_NOISE) for s in seeds]
    imperfections = SensorImperfections.of(p)
    real = None if imperfections.neutral else imperfections
    sensor_rngs = [seeding.stream(s, seeding.SENSOR_CHAIN) for s in seeds] if real is not None else None
    stream = NoiseStream(rngs, noise, lsb=imperfections.lsb)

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
    return _Prepared(B=B, n_ticks=n_ticks, n_sub=n_sub, n_steps=n_steps, control_dt=control_dt, z_road=z_road,
                     z_feed=z_feed, state=state, sens_now=sens_now, stream=stream, real=real,
                     sensor_rngs=sensor_rngs)


def run_batch(
    car: HalfCar,
    roads: list[tuple[np.ndarray, np.ndarray]],
    controller,
    *,
    duration_s: float,
    seeds: list[int],
    control_dt: float | None = None,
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
    controller : halfcar_mj.protocol.Controller
        Vectorised: ``tick(t, y (B, 3), x_true (B, 8))`` returns B commands; its
        ``active`` must match the car's.
    duration_s : float
    seeds : list of int
        Seed per run (its ``sensor_noise`` and ``sensor_chain`` streams, as a single run).
    control_dt : float, optional
        Controller period [s]; ``noise.period_s`` by default.
    nthread : int
        rollout threads.
    """
    if bool(controller.active) != bool(car.active):
        raise InputError("controller", type(controller).__name__,
                         f"a controller whose 'active' matches the model's rear damper (active={car.active})")
    pr = _prepare(car, roads, duration_s=duration_s, seeds=seeds, control_dt=control_dt, noise=noise)
    m, p, ix, dt = car.model, car.params, car.index, car.model.opt.timestep
    B, n_ticks, n_sub, n_steps, control_dt = pr.B, pr.n_ticks, pr.n_sub, pr.n_steps, pr.control_dt
    z_road, z_feed, state, sens_now, stream = pr.z_road, pr.z_feed, pr.state, pr.sens_now, pr.stream
    real, sensor_rngs = pr.real, pr.sensor_rngs
    datas = [mujoco.MjData(m) for _ in range(max(1, nthread))]
    controller.reset()
    n = n_ticks + 1
    y_meas = np.empty((B, n, 3))
    u_cmd = np.zeros((B, n))

    def on_block(b: Block) -> None:
        y_meas[:, b.k0:b.k1] = b.y_meas
        u_cmd[:, b.k0:b.k1] = b.u_cmd

    with rollout.Rollout(nthread=nthread) as pool:
        plant = _BatchPlant(car, state=state, sens_now=sens_now, z_road=z_road, z_feed=z_feed, n=n, n_sub=n_sub,
                            pool=pool, datas=datas, period=control_dt, sensors=real, sensor_rngs=sensor_rngs)
        run_ticks(plant, controller, stream, n=n, period_s=control_dt, force_limit_per_motor=p.motor_force_max,
                  on_block=on_block)
    for dd in datas:
        for i, w in enumerate(dd.warning):
            if w.number > 0:
                raise SimulationError(f"MuJoCo warning {mujoco.mjtWarning(i).name} in the batch")
    if not (np.isfinite(plant.qpos).all() and np.isfinite(plant.qvel).all()):
        raise SimulationError("non-finite state in the batch")
    z0_ticks = z_road[:, : n_steps + 1 : n_sub]
    t_log = np.arange(n) * n_sub * dt
    series = []
    for b in range(B):
        lg = logged_from_rows(car, plant.qpos[b], plant.qvel[b], plant.sens[b], z0_ticks[b])
        series.append(RunSeries(
            t=t_log, z0f=z0_ticks[b, :, 0], z0r=z0_ticks[b, :, 1], x=lg.x, sma=lg.sma, u_cmd=u_cmd[b], u=lg.u,
            tire_force_front=lg.tire[:, 0], tire_force_rear=lg.tire[:, 1], bilateral_tire=car.options.tire == "linear",
            extra=lg.body,
        ))
    return BatchResult(series=series, y_meas=y_meas, steps=n_steps)


class BatchStepper:
    """B MuJoCo runs advanced one tick per call, each a :class:`halfcar_mj.sim.Stepper` (so
    each is the single run's numbers by construction; a vectorised RL environment).

    With Numba a tick of all B runs is one compiled call, the runs in ``nthread`` threads
    (:func:`halfcar_mj.car_kernel.act_all`: each run its own ``mjData``); else the Steppers
    step in turn.

    Parameters
    ----------
    cars : list of HalfCar
        One compiled car per run (on its own road), active rear damper.
    n_ticks, seeds, noise, nthread, estimator, coupling, datas : keyword-only
        Commands each run takes; one seed per run (its noise and sensor-chain streams, as a
        single run draws them); the sensors; threads; :class:`~halfcar_mj.sim.Stepper`'s
        (``datas``: one ``data`` per run, or None).

    Attributes
    ----------
    x, y_meas : ndarray, shapes (B, 8), (B, m)
        True states and noisy readings at the current tick.
    x_hat : ndarray, shape (B, 8), or None
        The compiled loop's estimates (:attr:`halfcar_mj.sim.Stepper.x_hat`); None without Numba.
    sens : ndarray, shape (B, nsensordata)
        After :meth:`advance`: the sensor data of the tick the commands were applied at.
    """

    def __init__(self, cars: list[HalfCar], *, n_ticks: int, seeds: list[int], noise: SensorNoise = TABLE_3_1,
                 nthread: int = 2, estimator: Any = None, coupling: str = "physical",
                 datas: list[mujoco.MjData | None] | None = None) -> None:
        datas = datas or [None] * len(cars)
        self.steppers = [Stepper(car, n_ticks=n_ticks, rng=seeding.stream(s, seeding.SENSOR_NOISE),
                                 chain_rng=seeding.stream(s, seeding.SENSOR_CHAIN), coupling=coupling, noise=noise,
                                 estimator=estimator, data=d) for car, s, d in zip(cars, seeds, datas)]
        first = self.steppers[0]
        self.B, self.n_ticks, self.period, self.k = len(cars), first.n_ticks, first.period, 0
        self.nthread = int(nthread)
        self.compiled = first.compiled
        B = self.B
        self.x, self.y_meas = np.empty((B, 8)), np.empty((B, first.y_meas.shape[0]))
        self.x_hat = np.empty((B, 8)) if self.compiled else None
        self.sens = np.empty((B, cars[0].model.nsensordata))
        self._status = np.zeros(B, dtype=np.int64)
        if self.compiled:
            # one warning trap for the batch (MuJoCo's warning callback is process-global)
            self.trap = first.trap
            for st in self.steppers:
                st.trap = st.plant.trap = self.trap
            self._gather(0)
        else:
            self._now()

    def _gather(self, j: int) -> None:
        """The compiled runs' current rows, and their log's sensor data of row j."""
        st0 = self.steppers[0]
        if getattr(self, "_k0", None) != st0._run.k0:  # a new block: the runs' new Ticks
            from numba import typed

            self._ticks, self._k0 = typed.List([st._ticks for st in self.steppers]), st0._run.k0
        kernel = st0._run.kernel
        with jit.first_call("the batched loop", kernel.rows):
            kernel.rows(self._ticks, j, self.x, self.y_meas, self.x_hat, self.sens)

    def _now(self) -> None:
        for b, st in enumerate(self.steppers):
            self.x[b], self.y_meas[b] = st.x, st.y_meas

    def advance(self, u_cmd: np.ndarray) -> None:
        """Apply B total force commands [N] from the current tick on and advance one tick;
        afterwards :attr:`x` and :attr:`y_meas` are the next tick's.

        Raises
        ------
        SimulationError
            A non-finite command, a MuJoCo warning or a non-finite state in any run (the
            first such run's message).
        InputError
            A step after the last tick.
        """
        k = self.k
        if k >= self.n_ticks:
            raise InputError("step", k, f"at most {self.n_ticks} steps (the run's ticks); reset for another run")
        u = np.ascontiguousarray(u_cmd, dtype=float)
        if u.shape != (self.B,) or not np.all(np.isfinite(u)):
            raise bad_command(None, k, k * self.period)
        if not self.compiled:
            for b, st in enumerate(self.steppers):
                st.advance(u[b])
                self.sens[b] = st.sens
            self.k = k + 1
            self._now()
            return
        st0 = self.steppers[0]
        run = st0._run
        j = k - run.k0
        run.kernel.set_threads(self.nthread)
        with self.trap:
            with jit.first_call("the batched loop", run.kernel.act_all):
                run.kernel.act_all(self._ticks, j, u, st0._within(k + 1), self._status)
            if self._status.any():
                for b in np.flatnonzero(self._status):
                    self.steppers[b]._run.check(int(self._status[b]))
            self.k = k + 1
            for st in self.steppers:
                st._moved(k + 1)
            # (row j of the log is the plant's buffer's, which a new block keeps until its own row j)
            self._gather(j)

    @property
    def t(self) -> float:
        """Time of the current tick [s]."""
        return self.k * self.period

    def close(self) -> None:
        """Nothing to release (kept for callers of the rollout-based stepper)."""
