"""The ride-height sensor preset: a front hub accelerometer and two suspension-deflection
sensors besides Table 3.1's three, measured on both engines and used by every estimator."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from halfcar_mj.errors import InputError
from halfcar_mj.sensors import RIDE_HEIGHT, TABLE_3_1, SensorNoise
from halfcar_mj.telemetry import read_mcap
from validation.experiment import RunConfig, simulate

BASE = RunConfig(road="iso:B", duration_s=10.0, seed=4)


def test_preset_channels_and_variances():
    assert TABLE_3_1.channels == ("unsprung_acc_rear", "pitch_rate", "sma") and not TABLE_3_1.extended
    assert RIDE_HEIGHT.channels[3:] == ("unsprung_acc_front", "susp_defl_front", "susp_defl_rear")
    assert RIDE_HEIGHT.R.shape == (6, 6) and RIDE_HEIGHT.variances[4] == RIDE_HEIGHT.variances[5] == 2.5e-7
    with pytest.raises(InputError, match="sensors"):
        SensorNoise(var_unsprung_acc_rear=0.4, var_pitch_rate=1e-4, var_sma=1e-3, period_s=0.01, var_susp_defl=1e-6)


@pytest.mark.parametrize("engine", ["linear", "mujoco"])
def test_deflection_readings_are_the_true_deflection_plus_the_declared_noise(engine):
    r = simulate(BASE.replace(engine=engine, sensors=RIDE_HEIGHT), "lqr-ga")
    assert r.y_meas.shape == (r.series.t.size, 6)
    for ch, col in ((4, 2), (5, 3)):
        err = r.y_meas[:, ch] - r.series.x[:, col]
        # 1001 samples: the standard deviation's own standard error is ~2.2 %.
        assert abs(np.std(err) / 5e-4 - 1.0) < 0.1 and abs(np.mean(err)) < 1e-4


def test_front_hub_reading_matches_the_linear_model():
    # Near-noiseless sensors, bilateral tire, passive car on a class A road: MuJoCo's front
    # hub accelerometer (specific force minus g) against the linear plant's ẋ5 output,
    # as closely as the rear hub's (Table 3.1's) reading does. Both are 6.1 % NRMSE on
    # MuJoCo 4.2, which integrates the struts' damping explicitly (3.5 % on 4.1, which
    # took it implicitly; docs/versions.md): the hubs' 14 Hz wheel hop is where a 1 ms
    # semi-implicit step errs most. test_the_car_converges_to_the_linear_model_with_rk4
    # shows the gap is the integrator's, not the model's.
    quiet = SensorNoise(var_unsprung_acc_rear=1e-12, var_pitch_rate=1e-12, var_sma=1e-12, period_s=0.01,
                        var_unsprung_acc_front=1e-12, var_susp_defl=1e-12)
    cfg = BASE.replace(road="iso:A", sensors=quiet, tire="linear")
    mj, lin = simulate(cfg, "passive"), simulate(cfg.replace(engine="linear"), "passive")
    def nrmse(ch: int) -> float:
        a, b = mj.y_meas[:, ch], lin.y_meas[:, ch]
        return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))

    assert nrmse(3) < 0.07 and nrmse(3) < 1.2 * nrmse(0)
    assert nrmse(4) < 0.02 and nrmse(5) < 0.02  # the deflections


def test_the_filter_uses_the_deflections():
    # With the deflections measured the estimate of x3, x4 is far better than from
    # Table 3.1's accelerometers and gyro.
    def rmse(sensors):
        r = simulate(BASE.replace(engine="linear", sensors=sensors), "lqr-ga")
        return np.sqrt(np.mean((r.x_hat[:, 2:4] - r.series.x[:, 2:4]) ** 2, axis=0))

    assert np.all(rmse(RIDE_HEIGHT) < 0.5 * rmse(TABLE_3_1))


def test_the_preset_is_refused_with_the_imperfect_sensor_chain():
    with pytest.raises(InputError, match="sensors"):
        simulate(BASE.replace(params="realistic", sensors=RIDE_HEIGHT, duration_s=1.0), "lqr-ga")


def test_cli_ride_height_run_logs_six_channels(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "validation", "simulate", "--out", str(out), "--controller", "smc", "--road", "iso:B",
           "--duration", "1", "--sensors", "ride_height"]
    subprocess.run(cmd, check=True, capture_output=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sensors"] == "ride_height"
    log = read_mcap(out / "run.mcap")
    ch = log.channels["/sensors"]
    assert {"acc_unsprung_front", "susp_defl_front", "susp_defl_rear"} <= set(ch)
    assert ch["susp_defl_rear"].size == 101 and np.all(np.isfinite(ch["susp_defl_rear"]))


def test_the_car_converges_to_the_linear_model_with_rk4():
    # The same run integrated by RK4 at the same 1 ms step: the MuJoCo car's readings
    # and deflections close on the linear plant's (SMA 1.6-2 % -> 0.04 %, deflections
    # 1.9 % -> 0.01 %, hubs 6 % -> 2.8 %), so the MuJoCo car is the linear model where
    # the linear model holds and what remains at 1 ms is the integrator's error.
    import mujoco

    from validation.experiment import prepare

    quiet = SensorNoise(var_unsprung_acc_rear=1e-12, var_pitch_rate=1e-12, var_sma=1e-12, period_s=0.01,
                        var_unsprung_acc_front=1e-12, var_susp_defl=1e-12)
    cfg = BASE.replace(road="iso:A", sensors=quiet, tire="linear", duration_s=5.0)
    run = prepare(cfg, "passive")
    run.car.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mj, lin = run.run(), simulate(cfg.replace(engine="linear"), "passive")

    def nrmse(ch: int) -> float:
        a, b = mj.y_meas[:, ch], lin.y_meas[:, ch]
        return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))

    assert nrmse(2) < 0.002 and nrmse(1) < 0.002  # SMA, pitch rate
    assert nrmse(4) < 0.001 and nrmse(5) < 0.001  # the deflections
    assert nrmse(0) < 0.04 and nrmse(3) < 0.04  # the hubs
