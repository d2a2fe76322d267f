"""The MuJoCo half car: parameters, equilibrium, geometry, road, tires, energy, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from halfcar_mj import model, road, sim
from halfcar_mj.errors import SimulationError
from halfcar_mj.metrics import summarize
from halfcar_mj.params import named
from halfcar_mj.protocol import Passive
from mj_helpers import V40, build, passive_run, vertical_energy


def _arrays(m: mujoco.MjModel) -> dict[str, bytes]:
    """Every array of a compiled model, and its option and statistic fields, as bytes."""
    out = {}
    for obj, prefix in ((m, ""), (m.opt, "opt."), (m.stat, "stat."), (m.vis.global_, "vis.global.")):
        for name in dir(obj):
            if name.startswith("_"):
                continue
            try:
                v = getattr(obj, name)
            except Exception:  # pragma: no cover - a property MuJoCo computes on demand
                continue
            if isinstance(v, (np.ndarray, int, float)) and not isinstance(v, bool):
                out[prefix + name] = np.asarray(v).tobytes()
    return out


@pytest.mark.parametrize("name,tire,active", [("thesis_code", "contact", True), ("thesis_code", "linear", False),
                                              ("realistic", "contact", True), ("realistic", "contact", False)])
def test_compiled_car_is_the_model_with_mujocos_own_textures(name, tire, active, monkeypatch):
    # build() compiles with the builtin textures flat (1 × 1 for the keyframe's sizing)
    # and paints MuJoCo's pixels in afterwards: the model must be the one the compiler
    # makes with the builtin patterns themselves, every array the same bytes.
    car = build(named(name), "iso:C", tire=tire, active=active, duration=2.0, seed=3)
    monkeypatch.setattr(model, "_flat_textures", lambda spec: [])
    monkeypatch.setattr(model, "_paint_textures", lambda m: None)
    plain = build(named(name), "iso:C", tire=tire, active=active, duration=2.0, seed=3)
    mine, theirs = _arrays(car.model), _arrays(plain.model)
    assert mine.keys() == theirs.keys() and len(mine) > 300
    assert [k for k in mine if mine[k] != theirs[k]] == []
    assert car.model.tex_data.size > 4_000_000  # the 512² skybox, not a 1-pixel stand-in
    assert car.xml == plain.xml


def test_the_mjcf_describes_the_compiled_car():
    # HalfCar.xml is written on first reading, from the car and its compiled road. Its
    # numbers are MuJoCo's writer's (six significant digits in places: the carrier's
    # 11.1111 m/s), so the rebuilt model agrees to that precision, the road and the
    # textures exactly. (The realistic car's text does not compile back at all: a
    # damper knee's control range, so written, is empty. Not mended here.)
    car = build(named("thesis_code"), "iso:C", active=True, duration=2.0, seed=3)
    assert 'builtin="gradient"' in car.xml and 'builtin="checker"' in car.xml
    again = mujoco.MjSpec.from_string(car.xml, assets={model.ROAD_ASSET: car.road_asset}).compile()
    for field in ("hfield_data", "tex_data", "jnt_type", "actuator_dyntype", "tendon_num"):
        assert np.array_equal(getattr(car.model, field), getattr(again, field)), field
    for field in ("body_mass", "body_inertia", "tendon_stiffness", "tendon_damping", "tendon_lengthspring",
                  "actuator_gainprm", "actuator_biasprm", "actuator_dynprm", "actuator_ctrlrange", "hfield_size",
                  "geom_pos", "key_qpos", "key_qvel", "key_act"):
        assert np.allclose(getattr(car.model, field), getattr(again, field), rtol=2e-6, atol=1e-7), field


@pytest.mark.parametrize("name", ["thesis_code", "thesis_table"])
@pytest.mark.parametrize("tire", ["contact", "linear"])
@pytest.mark.parametrize("active", [False, True])
def test_compiled_model_carries_the_parameters_exactly(name, tire, active):
    p = named(name)
    car = build(p, tire=tire, active=active, duration=1.0)
    v = model.compiled_values(car)
    c_r = p.c_r(active=active)
    expected = {
        "sprung_mass": p.sprung_mass, "pitch_inertia": p.pitch_inertia, "a": p.a, "b": p.b,
        "hub_front_x": p.a, "hub_rear_x": p.b,
        "k_s_front_axle": 2 * p.k_sf, "k_s_rear_axle": 2 * p.k_sr,
        "c_front_axle": 2 * p.c_f, "c_rear_axle": 2 * c_r,
        "motor_force_max": p.motor_force_max, "motor_ctrl_max": p.motor_force_max, "gravity": p.gravity,
        "unsprung_front_axle": 2 * p.unsprung_mass, "unsprung_rear_axle": 2 * p.unsprung_mass,
        "k_t_front_axle": 2 * p.k_t, "k_t_rear_axle": 2 * p.k_t,
        "k_t_front_axle_bias": 2 * p.k_t, "k_t_rear_axle_bias": 2 * p.k_t,
        "tire_front_static_load": p.static_axle_load()[0], "tire_rear_static_load": p.static_axle_load()[1],
    }
    assert set(v) == set(expected)
    for k, val in expected.items():
        assert v[k] == pytest.approx(val, rel=1e-12, abs=1e-12), k
    # The contact tire can only push; the linear one is bilateral.
    m = car.model
    aid = m.actuator("tire_front").id
    assert bool(m.actuator_forcelimited[aid]) == (tire == "contact")


@pytest.mark.parametrize("tire", ["contact", "linear"])
def test_keyframe_is_static_equilibrium(code_params, tire):
    car = build(code_params, tire=tire, duration=1.0)
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("static").id)
    mujoco.mj_forward(m, d)
    # 1e-9 m/s² is rounding of ~1e4 N loads; a wrong preload of 1 N would give ~1e-2.
    assert np.max(np.abs(d.qacc)) < 1e-9
    f, r = code_params.static_axle_load()
    assert d.actuator_force[m.actuator("tire_front").id] == pytest.approx(f, rel=1e-12)
    assert d.actuator_force[m.actuator("tire_rear").id] == pytest.approx(r, rel=1e-12)


def test_pitch_positive_is_nose_down(code_params):
    car = build(code_params, duration=1.0)
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_kinematics(m, d)
    z_front0 = d.site_xpos[m.site("strut_top_front").id][2]
    z_rear0 = d.site_xpos[m.site("strut_top_rear").id][2]
    theta = 0.02
    d.qpos[car.qadr("pitch")] = theta
    mujoco.mj_kinematics(m, d)
    # docs/conventions.md: front attachment at z_s − a·sinθ, rear at z_s + b·sinθ.
    assert d.site_xpos[m.site("strut_top_front").id][2] - z_front0 == pytest.approx(-code_params.a * np.sin(theta), abs=1e-12)
    assert d.site_xpos[m.site("strut_top_rear").id][2] - z_rear0 == pytest.approx(code_params.b * np.sin(theta), abs=1e-12)


def test_heightfield_is_the_profile(code_params):
    x, h = road.profile("iso:C", 120.0, 0.05, 3)
    car = model.build(code_params, x, h, speed_mps=V40, active=False)
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    xq = np.linspace(0.01, 119.9, 400)
    surf = model.road_surface_height(car, xq)
    # float32 storage of the heightfield: 6e-8 of the elevation range.
    assert np.max(np.abs(surf - np.interp(xq, x, h))) < 1e-7 * (h.max() - h.min())
    # ...and it is the surface MuJoCo itself has: a ray straight down hits it.
    group = np.array([1, 0, 0, 0, 0, 0], np.uint8)  # the road is in geom group 0, the car in 2
    gid = np.zeros(1, np.int32)
    ray = np.array([5.0 - mujoco.mj_ray(m, d, np.array([xi, 0.0, 5.0]), np.array([0.0, 0.0, -1.0]), group, 1, -1, gid)
                    for xi in xq])
    assert gid[0] == m.geom("road").id
    assert np.max(np.abs(ray - surf)) < 1e-12


def test_constant_speed(code_params):
    car = build(code_params, "iso:C", duration=5.0)
    m = car.model
    d = mujoco.MjData(m)
    sim.initial_state(car, d)
    mujoco.mj_step(m, d, nstep=5000)
    assert abs(d.qvel[car.dadr("carrier_x")] / V40 - 1.0) < 1e-3  # required: speed error < 0.1%
    assert d.qpos[car.dadr("carrier_x")] == pytest.approx(V40 * 5.0, rel=1e-3)


def test_static_tire_deflection_is_load_over_2kt(code_params):
    # Contact tire: raise the front hub until the tire force reaches zero. The height at
    # which the wheel leaves the road is the static tire deflection, load / (2 k_t).
    car = build(code_params, duration=1.0)
    m = car.model
    d = mujoco.MjData(m)
    aid = m.actuator("tire_front").id
    q = car.qadr("hub_front_z")

    def force(z):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[q] = z
        mujoco.mj_forward(m, d)
        return d.actuator_force[aid]

    lo, hi = 0.0, 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if force(mid) > 0 else (lo, mid)
    load = code_params.static_axle_load()[0]
    assert lo == pytest.approx(load / (2 * code_params.k_t), rel=1e-9)
    assert force(0.02 + lo) == 0.0  # off the road: no pull


def test_wheel_hop_frequency(code_params):
    # Free vibration of the front hub against its tire and strut while the body is held
    # by its inertia: the dominant frequency equals the linear plant's wheel-hop pole.
    from linear_design import analysis
    from linear_design.plant import plant

    car = build(code_params, duration=2.0, tire="contact")
    m = car.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[car.qadr("hub_front_z")] = 0.002  # small: stays on the road
    z = []
    for _ in range(4000):
        mujoco.mj_step(m, d)
        z.append(d.qpos[car.qadr("hub_front_z")])
    z = np.array(z) - np.mean(z[-500:])
    f = np.fft.rfftfreq(8 * z.size, m.opt.timestep)
    spec = np.abs(np.fft.rfft(z * np.hanning(z.size), n=8 * z.size))
    band = f > 5
    f_peak = f[band][np.argmax(spec[band])]
    ev = analysis.poles(plant(code_params, speed_mps=V40, coupling="physical", active=False))
    hop = ev[np.argmax(np.abs(ev.imag))]  # the two wheel-hop modes lie at 63.7–64.5 rad/s
    f_hop = np.abs(ev[np.abs(ev.imag) > 60].imag) / (2 * np.pi)
    # FFT resolution with 8x padding: 0.03 Hz; the two hop modes are 0.1 Hz apart.
    assert np.min(np.abs(f_hop - f_peak)) < 0.1, (f_peak, f_hop, hop)


def test_flat_road_tire_force_constant(code_params):
    car = build(code_params, "flat", duration=10.0, tire="contact")
    s = passive_run(car, 10.0).series
    f = code_params.static_axle_load()
    assert np.max(np.abs(s.tire_force_front / f[0] - 1)) < 1e-3  # required: constant to 0.1%
    assert np.max(np.abs(s.tire_force_rear / f[1] - 1)) < 1e-3


def test_energy_conserved_without_dampers_and_never_rises_with_them():
    base = named("thesis_code")
    for damped in (False, True):
        p = base if damped else base.replace(c_f=0.0, c_r_passive=0.0, c_r_active=0.0)
        # RK4: energy is then a property of the model, not of a symplectic integrator's
        # shadow energy (semi-implicit Euler oscillates ±8% at this step, without drift).
        car = build(p, "flat", duration=10.0, tire="linear", integrator="RK4")
        m = car.model
        d = mujoco.MjData(m)
        sim.initial_state(car, d)
        mujoco.mj_forward(m, d)
        e_static = vertical_energy(car, d)
        d.qpos[car.qadr("heave")] += 0.03
        d.qpos[car.qadr("pitch")] += 0.01
        d.qvel[car.dadr("hub_front_z")] += 0.1
        mujoco.mj_forward(m, d)
        e0 = vertical_energy(car, d) - e_static
        e = np.empty(10000)
        for k in range(e.size):
            mujoco.mj_step(m, d)
            e[k] = vertical_energy(car, d) - e_static
        if not damped:
            assert np.max(np.abs(e / e0 - 1.0)) < 5e-3
        else:
            # Round-off of ~1e4 J of gravity energy is ~1e-11 J per step.
            assert np.max(np.diff(e)) < 1e-8
            assert e[-1] < 0.5 * e0


def test_bump_lifts_a_wheel_only_with_contact_tire(code_params):
    V60 = 60 / 3.6
    out = {}
    for tire in ("contact", "linear"):
        car = build(code_params, "bump:height=0.15,length=0.3", duration=3.0, speed=V60, tire=tire)
        s = passive_run(car, 3.0).series
        out[tire] = summarize(s, code_params).to_dict()
    assert out["contact"]["liftoff_fraction_front"] > 0 and out["contact"]["liftoff_fraction_rear"] > 0
    assert out["linear"]["liftoff_fraction_front"] == 0 and out["linear"]["liftoff_fraction_rear"] == 0
    # The bilateral tire pulls where the contact tire lets go.
    assert out["linear"]["tension_fraction_front"] > 0


def test_accelerometer_conversion(code_params):
    # Sensors measure specific force; z̈ = f_z − g. On the hub (vertical axis) exact; at the
    # pitching CG within the stated O(θ²) bound.
    from halfcar_mj.sensors import conversion_error_bound

    car = build(code_params, "iso:D", duration=3.0)
    m = car.model
    d = mujoco.MjData(m)
    sim.initial_state(car, d)
    ix = car.index
    worst_hub, worst_cg, worst_true, bound = 0.0, 0.0, 0.0, 0.0
    for k in range(3000):
        mujoco.mj_step(m, d)
        if k % 10:
            continue
        mujoco.mj_forward(m, d)
        g = code_params.gravity
        worst_hub = max(worst_hub, abs(d.sensordata[ix.acc_hub_r_z] - g - d.qacc[ix.hub_r]))
        worst_cg = max(worst_cg, abs(d.sensordata[ix.acc_cg_z] - g - d.qacc[ix.heave]))
        worst_true = max(worst_true, abs(d.sensordata[ix.true_acc_cg_z] - g - d.qacc[ix.heave]))
        theta = d.qpos[ix.pitch]
        bound = max(bound, conversion_error_bound(theta, abs(d.sensordata[ix.acc_cg_z - 2]) + 1.0, g))
    assert worst_hub < 1e-9
    assert worst_true < 1e-9  # the logged SMA is the CG's true vertical acceleration
    assert 0 < worst_cg <= bound


def test_nan_stops_the_run_with_step_and_time(code_params):
    class Bad:
        active = True
        def reset(self):
            pass
        def tick(self, t, y, x):
            return float("nan") if t >= 0.5 else 0.0

    car = build(code_params, "iso:C", duration=1.0, active=True)
    with pytest.raises(SimulationError, match=r"controller returned nan at tick 50, t = 0\.5"):
        sim.run(car, Bad(), duration_s=1.0, rng=np.random.default_rng(0))


def test_divergence_stops_with_warning(code_params):
    # A tire so stiff the 1 ms step is unstable (ω·dt ≈ 3.3 > 2): the state blows up and
    # MuJoCo's bad-qacc warning stops the run (autoreset is disabled, no silent reset).
    p = code_params.replace(k_t=5e8)
    car = build(p, "iso:C", duration=1.0, tire="linear")
    assert car.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    with pytest.raises(SimulationError, match=r"(warning|non-finite).* at step \d+, t = "):
        passive_run(car, 1.0)


def test_controller_active_must_match_model(code_params):
    car = build(code_params, duration=1.0, active=False)

    class Active(Passive):
        active = True

    with pytest.raises(Exception, match="active"):
        sim.run(car, Active(active=True), duration_s=1.0, rng=np.random.default_rng(0))


@pytest.mark.parametrize("tire", ["contact", "linear"])
def test_open_loop_rollout_equals_the_step_loop_bitwise(code_params, tire):
    car = build(code_params, "iso:D", duration=3.0, tire=tire)
    fast = sim.run(car, Passive(), duration_s=3.0, rng=np.random.default_rng(5))
    loop = sim.run(car, Passive(), duration_s=3.0, rng=np.random.default_rng(5), open_loop_rollout=False)
    for name in ("t", "x", "sma", "u", "tire_force_front", "tire_force_rear", "z0f", "z0r"):
        assert np.array_equal(getattr(fast.series, name), getattr(loop.series, name)), name
    assert np.array_equal(fast.y_meas, loop.y_meas)
    assert fast.steps == loop.steps == 3000


def test_sensor_noise_has_table_3_1_variances(code_params):
    car = build(code_params, "flat", duration=20.0)
    r = sim.run(car, Passive(), duration_s=20.0, rng=np.random.default_rng(1))
    # On a flat road the true measurements are 0: the readings are the noise alone.
    var = np.var(r.y_meas, axis=0)
    # Table 3.1: z̈_u 0.4, θ̇ 1e-4, z̈_s 1e-3; 2001 samples: the sample variance has a
    # relative standard deviation sqrt(2/2000) = 3.2%, so 12% is about 4 sigma.
    assert var == pytest.approx([0.4, 1e-4, 1e-3], rel=0.12)
