"""Every exit 0 is physical and every file is valid JSON.

A run that leaves the model's range fails with one line (exit 3) or completes with the
condition in ``validity``; no number that is not finite reaches a file; a failure names
the step and time where it began. The bounds are those of :mod:`halfcar_mj.limits`,
checked here against the committed study so that none of its completed runs would fail.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from halfcar_mj import sim
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.limits import BODY_ACCEL_BOUND_M_S2, DIVERGENCE_BOUND_M, WHEEL_TRAVEL_BOUND_M
from halfcar_mj.metrics import METRIC_KEYS, Metrics, MetricsAccumulator, check_finite
from halfcar_mj.params import NAMED_SETS
from halfcar_mj.runio import BODY_COLUMNS, RunSeries, finite_json, first_non_finite, summary_json
from cli_helpers import run_cli
from validation.experiment import RunConfig, prepare

THESIS_CODE = NAMED_SETS["thesis_code"]
ROOT = Path(__file__).resolve().parents[1]
#: Every stiffness at its documented maximum (docs/formats.md section 5).
STIFF = 'base = "thesis_code"\nk_sf = 1e8\nk_sr = 1e8\nk_t = 1e9\n'
TINY = 'base = "thesis_code"\nsprung_mass = 1e-6\nunsprung_mass = 1e-6\npitch_inertia = 1e-6\n'


def _spike(path: Path, x0: float, h: float) -> str:
    """A flat road file with one spike of height ``h`` [m] at x0 (one 5 cm grid point)."""
    path.write_text(f"x,h\n-1,0\n{x0 - 0.05:g},0\n{x0:g},{h:g}\n{x0 + 0.05:g},0\n400,0\n")
    return f"file:{path.name}"


def _cli(argv: list[str], capsys) -> tuple[int, list[str]]:
    rc, _, err = run_cli(argv, capsys)
    assert "Traceback" not in err
    return rc, err.strip().splitlines()


def _no_non_finite_file(d: Path) -> None:
    for p in d.rglob("*.json"):
        text = p.read_text()
        assert "Infinity" not in text and "NaN" not in text, p
        json.loads(text, parse_constant=lambda c: pytest.fail(f"{p}: {c}"))


# ------------------------------------------------------------------- the bounds
def test_the_bounds_are_stated_and_ordered():
    assert DIVERGENCE_BOUND_M == 0.5
    assert WHEEL_TRAVEL_BOUND_M == 100.0 and WHEEL_TRAVEL_BOUND_M > DIVERGENCE_BOUND_M
    assert BODY_ACCEL_BOUND_M_S2 == pytest.approx(5 * 9.80665)


def test_no_completed_run_of_the_committed_study_passes_a_bound_that_fails_a_run():
    """The study's status is unchanged: every `ok` run is within the failing bounds
    (struts 0.5 m, linear wheels 0.5 m, MuJoCo wheels 2 m) and has finite metrics."""
    r = json.loads((ROOT / "validation" / "results" / "results.json").read_text())
    ok = [x for x in r["runs"] if x["ok"]]
    assert len(ok) > 1000
    for x in ok:
        api = r["engines"][x["engine"]][0]
        assert max(x["max_susp_defl_front"], x["max_susp_defl_rear"]) <= DIVERGENCE_BOUND_M, x
        wheel = max(x["max_wheel_travel_front"], x["max_wheel_travel_rear"])
        assert wheel <= (WHEEL_TRAVEL_BOUND_M if api == "mujoco" else DIVERGENCE_BOUND_M), x
        assert all(x[k] is not None and math.isfinite(x[k]) for k in METRIC_KEYS), x
    for ev in r["events"]:
        if ev["ok"]:
            assert ev["max_travel"] <= DIVERGENCE_BOUND_M and ev["max_sma"] <= BODY_ACCEL_BOUND_M_S2, ev
    # The amplitude sweep's MuJoCo runs on ISO classes up to H throw the car up to 16.8 m:
    # completed runs (noted), within the wheel-travel bound.
    travel = [v for row in r["sweep"] for k, v in row.items() if k.startswith("max_travel_mujoco") and v is not None]
    assert len(travel) > 100 and max(travel) <= WHEEL_TRAVEL_BOUND_M


# -------------------------------------------------------- extreme parameters
@pytest.mark.parametrize("controller,tire", [("lqr-ga", "contact"), ("passive", "contact"), ("lqr-ga", "linear")])
def test_every_stiffness_at_its_maximum_fails_on_mujoco_instead_of_flying(tmp_path, monkeypatch, capsys,
                                                                           controller, tire):
    """Before: exit 0 with the wheels 326 m above the road and no note."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "stiff.toml").write_text(STIFF)
    rc, lines = _cli(["simulate", "--out", "run", "--params", "stiff.toml", "--controller", controller,
                      "--tire", tire, "--duration", "3"], capsys)
    assert rc == 3 and len(lines) == 1, lines
    assert lines[0].startswith("halfcar-mj: simulation stopped: ")
    assert re.search(r"(beyond the (wheel-travel|divergence) bound|MuJoCo warning)", lines[0]), lines[0]
    assert not (tmp_path / "run").exists()


def test_the_stiff_car_in_a_shorter_run_completes_with_the_wheels_and_body_noted(tmp_path, monkeypatch, capsys):
    """Stopped before its wheels pass 100 m it completes: never silently, its wheels
    beyond 0.5 m and its body beyond 5 g in `validity` and the CLI's note line."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "stiff.toml").write_text(STIFF)
    rc, lines = _cli(["simulate", "--out", "run", "--params", "stiff.toml", "--controller", "lqr-ga",
                      "--duration", "1"], capsys)
    assert rc == 0 and len(lines) == 1 and lines[0].startswith("halfcar-mj: note: "), lines
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert max(s["max_wheel_travel_front"], s["max_wheel_travel_rear"]) > DIVERGENCE_BOUND_M
    assert any("wheel" in n and "above its static height over the road" in n for n in s["validity"]), s["validity"]
    assert any(n.startswith("body acceleration") for n in s["validity"]), s["validity"]
    _no_non_finite_file(tmp_path)


def test_a_car_thrown_off_a_1_m_bump_flies_and_says_so():
    """A 1 m bump at 120 km/h throws the car about 10 m up: MuJoCo's physics, a completed
    run, with the wheel's height and the body's landing in `validity`."""
    from validation.experiment import simulate

    res = simulate(RunConfig(road="bump:height=1,length=5", speed_kmh=120.0, duration_s=4.0))
    notes = res.validity
    assert min(res.series.x[:, :2].min(), 0.0) < -5.0
    assert any(n.startswith("front wheel") for n in notes) and any(n.startswith("body acceleration") for n in notes)


def test_a_run_that_leaves_the_models_range_but_completes_says_so():
    """The tiny car on the linear engine completes (a linear model stays linear): its
    summary names the body acceleration beyond 5 g and the tires in tension."""
    p = THESIS_CODE.replace(sprung_mass=1e-6, unsprung_mass=1e-6, pitch_inertia=1e-6)
    from validation.experiment import simulate

    res = simulate(RunConfig(engine="linear", params=p, road="iso:C", duration_s=1.0))
    notes = res.summary()["validity"]
    assert any(n.startswith("body acceleration") and "beyond the 5 g bound" in n for n in notes), notes
    assert any("tire in tension" in n for n in notes), notes


# --------------------------------------------------------------- road spikes
@pytest.mark.parametrize("engine,height", [("mujoco", 1e6), ("linear", 1e6), ("linear", 1e300), ("mujoco", 1e300)])
@pytest.mark.parametrize("x0", [0.05, 8.0])
def test_a_road_spike_stops_the_run_in_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys, engine, height,
                                                                     x0):
    monkeypatch.chdir(tmp_path)
    road = _spike(tmp_path / "spike.csv", x0, height)
    rc, lines = _cli(["simulate", "--out", "run", "--engine", engine, "--road", road, "--duration", "1"], capsys)
    assert rc == 3 and len(lines) == 1, lines
    assert lines[0].startswith("halfcar-mj: simulation stopped: ")
    assert not (tmp_path / "run").exists()
    _no_non_finite_file(tmp_path)


def test_a_spike_the_run_never_reaches_leaves_a_physical_run(tmp_path, monkeypatch, capsys):
    """The same 1e6 m spike beyond the run's 1 s: exit 0, every number finite, no note."""
    monkeypatch.chdir(tmp_path)
    road = _spike(tmp_path / "spike.csv", 60.0, 1e6)
    for engine in ("mujoco", "linear"):
        rc, lines = _cli(["simulate", "--out", engine, "--engine", engine, "--road", road, "--duration", "1"], capsys)
        assert rc == 0 and lines == [], lines
        s = json.loads((tmp_path / engine / "summary.json").read_text())
        assert max(s["max_wheel_travel_front"], s["max_wheel_travel_rear"]) < 0.05
    _no_non_finite_file(tmp_path)


# ------------------------------------------------------------- strict JSON
def test_a_design_on_a_car_of_micrograms_is_refused_in_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    """Before: `design skyhook` wrote "heave": Infinity."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY)
    for kind in ("skyhook", "groundhook", "lqg", "mpc-preview"):
        rc, lines = _cli(["design", kind, "--params", "tiny.toml", "--out", "d.json"], capsys)
        assert rc == 2 and len(lines) == 1, lines
        assert lines[0].startswith("halfcar-mj: error: params: got 'tiny.toml'"), lines[0]
        assert not (tmp_path / "d.json").exists()


def test_the_design_writer_names_the_key_that_is_not_finite(tmp_path, monkeypatch, capsys):
    """A design whose record holds inf (whatever the algebra): InputError naming params
    and the key, no file."""
    from linear_design import baselines

    real = baselines.design_record

    def overflowing(*args, **kwargs):
        record = real(*args, **kwargs)
        record["rms_exact"]["pitch"] = math.inf
        return record

    monkeypatch.setattr(baselines, "design_record", overflowing)
    monkeypatch.chdir(tmp_path)
    rc, lines = _cli(["design", "skyhook", "--out", "d.json"], capsys)
    assert rc == 2 and len(lines) == 1, lines
    assert "params: got 'thesis_code'" in lines[0] and "'rms_exact.pitch' is inf" in lines[0], lines[0]
    assert not (tmp_path / "d.json").exists()


def test_finite_json_finds_the_first_non_finite_number_and_never_writes_nan():
    assert first_non_finite({"a": 1.0, "b": [0.0, {"c": np.float64("nan")}]}) == ("b[1].c", pytest.approx(math.nan,
                                                                                                         nan_ok=True))
    assert first_non_finite({"K": np.array([1.0, -np.inf])}) == ("K[1]", -math.inf)
    assert first_non_finite({"ok": [1, 2.5, "inf", None, True]}) is None
    with pytest.raises(InputError, match=r"^x: got 'K\[1\]'"):
        finite_json({"K": [0.0, math.inf]}, fail=lambda k, v: InputError("x", k, "finite"))
    assert json.loads(finite_json({"a": [1.0, 2]}, fail=None)) == {"a": [1.0, 2]}  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match=r"^summary.json key rms_sma is inf, not a finite number"):
        summary_json({"rms_sma": math.inf, "engine": "linear"})


def test_a_run_whose_metrics_are_not_finite_fails_before_anything_is_written():
    m = Metrics(**dict.fromkeys(METRIC_KEYS, 0.0))
    assert check_finite(m) is m
    with pytest.raises(SimulationError, match=r"^metric max_sma is inf, not a finite number"):
        check_finite(Metrics(**{**dict.fromkeys(METRIC_KEYS, 0.0), "max_sma": math.inf}))


def _series(x: np.ndarray, sma: np.ndarray, k0: int = 0) -> RunSeries:
    n = len(sma)
    z = np.zeros(n)
    return RunSeries(t=np.arange(k0, k0 + n) * 0.01, z0f=z, z0r=z, x=x, sma=sma, u_cmd=z, u=z,
                     tire_force_front=z + 8000.0, tire_force_rear=z + 6000.0, bilateral_tire=False,
                     extra={c: z for c in BODY_COLUMNS})


def test_the_validity_notes_of_a_wheel_beyond_half_a_metre_and_a_body_beyond_5_g():
    n = 200
    x = np.zeros((n, 8))
    x[50:60, 1] = -0.9  # the rear wheel 0.9 m above the road from t = 0.5 s
    sma = np.zeros(n)
    sma[120] = -60.0  # 6.1 g at t = 1.2 s
    acc = MetricsAccumulator(THESIS_CODE, n, bilateral_tire=False)
    acc.add(_series(x[:100], sma[:100]))
    acc.add(_series(x[100:], sma[100:], k0=100))  # handed on in two blocks, as a run is
    notes = acc.validity(stops_modelled=True)
    assert len(notes) == 2, notes
    assert notes[0].startswith("rear wheel 0.9 m above its static height over the road from t = 0.50 s"), notes
    assert notes[1].startswith("body acceleration 60 m/s^2 (6.12 g) from t = 1.20 s, beyond the 5 g bound"), notes
    within = MetricsAccumulator(THESIS_CODE, n, bilateral_tire=False)
    within.add(_series(np.clip(x, -0.5, 0.5), np.clip(sma, -49.0, 49.0)))
    assert within.validity(stops_modelled=True) == []


# ------------------------------------------------------ where a failure began
_MJ_TIME = re.compile(r"Time = (\d+\.\d+)\.\) at step (\d+), t = (\d+\.\d{4}) s$")


@pytest.mark.parametrize("kw", [{}, {"open_loop_rollout": False}, {"open_loop_rollout": False, "compiled_loop": False}],
                         ids=["rollout", "compiled", "python"])
def test_a_mujoco_warning_is_reported_where_mujoco_says_it_began(tmp_path, monkeypatch, kw):
    """Before: "at step 2001, t = 2.0010 s" (the end of the rollout block) for a warning
    MuJoCo raised at 0.003 s. Now every path names MuJoCo's own step and time, and the
    same run stopped before that time completes."""
    monkeypatch.chdir(tmp_path)
    road = _spike(tmp_path / "spike.csv", 6.0, 1e300)  # under the rear wheel at ~0.54 s
    config = RunConfig(road=road, duration_s=2.0)
    p = prepare(config, "passive")
    with pytest.raises(SimulationError) as err:
        sim.run(p.car, p.runtime, duration_s=2.0, rng=np.random.default_rng(0), **kw)
    msg = str(err.value)
    hit = _MJ_TIME.search(msg)
    assert hit, msg
    mj_time, step, t = float(hit.group(1)), int(hit.group(2)), float(hit.group(3))
    assert t <= mj_time and t == pytest.approx(step * 0.001) and t < 1.0, msg
    shorter = (int(t * 100) // 1) / 100  # the last tick before it
    sim.run(prepare(config.replace(duration_s=shorter), "passive").car, p.runtime, duration_s=shorter,
            rng=np.random.default_rng(0), **kw)


def test_every_mujoco_path_gives_the_same_step_for_an_early_instability():
    """Masses of 1e-6 kg: MuJoCo goes unstable in the first steps; the rollout, the
    compiled and the Python loop name the same step and time as MuJoCo."""
    p = THESIS_CODE.replace(sprung_mass=1e-6, unsprung_mass=1e-6, pitch_inertia=1e-6)
    config = RunConfig(road="iso:C", duration_s=2.0, params=p)
    messages = []
    for kw in ({}, {"open_loop_rollout": False}, {"open_loop_rollout": False, "compiled_loop": False}):
        run = prepare(config, "passive")
        with pytest.raises(SimulationError) as err:
            sim.run(run.car, run.runtime, duration_s=2.0, rng=np.random.default_rng(0), **kw)
        messages.append(str(err.value))
    assert messages[0] == messages[1] == messages[2], messages
    hit = _MJ_TIME.search(messages[0])
    assert hit and float(hit.group(3)) <= float(hit.group(1)) < 0.01, messages[0]
