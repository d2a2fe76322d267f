"""The elements a real car has, each measured on the compiled MuJoCo model against its declared curve.

Stops, nonlinear dampers, motor lag and force-velocity envelope, tire damping and the
enveloping tire, real sensors; the thesis car unchanged where the stops are not reached;
the batch equal to the single run on the realistic car.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from halfcar_mj import seeding
from halfcar_mj import batch, model, road, sim, suspension
from halfcar_mj.params import NAMED_SETS, WHEELS_PER_AXLE, named
from halfcar_mj.protocol import Passive
from halfcar_mj.sensors import SensorChain, SensorImperfections, quantise
from halfcar_mj.timing import ROAD_DX_M
from halfcar_mj.tire import RoadInput, cam_drop
from linear_design import kalman
from linear_design.batch_control import BatchStateFeedback
from linear_design.controllers import resolve
from linear_design.plant import plant
from validation.experiment import RunConfig, simulate
from validation.study import CONTROLLERS

V = 40 / 3.6
REAL = named("realistic")
TIRE_FIELDS = ("tire_ellipse_length", "tire_ellipse_height", "tire_ellipse_order", "tire_cam_separation")


def _car(p, *, active=True, road_spec="flat", length=60.0, dx=0.05):
    x, h = road.profile(road_spec, length, dx, 0)
    return model.build(p, x, h, speed_mps=V, active=active)


def _tendon_force(car, d, prefix):
    """Force of the actuators named ``prefix*`` along their tendon (gear · actuator force) [N]."""
    m = car.model
    return sum(m.actuator_gear[i][0] * d.actuator_force[i] for i in range(m.nu) if m.actuator(i).name.startswith(prefix))


# ------------------------------------------------------------------------- stops
@pytest.mark.parametrize("set_name", sorted(NAMED_SETS))
@pytest.mark.parametrize("end", ["front", "rear"])
def test_stop_force_deflection_matches_declared_curve(set_name, end):
    """Quasi-static: impose a strut compression, read the stops' force, compare with stop_force."""
    p = NAMED_SETS[set_name]
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    tid = m.tendon(f"susp_{end}").id
    k = 0 if end == "front" else 1
    worst, checked = 0.0, 0
    for delta in np.linspace(-(p.rebound_stop_clearance + p.rebound_stop_travel),
                             p.bump_stop_clearance + p.bump_stop_travel, 521):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[ix.heave] -= delta  # both struts compressed by delta (pitch 0)
        mujoco.mj_forward(m, d)
        comp = car.strut0[k] - d.ten_length[tid]
        declared = WHEELS_PER_AXLE * (suspension.stop_force(p, "bump", comp - p.bump_stop_clearance)
                                      - suspension.stop_force(p, "rebound", -comp - p.rebound_stop_clearance))
        got = _tendon_force(car, d, f"bump_stop_{end}") + _tendon_force(car, d, f"rebound_stop_{end}")
        if declared == 0.0:
            assert got == 0.0, (delta, got)
        else:
            worst = max(worst, abs(got / declared - 1.0))
            checked += 1
    assert checked > 100
    assert worst <= 0.02, worst


def test_stop_characteristic_is_progressive_over_its_travel():
    p = REAL
    s = np.linspace(0.0, p.bump_stop_travel, 101)
    k = np.gradient(suspension.stop_force(p, "bump", s), s)
    assert np.all(np.diff(k) > 0.0)  # stiffness rises
    # Force rises steeply over the travel: from the initial to the final rate.
    assert k[0] == pytest.approx(p.bump_stop_rate, rel=0.02)
    assert k[-1] == pytest.approx(p.bump_stop_rate_end, rel=0.02)


def test_stop_never_pulls_and_damps_only_in_contact():
    p = REAL
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    for delta, v in ((0.09, 0.5), (0.09, -0.5), (0.09, -5.0), (0.0, 1.0), (-0.09, 0.5), (-0.09, -5.0)):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[ix.heave] -= delta
        d.qvel[ix.heave] = -v  # strut velocity dL/dt = v
        mujoco.mj_forward(m, d)
        bump = _tendon_force(car, d, "bump_stop_front")
        rebound = _tendon_force(car, d, "rebound_stop_front")
        assert bump >= 0.0 and rebound <= 0.0  # a stop pushes (bump) or pulls (rebound), never the other way
        if abs(delta) < p.bump_stop_clearance:
            assert bump == 0.0 and rebound == 0.0


@pytest.mark.parametrize("spec,speed", [("bump:height=1,length=5", 120.0), ("sine:amplitude=0.6,wavelength=5", 40.0)])
def test_extreme_roads_keep_every_deflection_within_the_stops(spec, speed):
    """A 1 m bump at 120 km/h and a 0.6 m sine: the struts stay within the stops' range.

    The range ends where the elastomer is solid (clearance + travel, 0.13 m); the solid
    limit is MuJoCo's soft constraint (2 ms time constant at the 1 ms step), which
    yields by millimetres under the largest loads: 15 mm is allowed for that.
    """
    for p in (named("thesis_code"), REAL):
        r = simulate(RunConfig(params=p, road=spec, speed_kmh=speed, duration_s=4.0), "passive")
        x = r.series.x
        assert np.max(x[:, 2:4]) <= p.bump_stop_clearance + p.bump_stop_travel + 0.015
        assert -np.min(x[:, 2:4]) <= p.rebound_stop_clearance + p.rebound_stop_travel + 0.015
        assert r.metrics.stop_fraction_front > 0.0  # they were reached


def test_thesis_car_unchanged_where_the_stops_are_not_reached():
    """iso:B with stops as built and with the stops moved out of reach: bitwise the same."""
    p = named("thesis_code")
    far = p.replace(bump_stop_clearance=0.19, rebound_stop_clearance=0.19)
    a = simulate(RunConfig(params=p, road="iso:B", duration_s=5.0, seed=2), "lqr-ga")
    b = simulate(RunConfig(params=far, road="iso:B", duration_s=5.0, seed=2), "lqr-ga")
    assert a.metrics.stop_fraction_front == 0.0 and a.metrics.stop_fraction_rear == 0.0
    for name in ("x", "sma", "u", "tire_force_front", "tire_force_rear"):
        assert np.array_equal(getattr(a.series, name), getattr(b.series, name)), name


# ------------------------------------------------------------------------ dampers
@pytest.mark.parametrize("shape", [dict(), dict(damper_rebound_ratio=0.5, damper_high_speed_ratio=1.8,
                                               damper_knee_velocity=0.3)])
def test_damper_force_velocity_matches_declared_curve(shape):
    """Impose a strut velocity, read the strut's damping plus the damper ramps: within 1 % over ±1.5 m/s."""
    p = REAL.replace(**shape)
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    for end, c in (("front", p.c_f), ("rear", p.c_r_active)):
        tid = m.tendon(f"susp_{end}").id
        worst = 0.0
        for v in np.linspace(-1.5, 1.5, 301):
            mujoco.mj_resetDataKeyframe(m, d, 0)
            d.qvel[ix.heave] = -v
            mujoco.mj_forward(m, d)
            L_dot = d.ten_velocity[tid]
            got = -m.tendon_damping[tid] * L_dot + _tendon_force(car, d, f"damper_{end}")
            declared = WHEELS_PER_AXLE * suspension.damper_force(p, c, L_dot)
            if v != 0.0:
                worst = max(worst, abs(got / declared - 1.0))
        assert worst <= 0.01, (end, worst)


def test_damper_is_asymmetric_and_digressive():
    p = REAL
    reb_lo, reb_hi, comp_lo, comp_hi = suspension.damper_slopes(p, p.c_f)
    assert reb_lo / comp_lo == pytest.approx(p.damper_rebound_ratio)
    assert 2.0 <= p.damper_rebound_ratio <= 3.0 and p.damper_high_speed_ratio < 1.0
    assert 0.5 * (reb_lo + comp_lo) == pytest.approx(p.c_f)  # linearised about v = 0: the linear model's c


def test_neutral_dampers_add_no_actuators():
    car = _car(named("thesis_code"))
    names = [car.model.actuator(i).name for i in range(car.model.nu)]
    assert not [n for n in names if n.startswith(("damper_", "motor_envelope", "motor_overspeed"))]


# ---------------------------------------------------------------------- actuator
def test_motor_step_response_time_constant():
    """A force step on the compiled model: the motor force follows 1 − exp(−t/τ)."""
    p = REAL.replace(motor_back_emf=0.0)
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    mujoco.mj_resetDataKeyframe(m, d, 0)
    u = 1500.0
    d.ctrl[ix.act_l] = d.ctrl[ix.act_r] = u
    forces = []
    for _ in range(20):
        mujoco.mj_step(m, d)
        forces.append(d.actuator_force[ix.act_l])
    forces = np.array(forces)
    # actuator_force of step k is computed before step k's integration: act after k steps.
    k = np.arange(len(forces))[1:]
    tau = -k * m.opt.timestep / np.log(1.0 - forces[1:] / u)
    assert np.allclose(tau, p.motor_time_constant, rtol=0.01), tau


def test_motor_envelope_on_compiled_model():
    """Imposed strut velocity and command: the produced force is the command clipped to the envelope."""
    p = REAL
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    tid = m.tendon("susp_rear").id
    acts = (ix.act_l, ix.act_r) + ix.envelope_cmd
    v0 = p.motor_force_max / p.motor_back_emf
    for v in np.linspace(-3 * v0, 3 * v0, 61):
        for u in np.linspace(-2 * p.motor_force_max, 2 * p.motor_force_max, 21):
            mujoco.mj_resetDataKeyframe(m, d, 0)
            d.qvel[ix.heave] = -v
            d.ctrl[ix.act_l] = d.ctrl[ix.act_r] = 0.5 * u
            for i in ix.envelope_cmd:
                d.ctrl[i] = u
            for i in acts:  # in steady state the lagged force equals the command
                d.act[m.actuator_actadr[i]] = d.ctrl[i]
            mujoco.mj_forward(m, d)
            got = sim.logged_from_rows(car, d.qpos[None], d.qvel[None], d.sensordata[None], np.zeros((1, 2))).u[0]
            lo, hi = suspension.motor_envelope(p, d.ten_velocity[tid])
            assert got == pytest.approx(WHEELS_PER_AXLE * np.clip(0.5 * u, lo, hi), abs=1e-6), (v, u)
            assert abs(got) <= WHEELS_PER_AXLE * p.motor_force_max + 1e-6


# -------------------------------------------------------------------------- tire
def _envelope(p):
    return p.replace(**{f: getattr(REAL, f) for f in TIRE_FIELDS})


def test_tire_damping_force_on_compiled_model():
    p = named("thesis_code").replace(tire_damping=REAL.tire_damping)
    car = _car(p)
    m, d, ix = car.model, mujoco.MjData(car.model), car.index
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qvel[ix.hub_f] = 0.7
    mujoco.mj_forward(m, d)
    static = p.static_axle_load()[0]
    assert d.sensordata[ix.f_tire_f] == pytest.approx(static - WHEELS_PER_AXLE * p.tire_damping * 0.7, rel=1e-12)
    # The road's rate enters through the feed: a road rising at 1 m/s under a still wheel.
    tire = RoadInput(p, lambda q: 1.0 * q / V, x_range=(-10.0, 1e3), road_step=0.05)
    feed = tire.feed(np.array([5.0]), V * 1e-3, 1e-3)
    assert feed[0] == pytest.approx(5.0 / V + p.tire_damping / p.k_t * 1.0, rel=1e-9)


@pytest.mark.parametrize("wavelength", [20.0, 40.0])
def test_envelope_equals_point_tire_for_long_wavelengths(wavelength):
    base = named("thesis_code")
    spec = f"sine:amplitude=0.01,wavelength={wavelength},start=0"
    a = simulate(RunConfig(params=base, road=spec, duration_s=6.0), "passive").metrics.rms_sma
    b = simulate(RunConfig(params=_envelope(base), road=spec, duration_s=6.0), "passive").metrics.rms_sma
    assert b == pytest.approx(a, rel=0.005)


def test_envelope_reuses_its_basic_curve_with_the_same_numbers():
    """Heights and feeds from a tire that reuses its curves equal a fresh tire's, bit for bit,
    for overlapping stretches asked in any order (the block feed's pattern and others)."""
    p = dataclasses.replace(_envelope(named("thesis_code")), tire_damping=150.0)
    x, h = road.profile("iso:C", 60.0, 0.05, 3)

    def tire():
        return RoadInput(p, lambda q: np.interp(q, x, h), x_range=(0.0, float(x[-1])), road_step=0.05)

    reused = tire()
    stretches = [(10.0, 21.1), (21.1, 32.2), (12.0, 15.0), (20.0, 25.0), (5.0, 40.0), (30.0, 31.0)]
    for a, b in stretches:
        xs = np.linspace(a, b, 1234)
        assert np.array_equal(reused.height(xs), tire().height(xs)), (a, b)
        assert np.array_equal(reused.feed(xs, 0.0111, 0.001), tire().feed(xs, 0.0111, 0.001)), (a, b)
    assert len(reused._curves) <= 4


def test_envelope_on_a_cleat_matches_the_basic_curve():
    """The tandem cam's effective height over a rectangular cleat, against its closed form.

    Over a plateau of height H the cam's lowest point is H − drop(d), d the distance
    from the cam centre to the plateau (0 over it), while that exceeds the flat road
    (0); the tandem averages two cams l_s apart.
    """
    p = _envelope(named("thesis_code"))
    H, L, x0 = 0.02, 0.3, 5.0
    x, h = road.profile(f"cleat:height={H},length={L},start={x0}", 10.0, 0.01, 0)
    tire = RoadInput(p, lambda q: np.interp(q, x, h), x_range=(0.0, float(x[-1])), road_step=0.01)
    xs = np.linspace(3.5, 7.0, 3501)

    def cam(xc):
        dist = np.maximum(np.maximum(x0 - xc, xc - (x0 + L)), 0.0)
        return np.where(dist < p.tire_ellipse_length, np.maximum(H - cam_drop(p, dist), 0.0), 0.0)

    half = 0.5 * p.tire_cam_separation
    analytic = 0.5 * (cam(xs - half) + cam(xs + half))
    err = np.abs(tire.height(xs) - analytic)
    # The heightfield's edges are ramps one road step (1 cm) long, the closed form's
    # vertical: the largest difference sits at the edges.
    assert np.max(err) <= 0.02 * H
    assert np.sqrt(np.mean(err ** 2)) <= 0.005 * H
    assert tire.height(np.array([x0 - p.tire_ellipse_length - half - 0.01]))[0] == 0.0  # before it reaches the cleat


def _cleat_closed_form(p, H: float, L: float, x0: float, xs: np.ndarray) -> np.ndarray:
    """The tandem cam's effective height over a cleat with vertical edges [m] (as above)."""
    def cam(xc):
        dist = np.maximum(np.maximum(x0 - xc, xc - (x0 + L)), 0.0)
        return np.where(dist < p.tire_ellipse_length, np.maximum(H - cam_drop(p, dist), 0.0), 0.0)

    half = 0.5 * p.tire_cam_separation
    return 0.5 * (cam(xs - half) + cam(xs + half))


#: docs/car.md's table: the largest envelope error over a 20 mm, 0.3 m cleat in a file
#: road, in parts of the height, per road grid: (top corners on nodes, worst between).
ENVELOPE_ACCURACY = {0.05: (0.012, 0.33), 0.02: (0.012, 0.15), 0.01: (0.012, 0.086)}


@pytest.mark.parametrize("dx", sorted(ENVELOPE_ACCURACY, reverse=True))
def test_envelope_accuracy_on_a_file_road_per_grid(tmp_path, dx):
    """The realistic tire over a cleat written as a ``file:`` road, on each road grid.

    The grid turns each vertical edge into a ramp one step long; with the edges' top
    corners on grid nodes (the foot a hair outside) the effective height is within about
    1 % of the height of the cams' closed form on any grid; with an edge between nodes
    the top corner moves inside, by up to one step, and the error grows with the step.
    The measured figures are docs/car.md's table; the lower bounds keep the table from
    claiming a grid effect that is not there.
    """
    p = REAL
    H, L, eps = 0.02, 0.3, 1e-9

    def error(x0: float, corners_on_nodes: bool) -> float:
        path = tmp_path / "cleat.csv"
        pts = ([(x0 - eps, 0.0), (x0, H), (x0 + L, H), (x0 + L + eps, 0.0)] if corners_on_nodes
               else [(x0, 0.0), (x0 + eps, H), (x0 + L - eps, H), (x0 + L, 0.0)])
        path.write_text("x,h\n0,0\n" + "".join(f"{a!r},{b!r}\n" for a, b in pts) + "30,0\n")
        x, h = road.profile(f"file:{path}", 12.0, dx, 0)
        # The surface the MuJoCo car is built on (float32 heightfield), as a run has it.
        tire = RoadInput(p, lambda q: batch.surface_from_profile(x, h, q), x_range=(0.0, float(x[-1])),
                         road_step=dx)
        xs = np.linspace(x0 - 1.5, x0 + L + 1.5, 6001)
        return float(np.max(np.abs(tire.height(xs) - _cleat_closed_form(p, H, L, x0, xs)))) / H

    on_nodes, worst = ENVELOPE_ACCURACY[dx]
    assert error(5.0, True) <= on_nodes  # 5.0 and 5.3 are nodes of every grid here
    # The edges at ten positions across one step; at 5.0 both top corners are a full
    # step inside (the node at each edge takes the foot's height).
    between = max(error(5.0 + k * dx / 10, False) for k in range(10))
    assert 0.9 * worst <= between <= worst


def test_file_roads_keep_the_default_grid_and_obstacles_get_a_fine_one(tmp_path):
    """The grids docs/car.md's accuracy table names: 5 cm for a file road, length/30 for a cleat."""
    f = tmp_path / "road.csv"
    f.write_text("x,h\n0,0\n100,0\n")
    assert RunConfig(road=f"file:{f}", duration_s=1.0).timing.road_dx_m == ROAD_DX_M == 0.05
    assert RunConfig(road="cleat:height=0.02,length=0.3", duration_s=1.0).timing.road_dx_m == pytest.approx(0.01)
    assert RunConfig(road="pothole:depth=0.05,length=0.3", duration_s=1.0).timing.road_dx_m == pytest.approx(0.01)


@pytest.mark.parametrize("speed", [20.0, 40.0, 60.0])
def test_envelope_bridges_a_short_pothole(speed):
    base = named("thesis_code")
    spec = "pothole:depth=0.05,length=0.3,start=5"
    point = simulate(RunConfig(params=base, road=spec, speed_kmh=speed, duration_s=2.0), "passive")
    env = simulate(RunConfig(params=_envelope(base), road=spec, speed_kmh=speed, duration_s=2.0), "passive")
    # Wheel hop: the front hub's peak vertical speed, and the body's peak acceleration.
    assert np.max(np.abs(env.series.x[:, 4])) < 0.8 * np.max(np.abs(point.series.x[:, 4]))
    assert env.metrics.max_sma < point.metrics.max_sma


# ----------------------------------------------------------------------- sensors
def test_sensor_chain_filter_latency_bias_and_quantisation():
    dt, period = 0.001, 0.01
    imp = SensorImperfections(filter_cutoff_hz=23.0, latency_s=0.003)
    y0 = np.zeros(3)
    chain = SensorChain(imp, dt=dt, period=period, rngs=np.random.default_rng(0), y0=y0)
    assert np.array_equal(chain.start(), y0)
    # DC passes unchanged once settled; a 40 Hz tone is attenuated as a 2nd-order Butterworth at 23 Hz.
    t = np.arange(1, 4001) * dt
    tone = np.sin(2 * np.pi * 40.0 * t)
    out = np.array([chain.tick(np.column_stack([tone[i:i + 10]] * 3))[0] for i in range(0, 4000, 10)])
    gain = np.sqrt(2) * np.std(out[100:])  # the samples of a sine at 100 Hz sampling
    assert gain == pytest.approx(1.0 / np.sqrt(1.0 + (40.0 / 23.0) ** 4), rel=0.1)
    # Latency alone: a ramp read 3 steps late.
    chain = SensorChain(SensorImperfections(latency_s=0.003), dt=dt, period=period,
                        rngs=np.random.default_rng(0), y0=y0)
    ramp = np.arange(1, 21, dtype=float)
    r1 = chain.tick(np.column_stack([ramp[:10]] * 3))
    r2 = chain.tick(np.column_stack([ramp[10:]] * 3))
    assert r1[0] == 7.0 and r2[0] == 17.0
    # Bias: drawn per run with the stated spread, and its walk grows as sqrt(t).
    imp = SensorImperfections(acc_bias=0.02, gyro_bias=0.001)
    b = np.array([SensorChain(imp, dt=dt, period=period, rngs=np.random.default_rng(s), y0=y0).start()
                  for s in range(2000)])
    assert np.std(b[:, 0]) == pytest.approx(0.02, rel=0.1) and np.std(b[:, 1]) == pytest.approx(0.001, rel=0.1)
    lsb = SensorImperfections(acc_lsb=0.01, gyro_lsb=0.001).lsb
    assert np.allclose(quantise(np.array([0.123, 0.0123, -0.127]), lsb), [0.12, 0.012, -0.13])


def test_real_sensors_leave_the_white_noise_and_the_physics_alone():
    """Ideal and real sensors on the same seed: the same noise draws, the same car until the
    controller reacts; and the real readings differ from the ideal ones by bias, filter, delay."""
    p = named("thesis_code")
    sens = {f: getattr(REAL, f) for f in REAL.__dataclass_fields__ if f.startswith("sensor_")}
    a = simulate(RunConfig(params=p, road="iso:B", duration_s=2.0, seed=3), "passive")
    b = simulate(RunConfig(params=p.replace(**sens), road="iso:B", duration_s=2.0, seed=3), "passive")
    assert np.array_equal(a.series.x, b.series.x)  # passive: the readings change nothing
    assert not np.array_equal(a.y_meas, b.y_meas)
    # Same seed, same bytes.
    c = simulate(RunConfig(params=p.replace(**sens), road="iso:B", duration_s=2.0, seed=3), "passive")
    assert np.array_equal(b.y_meas, c.y_meas)


# ------------------------------------------------------------- batch and controllers
def test_batch_equals_single_runs_on_the_realistic_car():
    p = REAL
    T = 2.0
    roads = [road.profile("iso:C", road.required_length(T, V, p.wheelbase), 0.05, s) for s in (0, 1)]
    spec = resolve("lqr-ga")
    car0 = model.build(p, *roads[0], speed_mps=V, active=True)
    kd = kalman.design(plant(p, speed_mps=V, coupling=spec.coupling, active=True), dt=0.01)
    res = batch.run_batch(car0, roads, BatchStateFeedback(spec.K, kd, 2, force_limit_per_motor=p.motor_force_max),
                          duration_s=T, seeds=[0, 1])
    for b, (x, h) in enumerate(roads):
        car = model.build(p, x, h, speed_mps=V, active=True)
        one = sim.run(car, spec.build(p, speed_mps=V), duration_s=T, rng=seeding.stream(b, seeding.SENSOR_NOISE),
                      chain_rng=seeding.stream(b, seeding.SENSOR_CHAIN))
        for name in ("x", "sma", "u", "u_cmd"):
            a, c = getattr(one.series, name), getattr(res.series[b], name)
            assert np.max(np.abs(a - c)) <= 1e-12 * np.max(np.abs(a)), (b, name)
        assert np.max(np.abs(one.y_meas - res.y_meas[b])) <= 1e-12 * np.max(np.abs(one.y_meas))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_controller_runs_on_the_realistic_car(controller):
    # 2 s here; the study runs every controller for 20 s of iso:B on this car.
    r = simulate(RunConfig(params="realistic", road="iso:B", duration_s=2.0, seed=0), controller)
    assert np.isfinite(r.metrics.rms_sma) and r.metrics.rms_sma > 0.0
