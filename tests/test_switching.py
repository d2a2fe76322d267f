"""H∞ gain switching by the real-time SMA spectrum (Sections 5.3, 6.3, 7.2.2)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from halfcar_mj import road
from halfcar_mj.errors import InputError
from halfcar_mj.sensors import TABLE_3_1
from linear_design import analysis, controllers, kalman, switching, thesis
from linear_design.engine import run_sampled
from linear_design.plant import plant

V = 40 / 3.6
FS = 100.0
CFG = switching.StftConfig()


def test_default_analyser_settings():
    assert CFG.window_len == 128 and CFG.hop == 10 and CFG.window == "hamming"
    assert CFG.resolution_hz == pytest.approx(0.78125) and CFG.bin_hz == pytest.approx(0.1953125)
    assert CFG.window_s == pytest.approx(1.28)


@pytest.mark.parametrize("f0", [1.0, 2.0, 6.0, 12.3])
def test_dominant_frequency_of_a_sine_within_half_a_bin(f0):
    # A 0.5 offset and a weaker 0.2 Hz drift must not win (mean removal, 0.5 Hz cut).
    t = np.arange(CFG.window_len) / FS
    x = np.sin(2 * np.pi * f0 * t + 0.3) + 0.5 + 0.3 * np.sin(2 * np.pi * 0.2 * t)
    f = switching.dominant_frequency(x, CFG)
    # Peak of the Hamming main lobe is at the grid point nearest f0 (symmetric lobe),
    # so the error is at most half the 0.195 Hz zero-padded bin spacing.
    assert abs(f - f0) <= CFG.bin_hz / 2 + 1e-12


def test_spectrum_equals_scipy_short_time_fft():
    if not hasattr(scipy.signal, "ShortTimeFFT"):  # scipy >= 1.12
        pytest.skip("scipy.signal.ShortTimeFFT not available")
    x = np.random.default_rng(1).normal(size=1000)
    sft = scipy.signal.ShortTimeFFT(CFG.window_array(), hop=CFG.hop, fs=FS, mfft=CFG.nfft)
    Sx = sft.stft_detrend(x, "constant")  # mean removed per segment, before windowing
    for p in (10, 20, 50):
        start = p * CFG.hop - sft.m_num_mid  # slice p is centred on sample p·hop
        _, mag = switching.spectrum_magnitude(x[start:start + CFG.window_len], CFG)
        assert np.allclose(mag, np.abs(Sx[:, p - sft.p_min]), rtol=0, atol=1e-12 * mag.max())


def test_streaming_equals_offline_track():
    # An offset of 3 (an accelerometer bias) must be removed on both paths.
    x = np.random.default_rng(2).normal(size=700) + np.sin(2 * np.pi * 4 * np.arange(700) / FS) + 3.0
    stream = switching.StreamingSpectrum(CFG)
    got = [(i / FS, f) for i, s in enumerate(x) if (f := stream.push(s)) is not None]
    t_end, dom = switching.dominant_frequency_track(x, CFG)
    assert len(got) == len(t_end) == (700 - 128) // 10 + 1
    assert np.allclose([g[0] for g in got], t_end) and np.array_equal([g[1] for g in got], dom)
    # The last window ends at sample 697; the stream's spectrum is that window's.
    _, mag = switching.spectrum_magnitude(x[570:698], CFG)
    assert np.allclose(stream.magnitude, mag, rtol=0, atol=1e-12 * mag.max())
    # ... and does not see the offset at all (mean removed before windowing).
    _, mag0 = switching.spectrum_magnitude(x[570:698] - 3.0, CFG)
    assert np.allclose(mag, mag0, rtol=0, atol=1e-12 * mag.max())


def _feed(ctrl, sma):
    ctrl.reset()
    for k, s in enumerate(sma):
        ctrl.tick(k / FS, np.array([0.0, 0.0, s]), np.zeros(8))


def _switcher(**kw):
    return switching.GainSwitching(thesis.gain("hinf-k1"), thesis.gain("hinf-k2"), None,
                                   force_limit_per_motor=2150.0, **kw)


def test_switches_from_k1_to_k2_when_the_road_goes_from_2_to_6_hz():
    t = np.arange(1000) / FS
    sma = np.where(t < 5.0, np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 6 * t))
    c = _switcher()
    _feed(c, sma)
    # K1 before the first full window (127 ticks) and during the 2 Hz part.
    assert set(c.gain_log[:127]) == {"K1"} and np.all(np.isnan(c.dominant_log[:127]))
    assert len(c.events) == 1
    ev = c.events[0]
    assert ev["event"] == "gain_switch" and ev["from"] == "K1" and ev["to"] == "K2"
    # 6 Hz dominates once it fills about half the Hamming-weighted window: within one
    # window length (1.28 s) after the change.
    assert 5.0 < ev["t"] <= 5.0 + CFG.window_s
    # At the switch the window is part 2 Hz, part 6 Hz: the shorter 6 Hz burst has a
    # wider lobe, so its peak is within one resolution (0.78 Hz) of 6 Hz; once the
    # window is all 6 Hz, within half a bin.
    assert abs(ev["dominant_hz"] - 6.0) <= CFG.resolution_hz
    assert abs(c.dominant_log[-1] - 6.0) <= CFG.bin_hz / 2
    assert c.active_gain == "K2" and c.gain_log[-1] == "K2"
    k_sw = int(round(ev["t"] * FS))
    assert c.gain_log[k_sw - 1] == "K1" and c.gain_log[k_sw] == "K2"


def test_dwell_limits_switching_on_a_quickly_alternating_signal():
    # 2 Hz and 6 Hz alternate every 0.8 s: the dominant frequency flips about as often.
    t = np.arange(3000) / FS
    sma = np.where((t // 0.8) % 2 == 0, np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 6 * t))
    free = _switcher(dwell_s=0.0)
    _feed(free, sma)
    held = _switcher(dwell_s=2.0)
    _feed(held, sma)
    times = np.array([e["t"] for e in held.events])
    assert len(free.events) > len(held.events) >= 2
    assert np.min(np.diff(times)) >= 2.0 - 1e-9
    # At most one switch per dwell after the first window is available.
    assert len(held.events) <= int((t[-1] - (CFG.window_len - 1) / FS) // 2.0) + 1
    # Events alternate and match the telemetry.
    assert all(a["to"] == b["from"] for a, b in zip(held.events, held.events[1:]))


def test_hysteresis_keeps_k1_near_the_threshold():
    t = np.arange(400) / FS
    sma = np.sin(2 * np.pi * 3.1 * t)  # dominant bin 3.125 Hz
    plain = _switcher()
    _feed(plain, sma)
    assert [e["to"] for e in plain.events] == ["K2"]
    hyst = _switcher(hysteresis_hz=0.5)  # K2 only from 3.25 Hz
    _feed(hyst, sma)
    assert hyst.events == [] and hyst.active_gain == "K1"


def test_tick_rate_must_match_the_analyser():
    c = _switcher()
    c.reset()
    c.tick(0.0, np.zeros(3), np.zeros(8))
    with pytest.raises(InputError, match="control_dt"):
        c.tick(0.02, np.zeros(3), np.zeros(8))


def test_applied_force_matches_state_feedback():
    sf = controllers.StateFeedback(K=np.zeros(8), estimator=None, force_limit_per_motor=2150.0)
    c = _switcher()
    for u in (-1e5, -4300.0, -1.0, 0.0, 4299.9, 4300.0, 7e3):
        assert c.applied(u) == sf.applied(u)


def test_switching_runs_on_the_linear_engine(code_params):
    P = plant(code_params, speed_mps=V, coupling="thesis", active=True)
    x, h = road.profile("iso:C", road.required_length(8.0, V, code_params.wheelbase), 0.05, 0)
    t = np.arange(8001) * 0.001
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=code_params.wheelbase)
    c = switching.GainSwitching(thesis.gain("hinf-k1"), thesis.gain("hinf-k2"),
                                kalman.KalmanEstimator(kalman.design(P, dt=0.01)),
                                force_limit_per_motor=code_params.motor_force_max)
    s, y = run_sampled(P, t, z0f, z0r, c, rng=np.random.default_rng(0), noise=TABLE_3_1, control_dt=0.01,
                       force_limit_per_motor=code_params.motor_force_max, tire_static=code_params.static_axle_load())
    assert np.all(np.isfinite(s.x)) and np.max(np.abs(s.u)) <= 2 * code_params.motor_force_max + 1e-9
    assert len(c.gain_log) == len(s.t)
    # Every logged switch is where the gain in use changes, and nowhere else.
    changes = [k for k in range(1, len(c.gain_log)) if c.gain_log[k] != c.gain_log[k - 1]]
    assert changes == [int(round(e["t"] / 0.01)) for e in c.events]
    # The analyser saw the measured SMA: its dominant frequency is that of y[:, 2].
    _, dom = switching.dominant_frequency_track(y[:, 2], CFG)
    assert np.array_equal(np.asarray(c.dominant_log)[127::10], dom)


def test_crossover_of_the_thesis_gains_under_class_f(code_params):
    P = plant(code_params, speed_mps=V, coupling="thesis", active=True)
    K1, K2 = thesis.gain("hinf-k1"), thesis.gain("hinf-k2")
    spec_f = road.parse_spec("iso:F").iso_spectrum()
    cross = switching.crossover_frequency(P, K1, K2, spec_f)
    up = [c.freq_hz for c in cross if c.k2_better_above]
    assert up, "K2 never becomes better than K1 in 0.5-20 Hz"
    f_x = up[0]
    # Computed: f_x ≈ 2.90 Hz (first crossing where K2 becomes better), then further
    # crossings near 6.0/6.4, 9.8-10.4, 13.9, 19.8 Hz from the delay notches. The thesis
    # reads 4 Hz (Section 5.3, Figure 5.5) and 4.5 Hz / 3 Hz (Section 7.2.2).
    assert 0.5 < f_x < 20.0 and np.isfinite(f_x)
    # The crossing is real: K1 lower just below, K2 lower just above.
    below, above = np.array([f_x - 0.02]), np.array([f_x + 0.02])
    psd = lambda K, f: analysis.output_psd(P, "sma", f, spec_f, K=K)[0]  # noqa: E731
    assert psd(K1, below) < psd(K2, below) and psd(K2, above) < psd(K1, above)
    # The spectrum multiplies both PSDs: the crossings do not depend on the class.
    cross_c = switching.crossover_frequency(P, K1, K2, road.parse_spec("iso:C").iso_spectrum())
    assert np.allclose([c.freq_hz for c in cross_c], [c.freq_hz for c in cross], rtol=1e-8)
    # Directions alternate along the axis.
    dirs = [c.k2_better_above for c in cross]
    assert all(a != b for a, b in zip(dirs, dirs[1:]))


def test_crossover_rejects_an_unstable_gain(code_params):
    P = plant(code_params, speed_mps=V, coupling="thesis", active=True)
    with pytest.raises(InputError, match="K2"):
        switching.crossover_frequency(P, thesis.gain("hinf-k1"), -thesis.gain("hinf-k2"),
                                      road.parse_spec("iso:F").iso_spectrum())


def test_bad_configuration_is_an_input_error():
    with pytest.raises(InputError, match="nfft"):
        switching.StftConfig(nfft=64)
    with pytest.raises(InputError, match="window"):
        switching.StftConfig(window="no-such-window")
    with pytest.raises(InputError, match="K1"):
        switching.GainSwitching(np.zeros(7), np.zeros(8), None, force_limit_per_motor=2150.0)
