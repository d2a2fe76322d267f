"""Tests of halfcar_mj.comfort: ISO 2631-1 W_k weighting, measures, boundaries, PSDs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from halfcar_mj import comfort
from halfcar_mj.errors import InputError

FS = 100.0  # Hz, the controller rate (Table 3.1: every 10 ms)


def _sine(amplitude: float, freq_hz: float, duration_s: float, fs_hz: float = FS) -> np.ndarray:
    t = np.arange(round(duration_s * fs_hz)) / fs_hz
    return amplitude * np.sin(2.0 * math.pi * freq_hz * t)


def _amplitude(x: np.ndarray) -> float:
    # For a sampled sine over a whole number of periods (and below Nyquist) the mean of
    # sin² is exactly 1/2, so amplitude = √2 · RMS without fitting.
    return math.sqrt(2.0 * np.mean(x * x))


# --- the W_k weighting ------------------------------------------------------------------


# ISO 2631-1:1997 Table 3 W_k factors, bands 0.5-80 Hz (the band ISO 2631-1 uses for
# health, comfort and perception). Tolerance 1 %: the table prints 3 significant
# figures (rounding <= 0.38 %, at 0.132) and the weighting reproduces it to 0.28 %.
IN_BAND = sorted(f for f in comfort.ISO2631_WK_TABLE if 0.5 <= f <= 80.0)


def test_in_band_table_has_all_23_bands():
    # 0.5 ... 80 Hz in one-third octaves is 23 bands (ISO 2631-1 Table 3).
    assert len(IN_BAND) == 23


@pytest.mark.parametrize("freq_hz", IN_BAND)
def test_wk_magnitude_matches_iso_table_in_band(freq_hz):
    expected = comfort.ISO2631_WK_TABLE[freq_hz]
    assert comfort.wk_magnitude(freq_hz) == pytest.approx(expected, rel=0.01)


def test_wk_magnitude_matches_whole_iso_table():
    # All 37 bands 0.1-400 Hz of ISO 2631-1 Table 3, same 1 % tolerance as above: this
    # also pins the band-limiting factors H_h (0.4 Hz) and H_l (100 Hz).
    f = np.array(sorted(comfort.ISO2631_WK_TABLE))
    expected = np.array([comfort.ISO2631_WK_TABLE[k] for k in f])
    np.testing.assert_allclose(comfort.wk_magnitude(f), expected, rtol=0.01)


def test_wk_magnitude_shape_and_limits():
    f = np.array([[0.0, 1.0], [5.0, 50.0]])
    w = comfort.wk_magnitude(f)
    assert w.shape == (2, 2)
    assert w[0, 0] == 0.0  # H_h has s² in its numerator: no response to a constant
    # |W| is even in f: a real filter.
    assert comfort.wk_magnitude(-5.0) == pytest.approx(comfort.wk_magnitude(5.0), rel=1e-14)


def test_transfer_function_equals_factored_magnitude():
    # The expanded polynomials (wk_coefficients, control.TransferFunction) must be the
    # same function as the factor-by-factor evaluation; 1e-9 relative allows for the
    # rounding of degree-8 polynomials whose coefficients span 12 decades.
    num, den = comfort.wk_coefficients()
    assert (num.size, den.size) == (6, 9)  # degree 5 over degree 8 (Eq 4.1-4.5)
    assert num[-2:].tolist() == [0.0, 0.0]  # the s² of the high pass
    f = np.geomspace(0.1, 400.0, 50)
    s = 2j * math.pi * f
    np.testing.assert_allclose(np.abs(np.polyval(num, s) / np.polyval(den, s)), comfort.wk_magnitude(f), rtol=1e-9)
    tf = comfort.wk_transfer_function()
    np.testing.assert_allclose(np.abs(tf(s)), comfort.wk_magnitude(f), rtol=1e-9)


# --- the digital filter -----------------------------------------------------------------


def test_bilinear_frequency_response_error_at_100hz():
    # The error documented in wk_filter: 0.46 % on 0.5-10 Hz, 8.2 % on 0.5-20 Hz at
    # fs = 100 Hz. Bounds 0.5 % and 8.5 % leave margin for the grid only; a design
    # change that worsens the in-band error trips them.
    f = np.geomspace(0.5, 20.0, 2000)
    _, h = scipy.signal.sosfreqz(comfort.wk_sos(FS), worN=f, fs=FS)
    err = np.abs(np.abs(h) / comfort.wk_magnitude(f) - 1.0)
    assert err[f <= 10.0].max() < 0.005
    assert err.max() < 0.085


def test_bilinear_keeps_low_pass_only_well_below_nyquist():
    # H_l (100 Hz) is dropped for fs/2 <= 2·f2: 3 sections at 100 and 400 Hz, 4 at 1 kHz.
    assert comfort.wk_sos(100.0).shape == (3, 6)
    assert comfort.wk_sos(400.0).shape == (3, 6)
    assert comfort.wk_sos(1000.0).shape == (4, 6)
    # At 1 kHz the digital filter follows ISO 2631-1 Table 3 on all of 0.5-80 Hz:
    # measured worst 1.4 % (80 Hz) against |W_k|; 2 % bound adds the table's <= 0.3 %.
    f = np.array(IN_BAND)
    _, h = scipy.signal.sosfreqz(comfort.wk_sos(1000.0), worN=f, fs=1000.0)
    expected = np.array([comfort.ISO2631_WK_TABLE[k] for k in IN_BAND])
    np.testing.assert_allclose(np.abs(h), expected, rtol=0.02)


# Measured |H_d|/|W_k| - 1 at fs = 100 Hz: 1 Hz -0.39 %, 2 Hz -0.46 %, 4 Hz -0.03 %,
# 8 Hz +0.27 %, 16 Hz -2.8 %. Tolerances: 0.6 % up to 8 Hz, 3.5 % at 16 Hz.
BILINEAR_TOL = {1.0: 0.006, 2.0: 0.006, 4.0: 0.006, 8.0: 0.006, 16.0: 0.035}


@pytest.mark.parametrize("freq_hz", sorted(BILINEAR_TOL))
def test_bilinear_steady_state_sine_amplitude(freq_hz):
    x = _sine(1.0, freq_hz, 20.0)
    y = comfort.wk_filter(x, FS, method="bilinear")
    assert y.shape == x.shape
    # Last 10 s only: the slowest transient (0.4 Hz high pass, ζ = 0.71) decays as
    # exp(-1.78 t), i.e. to 2e-8 after 10 s.
    amp = _amplitude(y[-1000:])
    # The time-domain run must equal the filter's own frequency response (1e-6: the
    # remaining transient), and that lies within the documented design error of |W_k|.
    _, h = scipy.signal.sosfreqz(comfort.wk_sos(FS), worN=[freq_hz], fs=FS)
    assert amp == pytest.approx(abs(h[0]), rel=1e-6)
    assert amp == pytest.approx(comfort.wk_magnitude(freq_hz), rel=BILINEAR_TOL[freq_hz])


def test_bilinear_is_causal():
    # An impulse at sample 500 leaves samples before it untouched (exactly 0).
    x = np.zeros(1000)
    x[500] = 1.0
    y = comfort.wk_filter(x, FS)
    assert np.all(y[:500] == 0.0)
    assert y[500] != 0.0


@pytest.mark.parametrize("freq_hz", [1.0, 2.0, 4.0, 8.0, 16.0, 40.0])
def test_fft_sine_amplitude_is_exact(freq_hz):
    # 20 s at 100 Hz puts every test frequency on an FFT bin, so the zero-phase weighting
    # multiplies that one bin by |W_k(f)|: exact up to FFT rounding (1e-9).
    x = _sine(1.0, freq_hz, 20.0)
    y = comfort.wk_filter(x, FS, method="fft")
    assert _amplitude(y) == pytest.approx(comfort.wk_magnitude(freq_hz), rel=1e-9)
    # Zero phase: the output is the input scaled, sample by sample.
    np.testing.assert_allclose(y, comfort.wk_magnitude(freq_hz) * x, atol=1e-9)


def test_filter_works_along_last_axis():
    x = np.stack([_sine(1.0, 2.0, 10.0), _sine(0.5, 8.0, 10.0)])
    for method in ("bilinear", "fft"):
        y = comfort.wk_filter(x, FS, method=method)
        assert y.shape == x.shape
        np.testing.assert_allclose(y[1], comfort.wk_filter(x[1], FS, method=method), rtol=0, atol=1e-12)


@pytest.mark.parametrize("freq_hz", [1.0, 4.0, 6.3, 12.5])
def test_weighted_rms_of_sine(freq_hz):
    # a_w of A sin(2πft) is A/√2 · |W_k(f)| (Eq 4.6 on the weighted sine).
    amplitude = 0.8
    x = _sine(amplitude, freq_hz, 20.0)
    expected = amplitude / math.sqrt(2.0) * comfort.wk_magnitude(freq_hz)
    # fft: f on a bin -> exact (1e-9).
    assert comfort.weighted_rms(x, FS) == pytest.approx(expected, rel=1e-9)
    # bilinear over the whole record, start transient included: within 1 % (design error
    # <= 0.46 % below 10 Hz, 0.6 % at 12.5 Hz, plus <0.3 % from the first second).
    got = comfort.weighted_rms(x, FS, method="bilinear")
    assert got == pytest.approx(expected, rel=0.01)
    # weighted=True skips the filter.
    assert comfort.weighted_rms(x, FS, weighted=True) == pytest.approx(amplitude / math.sqrt(2.0), rel=1e-12)


def test_weighted_rms_of_two_channels():
    x = np.stack([_sine(1.0, 4.0, 20.0), _sine(2.0, 4.0, 20.0)])
    r = comfort.weighted_rms(x, FS)
    assert r.shape == (2,)
    assert r[1] == pytest.approx(2.0 * r[0], rel=1e-12)  # linear in the amplitude


# --- VDV and crest factor ---------------------------------------------------------------


def test_vdv_of_weighted_sine_matches_analytic():
    # ISO 2631-1 §6.3.2: VDV = (∫ a_w⁴ dt)^(1/4); for A sin over T whole periods
    # ∫ = (3/8) A⁴ T. With more than 4 samples per period the discrete mean of sin⁴ is
    # exactly 3/8, so only rounding remains (1e-12).
    amplitude, duration = 0.7, 10.0
    x = _sine(amplitude, 2.0, duration)
    expected = (3.0 / 8.0 * amplitude**4 * duration) ** 0.25
    assert comfort.vdv(x, FS, weighted=True) == pytest.approx(expected, rel=1e-12)


def test_vdv_filters_when_not_weighted():
    x = _sine(1.0, 5.0, 10.0)
    aw = comfort.wk_filter(x, FS)
    assert comfort.vdv(x, FS) == pytest.approx(comfort.vdv(aw, FS, weighted=True), rel=1e-12)
    # And the weighting matters: |W_k(5 Hz)| = 1.04 != 1.
    assert comfort.vdv(x, FS) != pytest.approx(comfort.vdv(x, FS, weighted=True), rel=0.01)


def test_crest_factor_of_sine_is_sqrt2():
    # ISO 2631-1 §6.2.1: peak / RMS. A 1 Hz sine at 100 Hz has samples on its peaks
    # (t = 0.25 s) and an exact RMS of A/√2 over whole periods: √2 to rounding.
    x = _sine(0.3, 1.0, 10.0)
    assert comfort.crest_factor(x, FS, weighted=True) == pytest.approx(math.sqrt(2.0), rel=1e-12)


def test_crest_factor_of_zero_signal_raises():
    with pytest.raises(InputError):
        comfort.crest_factor(np.zeros(100), FS, weighted=True)


# --- comfort boundaries (thesis Tables 4.2, 4.3) ----------------------------------------

# Thesis Table 4.2 (ISO 2631-1:1985), RMS in m/s² at 1, 4, 8, 80 Hz, typed from the table.
TABLE_4_2 = {
    "1min": (1.778, 0.889, 0.889, 8.89),
    "16min": (1.349, 0.673, 0.673, 6.73),
    "25min": (1.127, 0.571, 0.571, 5.71),
    "1h": (0.749, 0.375, 0.375, 3.75),
    "2.5h": (0.444, 0.225, 0.225, 2.25),
    "4h": (0.337, 0.168, 0.168, 1.68),
    "8h": (0.2, 0.1, 0.1, 1.0),
}
# Thesis Table 4.3 (ISO 2631-1:1985), PSD in (m/s²)²/Hz.
TABLE_4_3 = {
    "1h": (2.42, 0.152, 0.076, 0.757),
    "4h": (0.489, 0.031, 0.015, 0.153),
    "8h": (0.173, 0.011, 0.005, 0.054),
}
NODES = (1.0, 4.0, 8.0, 80.0)


@pytest.mark.parametrize("exposure", sorted(TABLE_4_2))
def test_rms_boundary_nodes_exact(exposure):
    got = comfort.comfort_rms_boundary(np.array(NODES), exposure)
    assert got.tolist() == list(TABLE_4_2[exposure])  # exact equality, not approx


@pytest.mark.parametrize("exposure", sorted(TABLE_4_3))
def test_psd_boundary_nodes_exact(exposure):
    got = comfort.comfort_psd_boundary(np.array(NODES), exposure)
    assert got.tolist() == list(TABLE_4_3[exposure])


def test_boundary_log_log_interpolation():
    # Linear on log-log axes: at the geometric mean of two nodes the value is the
    # geometric mean of theirs. 2 Hz = sqrt(1·4), sqrt(8·80) = 25.3 Hz. 1e-12: rounding.
    v = TABLE_4_2["1h"]
    assert comfort.comfort_rms_boundary(2.0, "1h") == pytest.approx(math.sqrt(v[0] * v[1]), rel=1e-12)
    assert comfort.comfort_rms_boundary(math.sqrt(640.0), "1h") == pytest.approx(math.sqrt(v[2] * v[3]), rel=1e-12)
    p = TABLE_4_3["4h"]
    assert comfort.comfort_psd_boundary(2.0, "4h") == pytest.approx(math.sqrt(p[0] * p[1]), rel=1e-12)
    # Off the midpoint: the 8 h RMS line goes 0.1 -> 1.0 over 8 -> 80 Hz, slope exactly 1,
    # so at 20 Hz it is 0.1 · 20/8 = 0.25 m/s²; flat at 0.1 between 4 and 8 Hz.
    assert comfort.comfort_rms_boundary(20.0, "8h") == pytest.approx(0.25, rel=1e-12)
    assert comfort.comfort_rms_boundary(5.5, "8h") == pytest.approx(0.1, rel=1e-12)
    # Not linear in f: a linear interpolation at 2 Hz would give 0.749 - (0.374/3).
    assert comfort.comfort_rms_boundary(2.0, "1h") != pytest.approx(0.749 - 0.374 / 3.0, rel=1e-3)


def test_boundary_nan_outside_1_to_80_hz():
    f = np.array([0.5, 0.999, 80.001, 100.0])
    assert np.all(np.isnan(comfort.comfort_rms_boundary(f, "4h")))
    assert np.all(np.isnan(comfort.comfort_psd_boundary(f, "4h")))


@pytest.mark.parametrize("exposure", ["3h", "8 hours", "", 8])
def test_unknown_rms_exposure_raises(exposure):
    with pytest.raises(InputError) as info:
        comfort.comfort_rms_boundary(4.0, exposure)
    assert info.value.parameter == "exposure"
    assert "'8h'" in info.value.allowed and "'1min'" in info.value.allowed


def test_psd_boundary_has_only_1h_4h_8h():
    with pytest.raises(InputError) as info:
        comfort.comfort_psd_boundary(4.0, "1min")
    assert info.value.allowed == "one of '1h', '4h', '8h'"


# --- best_boundary_met -------------------------------------------------------------------

F_GRID = np.geomspace(0.5, 50.0, 400)  # Hz; the samples below 1 Hz must be ignored


def _scaled_boundary(exposure: str, scale: float) -> np.ndarray:
    psd = scale * comfort.comfort_psd_boundary(F_GRID, exposure)
    # Outside 1-80 Hz put a huge PSD: it must not count (no boundary is defined there).
    return np.where(np.isnan(psd), 1e3, psd)


@pytest.mark.parametrize(
    ("exposure", "scale", "expected"),
    [
        ("8h", 0.9, "8h"),
        ("8h", 1.0, "8h"),  # "at or under": exactly on the line meets it
        ("4h", 0.9, "4h"),  # 0.9 x 4h is above 8h everywhere (4h/8h >= 2.8 at the nodes)
        ("1h", 0.9, "1h"),
        ("1h", 1.1, None),
    ],
)
def test_best_boundary_met(exposure, scale, expected):
    assert comfort.best_boundary_met(F_GRID, _scaled_boundary(exposure, scale)) == expected


def test_single_spike_decides_the_line():
    # Half the 8h line except one sample near 6 Hz set to 0.05 (m/s²)²/Hz, between the
    # 4h line (0.0203 there) and the 1h line (0.102): only "1h" holds.
    psd = _scaled_boundary("8h", 0.5)
    i = int(np.argmin(np.abs(F_GRID - 6.0)))
    psd[i] = 0.05
    assert comfort.comfort_psd_boundary(F_GRID[i], "4h") < 0.05 < comfort.comfort_psd_boundary(F_GRID[i], "1h")
    assert comfort.best_boundary_met(F_GRID, psd) == "1h"
    assert not comfort.psd_meets_boundary(F_GRID, psd, "4h")


def test_psd_meets_boundary_needs_in_band_samples():
    with pytest.raises(InputError):
        comfort.psd_meets_boundary(np.array([0.2, 0.5]), np.array([0.0, 0.0]), "1h")
    with pytest.raises(InputError):
        comfort.psd_meets_boundary(np.array([2.0, 3.0]), np.array([-1.0, 0.0]), "1h")


# --- comfort scale (ISO 2631-1 Annex C, thesis Figure 4.2) ------------------------------


@pytest.mark.parametrize(
    ("a_w", "labels"),
    [
        (0.0, ["not uncomfortable"]),
        (0.2, ["not uncomfortable"]),
        (0.315, ["a little uncomfortable"]),  # "less than 0.315" excludes 0.315
        (0.6, ["a little uncomfortable", "fairly uncomfortable"]),
        (0.9, ["fairly uncomfortable", "uncomfortable"]),
        (1.1, ["uncomfortable"]),
        (1.5, ["uncomfortable", "very uncomfortable"]),
        (2.0, ["very uncomfortable"]),  # "greater than 2" excludes 2
        (2.2, ["very uncomfortable", "extremely uncomfortable"]),
        (3.0, ["extremely uncomfortable"]),
    ],
)
def test_comfort_scale(a_w, labels):
    assert comfort.comfort_scale(a_w) == labels


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, "0.5"])
def test_comfort_scale_bad_input(bad):
    with pytest.raises(InputError):
        comfort.comfort_scale(bad)


# --- PSD helpers ------------------------------------------------------------------------


def test_rms_from_flat_psd():
    # ∫_0^10 2 df = 20 exactly for the trapezoid rule on a constant.
    f = np.linspace(0.0, 10.0, 11)
    assert comfort.rms_from_psd(f, np.full(11, 2.0)) == pytest.approx(math.sqrt(20.0), rel=1e-15)


def test_welch_psd_of_sine_integrates_to_its_rms():
    # Parseval for the Hann-windowed density estimate: ∫ S df = A²/2 for a sine well
    # away from 0 Hz and Nyquist. Residual from the window's leakage at 2f is ~1e-6;
    # 0.1 % tolerance.
    x = _sine(1.5, 5.0, 60.0)
    f, p = comfort.welch_psd(x, FS)
    assert f.shape == (129,) and p.shape == (129,)  # nperseg 256 -> 129 one-sided bins
    assert f[-1] == pytest.approx(FS / 2.0)
    assert comfort.rms_from_psd(f, p) == pytest.approx(1.5 / math.sqrt(2.0), rel=1e-3)
    assert f[np.argmax(p)] == pytest.approx(5.0, abs=FS / 256)  # peak in the 5 Hz bin


def test_welch_psd_white_noise_level_and_units():
    # Unit-variance white noise sampled at fs has a one-sided PSD of 1/(fs/2) = 0.02
    # (m/s²)²/Hz. Averaged over the 127 interior bins and 468 segments the estimate's
    # relative spread is ~0.3 %; 3 % tolerance. Seeded.
    rng = np.random.default_rng(0)
    x = rng.standard_normal(60_000)
    f, p = comfort.welch_psd(x, FS)
    assert np.mean(p[1:-1]) == pytest.approx(2.0 / FS, rel=0.03)


def test_welch_psd_nperseg():
    f, p = comfort.welch_psd(_sine(1.0, 5.0, 10.0), FS, nperseg=500)
    assert f[1] == pytest.approx(FS / 500)
    f, _ = comfort.welch_psd(np.ones(100), FS)  # short record: one 100-sample segment
    assert f.size == 51
    with pytest.raises(InputError):
        comfort.welch_psd(np.ones(100), FS, nperseg=101)


# --- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize("fs", [0.0, -100.0, math.nan, math.inf, "100"])
@pytest.mark.parametrize(
    "call",
    [
        lambda x, fs: comfort.wk_filter(x, fs),
        lambda x, fs: comfort.wk_filter(x, fs, method="fft"),
        lambda x, fs: comfort.weighted_rms(x, fs),
        lambda x, fs: comfort.vdv(x, fs, weighted=True),
        lambda x, fs: comfort.welch_psd(x, fs),
    ],
)
def test_bad_sampling_rate_raises(call, fs):
    with pytest.raises(InputError) as info:
        call(np.ones(100), fs)
    assert info.value.parameter == "fs_hz"


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_data_raises(bad):
    x = _sine(1.0, 2.0, 5.0)
    x[17] = bad
    for method in ("bilinear", "fft"):
        with pytest.raises(InputError) as info:
            comfort.wk_filter(x, FS, method=method)
        assert info.value.parameter == "accel"
    with pytest.raises(InputError):
        comfort.weighted_rms(x, FS, weighted=True)


@pytest.mark.parametrize("x", [np.array([]), np.array(1.0), np.array([1.0])])
def test_too_short_data_raises(x):
    with pytest.raises(InputError):
        comfort.wk_filter(x, FS)


@pytest.mark.parametrize("method", ["butter", "FFT", None])
def test_unknown_method_raises(method):
    x = _sine(1.0, 2.0, 5.0)
    with pytest.raises(InputError) as info:
        comfort.wk_filter(x, FS, method=method)
    assert info.value.parameter == "method"
    with pytest.raises(InputError):
        comfort.weighted_rms(x, FS, method=method, weighted=True)


def test_bilinear_needs_fs_above_25hz():
    # The 12.5 Hz a-v transition must lie below Nyquist to be mapped; fft still works.
    x = _sine(1.0, 1.0, 10.0, fs_hz=20.0)
    with pytest.raises(InputError):
        comfort.wk_filter(x, 20.0)
    assert comfort.wk_filter(x, 20.0, method="fft").shape == x.shape


def test_non_finite_frequency_raises():
    with pytest.raises(InputError):
        comfort.wk_magnitude([1.0, math.nan])


def test_band_rms_keeps_what_is_below_the_cut_off_and_splits_the_mean_square():
    fs, n = 100.0, 2000
    t = np.arange(n) / fs
    low, high = 0.3 * np.sin(2 * np.pi * 1.5 * t), 0.4 * np.sin(2 * np.pi * 8.0 * t)
    assert comfort.band_rms(low, fs, f_max_hz=4.0) == pytest.approx(np.sqrt(np.mean(low ** 2)), rel=1e-12)
    assert comfort.band_rms(high, fs, f_max_hz=4.0) < 1e-12
    assert comfort.band_rms(low + high + 0.1, fs, f_max_hz=4.0) == pytest.approx(
        np.sqrt(np.mean(low ** 2) + 0.01), rel=1e-12)  # the mean is in the band
    x = np.random.default_rng(0).standard_normal(n)
    assert comfort.band_rms(x, fs, f_max_hz=4.0) == pytest.approx(np.sqrt(np.mean(x ** 2)) * np.sqrt(4.0 / 50.0),
                                                                   rel=0.2)  # white: its share of the band
    with pytest.raises(InputError, match="^f_max_hz: got"):
        comfort.band_rms(x, fs, f_max_hz=60.0)
