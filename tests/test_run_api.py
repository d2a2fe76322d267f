"""The run API keeps its promises (validation.experiment).

* ``RunConfig.replace(**c)`` is ``RunConfig(**given, **c)`` for every field, derived
  values included (a pothole reached by replace gets its fine road grid);
* a ``RunResult`` pickles and comes back from a ``multiprocessing`` pool with its metrics
  and its run directory;
* ``simulate_many`` gives the single path's numbers unless the batch is asked for, and
  the batch keeps the tolerance its docstring states on well-behaved runs.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import pickle

import numpy as np
import pytest

from halfcar_mj import road as road_mod
from halfcar_mj.params import named
from halfcar_mj.sensors import TABLE_3_1
from halfcar_mj.timing import ROAD_DX_M, Timing
from validation.experiment import RunCar, RunConfig, RunResult, road_profile, simulate, simulate_many

#: The configuration every replace() starts from, as given (timing left to the road).
BASE = dict(params="thesis_code", road="iso:C", speed_kmh=40.0, duration_s=2.0, seed=0, engine="mujoco",
            tire="contact", coupling="physical", timing=None, sensors=TABLE_3_1, design_params=None)
#: One other value per field; the test fails when RunConfig gains a field this does not name.
OTHER = {
    "params": "thesis_table",
    "road": "pothole:depth=0.05,length=0.3,start=3",
    "speed_kmh": 60.0,
    "duration_s": 3.0,
    "seed": 7,
    "engine": "linear",
    "tire": "linear",
    "coupling": "thesis",
    "timing": Timing(physics_dt_s=0.0005),
    "sensors": dataclasses.replace(TABLE_3_1, var_sma=2 * TABLE_3_1.var_sma),
    "design_params": "thesis_table",
}
#: Everything a configuration derives from its fields.
DERIVED = ("timing", "vehicle", "design_vehicle", "road_spec", "params_label", "speed_mps", "control_dt_s", "n_ticks",
           "effective_tire", "run_id")
FEATURE_ROADS = ("pothole:depth=0.05,length=0.3,start=3", "cleat:height=0.02,length=0.3,start=3")


def _same(a: RunConfig, b: RunConfig, what: str) -> None:
    assert a == b and hash(a) == hash(b), what
    for name in DERIVED:
        assert getattr(a, name) == getattr(b, name), (what, name)


def test_the_other_values_name_every_field():
    assert set(OTHER) == set(BASE) == {f.name for f in dataclasses.fields(RunConfig)}


@pytest.mark.parametrize("field", sorted(OTHER))
def test_replace_is_construction_from_the_given_fields(field):
    for start in (BASE, {**BASE, "road": FEATURE_ROADS[0]}):  # a derived fine grid must not stick either
        config = RunConfig(**start)
        changed = {field: OTHER[field]}
        _same(config.replace(**changed), RunConfig(**{**start, **changed}), (start["road"], field))
    # Replacing with the value already there changes nothing.
    config = RunConfig(**BASE)
    _same(config.replace(**{field: getattr(config, field) if field != "timing" else None}), config, field)


@pytest.mark.parametrize("feature", FEATURE_ROADS)
def test_a_pothole_or_cleat_reached_by_replace_runs_on_its_fine_grid(feature):
    fine = road_mod.feature_dx(road_mod.parse_spec(feature), ROAD_DX_M)
    assert fine < ROAD_DX_M  # the case this is about: the feature's own grid is finer than the default
    for engine in ("mujoco", "linear"):
        via = RunConfig(**{**BASE, "engine": engine}).replace(road=feature)
        direct = RunConfig(**{**BASE, "engine": engine, "road": feature})
        assert via.timing.road_dx_m == direct.timing.road_dx_m == fine
        x_via, h_via = road_profile(via)
        x_dir, h_dir = road_profile(direct)
        assert np.array_equal(x_via, x_dir) and np.array_equal(h_via, h_dir)
        assert np.allclose(np.diff(x_via), fine)
        # and back: the default road's coarse grid again
        assert via.replace(road="iso:C").timing.road_dx_m == ROAD_DX_M
    # A timing that was given is kept, as construction keeps it.
    coarse = Timing(road_dx_m=ROAD_DX_M)
    via = RunConfig(**{**BASE, "timing": coarse}).replace(road=feature)
    _same(via, RunConfig(**{**BASE, "timing": coarse, "road": feature}), feature)
    assert via.timing.road_dx_m == ROAD_DX_M


def test_a_configuration_pickles_hashes_and_compares_as_before():
    a = RunConfig(**{**BASE, "road": FEATURE_ROADS[0]})
    b = pickle.loads(pickle.dumps(a))
    _same(a, b, "pickled")
    # the same run spelled with its resolved timing is the same configuration
    _same(a, RunConfig(**{**BASE, "road": FEATURE_ROADS[0], "timing": a.timing}), "spelled out")
    assert len({a, b, RunConfig(**BASE)}) == 2
    # what was given survives the pickle: the unpickled one re-derives on replace too
    assert b.replace(road="iso:C").timing.road_dx_m == ROAD_DX_M
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.road = "iso:B"  # type: ignore[misc]
    with pytest.raises(TypeError):
        a.replace(no_such_field=1)


def test_the_gym_environment_resets_onto_a_pothole_with_its_fine_grid():
    pytest.importorskip("gymnasium")
    from halfcar_gym.env import HalfCarSuspensionEnv

    env = HalfCarSuspensionEnv(roads=("iso:B",), duration_s=0.5)
    env.reset(seed=0, options={"road": FEATURE_ROADS[0], "seed": 3})
    expected = RunConfig(road=FEATURE_ROADS[0], duration_s=0.5, seed=3, engine="mujoco")
    _same(env.config, expected, "gym")
    assert env.config.timing.road_dx_m < ROAD_DX_M


# ----------------------------------------------------------------------------- pickling
#: Tiny runs for the pool: both engines, a filter's estimates, a switching gain's log.
POOL_RUNS = [
    (RunConfig(road="iso:B", duration_s=0.5, seed=1), "lqr-ga"),
    (RunConfig(road="iso:B", duration_s=0.5, seed=2, engine="linear"), "hinf-switch"),
    (RunConfig(road=FEATURE_ROADS[1], duration_s=0.5, engine="mujoco"), "passive"),
]


def _simulate(job: tuple[RunConfig, str]) -> RunResult:
    """A pool worker's run (module level: the spawned process imports it)."""
    return simulate(*job)


def _run_dir(result: RunResult, path) -> dict[str, bytes]:
    out = result.write(path)
    return {name: (out / name).read_bytes() for name in ("summary.json", "timeseries.csv", "run.mcap")}


def test_a_result_comes_back_from_a_multiprocessing_pool_whole(tmp_path):
    here = [simulate(*job) for job in POOL_RUNS]
    # spawn: the jobs and the results both cross as pickles (fork would send the jobs free)
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        there = pool.map(_simulate, POOL_RUNS)
    for i, (a, b) in enumerate(zip(here, there)):
        assert isinstance(b, RunResult) and b.config == a.config
        assert b.metrics.to_dict() == a.metrics.to_dict(), i
        assert np.array_equal(b.series.x, a.series.x) and np.array_equal(b.y_meas, a.y_meas)
        assert b.validity == a.validity and b.events == a.events
        assert (b.x_hat is None) == (a.x_hat is None) and (b.gain_log is None) == (a.gain_log is None)
        # the run directory, its log's attachments (the compiled model, rebuilt) included
        assert _run_dir(b, tmp_path / f"there{i}") == _run_dir(a, tmp_path / f"here{i}"), i
        assert b.model_xml == a.model_xml
        assert (b.car is None) == (a.config.engine != "mujoco")


def test_a_result_pickles_after_its_car_was_built_and_from_a_batch(tmp_path):
    a = simulate(RunConfig(road="iso:B", duration_s=0.5), "lqr-ga")
    assert a.car is not None  # built and cached before pickling: it stays behind
    text = pickle.dumps(a)
    assert len(text) < 400_000, len(text)  # the series, not MuJoCo's structs
    b = pickle.loads(text)
    assert "car" not in b.__dict__ and b.car is not None and b.car is not a.car
    assert b.model_xml == a.model_xml
    many = simulate_many([RunConfig(road="iso:B", duration_s=0.5, seed=s) for s in (0, 1)], "lqr-ga", batch=True)
    back = pickle.loads(pickle.dumps(many))
    for r, s in zip(many, back):
        assert s.metrics == r.metrics and s.model_xml == r.model_xml
    assert _run_dir(back[1], tmp_path / "b") == _run_dir(many[1], tmp_path / "a")
    # a linear run has no car on either side
    lin = pickle.loads(pickle.dumps(simulate(RunConfig(road="iso:B", duration_s=0.5, engine="linear"), "lqr-ga")))
    assert lin.car is None and lin.model_xml is None
    assert pickle.loads(pickle.dumps(RunCar(None)))() is None


# ---------------------------------------------------------------------- simulate_many
def _rel(a: dict, b: dict) -> float:
    """The largest relative difference of two metrics dicts (0 where equal)."""
    return max((abs(a[k] - b[k]) / max(abs(a[k]), abs(b[k])) for k in a if a[k] != b[k]), default=0.0)


def test_simulate_many_is_the_single_path_unless_the_batch_is_asked_for():
    configs = [RunConfig(road=road, duration_s=2.0, seed=s) for road in ("iso:B", "iso:C") for s in (0, 1)]
    for controller in ("lqr-ga", "lqg"):
        single = [simulate(c, controller).metrics.to_dict() for c in configs]
        assert [r.metrics.to_dict() for r in simulate_many(configs, controller)] == single  # bit for bit
        batched = [r.metrics.to_dict() for r in simulate_many(configs, controller, batch=True)]
        worst = max(_rel(a, b) for a, b in zip(single, batched))
        assert worst <= 2e-12, (controller, worst)  # the docstring's bound on well-behaved runs
    passive = [simulate(c, "passive").metrics.to_dict() for c in configs]
    assert [r.metrics.to_dict() for r in simulate_many(configs, "passive", batch=True)] == passive


def test_simulate_many_keyword_defaults():
    import inspect

    params = inspect.signature(simulate_many).parameters
    assert params["batch"].default is False and params["batch"].kind is inspect.Parameter.KEYWORD_ONLY


def test_a_car_source_rebuilds_the_run_car():
    config = RunConfig(road="iso:B", duration_s=0.5, params=named("thesis_code"))
    result = simulate(config, "lqr-ga")
    rebuilt = RunCar(config, active=True)()
    assert rebuilt.xml == result.car.xml and rebuilt.road_asset == result.car.road_asset
