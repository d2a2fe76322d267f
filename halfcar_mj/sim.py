"""Closed-loop runs of the MuJoCo half car.

One run: physics steps of ``model.opt.timestep`` (1 ms by default); every controller
period (10 ms, Table 3.1) the sensors are sampled, the controller computes a total
rear force, the command is split between the two motors and clipped to each motor's
±F_max, and held (zero-order hold) until the next tick.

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

MuJoCo warnings and non-finite state stop the run with a :class:`SimulationError`
naming the step and time; autoreset is disabled in the MJCF, so nothing is silently
reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from halfcar_mj.errors import InputError, check_range
from halfcar_mj.model import HalfCar, road_surface_height
from halfcar_mj.protocol import Controller, Passive, applied_force
from halfcar_mj.runio import RunSeries
from halfcar_mj.sensors import TABLE_3_1, NoisySensors, SensorNoise, vertical_accel_from_specific_force

__all__ = [
    "Controller",
    "Passive",
    "SimulationError",
    "SimResult",
    "run",
    "initial_state",
    "COUPLINGS",
]

COUPLINGS: tuple[str, ...] = ("physical", "thesis")


class SimulationError(RuntimeError):
    """The physics went wrong: a MuJoCo warning or a non-finite value."""


@dataclass(frozen=True)
class SimResult:
    """A finished run.

    Attributes
    ----------
    series : RunSeries
        True values at the controller rate.
    y_meas : ndarray, shape (n, 3)
        The noisy measurements the controller saw.
    events : list of dict
        Notable moments (lift-off starts and ends, controller events).
    steps : int
        Physics steps taken.
    """

    series: RunSeries
    y_meas: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    steps: int = 0


@dataclass
class _Idx:
    """Addresses in qpos/qvel (equal here: slide and hinge joints only), ctrl, sensordata."""

    carrier: int
    heave: int
    pitch: int
    hub_f: int
    hub_r: int
    act_l: int
    act_r: int
    tire_f: int
    tire_r: int
    acc_cg_z: int
    gyro_y: int
    acc_hub_r_z: int
    true_acc_cg_z: int
    strut_f: int
    strut_r: int
    f_motor_l: int
    f_motor_r: int
    f_tire_f: int
    f_tire_r: int


def _indices(car: HalfCar) -> _Idx:
    m = car.model

    def dof(name: str) -> int:
        return int(m.jnt_dofadr[m.joint(name).id])

    def sens(name: str, axis: int = 0) -> int:
        return int(m.sensor_adr[m.sensor(name).id]) + axis

    return _Idx(
        carrier=dof("carrier_x"), heave=dof("heave"), pitch=dof("pitch"),
        hub_f=dof("hub_front_z"), hub_r=dof("hub_rear_z"),
        act_l=m.actuator("motor_rear_left").id, act_r=m.actuator("motor_rear_right").id,
        tire_f=m.actuator("tire_front").id, tire_r=m.actuator("tire_rear").id,
        acc_cg_z=sens("acc_cg", 2), gyro_y=sens("gyro_cg", 1), acc_hub_r_z=sens("acc_hub_rear", 2),
        true_acc_cg_z=sens("true_acc_cg", 2),
        strut_f=sens("strut_length_front"), strut_r=sens("strut_length_rear"),
        f_motor_l=sens("force_motor_left"), f_motor_r=sens("force_motor_right"),
        f_tire_f=sens("force_tire_front"), f_tire_r=sens("force_tire_rear"),
    )


@dataclass(frozen=True)
class _Logged:
    """True values and true measurements from qpos, qvel and sensordata rows."""

    x: np.ndarray  # (n, 8)
    sma: np.ndarray  # (n,)
    u: np.ndarray  # (n,)
    tire: np.ndarray  # (n, 2)
    y_true: np.ndarray  # (n, 3)


def _now(ix: _Idx, d: mujoco.MjData, z0: np.ndarray, strut0: np.ndarray, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """x_true (8,) and y_true (3,) of the current state: :func:`_from_rows` for one row,
    written out per element because it runs every tick (a test checks they agree)."""
    q, v, s = d.qpos, d.qvel, d.sensordata
    x = np.array([
        z0[0] - q[ix.hub_f], z0[1] - q[ix.hub_r],
        strut0[0] - s[ix.strut_f], strut0[1] - s[ix.strut_r],
        v[ix.hub_f], v[ix.hub_r], v[ix.pitch], v[ix.heave],
    ])
    y = np.array([s[ix.acc_hub_r_z] - gravity, s[ix.gyro_y], s[ix.acc_cg_z] - gravity])
    return x, y


def _from_rows(ix: _Idx, qpos: np.ndarray, qvel: np.ndarray, sens: np.ndarray, z0: np.ndarray,
               strut0: np.ndarray, gravity: float) -> _Logged:
    """Convert rows of MuJoCo state and sensor data into the logged quantities.

    x1, x2 = road height − hub displacement; x3, x4 = strut compression from the
    static length (the true, nonlinear deflection: z_f − z_s + a·sinθ to first order);
    velocities from qvel. Shapes: qpos, qvel (n, nv); sens (n, nsensordata); z0 (n, 2).
    """
    x = np.column_stack([
        z0[:, 0] - qpos[:, ix.hub_f],
        z0[:, 1] - qpos[:, ix.hub_r],
        strut0[0] - sens[:, ix.strut_f],
        strut0[1] - sens[:, ix.strut_r],
        qvel[:, ix.hub_f],
        qvel[:, ix.hub_r],
        qvel[:, ix.pitch],
        qvel[:, ix.heave],
    ])
    y_true = np.column_stack([
        vertical_accel_from_specific_force(sens[:, ix.acc_hub_r_z], gravity),
        sens[:, ix.gyro_y],
        vertical_accel_from_specific_force(sens[:, ix.acc_cg_z], gravity),
    ])
    return _Logged(
        x=x,
        # MuJoCo's frame accelerations carry the gravity offset (a body at rest reads +g).
        sma=sens[:, ix.true_acc_cg_z] - gravity,
        u=sens[:, ix.f_motor_l] + sens[:, ix.f_motor_r],
        tire=sens[:, [ix.f_tire_f, ix.f_tire_r]],
        y_true=y_true,
    )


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
        zf, zr = road_surface_height(car, car.x_cg0 + np.array([p.a, -p.b]))
    else:
        zf, zr = road_heights
    ix = _indices(car)
    data.qpos[ix.hub_f] += zf
    data.qpos[ix.hub_r] += zr
    theta = np.arcsin((zr - zf) / p.wheelbase)
    data.qpos[ix.pitch] += theta
    data.qpos[ix.heave] += zf + p.a * np.sin(theta)
    data.ctrl[ix.tire_f] = zf
    data.ctrl[ix.tire_r] = zr


class _WarningTrap:
    """Routes MuJoCo's text warnings into the run instead of stdout and MUJOCO_LOG.TXT.

    MuJoCo's warning callback is process-global, so it is installed for the duration
    of a run and the previous handler is restored afterwards.
    """

    def __init__(self) -> None:
        self.messages: list[str] = []

    def __call__(self, msg: str) -> None:
        self.messages.append(str(msg).strip())

    def __enter__(self) -> "_WarningTrap":
        mujoco.set_mju_user_warning(self)
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.set_mju_user_warning(None)


def _check(m: mujoco.MjModel, d: mujoco.MjData, step: int, trap: _WarningTrap, *, finite: bool = True) -> None:
    """Raise if MuJoCo warned (the trap saw its message) or the state is not finite.

    MuJoCo reports every warning through its warning callback, so the trap's list is
    the cheap test; the warning counters are read only to name the warning. Every
    ``mj_step`` runs MuJoCo's own NaN/huge-value checks, which warn, so inside the loop
    the explicit finiteness test (``finite``) is needed only at the end.
    """
    if trap.messages:
        names = [mujoco.mjtWarning(i).name for i, w in enumerate(d.warning) if w.number > 0]
        raise SimulationError(
            f"MuJoCo warning {', '.join(names) or '?'} ({trap.messages[0]}), "
            f"detected at step {step}, t = {d.time:.4f} s"
        )
    # One sum per array: NaN and ±inf propagate, so this is the finiteness test.
    if finite and not math.isfinite(float(d.qpos.sum()) + float(d.qvel.sum())):
        raise SimulationError(f"non-finite state at step {step}, t = {d.time:.4f} s")


def run(
    car: HalfCar,
    controller: Controller,
    *,
    duration_s: float,
    coupling: str = "physical",
    rng: np.random.Generator,
    control_dt: float = 0.01,
    noise: SensorNoise = TABLE_3_1,
    open_loop_rollout: bool = True,
) -> SimResult:
    """Run the closed loop for ``duration_s``.

    Parameters
    ----------
    car : HalfCar
        Compiled model (its rear damper must match ``controller.active``).
    controller : Controller
    duration_s : float, keyword-only
        [s]
    coupling : {"physical", "thesis"}, keyword-only
        ``thesis`` applies the heave force M_s·V_x·θ̇ (Eq 2.1) every physics step.
    rng : numpy.random.Generator, keyword-only
        Source of the sensor noise.
    control_dt : float, keyword-only
        Controller and sensor period [s]; a whole number of physics steps.
    noise : SensorNoise, keyword-only
    open_loop_rollout : bool, keyword-only
        Run open-loop cases (passive, physical coupling) in one ``mujoco.rollout`` call
        (same numbers, bitwise; a test checks it). False forces the per-step loop.

    Returns
    -------
    SimResult
    """
    m = car.model
    p = car.params
    if coupling not in COUPLINGS:
        raise InputError("coupling", coupling, f"one of {list(COUPLINGS)}")
    T = check_range("duration", duration_s, 0.0, 3600.0, low_inclusive=False, unit="s")
    dt = m.opt.timestep
    n_sub = int(round(control_dt / dt))
    if n_sub < 1 or abs(n_sub * dt - control_dt) > 1e-9:
        raise InputError("control_dt", control_dt, f"a whole multiple of the physics step {dt} s")
    if bool(controller.active) != bool(car.active):
        raise InputError(
            "controller", type(controller).__name__,
            f"a controller whose 'active' ({controller.active}) matches the model's rear damper (active={car.active})",
        )
    n_ticks = int(round(T / control_dt))
    n_steps = n_ticks * n_sub
    d = mujoco.MjData(m)
    initial_state(car, d)
    ix = _indices(car)
    sensors = NoisySensors(rng, noise)
    controller.reset()
    g = p.gravity
    V = car.speed_mps
    u_max = p.motor_force_max
    strut0 = _static_strut_lengths(car)
    # Road heights under both wheels at every physics step, from the heightfield itself.
    # The carrier moves at exactly V (no force acts along x), so the paths are known.
    # The tire force is held over each step, so it is fed the road height at the step's
    # midpoint: a second-order (midpoint-rule) hold of the road, where the height at
    # the step's start would lag the road by dt/2 (3% NRMSE in SMA at 1 ms).
    x_cg = car.x_cg0 + V * dt * np.arange(n_steps + 2)
    z_road = np.stack(
        [road_surface_height(car, x_cg + p.a), road_surface_height(car, x_cg - p.b)], axis=1
    )
    x_mid = np.minimum(x_cg + 0.5 * V * dt, x_cg[-1])
    z_feed = np.stack(
        [road_surface_height(car, x_mid + p.a), road_surface_height(car, x_mid - p.b)], axis=1
    )
    thesis_coupling = coupling == "thesis"
    heave_force = p.sprung_mass * V  # [N per rad/s] of the thesis coupling term
    ctrl, qvel, qfrc_applied = d.ctrl, d.qvel, d.qfrc_applied
    i_tf, i_tr, i_heave, i_pitch, i_l, i_r = ix.tire_f, ix.tire_r, ix.heave, ix.pitch, ix.act_l, ix.act_r
    # Plain floats: the per-step Python work is two item assignments and the step.
    feed_f, feed_r = z_feed[:, 0].tolist(), z_feed[:, 1].tolist()
    mj_step = mujoco.mj_step
    integrate = integrator_of(m)

    n = n_ticks + 1
    tick_steps = np.arange(n) * n_sub
    z0_ticks = z_road[tick_steps]
    ucmd_log = np.zeros(n)
    steps = 0
    with _WarningTrap() as trap:
        if open_loop_rollout and not controller.active and not thesis_coupling:
            # Open loop (no force depends on the state): the whole run in one
            # mujoco.rollout call with the tire feed as its control sequence, the ticks
            # read from the stored states and sensors. Bitwise the same as the loop.
            qpos_t, qvel_t, sens_t, steps = _rollout_open_loop(m, d, n_steps, n_sub, z_feed, i_tf, i_tr)
            _check(m, d, steps, trap)
            if not (np.isfinite(qpos_t).all() and np.isfinite(qvel_t).all()):
                bad = int(np.argmax(~(np.isfinite(qpos_t).all(axis=1) & np.isfinite(qvel_t).all(axis=1))))
                raise SimulationError(f"non-finite state at step {bad * n_sub}, t = {bad * control_dt:.4f} s")
            logged = _from_rows(ix, qpos_t, qvel_t, sens_t, z0_ticks, strut0, g)
            y_meas = sensors.measure(logged.y_true)
        else:
            qpos_t = np.empty((n, m.nq))
            qvel_t = np.empty((n, m.nv))
            sens_t = np.empty((n, m.nsensordata))
            y_meas = np.empty((n, 3))
            for k in range(n):
                ctrl[i_tf] = feed_f[steps]
                ctrl[i_tr] = feed_r[steps]
                if thesis_coupling:
                    qfrc_applied[i_heave] = heave_force * qvel[i_pitch]
                mujoco.mj_forward(m, d)  # state at t_k with the force held since t_{k-1}
                if trap.messages:  # the cheap test inline; _check names the warning
                    _check(m, d, steps, trap, finite=False)
                if controller.active:
                    x_now, y_now = _now(ix, d, z0_ticks[k], strut0, g)
                    y = sensors.measure(y_now)
                    u_cmd = float(controller.tick(k * control_dt, y, x_now))
                    if not math.isfinite(u_cmd):
                        raise SimulationError(f"controller returned {u_cmd} at step {steps}, t = {d.time:.4f} s")
                    # Split equally between the two motors, each clipped to its own limit.
                    f_half = 0.5 * applied_force(u_cmd, u_max)  # the two motors share it equally
                    if f_half != ctrl[i_l] or f_half != ctrl[i_r]:
                        ctrl[i_l] = ctrl[i_r] = f_half
                        # Same positions and velocities, new force: redo only the acceleration
                        # stage (and the sensors); these are the values logged at t_k.
                        mujoco.mj_forwardSkip(m, d, int(mujoco.mjtStage.mjSTAGE_VEL), 0)
                    ucmd_log[k] = u_cmd
                else:
                    y = sensors.measure(_now(ix, d, z0_ticks[k], strut0, g)[1])
                qpos_t[k], qvel_t[k], sens_t[k], y_meas[k] = d.qpos, d.qvel, d.sensordata, y
                if k == n - 1:
                    break
                integrate(m, d)
                steps += 1
                if thesis_coupling:
                    for _ in range(n_sub - 1):
                        ctrl[i_tf] = feed_f[steps]
                        ctrl[i_tr] = feed_r[steps]
                        qfrc_applied[i_heave] = heave_force * qvel[i_pitch]
                        mj_step(m, d)
                        steps += 1
                else:
                    for zf, zr in zip(feed_f[steps : steps + n_sub - 1], feed_r[steps : steps + n_sub - 1]):
                        ctrl[i_tf] = zf
                        ctrl[i_tr] = zr
                        mj_step(m, d)
                    steps += n_sub - 1
            _check(m, d, steps, trap)
            logged = _from_rows(ix, qpos_t, qvel_t, sens_t, z0_ticks, strut0, g)
    t_log = tick_steps * dt
    series = RunSeries(
        t=t_log, z0f=z0_ticks[:, 0], z0r=z0_ticks[:, 1], x=logged.x, sma=logged.sma,
        u_cmd=ucmd_log, u=logged.u, tire_force_front=logged.tire[:, 0], tire_force_rear=logged.tire[:, 1],
        bilateral_tire=car.options.tire == "linear",
    )
    events = _liftoff_events(series)
    events.extend(getattr(controller, "events", []) or [])
    return SimResult(series=series, y_meas=y_meas, events=events, steps=steps)


def _rollout_open_loop(m: mujoco.MjModel, d: mujoco.MjData, n_steps: int, n_sub: int,
                       z_feed: np.ndarray, i_tf: int, i_tr: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Open-loop run in one ``mujoco.rollout`` call.

    Rolls out n_steps + 1 steps: the sensor data of step i is computed in that step's
    forward pass, i.e. at the state of t_i, so the extra step supplies the sensors of
    the last tick. Returns qpos, qvel and sensordata at the ticks, and the step count.
    """
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty((1, mujoco.mj_stateSize(m, spec)))
    mujoco.mj_getState(m, d, state0[0], spec)
    control = np.tile(d.ctrl, (1, n_steps + 1, 1))
    control[0, :, i_tf] = z_feed[: n_steps + 1, 0]
    control[0, :, i_tr] = z_feed[: n_steps + 1, 1]
    states, sensordata = rollout.rollout(m, d, state0, control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL))
    ticks = np.arange(0, n_steps + 1, n_sub)
    # State before step i = initial state (i = 0) or the output of step i − 1.
    before = np.concatenate([state0, states[0, :-1]])[ticks]
    # FULLPHYSICS layout: time, qpos, qvel, act, ...
    qpos = before[:, 1 : 1 + m.nq]
    qvel = before[:, 1 + m.nq : 1 + m.nq + m.nv]
    # Leave d at the last tick's state, as the loop does.
    mujoco.mj_setState(m, d, before[-1], spec)
    return qpos, qvel, sensordata[0, ticks], n_steps


def integrator_of(m: mujoco.MjModel):
    """The function that advances one step from an up-to-date ``mj_forward``.

    mj_step minus its forward pass; chosen once per run (it is called every tick).
    """
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER:
        return mujoco.mj_Euler
    if m.opt.integrator in (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        return mujoco.mj_implicit
    return mujoco.mj_step  # RK4 evaluates its own stages: redo the step from scratch


def _static_strut_lengths(car: HalfCar) -> np.ndarray:
    """Strut (tendon) lengths at the static keyframe [m], shape (2,) front, rear."""
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("static").id)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_tendon(m, d)
    return np.array([d.ten_length[m.tendon("susp_front").id], d.ten_length[m.tendon("susp_rear").id]])


def _liftoff_events(series: RunSeries) -> list[dict[str, Any]]:
    events: list[dict[str, Any]] = []
    if series.bilateral_tire:
        return events
    for axle, f in (("front", series.tire_force_front), ("rear", series.tire_force_rear)):
        off = f <= 0.0
        edges = np.flatnonzero(np.diff(off.astype(int)))
        for e in edges:
            events.append({"t": float(series.t[e + 1]), "event": "liftoff" if off[e + 1] else "touchdown", "axle": axle})
    events.sort(key=lambda ev: ev["t"])
    return events
