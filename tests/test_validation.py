"""The validation study (``validation``): a reduced run end to end, and linear vs MuJoCo
agreement per controller at small amplitude."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from halfcar_mj.params import named
from halfcar_mj.sensors import TABLE_3_1
from linear_design import hinf, thesis
from linear_design.controllers import resolve
from validation import study, thesis_road
from validation.experiment import RunConfig, simulate


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate") / "out"
    res = study.run_study(out, "tiny")
    return out, res


def test_tiny_study_writes_report_results_and_figures(tiny_study):
    out, res = tiny_study
    report = (out / "report.md").read_text()
    # Table 7.2 with the thesis' five values (Table 7.2, Paper) ...
    assert "## 2. Table 7.2" in report
    t72 = report.split("## 2. Table 7.2")[1].split("## 3.")[0]
    for key, v in thesis.TABLE_7_2_RMS_SMA.items():
        row = next(line for line in t72.splitlines() if line.startswith(f"| {key} → `{key}`"))
        assert f"{v:.4f}" in row
    # ... beside our numbers (mean ± sd, Sim) for the controllers the tiny mode ran.
    for c in ("passive", "lqr-ga"):
        row = next(line for line in t72.splitlines() if line.startswith(f"| {c} → `{c}`"))
        assert re.search(r"\d\.\d{4} ± \d", row), row
    data = json.loads((out / "results.json").read_text())
    assert data["mode"] == "tiny"
    assert len(data["runs"]) == len(res["runs"]) > 0
    ok = [r for r in data["runs"] if r["ok"]]
    assert ok and all(np.isfinite(r["rms_sma"]) and r["rms_sma"] > 0 for r in ok)
    figs = data["figures"]
    files = list(figs["overlay"].values()) + [figs["sma_psd"], figs["crossover"], figs["root_loci"]]
    for f in files:
        p = out / "figures" / f
        assert p.is_file() and p.stat().st_size > 5000, p
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Every section present and tagged.
    for sec in ("## 1.", "## 3. Table 7.3", "## 4. Table 7.1", "## 5. Constraint", "## 6. The gap", "## 8. Findings",
                "## 10. H∞"):
        assert sec in report
    assert "**Reconstructed**" in report and "**Paper**" in report and "**Sim**" in report


def test_printed_passive_poles_and_k1_reproduce_table_7_3(tiny_study):
    # Table 7.3 passive and H∞ K1 rows are reproduced to the printed 4 decimals (docs/thesis.md).
    poles = {p["name"]: p for p in tiny_study[1]["poles"]}
    assert poles["passive"]["max_dev"] < 5e-3
    assert poles["hinf-k1"]["max_dev"] < 5e-3
    assert not poles["lqr-ga"]["reproduces"]
    assert poles["passive"]["printed_eq_2_9_stable"] is False  # Eq 2.9's +b: unstable


def test_hinf_section_brackets_every_norm(tiny_study):
    # Section 10: for every stable gain the sweep peak (lower bound) is at most the KYP
    # certificate (upper bound, solved to status optimal), and the two agree within the
    # solver's relaxation (KYP analysis is lossless for a fixed gain).
    h = tiny_study[1]["hinf"]
    assert len(h["rows"]) == 8
    for r in h["rows"]:
        assert r["stable"], r["gain"]
        for k in ("entire", "band"):
            assert r[f"{k}_kyp_status"] == "optimal"
            assert r[f"{k}_sweep"] <= r[f"{k}_kyp"] <= r[f"{k}_sweep"] * 1.012
    # Our designs' γ are certified by 'optimal' solves and bound their own gains' norms.
    for name, d in h["designs"].items():
        assert d["status"] == "optimal"
        own = next(r for r in h["rows"] if r["gain"] == name and r["coupling"] == d["coupling"])
        assert own["band_kyp" if d["band_hz"] else "entire_kyp"] <= d["gamma"] * (1 + 1e-3 + max(hinf.GAMMA_RELAXATION))
    # Figure 5.5: the printed K2 becomes better than K1 somewhere in 0.5–20 Hz.
    fx = h["crossover"]["printed, thesis plant"]["k2_better_from_hz"]
    assert fx is not None and 0.5 < fx < 20.0


def test_road_reconstruction_matches_text_value():
    # Section 7.2.3 text: passive RMS of SMA 0.4066 m/s² (Paper). It is class B, W_k-weighted,
    # thesis coupling; exact integration, so 1 % is generous against quadrature error
    # (rtol 1e-6) and tight against the factor 2 between neighbouring classes.
    v = thesis_road.passive_rms("B", weighting="wk", coupling="thesis")
    assert v == pytest.approx(thesis.TEXT_7_2_3_PASSIVE_RMS, rel=0.01)


def test_run_one_is_deterministic():
    a = study.run_one("lqr-ga", "mujoco-physical", "iso:B", 3, 1.0)
    b = study.run_one("lqr-ga", "mujoco-physical", "iso:B", 3, 1.0)
    # Two identical failures would also compare equal: both runs must have succeeded.
    assert a.summary["ok"] and b.summary["ok"], (a.summary.get("error"), b.summary.get("error"))
    assert a.summary == b.summary
    c = study.run_one("lqr-ga", "mujoco-physical", "iso:B", 4, 1.0)
    assert c.summary["ok"] and c.summary["rms_sma"] != a.summary["rms_sma"]  # the seed matters


def test_a_run_that_fails_is_recorded_and_a_fault_of_the_code_stops_the_study(monkeypatch):
    """A diverging run is a finding (recorded with its error); an error that is not a
    run's failure (a bug: a typing error of the compiled loop once made every run of a
    study 'fail' quietly) propagates."""
    from halfcar_mj.errors import SimulationError

    def diverges(*a, **k):
        raise SimulationError("MuJoCo warning at step 7, t = 0.007 s")

    monkeypatch.setattr(study, "simulate", diverges)
    r = study.run_one("lqr-ga", "mujoco-physical", "iso:B", 3, 1.0).summary
    assert r["ok"] is False and r["error"] == "SimulationError: MuJoCo warning at step 7, t = 0.007 s"

    def bug(*a, **k):
        raise TypeError("a fault of the code")

    monkeypatch.setattr(study, "simulate", bug)
    with pytest.raises(TypeError, match="a fault of the code"):
        study.run_one("lqr-ga", "mujoco-physical", "iso:B", 3, 1.0)


# Linear vs nonlinear at small amplitude: ISO class A (smallest), physical coupling,
# MuJoCo with the linear (bilateral) tire, true-state feedback, 3 s, seed 0. Measured
# NRMSE of SMA (MuJoCo vs linear engine) on this machine: 0.8–3.9 % for every controller
# except the printed H∞ K1 (9.5 %) and the printed switching pair (6.9 %), which runs K1
# between its switches; what remains at this amplitude is MuJoCo's 1 ms time integration
# and the exact sin θ pitch geometry. Threshold 5 % (≈ 1.3× the worst measured value).
# The printed K1 (k3 = 5.5e5 N/m, a real pole at −108.7 1/s) amplifies integration
# differences: its stated threshold is 15 % (1.5× measured), the pair's 10 % (1.5×). A
# switching law can also switch on one engine and not on the other when a window's
# spectrum is marginal (seed 1: MuJoCo alone switches back to K2 at 2.97 s, 37 %), so
# this check holds one seed, not every seed.
NRMSE_LIMIT = 0.05
NRMSE_LIMIT_STIFF = {"thesis-hinf-k1": 0.15, "thesis-hinf-switch": 0.10}


@pytest.mark.parametrize("controller", study.CONTROLLERS)
def test_linear_matches_mujoco_at_small_amplitude(controller):
    # The learned policy and the loop-aware LQG have no true-state variant: each runs with its
    # own Kalman filter (the same noise on both engines; measured NRMSE 1.8 % and 1.9 %).
    c = (controller if controller == "passive" or resolve(controller).kind in ("mlp-policy", "loop-lqg")
         else f"oracle:{controller}")
    lin = study.run_one(c, "linear-physical", "iso:A", 0, 3.0, keep_series=True)
    mj = study.run_one(c, "mujoco-physical-lintire", "iso:A", 0, 3.0, keep_series=True)
    assert lin.summary["ok"] and mj.summary["ok"]
    e = study.nrmse(mj.series.sma, lin.series.sma)
    assert e < NRMSE_LIMIT_STIFF.get(controller, NRMSE_LIMIT), f"{controller}: NRMSE {e:.3%}"


@pytest.mark.slow
def test_validate_quick_runs_from_the_command_line(tmp_path, capsys):
    # The README's main job end to end (measured ~30 s on 2 idle cores): `pytest -m slow`.
    from validation.cli import main

    out = tmp_path / "quick"
    assert main(["validate", "--quick", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "Mode **quick**" in report and "## 2. Table 7.2" in report
    # The learned policy beside the designed controllers, with its learning curve.
    assert "## 14. A learned policy" in report and "| `rl` |" in report
    assert (out / "figures" / "rl_learning_curve.png").stat().st_size > 0
    assert (out / "figures" / "fig5_5_crossover.png").stat().st_size > 0


def test_tiny_study_has_the_realistic_car(tiny_study):
    """mujoco-realistic in the tables, its element decomposition, the events table, the designs."""
    out, res = tiny_study
    assert any(k.split("|")[1] == "mujoco-realistic" for k in res["aggregates"])
    for engine in ("mujoco-nostops", "mujoco+dampers", "mujoco+actuator", "mujoco+tire", "mujoco+sensors"):
        assert any(r["engine"] == engine and r["ok"] for r in res["runs"]), engine
    events = res["events"]
    assert {e["event"] for e in events} == {"speed hump", "pothole", "cleat"}
    assert all(e["ok"] for e in events)
    assert {e["engine"] for e in events} == {"linear-physical", "mujoco-physical", "mujoco-realistic"}
    # The MuJoCo cars have stops: no run of theirs leaves the stops' range (+ the solid limit's softness).
    prm = named("realistic")
    for e in events:
        if e["engine"] != "linear-physical":
            assert e["max_travel"] <= prm.bump_stop_clearance + prm.bump_stop_travel + 0.015
    assert {r["controller"] for r in res["runs"] if r["engine"] == "mujoco-realistic"} >= {
        "lqr-realistic-lin", "lqr-realistic-eq29"}
    text = (out / "report.md").read_text()
    assert "## 11. What a real car changes" in text and "**Conclusions (Sim).**" in text
    assert "### Events: speed hump, pothole, cleat" in text
    # The stops change nothing on the study's road: the column says exactly 0.
    row = next(line for line in text.splitlines() if line.startswith("| `lqr-ga` | +") and "realistic" not in line)
    assert "+0.0000 (+0.0 %)" in row


def test_tiny_study_has_the_frontier_and_worst_run_limits(tiny_study):
    out, res = tiny_study
    fr = res["frontier"]
    assert fr["pade_order"] >= 20 and len(fr["table"]) == 6
    placed = {(c["controller"], c["engine"]) for c in fr["placed"]}
    assert ("lqr-ga", "linear-physical") in placed and ("lqr-ga", "mujoco-physical") in placed
    text = (out / "report.md").read_text()
    assert "## 12. What comfort costs: the LQ frontier" in text and "figures/lq_frontier.png" in text
    assert (out / "figures" / "lq_frontier.png").is_file()
    # Limits judged on the worst run: the aggregates carry it and the table says so.
    a = res["aggregates"][f"lqr-ga|mujoco-physical|{res['roads'][0]}"]
    assert a["max_susp_defl_rear"]["max"] >= a["max_susp_defl_rear"]["mean"]
    assert "the worst run's maximum over the seeds" in text


def test_tiny_study_reports_the_comfort_trade_off(tiny_study):
    out, res = tiny_study
    text = (out / "report.md").read_text()
    assert "## 13. The whole comfort trade-off" in text
    assert "### The target: every limit in every run, pitch no worse than passive" in text
    run = next(r for r in res["runs"] if r["controller"] == "lqr-ga" and r["engine"] == "mujoco-physical")
    for key in ("rms_pitch_acc", "rms_acc_driver_seat", "rms_acc_driver_seat_wk", "vibration_total_value",
                "vdv_driver_seat", "rms_tire_load_ratio_front", "rms_tire_load_ratio_rear", "mean_actuator_power"):
        assert key in run and np.isfinite(run[key]), key
    assert any(r["controller"] == "matched:lqr-ga" and r["ok"] for r in res["runs"])


def test_batched_study_runs_equal_the_single_run_path(monkeypatch):
    # The study's runs through the batched engine (run_many) against each run alone
    # (run_one): bitwise for passive runs, 1e-12 relative with a Kalman filter; runs the
    # batch cannot take (SMC, the linear engine) are run alone either way.
    jobs = [(c, e, "iso:B", s) for c in ("passive", "lqr-ga", "matched:hinf-k1", "smc")
            for e in ("mujoco-physical", "mujoco-realistic", "linear-physical") for s in (0, 1)]
    sizes = []
    many = study.simulate_many
    # (the study asks for the batch: simulate_many's own default is the single path)
    monkeypatch.setattr(study, "simulate_many",
                        lambda cs, ss, *, batch: sizes.append(len(cs)) or many(cs, ss, batch=batch))
    batched = study.run_many(jobs, 1.0)
    # passive, lqr-ga, matched:hinf-k1 on both MuJoCo cars: six batches of both seeds.
    assert sizes == [2] * 6
    for job, b in zip(jobs, batched):
        one = study.run_one(*job, 1.0).summary
        assert b.summary["ok"] and one["ok"], job
        for k in study.SUMMARY_KEYS:
            x, y = one[k], b.summary[k]
            if job[0] == "passive" or job[1] == "linear-physical" or job[0] == "smc":
                assert x == y, (job, k)
            else:
                assert abs(x - y) <= 1e-12 * max(abs(x), 1e-300), (job, k, x, y)


@pytest.mark.slow  # 4 s of cluster start-up; the sweep's LocalCluster test (test_sweep.py) is in the default suite
def test_study_runs_on_a_dask_cluster_equal_the_serial_ones():
    distributed = pytest.importorskip("distributed")
    jobs = [(c, e, "iso:B", s) for c in ("passive", "lqr-ga", "smc") for e in ("mujoco-physical", "linear-physical")
            for s in (0, 1)]
    serial = study.run_many(jobs, 1.0)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cl, distributed.Client(cl) as client:
        remote = study.run_many(jobs, 1.0, client=client)
        rows = study.sweep_block("lqr-ga", "A", 1, 1.0)
        rows_remote = client.submit(study.sweep_block, "lqr-ga", "A", 1, 1.0, pure=False).result()
    assert [r.summary for r in serial] == [r.summary for r in remote]
    assert rows == rows_remote


def test_validate_workers_runs_the_study_on_local_processes(tmp_path, monkeypatch, capsys):
    """``validate --workers 2``: a local cluster of two processes whose runs (compiled loop
    included) equal the serial ones; the study is handed its client; each worker has one
    BLAS thread, Dask's profiler off and glibc's trim threshold unset (validation.cluster)."""
    pytest.importorskip("distributed")
    from validation import cli, cluster

    jobs = [(c, e, "iso:B", s) for c in ("passive", "lqr-ga", "hinf-k1") for e in ("mujoco-physical",
                                                                                  "mujoco-realistic")
            for s in (0, 1)]
    serial = study.run_many(jobs, 1.0)
    seen = {}

    def worker_setup():
        import os

        import dask
        from threadpoolctl import threadpool_info

        return ([i["num_threads"] for i in threadpool_info()], dask.config.get("distributed.worker.profile.enabled"),
                os.environ.get("MALLOC_TRIM_THRESHOLD_"))

    def fake_study(out, mode, *, client=None):
        seen["workers"] = len(client.scheduler_info()["workers"])
        seen["remote"] = study.run_many(jobs, 1.0, client=client)
        seen["setup"] = list(client.run(worker_setup).values())
        return {"runtime_s": 0.0}

    monkeypatch.setattr(study, "run_study", fake_study)
    assert cli.main(["validate", "--quick", "--out", str(tmp_path / "v"), "--workers", "2"]) == 0
    assert seen["workers"] == 2
    assert [r.summary for r in serial] == [r.summary for r in seen["remote"]]
    for threads, profiling, trim in seen["setup"]:
        assert threads and set(threads) == {1} and profiling is False and trim is None
    with pytest.raises(Exception, match="workers"):
        with cluster.local(0):
            pass


def test_a_figure_laid_out_once_has_the_bytes_savefig_gives(tmp_path, monkeypatch):
    # figures.save_png lays a figure out itself and draws it once; savefig would draw it
    # twice. The files must be the same bytes (the SMA PSD figure of two short series).
    from types import SimpleNamespace

    from validation import figures

    rng = np.random.default_rng(3)
    series = {name: SimpleNamespace(sma=rng.standard_normal(1024), fs_hz=100.0) for name in ("lqg", "thesis-lqr-ga")}
    figures.sma_psd(series, tmp_path / "once.png", title="test")

    def plain(fig, path):
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=figures.DPI, pil_kwargs=dict(figures.PNG))
        path.write_bytes(figures.light_png(buf.getvalue()))
        return path.name

    monkeypatch.setattr(figures, "save_png", plain)
    figures.sma_psd(series, tmp_path / "savefig.png", title="test")
    once, twice = (tmp_path / "once.png").read_bytes(), (tmp_path / "savefig.png").read_bytes()
    assert len(once) > 5000 and once == twice


def test_a_sweep_block_gives_the_main_tables_runs_as_they_run_alone():
    # The study takes the sweep's runs on a class its roads are from the sweep's block
    # (run once): each such record must be the run the main table would make itself.
    jobs = [("lqr-ga", "mujoco-physical", "iso:B", 0), ("lqr-ga", "linear-physical", "iso:B", 0),
            ("lqr-ga", study.realcar.REALISTIC, "iso:B", 0)]
    # (batch=False, as the study runs them: alone, bitwise the single-run path)
    rows, records = study.sweep_block_runs("lqr-ga", "B", 1, 1.0, batch=False, records=jobs, keep=jobs[:1])
    assert rows == study.sweep_block("lqr-ga", "B", 1, 1.0, batch=False)
    assert set(records) == set(jobs)
    for job in jobs:
        alone = study.run_one(*job, 1.0, keep_series=True)
        assert records[job].summary == alone.summary, job
    assert np.array_equal(records[jobs[0]].series.sma, study.run_one(*jobs[0], 1.0, keep_series=True).series.sma)
    assert records[jobs[1]].series is None  # only the runs a figure draws keep their series


def test_the_sensor_table_takes_the_thesis_sensing_from_the_main_table(tiny_study):
    # The "ideal" variant (no filter, no latency) is the thesis car's own sensing: its
    # row comes from the main table's mujoco-physical run, and equals the row the
    # variant's own run gives.
    _, res = tiny_study
    assert study._is_thesis_sensing(0.0, 0.0) and not study._is_thesis_sensing(40.0, 0.0)
    assert res["shared_runs"]["sensor_sensitivity"] == [["lqr-ga", "ideal", 0]]
    row = next(r for r in res["sensor_sensitivity"] if r["variant"] == "ideal")
    road = res["roads"][0]
    assert row == study.sensitivity_row("lqr-ga", "ideal", 0.0, 0.0, 0, road, res["duration_s"])
    main = next(r for r in res["runs"] if r["controller"] == "lqr-ga" and r["engine"] == "mujoco-physical")
    assert row["rms_sma"] == main["rms_sma"]
    # The other variants are their own runs.
    assert sum(r["rms_sma"] != row["rms_sma"] for r in res["sensor_sensitivity"]) == len(res["sensor_sensitivity"]) - 1


@pytest.mark.slow
def test_a_study_sweeping_its_own_road_runs_those_runs_once(tmp_path, monkeypatch):
    # The tiny study with its road's class (B) in the sweep: the sweep's runs on B on
    # the main table's engines are run once, and the main table's records of them are
    # the runs alone.
    # (No Kalman tables: they run their own copies of main-table runs, for the estimates.)
    mode = dataclasses.replace(study.MODES["tiny"], sweep_classes=("B",), kalman=False)
    calls = []
    real = study._run_prepared
    monkeypatch.setattr(study, "_run_prepared", lambda p, k: calls.append(p) or real(p, k))
    res = study.run_study(tmp_path / "out", mode)
    shared = [tuple(j) for j in res["shared_runs"]["sweep"]]
    # The swept lqr-ga on all four sweep engines: the main table has linear-physical,
    # mujoco-physical and the realistic car, its decomposition the linear tire.
    assert sorted(j[1] for j in shared) == sorted(study.SWEEP_ENGINES)
    assert all(j[0] == "lqr-ga" and j[2] == "iso:B" and j[3] == 0 for j in shared)
    # Each shared run's configuration is run once in the whole study (the sensor table
    # runs the same jobs with other sensors: other runs).
    for job in shared:
        config, spec, _ = study._job(*job, mode.duration_s)
        assert sum(c == config and s.name == spec.name for c, s, _ in calls) == 1, job
    by_job = {(r["controller"], r["engine"], r["road"], r["seed"]): r for r in res["runs"]}
    monkeypatch.undo()
    for job in shared[:2]:
        assert by_job[job] == study.run_one(*job, mode.duration_s).summary, job


def test_tiny_study_has_the_robustness_set(tiny_study):
    """Every case of the robustness set for each of the mode's controllers, passive on the
    perturbed car; the perturbation is real: a heavier body changes passive's RMS SMA."""
    from validation import realcar

    _, res = tiny_study
    rows = res["robustness"]
    cases = [c.label for c in realcar.ROBUSTNESS]
    assert {(x["controller"], x["case"]) for x in rows} == {(c, k) for c in ("passive", "lqr-ga") for k in cases}
    assert all(x["ok"] for x in rows)
    pas = {x["case"]: x["rms_sma"] for x in rows if x["controller"] == "passive"}
    assert pas["sprung mass +20 %"] != pas["nominal"] != pas["100 km/h"]
    assert {x["speed_kmh"] for x in rows if x["case"] == "100 km/h"} == {100.0}


def test_a_perturbed_run_keeps_the_controller_built_for_the_nominal_car():
    """The controller of a robustness run is the nominal car's: the same design on the
    perturbed car differs from a design rebuilt for it."""
    from validation import realcar

    case = next(c for c in realcar.ROBUSTNESS if c.label == "sprung mass +20 %")
    assert case.car().sprung_mass == pytest.approx(1.2 * named("realistic").sprung_mass)
    row = realcar.perturbed_run("lqg-real", case, "iso:B", 0, 2.0)
    rebuilt = simulate(RunConfig(params=case.car(), road="iso:B", duration_s=2.0, seed=0), "lqg-real").metrics
    assert row["ok"] and row["rms_sma"] != rebuilt.rms_sma
    noisy = next(c for c in realcar.ROBUSTNESS if c.label == "sensor noise × 2")
    assert noisy.sensors().var_sma == pytest.approx(4 * TABLE_3_1.var_sma)
