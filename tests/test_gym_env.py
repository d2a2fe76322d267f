"""The Gymnasium environment on the validated car.

The environment must be the study's car, not a look-alike: driven by a controller's
commands it reproduces ``simulate`` bit for bit; the vector environment reproduces the
single one; the reward is the study's metrics; and a learned policy runs as the
controller ``rl`` on both engines with the observation it was trained on.
"""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import halfcar_gym
from halfcar_gym import ComfortReward, HalfCarSuspensionEnv, HalfCarSuspensionVectorEnv
from halfcar_mj.errors import InputError
from linear_design.controllers import resolve
from linear_design.policy import STATE_SCALE, PolicyController
from validation.experiment import RunConfig, prepare, simulate


def _random_policy(path, *, observation="kalman", n_in=8, seed=0, width=16):
    """A small random tanh MLP as a design file (weights small: a gentle controller)."""
    rng = np.random.default_rng(seed)
    dims = [n_in, width, width, 1]
    layers = [{"W": (0.3 * rng.standard_normal((o, i))).tolist(), "b": (0.1 * rng.standard_normal(o)).tolist()}
              for i, o in zip(dims[:-1], dims[1:])]
    path.write_text(json.dumps({"controller": "rl-test", "kind": "mlp-policy", "observation": observation,
                                "activation": "tanh", "layers": layers}))
    return path


def test_registered_on_import_and_passes_check_env():
    assert halfcar_gym.ENV_ID in gym.registry
    for observation in ("sensors", "kalman", "true"):
        env = gym.make(halfcar_gym.ENV_ID, observation=observation, duration_s=1.0)
        with warnings.catch_warnings():
            # Only the checker's advice that an unbounded Box is "probably too low/high":
            # the readings are unbounded.
            warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value.*")
            check_env(env.unwrapped, skip_render_check=True)
        env.close()


def _episode(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs.tobytes()]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs.tobytes() + np.float64(r).tobytes())
        if term or trunc:
            break
    return info, out


def test_seeded_determinism():
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (150, 1)).astype(np.float32)
    env_a, env_b = (HalfCarSuspensionEnv(observation="kalman", duration_s=1.0) for _ in range(2))
    info_a, run_a = _episode(env_a, 7, actions)
    info_b, run_b = _episode(env_b, 7, actions)
    assert info_a == info_b and run_a == run_b  # the same bytes
    assert len(run_a) == 101  # 1 s of 10 ms ticks, then truncated
    info_c, run_c = _episode(env_a, 8, actions)
    assert run_c != run_a
    # A second episode on the same env with the same seed is the first again.
    assert _episode(env_a, 7, actions) == (info_a, run_a)


class _AsActions:
    """A controller whose command goes through the action's scaling (a = u / u_max, u = u_max · a)
    on its way to the car, in simulate as in the environment, so both see the same bits."""

    active = True

    def __init__(self, runtime, u_max):
        self.runtime, self.u_max = runtime, u_max

    def reset(self):
        self.runtime.reset()

    def action(self, t, y, x):
        return np.array([self.runtime.tick(t, y, x) / self.u_max])

    def tick(self, t, y, x):
        return self.u_max * min(max(float(self.action(t, y, x)[0]), -1.0), 1.0)


def test_driven_by_a_controller_it_is_simulate_bit_for_bit():
    # 10.5 s: the episode crosses a block of the compiled loop (1000 ticks)
    config = RunConfig(road="iso:C", duration_s=10.5, seed=11)
    env = HalfCarSuspensionEnv(observation="true", duration_s=10.5)
    ref = simulate(config, _AsActions(prepare(config, "lqr-ga").runtime, env.u_max))
    env.reset(seed=0, options={"road": "iso:C", "seed": 11})
    ctl = _AsActions(prepare(config, "lqr-ga").runtime, env.u_max)
    ctl.reset()
    st = env.unwrapped.stepper
    x, u, costs = [], [], []
    while True:
        a = ctl.action(st.t, st.y_meas, st.x)
        x.append(st.x.copy())
        _, r, term, trunc, info = env.step(a)
        u.append(info["u"])
        costs.append(info)
        if term or trunc:
            break
    n = config.n_ticks
    assert len(x) == n
    assert np.array_equal(np.array(x), ref.series.x[:n])
    assert np.array_equal(np.array(u), ref.series.u_cmd[:n])
    # The reward is the study's metrics: the mean heave and pitch terms are rms_sma² and
    # rms_pitch_acc² over the episode's ticks, the tire term the mean of the two load ratios².
    s = ref.series
    assert np.mean([c["cost_heave"] for c in costs]) == pytest.approx(np.mean(s.sma[:n] ** 2), rel=1e-12)
    assert np.mean([c["cost_pitch"] for c in costs]) == pytest.approx(0.5 * np.mean(s.extra["pitch_acc"][:n] ** 2),
                                                                       rel=1e-12)
    f0 = config.vehicle.static_axle_load()
    tire = 0.5 * (((s.tire_force_front[:n] - f0[0]) / f0[0]) ** 2 + ((s.tire_force_rear[:n] - f0[1]) / f0[1]) ** 2)
    assert np.mean([c["cost_tire"] for c in costs]) == pytest.approx(0.25 * np.mean(tire), rel=1e-12)


@pytest.mark.parametrize("observation", ["kalman", "sensors"])
def test_vector_env_is_the_single_env_batched(observation):
    B, steps = 3, 120
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, (steps, B, 1))
    venv = HalfCarSuspensionVectorEnv(B, observation=observation, duration_s=1.0)
    obs_v, info_v = venv.reset(seed=5)
    rows_v = [obs_v]
    rew_v = []
    for k in range(steps):
        obs, rew, term, trunc, _ = venv.step(actions[k])
        if k == 100:  # the step after the last: the whole batch resets, rewards 0
            assert not trunc.any() and np.all(rew == 0.0)
            break
        rows_v.append(obs)
        rew_v.append(rew)
        if k == 99:
            assert trunc.all()
    venv.close()
    for b in range(B):
        env = HalfCarSuspensionEnv(observation=observation, duration_s=1.0,
                                   roads=(str(info_v["road"][b]),))
        obs, _ = env.reset(options={"road": str(info_v["road"][b]), "seed": int(info_v["seed"][b])})
        assert np.array_equal(obs, rows_v[0][b])
        for k in range(100):
            obs, r, *_ = env.step(actions[k, b])
            assert np.array_equal(obs, rows_v[k + 1][b]) and r == rew_v[k][b]


@pytest.mark.parametrize("observation,n_in", [("sensors", 3), ("true", 8)])
def test_a_policy_of_every_observation_writes_a_run_on_both_engines(tmp_path, observation, n_in):
    path = _random_policy(tmp_path / "policy.json", observation=observation, n_in=n_in)
    for engine in ("mujoco", "linear"):
        res = simulate(RunConfig(road="iso:B", duration_s=1.0, seed=3, engine=engine), str(path))
        out = res.write(tmp_path / f"run-{engine}")
        assert (out / "summary.json").is_file() and (out / "run.mcap").stat().st_size > 0
        # A policy on the readings has no estimate to log; one on the states logs what it saw.
        assert (res.x_hat is None) == (observation == "sensors")


def test_learned_policy_runs_as_a_controller_on_both_engines(tmp_path):
    path = _random_policy(tmp_path / "policy.json")
    spec = resolve(str(path))
    assert spec.kind == "mlp-policy" and spec.active
    # 1.5 s on the linear engine: this random policy's saturated command there drives the
    # active car's rear wheel hop (under 1 % of critical damping with its 50 N·s/m
    # damper) into a growing oscillation that passes the 0.5 m divergence bound at
    # t = 1.98 s, which stops the run.
    for engine, duration in (("mujoco", 2.0), ("linear", 1.5)):
        res = simulate(RunConfig(road="iso:B", duration_s=duration, seed=3, engine=engine), str(path))
        assert np.all(np.isfinite(res.series.u_cmd)) and np.max(np.abs(res.series.u_cmd)) > 10.0
        assert res.metrics.rms_sma > 0
    # What the controller sees is what the environment shows (float32 in the env).
    config = RunConfig(road="iso:B", duration_s=1.0, seed=3)
    ctl = prepare(config, str(path)).runtime
    assert isinstance(ctl, PolicyController)
    ctl.reset()
    env = HalfCarSuspensionEnv(observation="kalman", duration_s=1.0)
    obs, _ = env.reset(options={"road": "iso:B", "seed": 3})
    st = env.unwrapped.stepper
    for _ in range(50):
        cmd = ctl.tick(st.t, st.y_meas, st.x)
        assert np.array_equal(obs, (ctl.x_hat_log[-1] / STATE_SCALE).astype(np.float32))
        obs, *_ = env.step(np.array([cmd / env.u_max]))
    with pytest.raises(InputError, match="oracle"):
        resolve(f"oracle:{path}")


def test_limits_terminate_when_asked():
    bump = "bump:height=0.12,length=0.5"
    env = HalfCarSuspensionEnv(roads=(bump,), duration_s=3.0, terminate_on_limits=True, speed_kmh=60.0)
    env.reset(seed=0)
    for _ in range(300):
        _, r, term, trunc, info = env.step(np.array([1.0], np.float32))  # full force: the struts hit the limit
        if term or trunc:
            break
    assert term and info["limit"] in ("travel", "liftoff")
    assert r < 0


def test_bad_options_are_one_line_errors():
    with pytest.raises(InputError, match="observation"):
        HalfCarSuspensionEnv(observation="camera")
    with pytest.raises(InputError, match="road"):
        HalfCarSuspensionEnv(roads=("iso:Q",))
    with pytest.raises(InputError, match="roads"):
        HalfCarSuspensionEnv(roads="iso:B")
    with pytest.raises(InputError, match="weight 'heave'"):
        ComfortReward(heave=-1.0)
    env = HalfCarSuspensionEnv(duration_s=0.5)
    with pytest.raises(InputError, match="reset"):
        env.step(np.zeros(1))
    env.reset(seed=0)
    with pytest.raises(InputError, match="action"):
        env.step(np.array([np.nan]))
    with pytest.raises(InputError, match="num_envs"):
        HalfCarSuspensionVectorEnv(0)


@pytest.mark.parametrize("engine", ["mujoco", "linear"])
def test_the_committed_policy_rl_beats_passive_on_both_engines(engine):
    config = RunConfig(road="iso:B", duration_s=5.0, seed=7, engine=engine)
    rl, passive = simulate(config, "rl"), simulate(config, "passive")
    assert rl.controller.source == "designs/rl.json"
    assert rl.metrics.rms_sma < 0.8 * passive.metrics.rms_sma
    assert rl.metrics.max_susp_defl_rear < 0.05


def test_kalman_command_measures_the_filter_a_controller_has(tmp_path, capsys):
    # A policy on the Kalman estimate is measured on its own filter in the loop; one on
    # the readings gets a filter run offline on its run, fed the force it applied.
    from validation.cli import main

    for observation, n_in, where in (("kalman", 8, "in the loop of"), ("sensors", 3, "fed its applied force")):
        path = _random_policy(tmp_path / f"{observation}.json", observation=observation, n_in=n_in)
        assert main(["kalman", "--controller", str(path), "--duration", "1"]) == 0
        assert where in capsys.readouterr().out
    path = _random_policy(tmp_path / "true.json", observation="true", n_in=8)
    assert main(["kalman", "--controller", str(path), "--duration", "1"]) == 2


@pytest.mark.parametrize("observation", ["sensors", "kalman"])
def test_the_compiled_step_is_the_python_step(monkeypatch, observation):
    """The environment's tick in the compiled loop and in the Python loop (no Numba): the
    same observations, rewards and infos, bit for bit."""
    from halfcar_mj import compiled

    actions = np.random.default_rng(3).uniform(-0.4, 0.4, (120, 1)).astype(np.float32)
    env = HalfCarSuspensionEnv(observation=observation, duration_s=1.0)
    ref = _episode(env, 4, actions)
    assert env.stepper.compiled
    monkeypatch.setattr(compiled, "_KERNEL", [None])
    env = HalfCarSuspensionEnv(observation=observation, duration_s=1.0)
    assert _episode(env, 4, actions) == ref
    assert not env.stepper.compiled


def test_a_physics_failure_ends_the_episode_with_the_python_loops_message(monkeypatch):
    """Motors geared up until MuJoCo's accelerations blow up: the compiled tick stops the
    episode at the step and time, with the message, the Python loop gives."""
    from halfcar_mj import compiled

    failures = []
    for python in (False, True):
        if python:
            monkeypatch.setattr(compiled, "_KERNEL", [None])
        env = HalfCarSuspensionEnv(observation="sensors", duration_s=2.0)
        env.reset(seed=1)
        m, ix = env.stepper.car.model, env.stepper.car.index
        m.actuator_gear[ix.act_l, 0] = m.actuator_gear[ix.act_r, 0] = 1e13
        for _ in range(200):
            _, r, term, trunc, info = env.step(np.array([1.0], dtype=np.float32))
            if term:
                break
        assert term and r == 0.0 and env.stepper is None
        failures.append(info["failure"])
    assert failures[0] == failures[1] and "at step" in failures[0], failures


def _vector_rows(venv, actions):
    obs, info = venv.reset(seed=6)
    rows = [obs]
    for a in actions:
        obs, rew, term, trunc, _ = venv.step(a)
        rows.append(obs.tobytes() + rew.tobytes())
        if trunc.all():
            break
    return info, rows


def test_vector_env_across_a_block_is_the_single_envs():
    """10.2 s: past the compiled loop's first block (1000 ticks), each car still its single env."""
    B, n = 2, 1020
    actions = np.random.default_rng(5).uniform(-0.5, 0.5, (n, B, 1))
    venv = HalfCarSuspensionVectorEnv(B, observation="kalman", duration_s=10.2)
    _, info = venv.reset(seed=6)
    obs_v, rew_v = [], []
    for k in range(n):
        obs, rew, *_ = venv.step(actions[k])
        obs_v.append(obs)
        rew_v.append(rew)
    for b in range(B):
        env = HalfCarSuspensionEnv(observation="kalman", duration_s=10.2)
        env.reset(options={"road": str(info["road"][b]), "seed": int(info["seed"][b])})
        for k in range(n):
            obs, r, *_ = env.step(actions[k, b])
            assert np.array_equal(obs, obs_v[k][b]) and r == rew_v[k][b], k


def test_vector_env_without_numba_is_the_compiled_one(monkeypatch):
    from halfcar_mj import compiled

    actions = np.random.default_rng(7).uniform(-0.5, 0.5, (100, 3, 1))
    ref = _vector_rows(HalfCarSuspensionVectorEnv(3, observation="kalman", duration_s=1.0), actions)
    monkeypatch.setattr(compiled, "_KERNEL", [None])
    venv = HalfCarSuspensionVectorEnv(3, observation="kalman", duration_s=1.0)
    got = _vector_rows(venv, actions)
    assert not venv.stepper.compiled
    assert np.array_equal(got[0]["seed"], ref[0]["seed"]) and got[1][0].tobytes() == ref[1][0].tobytes()
    assert got[1][1:] == ref[1][1:]


def test_a_physics_failure_in_one_car_ends_the_vector_episode_with_its_message():
    venv = HalfCarSuspensionVectorEnv(3, observation="sensors", duration_s=2.0)
    venv.reset(seed=2)
    m, ix = venv.cars[1].model, venv.cars[1].index
    m.actuator_gear[ix.act_l, 0] = m.actuator_gear[ix.act_r, 0] = 1e13
    for _ in range(200):
        obs, rew, term, trunc, info = venv.step(np.ones((3, 1)))
        if term.any():
            break
    assert term.all() and np.all(rew == 0.0)
    assert "at step" in str(info["failure"][0]), info["failure"][0]


def test_domain_randomisation_draws_the_car_speed_and_road_and_is_seeded():
    """Each episode its own masses, speed and road from the levels, the same ones for the
    same seed; the episode is simulate's run of that configuration (the policy's filter
    the nominal car's), and a rough road's reward is scaled down by its intensity."""
    from halfcar_gym.randomization import STUDY_RANDOMIZATION, DomainRandomization

    def episodes(seed):
        env = HalfCarSuspensionEnv(params="realistic", observation="kalman", duration_s=0.5,
                                   randomize=STUDY_RANDOMIZATION)
        out = []
        env.reset(seed=seed)
        for _ in range(8):
            c = env.config
            out.append((c.vehicle.sprung_mass, c.speed_kmh, c.road, c.seed))
            env.reset()
        return out, env

    a, env = episodes(3)
    assert a == episodes(3)[0]
    nominal = env.vehicle.sprung_mass
    assert {round(m / nominal, 9) for m, *_ in a} <= set(STUDY_RANDOMIZATION.mass_scales)
    assert len({(m, v, r) for m, v, r, _ in a}) > 4 and {r for *_, r, _ in a} <= set(STUDY_RANDOMIZATION.roads)
    # The episode's car is the drawn one (its compiled body), its speed the drawn one.
    from halfcar_mj.model import compiled_values

    c = env.config
    assert compiled_values(env.stepper.car)["sprung_mass"] == pytest.approx(c.vehicle.sprung_mass)
    assert env.stepper.n_ticks == c.n_ticks
    # The reward is the unscaled environment's times the road's scale.
    plain = HalfCarSuspensionEnv(params=c.vehicle, roads=(c.road,), speed_kmh=c.speed_kmh, observation="kalman",
                                 duration_s=0.5)
    plain.reset(options={"seed": c.seed})
    u = np.array([0.3], dtype=np.float32)
    r_plain = plain.step(u)[1]
    r = env.step(u)[1]
    assert r == pytest.approx(r_plain * STUDY_RANDOMIZATION.reward_scale(c.road, c.speed_kmh), rel=1e-9)
    assert STUDY_RANDOMIZATION.reward_scale("iso:B", 40.0) == pytest.approx(1.0)
    assert STUDY_RANDOMIZATION.reward_scale("pothole:depth=0.05,length=0.4,start=5", 60.0) == 1.0
    assert STUDY_RANDOMIZATION.reward_scale("iso:F", 100.0) == pytest.approx(1 / (4 ** 4 * 2.5))
    with pytest.raises(InputError, match="^randomize.speeds_kmh: got"):
        DomainRandomization(speeds_kmh=())
    with pytest.raises(InputError, match="^randomize: got"):
        HalfCarSuspensionEnv(randomize="yes")


def test_the_policy_for_the_real_car_was_randomised_and_keeps_the_limits_where_rl_does_not():
    """rl-real (trained with domain randomisation on the realistic car) against rl on the
    realistic car, iso:B, 2 seeds × 10 s: below passive in RMS heave and within the travel
    limit that rl, trained on the thesis car, passes."""
    from validation.study import run_one

    d = resolve("rl-real").design
    assert d["trained"]["params"] == "realistic" and d["trained"]["randomization"]["speeds_kmh"] == [20, 40, 60, 80,
                                                                                                      100]
    runs = {c: [run_one(c, "mujoco-realistic", "iso:B", s, 10.0).summary for s in (0, 1)]
            for c in ("passive", "rl", "rl-real")}
    heave = {c: sum(r["rms_sma"] for r in rs) / sum(r["rms_sma"] for r in runs["passive"]) for c, rs in runs.items()}
    travel = {c: max(r["max_susp_defl_rear"] for r in rs) for c, rs in runs.items()}
    assert heave["rl-real"] < 0.9 and travel["rl-real"] < 0.05 < travel["rl"], (heave, travel)
