"""Closed-loop runs of the MuJoCo half car.

One run: physics steps of ``model.opt.timestep`` (1 ms by default); every controller
period (10 ms, Table 3.1) the sensors are sampled, the controller computes a total
rear force, the command is split between the two motors and clipped to each motor's
±F_max, and held (zero-order hold) until the next tick. The tick itself is
:func:`halfcar_mj.loop.run_ticks`, shared with the linear engine; this module is the
MuJoCo plant it drives.

Per tick::

    mj_forward (force of the previous command)  → true measurements y_k (sensors)
    controller.tick(t_k, noisy y_k, true x_k)   → u_cmd_k, split and clipped → ctrl
    mj_forward (new force)                      → logged true values at t_k
    mj_implicit (integrate that step)  + mj_step × (n − 1)

so the log holds the exact state and acceleration at t_k with the force applied from
t_k on, and no physics step is computed twice. Every physics step the tires are fed
the heightfield's height under each wheel (precomputed along the wheels' paths: the
speed is exactly constant), and with ``coupling="thesis"`` the heave force
M_s·V_x·θ̇ of Eq 2.1 is applied to the chassis from the current pitch rate.

MuJoCo warnings and non-finite state stop the run with a
:class:`~halfcar_mj.errors.SimulationError` naming the step where it began and its time
(t = step·dt, MuJoCo's own "Time ="; the open-loop rollout path replays a failed block
step by step to find it); autoreset is disabled in the MJCF, so nothing is silently
reset. So does a strut beyond the divergence bound or a wheel beyond the wheel-travel
bound (:mod:`halfcar_mj.limits`: a wheel off the road is physics, one 100 m off it an
integration that ran away), naming the first tick beyond it, tested on each block as it
is handed on. A :class:`Stepper` (an environment's tick per call) leaves those limits to
its caller.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_mj import compiled, jit, laws
from halfcar_mj.errors import InputError, SimulationError, check_range, oneline
from halfcar_mj.kept import Kept
from halfcar_mj.limits import DIVERGENCE_BOUND_M, WHEEL_TRAVEL_BOUND_M
from halfcar_mj.loop import (BLOCK_TICKS, Block, NoiseStream, Stepped, TickReadings, bad_command,
                             check_mujoco_divergence, run_ticks)
from halfcar_mj.model import CarIndex, HalfCar, road_input, state_rows
from halfcar_mj.protocol import Controller, applied_force
from halfcar_mj.rundir import liftoff_events
from halfcar_mj.runio import MemorySink, RunSeries, RunSink
from halfcar_mj.sensors import TABLE_3_1, SensorChain, SensorImperfections, SensorNoise, chain_design

__all__ = [
    "SimResult",
    "run",
    "initial_state",
    "logged_from_rows",
    "true_readings",
    "Logged",
    "integrator_of",
    "WarningTrap",
    "COUPLINGS",
    "Stepper",
]

COUPLINGS: tuple[str, ...] = ("physical", "thesis")


@dataclass(frozen=True)
class SimResult:
    """A finished run: its true values at the controller rate (``series``), the noisy
    readings the controller saw (``y_meas``, (n, 3), or (n, 6) with the ride-height
    preset), notable moments (``events``: lift-offs, the controller's) and the physics
    ``steps`` taken."""

    series: RunSeries
    y_meas: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    steps: int = 0


@dataclass(frozen=True)
class Logged:
    """True values and true measurements from qpos, qvel and sensordata rows."""

    x: np.ndarray  # (n, 8)
    sma: np.ndarray  # (n,)
    u: np.ndarray  # (n,)
    tire: np.ndarray  # (n, 2)
    y_true: np.ndarray  # (n, 3)
    z0: np.ndarray | None = None  # (n, 2): road heights under the wheels at the ticks
    body: dict[str, np.ndarray] = field(default_factory=dict)  # BODY_COLUMNS, (n,) each


def logged_from_rows(car: HalfCar, qpos: np.ndarray, qvel: np.ndarray, sens: np.ndarray, z0: np.ndarray) -> Logged:
    """The logged quantities of rows of MuJoCo state and sensor data: the states and true
    readings of :func:`halfcar_mj.model.state_rows`, the SMA, the motors' and tires'
    forces and the body columns. Shapes: qpos, qvel (n, nv); sens (n, nsensordata); z0 (n, 2)."""
    ix, gravity = car.index, car.params.gravity
    n = qpos.shape[0]
    x, y_true = np.empty((n, 8)), np.empty((n, 3))
    jit.fast(state_rows)(car.state_map, np.ascontiguousarray(qpos), np.ascontiguousarray(qvel),
                             np.ascontiguousarray(sens), np.ascontiguousarray(z0), x, y_true)
    # Copies (the rows are the plant's buffers, reused block after block).
    body = {
        "pitch_acc": sens[:, ix.pitch_acc].copy(),
        "acc_front_body": sens[:, ix.acc_body_f] - gravity,
        "acc_rear_body": sens[:, ix.acc_body_r] - gravity,
        "acc_driver_seat": sens[:, ix.acc_seat_d] - gravity,
        "acc_rear_seat": sens[:, ix.acc_seat_r] - gravity,
        "strut_vel_front": sens[:, ix.strut_vel_f].copy(),
        "strut_vel_rear": sens[:, ix.strut_vel_r].copy(),
    }
    return Logged(
        body=body,
        x=x,
        # MuJoCo's frame accelerations carry the gravity offset (a body at rest reads +g).
        sma=sens[:, ix.true_acc_cg_z] - gravity,
        u=_motor_force(ix, sens),
        tire=sens[:, [ix.f_tire_f, ix.f_tire_r]],
        y_true=y_true,
        z0=z0,
    )


def true_readings(car: HalfCar, sens: np.ndarray) -> np.ndarray:
    """The true readings [z̈_r, θ̇, z̈_s] of sensor rows (n, nsensordata), shape (n, 3)
    (:func:`halfcar_mj.model.state_rows`' own)."""
    n, m = sens.shape[0], car.model
    y = np.empty((n, 3))
    jit.fast(state_rows)(car.state_map, np.zeros((n, m.nq)), np.zeros((n, m.nv)), np.ascontiguousarray(sens),
                             np.zeros((n, 2)), np.empty((n, 8)), y)
    return y


def _motor_force(ix: CarIndex, sens: np.ndarray) -> np.ndarray:
    """Total force of the rear motors [N] from sensor rows (n, nsensordata): both motors
    plus, with a force-velocity envelope, its actuators (:mod:`halfcar_mj.suspension`)."""
    u = sens[:, ix.f_motor_l] + sens[:, ix.f_motor_r]
    for i in ix.f_motor_extra:
        u = u + sens[:, i]
    return u


def initial_state(car: HalfCar, data: mujoco.MjData, road_heights: tuple[float, float] | None = None) -> None:
    """Put the car in static equilibrium on the road heights under its wheels at t = 0.

    The static keyframe (flat road at height 0) is shifted rigidly: each hub by the
    road height under it, the chassis by the heave and pitch that keep both strut
    deflections at their static values (sin θ = (z_r − z_f)/(a + b)). The heights are
    the car's own heightfield's unless ``road_heights`` (front, rear) [m] are given
    (a batch feeds each run its own road).
    """
    m = car.model
    mujoco.mj_resetDataKeyframe(m, data, m.key("static").id)
    p = car.params
    if road_heights is None:
        zf, zr = road_input(car).height(car.x_cg0 + np.array([p.a, -p.b]))
    else:
        zf, zr = road_heights
    ix = car.index
    data.qpos[ix.hub_f] += zf
    data.qpos[ix.hub_r] += zr
    theta = np.arcsin((zr - zf) / p.wheelbase)
    data.qpos[ix.pitch] += theta
    data.qpos[ix.heave] += zf + p.a * np.sin(theta)
    data.ctrl[ix.tire_f] = zf
    data.ctrl[ix.tire_r] = zr


class WarningTrap:
    """Routes MuJoCo's text warnings into the run instead of stdout and MUJOCO_LOG.TXT.

    MuJoCo's warning callback is process-global, so it is installed for the duration
    of a run and the previous handler is restored afterwards.
    """

    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(self, msg: str) -> None:
        self.messages.append(str(msg).strip())

    def __enter__(self) -> "WarningTrap":
        mujoco.set_mju_user_warning(self)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mju_user_warning(None)

    def warned(self, d: mujoco.MjData, began: int) -> SimulationError:
        """The error of the warning the trap saw, which arose in step ``began`` (from t =
        began·dt, MuJoCo's own time of it), naming the warnings MuJoCo counted."""
        names = [mujoco.mjtWarning(i).name for i, w in enumerate(d.warning) if w.number > 0]
        what = f" ({self.messages[0]})" if self.messages else ""
        return SimulationError(f"MuJoCo warning {', '.join(names) or '?'}{what} at step {began}, "
                               f"t = {began * d.model.opt.timestep:.4f} s")

    def check(self, d: mujoco.MjData, step: int, *, finite: bool = True, stepped: bool = True) -> None:
        """Raise if MuJoCo warned (the trap saw its message) or the state is not finite.

        MuJoCo reports every warning through its warning callback, so the trap's list
        is the cheap test; the warning counters are read only to name the warning.
        Every ``mj_step`` runs MuJoCo's own NaN/huge-value checks, which warn, so inside
        a loop the explicit finiteness test (``finite``) is needed only at the end.

        ``step`` is the number of steps taken; ``stepped``: the check follows a step, so a
        warning arose in that step, which began at step ``step - 1`` (False: in a forward
        pass at the current state, step ``step``). The message names where the failure
        began, the step and its time t = step·dt, which is MuJoCo's own "Time =".
        """
        if self.messages:
            raise self.warned(d, step - 1 if stepped else step)
        # One sum per array: NaN and ±inf propagate, so this is the finiteness test.
        if finite and not math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())):
            raise SimulationError(f"non-finite state at step {step}, t = {d.time:.4f} s")


class _RoadFeed:
    """Road heights under the wheels, computed a block of ticks at a time (a run's memory
    does not grow with its length).

    The carrier moves at exactly V, so at physics step i the CG is at x_cg0 + V·dt·i. The
    tire is fed the road at the step's midpoint (the height at its start would lag the
    road by dt/2, 3 % NRMSE in SMA at 1 ms), clamped to the run's last point, from the
    heightfield through the tire's road input (:func:`halfcar_mj.model.road_input`).
    """

    def __init__(self, car: HalfCar, n_steps: int) -> None:
        self.car = car
        self.input = road_input(car)
        self.dt = car.model.opt.timestep
        p = car.params
        self.front, self.rear = p.a, -p.b
        self.step = car.speed_mps * car.model.opt.timestep
        self.half = 0.5 * self.step
        # The last point of the run (step n_steps + 1), as the whole-run array had it.
        self.x_last = car.x_cg0 + self.step * np.arange(n_steps + 1, n_steps + 2)[0]
        # What a block's feed is a function of (_FEED_CACHE): the road surface and the
        # car's tire, and where and how fast the wheels roll over it.
        self._key = (_surface_key(car), car.x_cg0, self.step, self.dt, self.x_last, self.front, self.rear)

    def x_cg(self, i0: int, i1: int) -> np.ndarray:
        return self.car.x_cg0 + self.step * np.arange(i0, i1)

    def at(self, steps: np.ndarray) -> np.ndarray:
        """Road heights (front, rear) under the wheels at physics steps ``steps``, (len, 2)
        (a fresh array; from :data:`_FEED_CACHE` as :meth:`feed`)."""
        steps = np.asarray(steps)
        key = (self._key, "at", steps.dtype.str, steps.shape,
               hashlib.blake2b(np.ascontiguousarray(steps).tobytes(), digest_size=16).digest())
        hit = _FEED_CACHE.get(key)
        if hit is not None:
            return hit.copy()
        x_cg = self.car.x_cg0 + self.step * steps
        heights = np.stack([self.input.height(x_cg + self.front), self.input.height(x_cg + self.rear)], axis=1)
        _FEED_CACHE.put(key, heights.copy())
        return heights

    def feed(self, i0: int, i1: int) -> np.ndarray:
        """The tire feed (front, rear) of physics steps i0 … i1 − 1, shape (i1 − i0, 2)
        (a fresh array; the same numbers as the first run of this road and car computed)."""
        key = (self._key, i0, i1)
        hit = _FEED_CACHE.get(key)
        if hit is not None:
            return hit.copy()
        x_mid = np.minimum(self.x_cg(i0, i1) + self.half, self.x_last)
        feed = np.stack([self.input.feed(x_mid + self.front, self.step, self.dt),
                         self.input.feed(x_mid + self.rear, self.step, self.dt)], axis=1)
        _FEED_CACHE.put(key, feed.copy())
        return feed


def _surface_key(car: HalfCar) -> bytes:
    """A digest of everything :func:`halfcar_mj.model.road_input` reads: the road
    heightfield's samples and placement and the car's parameters (its tire's)."""
    m = car.model
    hid, gid = m.hfield("road").id, m.geom("road").id
    adr, size = int(m.hfield_adr[hid]), int(m.hfield_nrow[hid]) * int(m.hfield_ncol[hid])
    h = hashlib.blake2b(digest_size=20)
    h.update(np.ascontiguousarray(m.hfield_data[adr: adr + size]).tobytes())
    h.update(np.array([m.hfield_nrow[hid], m.hfield_ncol[hid]], dtype=np.int64).tobytes())
    h.update(np.concatenate([m.hfield_size[hid], m.geom_pos[gid]]).astype(np.float64).tobytes())
    h.update(repr(car.params).encode())
    return h.digest()


def _feed_cache(max_bytes: int) -> Kept:
    """The road feeds and tick heights of the last blocks computed in this process, by
    what they are a function of (:class:`_RoadFeed`), up to ``max_bytes``, least
    recently used out: a study runs every controller on the same roads with the same car,
    so a block's feed (for the realistic car's enveloping tire, a maximum over 75 cam
    offsets every 1.25 cm of road) is computed once."""
    return Kept(max_bytes, size=lambda a: a.nbytes)


#: The process's road feeds (:func:`_feed_cache`): 64 MB, ~400 blocks of 10 s at 1 ms.
_FEED_CACHE = _feed_cache(64 * 2 ** 20)


class _Sensors:
    """A run's real sensors (:class:`halfcar_mj.sensors.SensorChain`) fed from the plant.

    ``steps`` collects the true readings of the physics steps between two ticks (None
    when the chain needs only the tick's own sample); ``reading`` turns the tick's
    true reading into the sensors' output (white noise and quantisation come after,
    in the tick loop).
    """

    def __init__(self, imperfections: SensorImperfections, *, dt: float, period: float,
                 rng: np.random.Generator) -> None:
        self.imp, self.dt, self.period = imperfections, dt, period
        self.rng = rng  # the chain's own stream (halfcar_mj.seeding's sensor_chain), not the noise's
        self.chain: SensorChain | None = None
        self.steps: list[tuple[float, float, float]] | None = [] if imperfections.needs_steps else None

    def reading(self, y: np.ndarray) -> np.ndarray:
        if self.chain is None:
            self.chain = SensorChain(self.imp, dt=self.dt, period=self.period, rngs=self.rng, y0=y)
            return self.chain.start()
        if self.steps is None:
            return self.chain.tick(y[None, :])
        rows = np.array(self.steps + [tuple(y)])
        self.steps.clear()
        return self.chain.tick(rows)


class _Plant:
    """The MuJoCo car as :func:`halfcar_mj.loop.run_ticks` drives it (see module doc)."""

    def __init__(self, car: HalfCar, d: mujoco.MjData, *, n: int, n_sub: int, road: _RoadFeed,
                 thesis_coupling: bool, trap: WarningTrap, sensors: "_Sensors | None" = None,
                 ride_height: bool = False) -> None:
        m = car.model
        self.car = car
        self.sensors = sensors
        self.ride_height = ride_height
        self.m, self.d, self.ix, self.n_sub, self.trap = m, d, car.index, n_sub, trap
        self.road = road
        self.strut0 = car.strut0
        self.g = car.params.gravity
        self.thesis = thesis_coupling
        self.heave_force = car.params.sprung_mass * car.speed_mps  # [N per rad/s] of the thesis term
        self.integrate = integrator_of(m)
        self.n = n
        nb = min(BLOCK_TICKS, n)
        self.qpos = np.empty((nb, m.nq))
        self.qvel = np.empty((nb, m.nv))
        self.sens = np.empty((nb, m.nsensordata))
        self.k = 0
        self.steps = 0
        self._block(0)

    def _block(self, k0: int) -> None:
        """Road feed and tick heights of the block starting at tick k0."""
        nb = min(BLOCK_TICKS, self.n - k0)
        i0 = k0 * self.n_sub
        self.feed = self.road.feed(i0, i0 + nb * self.n_sub)  # the compiled loop reads the array
        self._floats: tuple[list[float], list[float]] | None = None
        self.z0 = self.road.at(np.arange(k0, k0 + nb) * self.n_sub)
        self.k0, self.i0 = k0, i0

    def _feed_floats(self) -> tuple[list[float], list[float]]:
        """The block's front and rear feed as plain floats, made when the Python loop first
        reads them (its per-step work is then two item assignments and the step)."""
        if self._floats is None:
            self._floats = self.feed[:, 0].tolist(), self.feed[:, 1].tolist()
        return self._floats

    @property
    def feed_f(self) -> list[float]:
        return self._feed_floats()[0]

    @property
    def feed_r(self) -> list[float]:
        return self._feed_floats()[1]

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        m, d, ix = self.m, self.d, self.ix
        if self.k - self.k0 == BLOCK_TICKS:  # the previous block has been handed on
            self._block(self.k)
        j = self.steps - self.i0
        d.ctrl[ix.tire_f] = self.feed_f[j]
        d.ctrl[ix.tire_r] = self.feed_r[j]
        if self.thesis:
            d.qfrc_applied[ix.heave] = self.heave_force * d.qvel[ix.pitch]
        mujoco.mj_forward(m, d)  # state at t_k with the force held since t_{k-1}
        if self.trap.messages:  # the cheap test inline; check() names the warning
            self.trap.check(d, self.steps, finite=False, stepped=False)
        x, y = np.empty((1, 8)), np.empty((1, 6 if self.ride_height else 3))
        j = self.k - self.k0
        jit.fast(state_rows)(self.car.state_map, d.qpos[None], d.qvel[None], d.sensordata[None], self.z0[j:j + 1], x, y)
        x, y = x[0], y[0]
        if self.sensors is not None:
            y = self.sensors.reading(y)
        return x, y

    def act(self, u_applied: float | None) -> None:
        d, ix = self.d, self.ix
        if u_applied is not None:
            f_half = 0.5 * u_applied  # the two motors share it equally
            ctrl = d.ctrl
            if f_half != ctrl[ix.act_l] or f_half != ctrl[ix.act_r]:
                ctrl[ix.act_l] = ctrl[ix.act_r] = f_half
                for i in ix.envelope_cmd:  # the envelope takes the pair's command
                    ctrl[i] = 2.0 * f_half
                # Same positions and velocities, new force: redo only the acceleration
                # stage (and the sensors); these are the values logged at t_k.
                mujoco.mj_forwardSkip(self.m, d, int(mujoco.mjtStage.mjSTAGE_VEL), 0)
        j = self.k - self.k0
        self.qpos[j], self.qvel[j], self.sens[j] = d.qpos, d.qvel, d.sensordata

    def logged(self, nb: int) -> Logged:
        """The logged quantities of the block's ``nb`` ticks."""
        return logged_from_rows(self.car, self.qpos[:nb], self.qvel[:nb], self.sens[:nb], self.z0[:nb])

    def advance(self) -> None:
        m, d, ix = self.m, self.d, self.ix
        ctrl, qvel, qfrc = d.ctrl, d.qvel, d.qfrc_applied
        i_tf, i_tr = ix.tire_f, ix.tire_r
        trap = self.trap
        self.integrate(m, d)
        steps = self.steps + 1
        if trap.messages:
            trap.check(d, steps, finite=False)
        n1 = self.n_sub - 1
        j = steps - self.i0
        mj_step = mujoco.mj_step
        thesis, i_heave, i_pitch, hf = self.thesis, ix.heave, ix.pitch, self.heave_force
        # Real sensors see the signal between ticks too: each step's true reading kept (its
        # sensors are computed in the step's forward pass).
        rows = None if self.sensors is None else self.sensors.steps
        sm, state, z0 = self.car.state_map, jit.fast(state_rows), self.z0[:1]
        xs, ys = np.empty((1, 8)), np.empty((1, 3))
        for zf, zr in zip(self.feed_f[j: j + n1], self.feed_r[j: j + n1]):
            ctrl[i_tf] = zf
            ctrl[i_tr] = zr
            if thesis:
                qfrc[i_heave] = hf * qvel[i_pitch]
            mj_step(m, d)
            steps += 1
            if trap.messages:  # names the step the warning came from
                trap.check(d, steps, finite=False)
            if rows is not None:
                state(sm, d.qpos[None], d.qvel[None], d.sensordata[None], z0, xs, ys)
                rows.append(tuple(ys[0].tolist()))
        self.steps = steps
        self.k += 1



def _steps_per_tick(dt: float, control_dt: float, parameter: str) -> int:
    """Physics steps per controller period; InputError ``parameter`` if not a whole number."""
    n_sub = int(round(control_dt / dt))
    if n_sub < 1 or abs(n_sub * dt - control_dt) > 1e-9:
        raise InputError(parameter, control_dt, f"a whole multiple of the physics step {dt} s")
    return n_sub


def _sensing(car: HalfCar, noise: SensorNoise, *, period: float, rng: np.random.Generator,
             chain_rng: np.random.Generator | None) -> tuple["_Sensors | None", NoiseStream]:
    """The run's sensor chain (None: ideal sensors), drawing its bias and walk from ``chain_rng``
    (None: a child spawned from ``rng``, which leaves ``rng``'s draws as they are), and its
    white-noise stream, drawn from ``rng``."""
    imperfections = SensorImperfections.of(car.params)
    if noise.extended and not imperfections.neutral:
        # The imperfect sensor chain (bias, filter, latency, quantisation) is modelled
        # for Table 3.1's three channels only.
        raise InputError("sensors", "ride_height", "Table 3.1's sensors with imperfect sensors (a sensor_* field set)")
    if imperfections.neutral:
        sensors = None
    else:
        sensors = _Sensors(imperfections, dt=car.model.opt.timestep, period=period,
                           rng=rng.spawn(1)[0] if chain_rng is None else chain_rng)
    return sensors, NoiseStream(rng, noise, lsb=imperfections.lsb)

def run(
    car: HalfCar,
    controller: Controller,
    *,
    duration_s: float,
    coupling: str = "physical",
    rng: np.random.Generator,
    chain_rng: np.random.Generator | None = None,
    control_dt: float | None = None,
    noise: SensorNoise = TABLE_3_1,
    open_loop_rollout: bool = True,
    compiled_loop: bool = True,
    sink: RunSink | None = None,
    divergence_bound_m: float = DIVERGENCE_BOUND_M,
    wheel_travel_bound_m: float = WHEEL_TRAVEL_BOUND_M,
) -> SimResult:
    """Run the closed loop for ``duration_s``.

    Parameters
    ----------
    car, controller : HalfCar, Controller
        The compiled model (its rear damper must match ``controller.active``) and its controller.
    duration_s : float, keyword-only
        [s], a whole number of controller periods.
    coupling : {"physical", "thesis"}, keyword-only
        ``thesis`` applies the heave force M_s·V_x·θ̇ (Eq 2.1) every physics step.
    rng, chain_rng : numpy.random.Generator, keyword-only
        The sensor noise's source and the imperfect sensors' bias and walk's (the seed's
        ``sensor_noise`` and ``sensor_chain`` streams, :func:`halfcar_mj.seeding.stream`;
        ``chain_rng`` None: a child spawned from ``rng``).
    control_dt : float, keyword-only
        Controller and sensor period [s], a whole number of physics steps; by default
        ``noise.period_s``.
    noise : SensorNoise, keyword-only
    open_loop_rollout : bool, keyword-only
        Run open-loop cases (passive, physical coupling) in ``mujoco.rollout`` calls
        (the same numbers); False forces the per-step loop.
    compiled_loop : bool, keyword-only
        Run the closed loop in machine code (:mod:`halfcar_mj.compiled`; the same
        numbers); False, or without Numba, the Python loop.
    sink : RunSink, keyword-only
        Where the run's blocks go (:class:`halfcar_mj.rundir.RunDirWriter` streams them
        to a run directory); None gathers them in memory for the result.
    divergence_bound_m, wheel_travel_bound_m : float, keyword-only
        [m] > 0: a run whose strut deflection x3 or x4, or whose wheel x1 or x2 from its
        static height over the road, passes it has diverged
        (:data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`, ``WHEEL_TRAVEL_BOUND_M`` by default).

    Returns
    -------
    SimResult
        With a ``sink`` its ``series`` and ``y_meas`` are None (they went to the sink).

    Raises
    ------
    SimulationError
        A MuJoCo warning or a non-finite state (naming the step), a bad command, or a
        strut or wheel beyond its bound (naming the tick).
    """
    m = car.model
    p = car.params
    if coupling not in COUPLINGS:
        raise InputError("coupling", coupling, f"one of {list(COUPLINGS)}")
    T = check_range("duration", duration_s, 0.0, 3600.0, low_inclusive=False, unit="s")
    control_dt = noise.period_s if control_dt is None else control_dt
    dt = m.opt.timestep
    n_sub = _steps_per_tick(dt, control_dt, "control_dt")
    if bool(controller.active) != bool(car.active):
        raise InputError(
            "controller", type(controller).__name__,
            f"a controller whose 'active' ({controller.active}) matches the model's rear damper (active={car.active})",
        )
    n_ticks = int(round(T / control_dt))
    n_steps = n_ticks * n_sub
    # A NaN or infinite bound, which nothing exceeds, would switch the test off unnoticed.
    bound = check_range("divergence_bound_m", divergence_bound_m, 0.0, math.inf, low_inclusive=False,
                        high_inclusive=False, unit="m")
    wheel_bound = check_range("wheel_travel_bound_m", wheel_travel_bound_m, 0.0, math.inf, low_inclusive=False,
                              high_inclusive=False, unit="m")
    d = mujoco.MjData(m)
    initial_state(car, d)
    ix = car.index
    controller.reset()
    g = p.gravity
    strut0 = car.strut0
    road = _RoadFeed(car, n_steps)
    n = n_ticks + 1
    memory = sink is None
    out = MemorySink() if memory else sink
    bilateral = car.options.tire == "linear"
    liftoff: list[dict[str, Any]] = []
    off: list[tuple[bool, bool] | None] = [None]

    def emit(k0: int, lg: Logged, y_meas: np.ndarray, u_cmd: np.ndarray) -> None:
        nb = lg.x.shape[0]
        t = np.arange(k0, k0 + nb) * n_sub * dt
        check_mujoco_divergence(lg.x, t, k0, bound, wheel_bound)
        series = RunSeries(
            t=t, z0f=lg.z0[:, 0], z0r=lg.z0[:, 1], x=lg.x, sma=lg.sma,
            u_cmd=u_cmd, u=lg.u, tire_force_front=lg.tire[:, 0], tire_force_rear=lg.tire[:, 1],
            bilateral_tire=bilateral, extra=lg.body,
        )
        liftoff.extend(liftoff_events(series, off[0]))
        if not bilateral:
            off[0] = (bool(series.tire_force_front[-1] <= 0.0), bool(series.tire_force_rear[-1] <= 0.0))
        out.add(series, y_meas, controller)

    sensors, stream = _sensing(car, noise, period=control_dt, rng=rng, chain_rng=chain_rng)
    with WarningTrap() as trap:
        if (open_loop_rollout and not controller.active and not coupling == "thesis" and sensors is None
                and not noise.extended):
            # Open loop (no force depends on the state): each block in one
            # mujoco.rollout call with the tire feed as its control sequence, the ticks
            # read from the stored states and sensors. Bitwise the same as the loop.
            steps = _rollout_open_loop(car, d, n, n_sub, road, trap, stream, emit)
        else:
            plant = _Plant(car, d, n=n, n_sub=n_sub, road=road, thesis_coupling=coupling == "thesis", trap=trap,
                           sensors=sensors, ride_height=noise.extended)

            def on_block(b: Block) -> None:
                emit(b.k0, plant.logged(b.k1 - b.k0), b.y_meas, b.u_cmd)

            fast, fb = compiled.plan(controller, stream, p.motor_force_max) if compiled_loop else (False, None)
            fast = fast and car_kernel() is not None
            if fast:
                _run_compiled(plant, fb, stream, n=n, period_s=control_dt, force_limit_per_motor=p.motor_force_max,
                              on_block=on_block)
            else:
                run_ticks(plant, controller, stream, n=n, period_s=control_dt,
                          force_limit_per_motor=p.motor_force_max, on_block=on_block)
            steps = plant.steps
            trap.check(d, steps)
    liftoff.sort(key=lambda ev: ev["t"])
    events = liftoff + list(getattr(controller, "events", []) or [])
    if memory:
        series, y_meas = out.result()
        return SimResult(series=series, y_meas=y_meas, events=events, steps=steps)
    return SimResult(series=None, y_meas=None, events=events, steps=steps)


def _chain(kernel, sensors: "_Sensors | None", *, n_sub: int):
    """The sensor chain of a compiled run as the kernel takes it, drawn from the run's
    sensor generator in :class:`~halfcar_mj.sensors.SensorChain`'s order (the turn-on
    biases, then one walk step per tick from tick 1 on, :func:`_walk_noise`)."""
    design = None if sensors is None else chain_design(sensors.imp, dt=sensors.dt, period=sensors.period)
    sections = 0 if design is None or design.sos is None else design.sos.shape[0]
    delay = 0 if design is None else design.delay
    return kernel.Chain(
        on=sensors is not None, needs_steps=sensors is not None and sensors.steps is not None,
        walks=design is not None and bool(design.walk.any()),
        sos=np.zeros((0, 6)) if sections == 0 else np.array(design.sos, dtype=float, order="C"),
        zi_unit=np.zeros((0, 2)) if sections == 0 else np.array(design.zi_unit, dtype=float, order="C"),
        zi=np.zeros((3, sections, 2)), line=np.zeros((delay, 3)),
        bias=np.zeros(3) if design is None else design.sigma0 * sensors.rng.standard_normal(3),
        walk=np.zeros(3) if design is None else np.array(design.walk, dtype=float),
        walk_eps=np.zeros((0, 3)), rows=np.zeros((n_sub, 3)))


def _walk_noise(chain, sensors: "_Sensors | None", k0: int, nb: int) -> np.ndarray:
    """The standard normal walk steps of ticks k0 … k0 + nb − 1, shape (nb, 3) (tick 0 has none)."""
    out = np.zeros((nb, 3))
    if chain.walks:
        first = 1 if k0 == 0 else 0
        out[first:] = sensors.rng.standard_normal((nb - first, 3))
    return out


class _CompiledRun:
    """A compiled run's kernel arrays, one block at a time: for :func:`_run_compiled`'s whole
    blocks and a :class:`Stepper`'s single ticks alike (the same draws, in the same order)."""

    def __init__(self, plant: _Plant, fb: "laws.FeedbackLaw | None", noise: NoiseStream, *, n: int,
                 period_s: float, force_limit_per_motor: float) -> None:
        m, d, ix = plant.m, plant.d, plant.ix
        self.kernel = kernel = car_kernel()
        self.plant, self.noise, self.n, self.period_s = plant, noise, n, period_s
        self.car = kernel.Car(mp=m._address, dp=d._address, qpos=d.qpos, qvel=d.qvel, ctrl=d.ctrl,
                              qfrc=d.qfrc_applied, sens=d.sensordata, warn=d.warning.number,
                              state_map=plant.car.state_map, tire_f=ix.tire_f, tire_r=ix.tire_r, act_l=ix.act_l,
                              act_r=ix.act_r, envelope_cmd=np.array(ix.envelope_cmd, dtype=np.int64),
                              thesis=bool(plant.thesis), heave_force=float(plant.heave_force),
                              integrator=integrator_code(m), n_sub=plant.n_sub, n=n,
                              steps=np.array([plant.steps], dtype=np.int64))
        self.chain = _chain(kernel, plant.sensors, n_sub=plant.n_sub)
        self.lsb = np.zeros(3) if noise.lsb is None else np.array(noise.lsb, dtype=float)
        self.where = np.zeros(1, dtype=np.int64)
        self.law = compiled.LawState(fb, period_s=period_s, force_limit_per_motor=force_limit_per_motor)
        self.k0 = self.nb = 0

    def begin(self, k0: int) -> tuple:
        """The kernel's arguments for the block from tick k0: its road feed, noise, logs and gains."""
        plant, kernel = self.plant, self.kernel
        self.k0 = k0
        self.nb = nb = min(BLOCK_TICKS, self.n - k0)
        if k0:
            plant._block(k0)  # the block's road feed and tick heights (block 0's: the plant's own)
        eps = self.noise.draw(nb)
        self.rd = compiled.Readings(eps=eps, quantised=self.noise.lsb is not None, lsb=self.lsb,
                                    log=np.empty(eps.shape))
        self.log = kernel.Log(u_cmd=np.zeros(nb), x_hat=np.empty((nb, 8)), law=np.empty((nb, 3)), qpos=plant.qpos,
                              qvel=plant.qvel, sens=plant.sens)
        ch = self.chain._replace(walk_eps=_walk_noise(self.chain, plant.sensors, k0, nb))
        return self.car, ch, self.law.controller(nb), self.rd, self.log, plant.feed, plant.z0

    def check(self, status: int) -> None:
        """The Python loop's error of a kernel's status other than OK."""
        if status == compiled.WARNED:
            # where[0]: the step the warning arose in, as the Python loop names it.
            self.plant.steps = int(self.where[0])
            raise self.plant.trap.warned(self.plant.d, self.plant.steps)
        if status != compiled.OK:
            raise self.law.failure(status, int(self.where[0]), self.period_s)

    def end(self) -> Block:
        """The block handed on after its last tick: the plant's step count and tick, the
        controller's estimates."""
        plant, k0, nb = self.plant, self.k0, self.nb
        plant.steps = int(self.car.steps[0])
        self.law.commit(self.log.x_hat, self.log.law)
        plant.k = min(k0 + nb, self.n - 1)
        return Block(k0=k0, k1=k0 + nb, y_meas=self.rd.log, u_cmd=self.log.u_cmd)


def _run_compiled(plant: _Plant, fb: "laws.FeedbackLaw | None", noise: NoiseStream, *, n: int,
                  period_s: float, force_limit_per_motor: float, on_block) -> None:
    """:func:`halfcar_mj.loop.run_ticks` for a compiled law (or none: a passive car), one
    :func:`halfcar_mj.car_kernel.block` at a time: the same ticks, noise draws, failures and
    messages as the Python loop; the plant's buffers receive the log, the controller its estimates."""
    run = _CompiledRun(plant, fb, noise, n=n, period_s=period_s, force_limit_per_motor=force_limit_per_motor)
    try:  # the law is released below, whatever happens
        for k0 in range(0, n, BLOCK_TICKS):
            args = run.begin(k0)
            with jit.first_call("the closed loop", run.kernel.block):
                status = run.kernel.block(*args, k0, run.nb, run.where)
            run.check(status)
            on_block(run.end())
    finally:
        run.law.release()


def _rollout_open_loop(car: HalfCar, d: mujoco.MjData, n: int, n_sub: int, road: _RoadFeed, trap: WarningTrap,
                       stream: NoiseStream, emit) -> int:
    """Open-loop run in ``mujoco.rollout`` calls, one per block of ticks.

    A block of ticks k0 … k1 − 1 rolls out steps k0·n_sub … (k1 − 1)·n_sub, plus one:
    the sensor data of step i is computed in that step's forward pass, i.e. at the
    state of t_i, so the extra step supplies the sensors of the block's last tick; the
    next block starts from the state after the block's own steps. Returns the step
    count; leaves ``d`` at the last tick's state, as the loop does.
    """
    m, ix = car.model, car.index
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((1, mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, d, state[0], spec)
    ctrl0 = d.ctrl.copy()
    g, strut0 = car.params.gravity, car.strut0
    for k0 in range(0, n, BLOCK_TICKS):
        k1 = min(n, k0 + BLOCK_TICKS)
        i0 = k0 * n_sub
        # Through the block's last tick's forward pass; a block that is not the last goes
        # on to the state the next one starts from (before step k1·n_sub).
        n_roll = (k1 - k0) * n_sub if k1 < n else (k1 - 1 - k0) * n_sub + 1
        control = np.tile(ctrl0, (1, n_roll, 1))
        feed = road.feed(i0, i0 + n_roll)
        control[0, :, ix.tire_f] = feed[:, 0]
        control[0, :, ix.tire_r] = feed[:, 1]
        states, sensordata = rollout.rollout(m, d, state, control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL))
        ticks = np.arange(0, (k1 - k0) * n_sub, n_sub)
        # State before step i = the block's initial state (i = 0) or the output of step i − 1.
        before = np.concatenate([state, states[0, :-1]])[ticks]
        bad = ~(np.isfinite(states[0]).all(axis=1))
        if trap.messages or bad.any():
            # rollout tells only that the block failed, not where: replay it step by step.
            raise _replay_failure(m, d, state[0], control[0], trap, i0, spec)
        # FULLPHYSICS layout: time, qpos, qvel, act, ...
        qpos = before[:, 1: 1 + m.nq]
        qvel = before[:, 1 + m.nq: 1 + m.nq + m.nv]
        z0 = road.at(np.arange(k0, k1) * n_sub)
        lg = logged_from_rows(car, qpos, qvel, sensordata[0, ticks], z0)
        y_meas = lg.y_true + stream.draw(k1 - k0)
        emit(k0, lg, y_meas, np.zeros(k1 - k0))
        if k1 < n:
            state = states[0, n_roll - 1: n_roll].copy()
    # Leave d at the last tick's state, as the loop does.
    mujoco.mj_setState(m, d, before[-1], spec)
    return (n - 1) * n_sub


def _replay_failure(m: mujoco.MjModel, d: mujoco.MjData, state0: np.ndarray, control: np.ndarray,
                    trap: WarningTrap, i0: int, spec: int) -> SimulationError:
    """The error of an open-loop block that failed, naming the step where it began.

    ``mujoco.rollout`` returns the whole block: its warnings have no step (a warning that
    is not fatal, such as a huge control MuJoCo zeroes, leaves every state finite), so
    the block is replayed from its initial state ``state0`` with ``mj_step`` and the
    same controls (the steps rollout takes) until MuJoCo warns or the state stops being
    finite: the step and time the Python loop reports for the same run. Only a failing
    run pays for it.
    """
    mujoco.mj_setState(m, d, state0, spec)
    d.warning.number[:] = 0  # MuJoCo reports (and counts) each warning anew
    trap.messages.clear()
    for i in range(control.shape[0]):
        d.ctrl[:] = control[i]
        mujoco.mj_step(m, d)
        if trap.messages or d.warning.number.sum():
            return trap.warned(d, i0 + i)  # it arose in step i0 + i, from t = (i0 + i)·dt
        if not math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())):
            return SimulationError(f"non-finite state at step {i0 + i + 1}, t = {(i0 + i + 1) * m.opt.timestep:.4f} s")
    # Not reproduced (it should be: the same steps): the block's end, as rollout saw it.
    return trap.warned(d, i0 + control.shape[0]) if trap.messages else SimulationError(
        f"non-finite state at step {i0 + control.shape[0]}, t = {(i0 + control.shape[0]) * m.opt.timestep:.4f} s")


#: Integrator codes of the compiled loop: the step after an up-to-date forward pass.
EULER, IMPLICIT, FULL_STEP = 0, 1, 2


def integrator_code(m: mujoco.MjModel) -> int:
    """The code of the step after a forward pass: Euler, implicit (also implicitfast), or the
    whole ``mj_step`` for RK4, which evaluates its own stages."""
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER:
        return EULER
    if m.opt.integrator in (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        return IMPLICIT
    return FULL_STEP


def integrator_of(m: mujoco.MjModel):
    """The function that advances one step from an up-to-date ``mj_forward``: mj_step minus
    its forward pass, chosen once per run as :func:`integrator_code` chooses it for the
    compiled loop."""
    return {EULER: mujoco.mj_Euler, IMPLICIT: mujoco.mj_implicit, FULL_STEP: mujoco.mj_step}[integrator_code(m)]


_CAR_KERNEL: list = []  # [halfcar_mj.car_kernel or None], on first use


def car_kernel():
    """The compiled car block (:mod:`halfcar_mj.car_kernel`), or None (said once, as a
    ``RuntimeWarning``) without Numba or without MuJoCo's shared library beside its bindings."""
    if not _CAR_KERNEL:
        kernel = None
        if compiled.available():
            try:
                import halfcar_mj.car_kernel as kernel
            except Exception as exc:  # noqa: BLE001 - no shared library, no writable cache, ...
                kernel = None
                jit.unavailable(oneline(str(exc)))
        _CAR_KERNEL.append(kernel)
    return _CAR_KERNEL[0]


class Stepper(Stepped):
    """One MuJoCo run advanced one controller tick per call.

    The caller, not a controller object, chooses each command (what a reinforcement-
    learning environment needs); each call does one tick of :func:`halfcar_mj.loop.run_ticks`
    on :func:`run`'s plant, road feed, sensors and noise, so a stepper driven by a
    controller's commands reproduces :func:`run` bit for bit. With Numba a tick is one call
    of the compiled loop (:func:`halfcar_mj.car_kernel.act_at`, the pieces of its blocks),
    else the Python loop.

    Parameters
    ----------
    car : HalfCar
        Compiled model with the active rear damper.
    n_ticks : int, keyword-only
        Commands the run takes (ticks 0 … n_ticks − 1; tick n_ticks is sampled last).
    rng, chain_rng, coupling, noise : keyword-only
        As :func:`run` takes them; ``noise.period_s`` is the tick.
    data : mujoco.MjData, keyword-only
        An ``mjData`` of ``car.model`` to reset and reuse (an environment's next episode)
        instead of a new one.
    estimator : keyword-only
        A Kalman filter (``matrices`` and ``gains_through``, as
        :class:`linear_design.kalman.KalmanEstimator` has them) the compiled loop runs on
        the readings, fed the applied force, for :attr:`x_hat`; None: none.

    Attributes
    ----------
    k : int
        The current tick.
    x, y_meas : ndarray, shapes (8,), (3,) (or (6,): the ride-height preset)
        True state and noisy readings at the current tick (before its command); in the
        compiled loop the kernel's arrays, written in place at each tick.
    x_hat : ndarray, shape (8,), or None
        The estimate of the current tick (the compiled loop with ``estimator``: the filter's;
        without: the true state), in place likewise; None in the Python loop.
    sens : ndarray, shape (nsensordata,), or None
        After a step: the sensor data of the tick the command was applied at (the run log's row).
    """

    def __init__(self, car: HalfCar, *, n_ticks: int, rng: np.random.Generator,
                 chain_rng: np.random.Generator | None = None, coupling: str = "physical",
                 noise: SensorNoise = TABLE_3_1, estimator: Any = None, data: mujoco.MjData | None = None) -> None:
        if coupling not in COUPLINGS:
            raise InputError("coupling", coupling, f"one of {list(COUPLINGS)}")
        self._check(car, n_ticks)
        self.period = noise.period_s
        n_sub = _steps_per_tick(car.model.opt.timestep, self.period, "sensors period")
        self.n_ticks = int(n_ticks)
        self.n = self.n_ticks + 1
        self.force_limit = car.params.motor_force_max
        if data is None:
            d = mujoco.MjData(car.model)
        else:  # an earlier run's, reset: what a new one holds
            d = data
            mujoco.mj_resetData(car.model, d)
        initial_state(car, d)
        sensors, stream = _sensing(car, noise, period=self.period, rng=rng, chain_rng=chain_rng)
        self.readings = TickReadings(stream, self.n, self.period)
        self.trap = WarningTrap()
        self.car, self.d = car, d
        self.x_hat = self.sens = None
        with self.trap:
            self.plant = _Plant(car, d, n=self.n, n_sub=n_sub, road=_RoadFeed(car, self.n_ticks * n_sub),
                                thesis_coupling=coupling == "thesis", trap=self.trap, sensors=sensors,
                                ride_height=noise.extended)
            self.k = 0
            self._run = None
            if compiled.available():
                fb = laws.FeedbackLaw.caller() if estimator is None else laws.FeedbackLaw.caller(
                    estimator.matrices, estimator.gains_through)
                self._run = _CompiledRun(self.plant, fb, stream, n=self.n, period_s=self.period,
                                         force_limit_per_motor=self.force_limit)
                self._xs, self._ys = np.empty((1, 8)), np.empty((1, 6 if noise.extended else 3))
                # the kernel's own arrays, written in place at each tick
                self.x, self.y_meas, self.x_hat = self._xs[0], self._ys[0], self._run.law.carried.x_hat
                self._begin(0)
            else:
                self._sample()

    @property
    def compiled(self) -> bool:
        """Whether the compiled loop steps this run."""
        return self._run is not None

    def _begin(self, k0: int) -> None:
        """The compiled loop's block from tick k0, and that tick sampled."""
        run = self._run
        args = run.begin(k0)
        with jit.first_call("the stepped loop", run.kernel.ticks):
            self._ticks = run.kernel.ticks(*args, k0, self._xs, self._ys, run.where)
        with jit.first_call("the stepped loop", run.kernel.sample_at):
            run.check(run.kernel.sample_at(self._ticks, 0))

    def step(self, u_cmd: float) -> Logged:
        """Apply a total force command [N] from the current tick on and advance one tick.

        Returns the logged quantities of the tick the command was applied at (one row:
        its state and accelerations with the new force, as the run's log has them);
        afterwards :attr:`x` and :attr:`y_meas` are the next tick's.

        Raises
        ------
        SimulationError
            A non-finite command, a MuJoCo warning or a non-finite state, naming the
            tick (or step) and time.
        InputError
            A step after the last tick.
        """
        plant = self.plant
        j = self.k - (plant.k0 if self._run is None else self._run.k0)
        z0 = plant.z0[j:j + 1]  # (a new block replaces the plant's array, not its rows of the old one)
        self.advance(u_cmd)
        return logged_from_rows(plant.car, plant.qpos[j:j + 1], plant.qvel[j:j + 1], plant.sens[j:j + 1], z0)

    def _next(self, u_cmd: float) -> tuple[int, float]:
        """The current tick and the command ``u_cmd`` as a float, checked."""
        k = self.k
        if k >= self.n_ticks:
            raise InputError("step", k, f"at most {self.n_ticks} steps (the run's ticks); reset for another run")
        u = float(u_cmd)
        if not math.isfinite(u):
            raise bad_command(u, k, k * self.period)
        return k, u

    def advance(self, u_cmd: float) -> None:
        """:meth:`step` without its logged row: the tick's sensor data is :attr:`sens`."""
        k, u = self._next(u_cmd)
        run, plant = self._run, self.plant
        with self.trap:
            if run is None:
                plant.act(applied_force(u, self.force_limit))
                self.sens = plant.sens[plant.k - plant.k0]
                plant.advance()
                self.trap.check(self.d, plant.steps)
                self.k = k + 1
                self._sample()
                return
            j = k - run.k0
            with jit.first_call("the stepped loop", run.kernel.act_at):
                run.check(run.kernel.act_at(self._ticks, j, u, self._within(k + 1)))
            self.sens = run.log.sens[j]
            self._moved(k + 1)

    def _within(self, k: int) -> bool:
        """Whether tick k is in the compiled loop's current block."""
        return k < self._run.k0 + self._run.nb

    def _moved(self, k: int) -> None:
        """At tick k after the compiled loop's act of tick k − 1: a new block sampled there
        where the last one ended (:meth:`halfcar_mj.batch.BatchStepper.advance` too)."""
        self.k = k
        if not self._within(k):
            self._run.end()
            self._begin(k)
