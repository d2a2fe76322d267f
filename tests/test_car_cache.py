"""Compiled cars reused across runs (validation.experiment._build_car's cache)."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj.kept import Kept
from validation import experiment
from validation.experiment import RunConfig, prepare, simulate


@pytest.fixture
def empty_cache(monkeypatch):
    monkeypatch.setattr(experiment, "_CARS", Kept(experiment.CAR_CACHE_SIZE))
    monkeypatch.setattr(experiment, "_GRIDS", Kept(experiment.CAR_CACHE_SIZE))
    return experiment._CARS


def _model_bytes(m) -> dict[str, bytes]:
    return {n: np.asarray(getattr(m, n)).tobytes() for n in ("body_mass", "tendon_stiffness", "actuator_gainprm",
                                                             "actuator_biasprm", "hfield_data", "geom_pos",
                                                             "hfield_size", "key_qvel", "key_qpos")}


def test_the_same_car_is_compiled_once_and_each_run_owns_a_copy(empty_cache, monkeypatch):
    builds = []
    real = experiment.model.build
    monkeypatch.setattr(experiment.model, "build", lambda *a, **k: builds.append(1) or real(*a, **k))
    config = RunConfig(road="iso:B", duration_s=2.0, seed=1)
    a, b = prepare(config, "lqr-ga"), prepare(config, "hinf-k1")
    assert len(builds) == 1 and len(empty_cache) == 1
    assert a.car.model is not b.car.model  # a copy each: a run may change its own
    assert _model_bytes(a.car.model) == _model_bytes(b.car.model)
    assert a.car.xml == b.car.xml
    # another road on the same grid is written into a copy, not compiled
    other = prepare(RunConfig(road="iso:B", duration_s=2.0, seed=2), "lqr-ga")
    assert len(builds) == 1 and len(empty_cache) == 2
    assert _model_bytes(other.car.model)["hfield_data"] != _model_bytes(a.car.model)["hfield_data"]
    # another damper or car is another build
    prepare(config, "passive")
    prepare(RunConfig(road="iso:B", duration_s=2.0, seed=1, tire="linear"), "lqr-ga")
    prepare(RunConfig(road="iso:B", duration_s=2.0, seed=1, params="thesis_table"), "lqr-ga")
    assert len(builds) == 4 and len(empty_cache) == 5


def test_a_reused_car_gives_the_freshly_compiled_cars_numbers(empty_cache):
    config = RunConfig(road="iso:C", duration_s=3.0, seed=4)
    first = simulate(config, "lqr-ga")  # compiled
    again = simulate(config, "lqr-ga")  # reused
    assert len(empty_cache) == 1
    for name in ("x", "sma", "u", "u_cmd", "tire_force_front", "tire_force_rear"):
        assert np.array_equal(getattr(first.series, name), getattr(again.series, name)), name
    assert first.model_xml == again.model_xml


def test_changing_one_runs_model_does_not_reach_the_next_run(empty_cache):
    config = RunConfig(road="iso:C", duration_s=1.0)
    p = prepare(config, "lqr-ga")
    p.car.model.actuator_gear[p.car.index.act_l, 0] = 1e9
    q = prepare(config, "lqr-ga")
    assert q.car.model.actuator_gear[q.car.index.act_l, 0] == 1.0


def test_a_run_that_shares_the_car_takes_the_caches_own_and_gives_the_same_numbers(empty_cache):
    """share_car (the study's runs): no copy, the cache's own model, and the numbers of a
    run on a copy of it; a run that does not share still gets a copy."""
    config = RunConfig(road="iso:C", duration_s=2.0, seed=3)
    first = prepare(config, "lqr-ga", share_car=True)  # compiled, kept and shared
    (kept,) = empty_cache.values()
    assert first.car is kept
    assert prepare(config, "hinf-k1", share_car=True).car.model is kept.model
    owned = prepare(config, "lqr-ga")
    assert owned.car.model is not kept.model and _model_bytes(owned.car.model) == _model_bytes(kept.model)
    a, b = first.run(), owned.run()
    for name in ("x", "sma", "u", "u_cmd", "tire_force_front", "tire_force_rear"):
        assert np.array_equal(getattr(a.series, name), getattr(b.series, name)), name
    assert np.array_equal(a.y_meas, b.y_meas)
    assert _model_bytes(kept.model) == _model_bytes(owned.car.model)  # the run left the shared model as it was


def test_long_roads_are_not_kept(empty_cache, monkeypatch):
    monkeypatch.setattr(experiment, "CAR_CACHE_MAX_POINTS", 1000)
    prepare(RunConfig(road="iso:B", duration_s=2.0), "lqr-ga")  # ~640 points
    assert len(empty_cache) == 1
    prepare(RunConfig(road="iso:B", duration_s=20.0), "lqr-ga")  # ~4,500 points
    assert len(empty_cache) == 1


def test_the_cache_keeps_the_most_recent_cars(empty_cache, monkeypatch):
    empty_cache.limit = 2
    builds = []
    real = experiment.model.build
    monkeypatch.setattr(experiment.model, "build", lambda *a, **k: builds.append(1) or real(*a, **k))

    def car(seed: int) -> None:
        prepare(RunConfig(road="iso:B", duration_s=1.0, seed=seed), "lqr-ga")

    written = []
    real_write = experiment.model.with_road
    monkeypatch.setattr(experiment.model, "with_road", lambda *a: written.append(1) or real_write(*a))
    for seed in (0, 1, 2):
        car(seed)
    assert len(builds) == 1 and len(written) == 2 and len(empty_cache) == 2  # one grid: compiled once
    car(2)  # kept
    car(1)  # kept
    assert len(builds) + len(written) == 3
    car(0)  # the oldest was dropped: written again
    assert len(builds) + len(written) == 4


def test_a_road_feed_is_computed_once_per_road_and_car_and_is_the_same(monkeypatch):
    """``sim._FEED_CACHE``: another controller on the same road and car gets the feed and
    tick heights the first run computed (a fresh array each time), and they equal those
    computed anew; another road or car is another feed."""
    from halfcar_mj import sim

    monkeypatch.setattr(sim, "_FEED_CACHE", sim._feed_cache(8 * 2 ** 20))
    computed = []
    from halfcar_mj import tire

    real = tire.RoadInput.feed
    monkeypatch.setattr(tire.RoadInput, "feed", lambda self, *a: computed.append(1) or real(self, *a))
    config = RunConfig(params="realistic", road="iso:C", duration_s=2.0, seed=1)
    a = simulate(config, "lqr-ga")
    n_first = len(computed)
    assert n_first > 0
    b = simulate(config, "hinf-k1")
    assert len(computed) == n_first, "the second controller's run reuses the feed"
    car = prepare(config, "lqr-ga").car
    road = sim._RoadFeed(car, 2000)
    cached, cached_at = road.feed(0, 2000), road.at(np.arange(0, 200) * 10)
    assert cached is not road.feed(0, 2000)  # a copy per call
    assert cached_at is not road.at(np.arange(0, 200) * 10)
    monkeypatch.setattr(sim, "_FEED_CACHE", sim._feed_cache(8 * 2 ** 20))
    fresh = sim._RoadFeed(car, 2000)
    np.testing.assert_array_equal(cached, fresh.feed(0, 2000))
    np.testing.assert_array_equal(cached_at, fresh.at(np.arange(0, 200) * 10))
    assert not np.array_equal(cached_at, fresh.at(np.arange(1, 201) * 10)), "other ticks, other heights"
    assert not np.array_equal(a.series.u, b.series.u)
    n = len(computed)
    simulate(RunConfig(params="realistic", road="iso:C", duration_s=2.0, seed=2), "lqr-ga")
    assert len(computed) > n, "another road"
    n = len(computed)
    simulate(RunConfig(params="realistic", road="iso:C", duration_s=2.0, seed=1, speed_kmh=50.0), "lqr-ga")
    assert len(computed) > n, "another speed"


def test_the_feed_cache_keeps_the_most_recent_feeds_within_its_bytes():
    from halfcar_mj import sim

    c = sim._feed_cache(3 * 800)
    for i in range(5):
        c.put(("k", i), np.full((50, 2), float(i)))  # 800 bytes each
    assert c.used == 2400 and c.get(("k", 0)) is None and c.get(("k", 1)) is None
    assert c.get(("k", 2)) is not None
    c.put(("k", 5), np.zeros((50, 2)))  # 2 was used last: 3 goes
    assert c.get(("k", 3)) is None and c.get(("k", 2)) is not None
    c.put(("big",), np.zeros((1000, 2)))  # beyond the cache: not kept, nothing evicted
    assert c.get(("big",)) is None and c.used == 2400


@pytest.mark.parametrize("params", ["thesis_code", "realistic"])
def test_a_road_written_into_a_compiled_car_is_the_compiled_car_array_for_array(params):
    """model.with_road: another road on the same grid, written into a copy of a compiled
    car, equals that road compiled, in every array of the model and its statistics, so
    runs on it are the compiled car's bit for bit."""
    import numpy as np

    from halfcar_mj import model as car_model
    from validation.experiment import RunConfig, road_profile

    base = RunConfig(road="iso:B", seed=1, duration_s=5.0, params=params)
    template = car_model.build(base.vehicle, *road_profile(base), speed_mps=base.speed_mps, active=True)
    for road, seed in (("iso:C", 7), ("iso:H", 3), ("bump:height=0.05,length=0.5", 0), ("sine:amplitude=0.001,wavelength=5", 0)):
        c = RunConfig(road=road, seed=seed, duration_s=5.0, params=params)
        x, h = road_profile(c)
        written = car_model.with_road(template, x, h)
        built = car_model.build(c.vehicle, x, h, speed_mps=c.speed_mps, active=True)
        arrays = [n for n in dir(built.model) if not n.startswith("_")
                  and isinstance(getattr(built.model, n, None), np.ndarray)]
        assert len(arrays) > 100
        assert [n for n in arrays if getattr(written.model, n).tobytes() != getattr(built.model, n).tobytes()] == []
        for f in ("extent", "center", "meaninertia", "meanmass", "meansize"):
            assert np.array_equal(getattr(written.model.stat, f), getattr(built.model.stat, f)), f
        assert written.model is not template.model
    longer = RunConfig(road="iso:C", seed=7, duration_s=6.0, params=params)
    assert car_model.with_road(template, *road_profile(longer)) is None  # another grid: compiled
