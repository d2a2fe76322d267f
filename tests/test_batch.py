"""Batched closed loop equals the single-run path; the batched Kalman filter equals the single one."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj import seeding
from halfcar_mj import batch, model, road, sim
from halfcar_mj.protocol import Passive
from linear_design import kalman
from linear_design.batch_control import BatchStateFeedback
from linear_design.controllers import resolve
from linear_design.plant import plant

V = 40 / 3.6
T = 3.0


@pytest.fixture(scope="module")
def roads(code_params):
    return [road.profile("iso:C", road.required_length(T, V, code_params.wheelbase), 0.05, s) for s in (0, 1, 2)]


def test_surface_from_profile_is_the_compiled_heightfield(code_params, roads):
    x, h = roads[1]
    car = model.build(code_params, x, h, speed_mps=V, active=False)
    xq = np.linspace(0.1, x[-1] - 0.1, 2000)
    assert np.array_equal(batch.surface_from_profile(x, h, xq), model.road_surface_height(car, xq))


def test_passive_batch_is_bitwise_the_single_runs(code_params, roads):
    # Each run on its own road, all through one compiled car (built on the first road).
    car0 = model.build(code_params, *roads[0], speed_mps=V, active=False)
    res = batch.run_batch(car0, roads, Passive(), duration_s=T, seeds=[0, 1, 2])
    for b, (x, h) in enumerate(roads):
        car = model.build(code_params, x, h, speed_mps=V, active=False)
        one = sim.run(car, Passive(), duration_s=T, rng=seeding.stream(b, seeding.SENSOR_NOISE),
                      open_loop_rollout=False)
        for name in ("t", "x", "sma", "u", "tire_force_front", "tire_force_rear", "z0f", "z0r"):
            assert np.array_equal(getattr(one.series, name), getattr(res.series[b], name)), (b, name)
        assert np.array_equal(one.y_meas, res.y_meas[b])


def test_lqr_kalman_batch_equals_single_runs_to_1e12(code_params, roads):
    spec = resolve("lqr-ga")
    car0 = model.build(code_params, *roads[0], speed_mps=V, active=True)
    kd = kalman.design(plant(code_params, speed_mps=V, coupling=spec.coupling, active=True), dt=0.01)
    res = batch.run_batch(car0, roads, BatchStateFeedback(spec.K, kd, 3, force_limit_per_motor=code_params.motor_force_max), duration_s=T, seeds=[0, 1, 2])
    for b, (x, h) in enumerate(roads):
        car = model.build(code_params, x, h, speed_mps=V, active=True)
        one = sim.run(car, spec.build(code_params, speed_mps=V), duration_s=T,
                     rng=seeding.stream(b, seeding.SENSOR_NOISE)).series
        for name in ("x", "sma", "u", "u_cmd"):
            a, c = getattr(one, name), getattr(res.series[b], name)
            # The physics is the same code path; the B filters run as (B, 8) matrix
            # products instead of 8-vector ones, which rounds differently: 1e-12.
            assert np.max(np.abs(a - c)) <= 1e-12 * np.max(np.abs(a)), (b, name)
