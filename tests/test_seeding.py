"""A run's random streams are separate children of its seed (halfcar_mj.seeding).

On a flat road the linear engine's passive car stays at equilibrium, so its readings
are exactly the run's sensor noise: that is how these tests see the noise stream.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from halfcar_mj import road, seeding
from halfcar_mj.sensors import TABLE_3_1
from validation.experiment import RunConfig, road_profile, simulate


def _noise(seed: int, duration_s: float = 2.0) -> np.ndarray:
    """The sensor noise of run ``seed``: its readings on a flat road at rest, (n, 3)."""
    r = simulate(RunConfig(engine="linear", road="flat", duration_s=duration_s, seed=seed), "passive")
    assert not np.any(r.series.x)  # nothing moved: the readings are the noise alone
    return r.y_meas


def _shape_innovations(h: np.ndarray, dx: float, spec: str) -> np.ndarray:
    """The N(0, 1) innovations ξ a ``gen=shape`` road was made from, recovered from its
    heights by inverting road._shape's recursion z[k+1] = ρ z[k] + g ξ[k+1]."""
    sp = road.parse_spec(spec).spectrum()
    rho = math.exp(-sp.alpha * dx)
    gain = math.sqrt(sp.sigma2 * -math.expm1(-2.0 * sp.alpha * dx))
    return np.concatenate([[h[0] / math.sqrt(sp.sigma2)], (h[1:] - rho * h[:-1]) / gain])


def test_spawn_keys_are_numpys_children_of_the_seed():
    # The documented keys are SeedSequence(seed).spawn's own children, fixed by number.
    assert (seeding.ROAD, seeding.SENSOR_NOISE, seeding.SENSOR_CHAIN) == (0, 1, 2)
    children = np.random.SeedSequence(11).spawn(3)
    for key in seeding.SOURCES.values():
        a = seeding.stream(11, key).standard_normal(5)
        b = np.random.default_rng(children[key]).standard_normal(5)
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="source"):
        seeding.stream(0, 7)


def test_the_noise_is_not_the_roads_stream():
    # With default_rng(seed) for both, a gen=shape road's innovations were exactly the
    # first sensor-noise numbers of the same seed. Now the noise is the seed's
    # sensor_noise stream, and the road's innovations are its road stream.
    seed, spec = 5, "iso:B:gen=shape"
    x, h = road.profile(spec, 50.0, 0.05, seed)
    xi = _shape_innovations(h, 0.05, spec)
    np.testing.assert_allclose(xi[:30], seeding.stream(seed, seeding.ROAD).standard_normal(30), rtol=0, atol=1e-9)
    eps = _noise(seed) / np.sqrt(TABLE_3_1.variances)
    np.testing.assert_allclose(eps.ravel(), seeding.stream(seed, seeding.SENSOR_NOISE).standard_normal(eps.size),
                               rtol=1e-12, atol=0)
    # Not one of the first noise numbers is one of the road's first innovations.
    first = eps.ravel()[:30]
    assert np.min(np.abs(first[:, None] - xi[None, :30])) > 1e-6
    # Over a long record the two are uncorrelated (|r| within 4 standard errors of 0).
    n = min(eps.size, xi.size)
    r = np.corrcoef(eps.ravel()[:n], xi[:n])[0, 1]
    assert abs(r) < 4.0 / math.sqrt(n)


def test_changing_the_noise_leaves_the_road_bitwise():
    base = RunConfig(road="iso:B", duration_s=2.0, seed=3)
    x0, h0 = road_profile(base)
    louder = TABLE_3_1.__class__(**{**{f: getattr(TABLE_3_1, f) for f in TABLE_3_1.__dataclass_fields__},
                                    "var_sma": 4.0 * TABLE_3_1.var_sma})
    x1, h1 = road_profile(base.replace(sensors=louder))
    np.testing.assert_array_equal(h0, h1)
    np.testing.assert_array_equal(x0, x1)


def test_a_road_seed_in_the_spec_fixes_the_road_alone():
    # iso:B:seed=9 is the same road for every run seed, and each run seed keeps its noise.
    a, b = RunConfig(road="iso:B:seed=9", duration_s=2.0, seed=1), RunConfig(road="iso:B:seed=9", duration_s=2.0, seed=2)
    np.testing.assert_array_equal(road_profile(a)[1], road_profile(b)[1])
    np.testing.assert_array_equal(road_profile(a)[1], road_profile(RunConfig(road="iso:B", duration_s=2.0, seed=9))[1])
    ra, rb = simulate(a.replace(engine="linear"), "passive"), simulate(b.replace(engine="linear"), "passive")
    # Same road, same passive linear car: the readings differ by the two seeds' noise only.
    np.testing.assert_allclose(ra.y_meas - rb.y_meas, _noise(1) - _noise(2), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ra.series.x, rb.series.x)


def test_table_3_1_noise_statistics_hold():
    # 200 s of ticks (n = 20001 per channel): each channel's variance within 5 % of Table
    # 3.1's (the estimator's relative sd is sqrt(2/n) = 1.0 %), zero mean and no
    # correlation between channels within 4 standard errors.
    y = _noise(8, duration_s=200.0)
    n = y.shape[0]
    np.testing.assert_allclose(y.var(axis=0), TABLE_3_1.variances, rtol=0.05)
    assert np.all(np.abs(y.mean(axis=0)) < 4.0 * np.sqrt(TABLE_3_1.variances / n))
    c = np.corrcoef(y.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 4.0 / math.sqrt(n))


def test_the_sensor_chain_draws_from_its_own_stream(monkeypatch):
    # On the realistic car the sensor chain (bias and walk) starts from the seed's
    # sensor_chain stream and the white noise from its sensor_noise stream: their
    # generators' states when the run makes them are those of fresh streams.
    from halfcar_mj import loop, sim

    seen: dict[str, dict] = {}
    chain_init, noise_init = sim._Sensors.__init__, loop.NoiseStream.__init__

    def spy_chain(self, *a, **k):
        chain_init(self, *a, **k)
        seen["chain"] = self.rng.bit_generator.state

    def spy_noise(self, *a, **k):
        noise_init(self, *a, **k)
        seen["noise"] = self.rngs[0].bit_generator.state

    monkeypatch.setattr(sim._Sensors, "__init__", spy_chain)
    monkeypatch.setattr(loop.NoiseStream, "__init__", spy_noise)
    simulate(RunConfig(params="realistic", road="iso:B", duration_s=1.0, seed=4), "passive")
    assert seen["chain"] == seeding.stream(4, seeding.SENSOR_CHAIN).bit_generator.state
    assert seen["noise"] == seeding.stream(4, seeding.SENSOR_NOISE).bit_generator.state
    assert seen["chain"] != seen["noise"]
