"""The whole comfort trade-off of a run, each metric against an independent computation.

Pitch acceleration against the logged pitch rate; seat and body-point accelerations
(MuJoCo site accelerometers) against heave and pitch; the W_e weighting against its
closed form; the vibration total value, tire loads, travel used and actuator power
against their definitions applied to the logged series; and the same numbers whether a
run is handed on in blocks or whole.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from halfcar_mj import comfort
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj import metrics as metrics_module
from halfcar_mj.metrics import MetricsAccumulator, summarize
from halfcar_mj.params import named
from halfcar_mj.runio import BODY_COLUMNS
from validation.experiment import RunConfig, simulate

P = named("thesis_code")


@pytest.fixture(scope="module")
def runs():
    out = {}
    for engine in ("mujoco", "linear"):
        for c in ("passive", "lqr-ga"):
            out[engine, c] = simulate(RunConfig(road="iso:B", duration_s=10.0, seed=4, engine=engine), c)
    return out


def test_every_engine_logs_the_body_columns(runs):
    for r in runs.values():
        assert set(BODY_COLUMNS) <= set(r.series.extra)
        assert all(np.all(np.isfinite(r.series.extra[k])) for k in BODY_COLUMNS)


def test_pitch_acceleration_integrates_to_the_logged_pitch_rate(runs):
    """Passive (no force steps at the ticks): the trapezoid of θ̈ reproduces θ̇ within 2 %."""
    for engine in ("mujoco", "linear"):
        s = runs[engine, "passive"].series
        dt = 1.0 / s.fs_hz
        acc = s.extra["pitch_acc"]
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dt)])
        rate = s.x[:, 6] - s.x[0, 6]
        err = np.sqrt(np.mean((integral - rate) ** 2)) / np.sqrt(np.mean(s.x[:, 6] ** 2))
        assert err < 0.02, (engine, err)


def test_seat_and_body_accelerations_are_heave_and_pitch(runs):
    """MuJoCo's site accelerometers against z̈_s − x_p·θ̈ (first order in θ), within 0.5 % of RMS."""
    for c in ("passive", "lqr-ga"):
        s = runs["mujoco", c].series
        for key, x_p in (("acc_driver_seat", P.driver_seat_x), ("acc_rear_seat", P.rear_seat_x),
                         ("acc_front_body", P.a), ("acc_rear_body", -P.b)):
            formula = s.sma - x_p * s.extra["pitch_acc"]
            err = np.sqrt(np.mean((s.extra[key] - formula) ** 2)) / np.sqrt(np.mean(formula ** 2))
            assert err < 0.005, (c, key, err)


def test_engines_agree_on_pitch_acceleration_at_small_amplitude(runs):
    """The multibody sensor and the linear plant's output, same road and seed: within 3 % RMS."""
    a = runs["mujoco", "passive"].metrics.rms_pitch_acc
    b = runs["linear", "passive"].metrics.rms_pitch_acc
    assert a == pytest.approx(b, rel=0.03)


def test_we_weighting_closed_form():
    # |W_e| = |H_h||H_l||H_t| with f1 0.4, f2 100, f3 = f4 = 1 Hz, Q4 0.63 (ISO 2631-1 Table A.2).
    def h(f):
        s = 2j * math.pi * f
        w1, w2, w4 = 2 * math.pi * 0.4, 2 * math.pi * 100.0, 2 * math.pi * 1.0
        hh = s * s / (s * s + math.sqrt(2) * w1 * s + w1 * w1)
        hl = w2 * w2 / (s * s + math.sqrt(2) * w2 * s + w2 * w2)
        ht = (1 + s / w4) / (1 + s / (0.63 * w4) + (s / w4) ** 2)
        return abs(hh * hl * ht)

    f = np.array([0.2, 0.5, 1.0, 2.0, 5.0, 20.0])
    assert np.allclose(comfort.we_magnitude(f), [h(x) for x in f], rtol=1e-12)
    # A pure tone: the weighted RMS is the tone's RMS times |W_e| at its frequency.
    fs, f0 = 100.0, 2.0
    t = np.arange(0, 100.0, 1 / fs)
    tone = np.sin(2 * np.pi * f0 * t)
    assert comfort.weighted_rms(tone, fs, weighting="e") == pytest.approx(h(f0) / math.sqrt(2), rel=1e-3)


def test_metric_definitions_on_the_logged_series(runs):
    for (engine, c), r in runs.items():
        s, m = r.series, r.metrics
        fs = s.fs_hz
        assert m.rms_pitch_acc == pytest.approx(np.sqrt(np.mean(s.extra["pitch_acc"] ** 2)), rel=1e-12)
        assert m.rms_acc_driver_seat_wk == pytest.approx(comfort.weighted_rms(s.extra["acc_driver_seat"], fs), rel=1e-12)
        we = comfort.weighted_rms(s.extra["pitch_acc"], fs, weighting="e")
        assert m.vibration_total_value == pytest.approx(math.hypot(m.rms_acc_driver_seat_wk, 0.40 * we), rel=1e-12)
        assert m.vdv_driver_seat == pytest.approx(float(np.sum(comfort.wk_filter(s.extra["acc_driver_seat"], fs) ** 4)
                                                        / fs) ** 0.25, rel=1e-12)
        static = P.static_axle_load()
        for axle, col, f0 in (("front", s.tire_force_front, static[0]), ("rear", s.tire_force_rear, static[1])):
            assert getattr(m, f"rms_tire_load_ratio_{axle}") == pytest.approx(
                np.sqrt(np.mean(((col - f0) / f0) ** 2)), rel=1e-12)
        assert m.travel_used == pytest.approx(m.max_travel / THESIS_LIMITS.travel_m, rel=1e-15)
        power = s.u * s.extra["strut_vel_rear"]
        assert m.mean_actuator_power == pytest.approx(np.mean(power), rel=1e-9, abs=1e-9)
        assert m.max_actuator_power == pytest.approx(np.max(np.abs(power)), rel=1e-12)
        if c == "passive":
            assert m.mean_actuator_power == 0.0


def test_strut_rate_is_the_deflections_derivative(runs):
    """Actuator power uses the strut's rate of extension: −dx4/dt of the logged deflection."""
    for engine in ("mujoco", "linear"):
        s = runs[engine, "passive"].series
        rate = -np.gradient(s.x[:, 3], 1.0 / s.fs_hz)
        v = s.extra["strut_vel_rear"]
        assert np.corrcoef(rate, v)[0, 1] > 0.97
        assert np.sqrt(np.mean(rate ** 2)) == pytest.approx(np.sqrt(np.mean(v ** 2)), rel=0.1)


def test_metrics_streamed_in_blocks_equal_the_whole(runs):
    s = runs["mujoco", "lqr-ga"].series
    whole = summarize(s, P).to_dict()
    acc = MetricsAccumulator(P, len(s), bilateral_tire=s.bilateral_tire)
    for k0 in range(0, len(s), 1000):
        acc.add(s.slice(k0, min(len(s), k0 + 1000)))
    assert acc.metrics(s.fs_hz).to_dict() == whole


def test_long_runs_keep_their_columns_on_disk_with_the_same_numbers(runs, monkeypatch):
    # A record longer than SPILL_TICKS keeps its full-record columns in a temporary file
    # (memory that does not grow with the run's length); the numbers are the
    # in-memory ones, bit for bit.
    s = runs["mujoco", "lqr-ga"].series
    whole = summarize(s, P).to_dict()
    monkeypatch.setattr(metrics_module, "SPILL_TICKS", 10)
    acc = MetricsAccumulator(P, len(s), bilateral_tire=s.bilateral_tire)
    assert acc.cols.file is not None and acc.cols.mem is None
    for k0 in range(0, len(s), 1000):  # the loop's blocks
        acc.add(s.slice(k0, min(len(s), k0 + 1000)))
    assert acc.metrics(s.fs_hz).to_dict() == whole
    assert acc.cols.file.closed
