"""LQR tuned on MuJoCo: small-budget run works; the committed design re-checks on MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest

import engine_drift
from halfcar_mj.params import named
from linear_design.controllers import DESIGNS_DIR, load_design
from validation.nonlinear_tuning import MujocoFitness, tune_on_mujoco


def test_committed_mujoco_tuned_design_meets_its_limits_on_mujoco():
    d = load_design(DESIGNS_DIR / "lqr-ga-mujoco.json")
    s = d["solver"]
    margin = s.get("travel_margin", 0.0)
    args = dict(road_spec=s["road"], seeds=s["seeds"], duration_s=s["duration_s"])
    fit = MujocoFitness(named(d["params"]), travel_margin=margin, **args)
    f, figs = fit(np.asarray(d["log10_Q"])[None])
    # Deterministic runs: the recorded figures are reproduced (exactly under the versions
    # that recorded them, tests/engine_drift.py), and the design's limits hold.
    tol = engine_drift.rtol(d.get("versions"))
    assert figs[0]["rms_sma"] == pytest.approx(d["rms_sma_mujoco"], rel=tol, abs=0)
    peak = engine_drift.rtol(d.get("versions"), peak=True)
    for key in ("max_travel", "max_pitch_rate"):
        assert figs[0][key] == pytest.approx(d["figures_mujoco"][key], rel=peak, abs=0)
    lim = d["constraints"]["limits"]
    assert figs[0]["max_travel"] <= lim["susp_defl_and_wheel_travel_peak"]
    assert figs[0]["max_pitch_rate"] <= lim["pitch_rate_peak"]
    # The fitness is the mean RMS SMA plus a penalty for travel beyond the GA's margin
    # (>= 1e3): a margin its runs keep costs nothing, one they miss is a penalty.
    kept = figs[0]["max_travel"] <= 0.05 * (1.0 - margin)
    assert (f[0] < 1e3) == kept
    tight = MujocoFitness(named(d["params"]), travel_margin=1.0 - figs[0]["max_travel"] / 0.05 + 0.01, **args)
    assert tight(np.asarray(d["log10_Q"])[None])[0][0] >= 1e3


def test_small_budget_mujoco_ga_runs():
    r = tune_on_mujoco(named("thesis_code"), population=6, generations=2, duration_s=2.0, seeds=(0,), progress=False)
    assert np.isfinite(r["fitness"]) and r["K"].shape == (8,)
    assert len(r["history"]) == 2 and r["history"][-1] <= r["history"][0]  # elitism: never worse
