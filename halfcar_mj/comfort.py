"""ISO 2631-1 ride comfort: the W_k weighting, weighted RMS, VDV, comfort boundaries, PSDs.

The thesis (chapter 4) rates ride comfort by the W_k-weighted vertical sprung-mass
acceleration (SMA, Eq 4.1-4.5, Table 4.1), its RMS (Eq 4.6) against the ISO 2631-1 Annex
C scale (Figure 4.2), and its PSD against the ISO 2631-1:1985 comfort boundaries (Tables
4.2, 4.3). SI units (m/s², Hz, (m/s²)²/Hz); sampled signals carry time on the **last** axis.

W_k is ``H(s) = H_h(s) H_l(s) H_t(s) H_s(s)`` with ``ω_i = 2π f_i``: high pass f1 = 0.4 Hz
(Eq 4.2), low pass f2 = 100 Hz (Eq 4.3), the a–v transition (Eq 4.4) and the upward step
``H_s = (s² + ω5 s/Q5 + ω5²) / (s² + ω6 s/Q6 + ω6²)`` (Eq 4.5 as printed, gain (f5/f6)² at
low frequency, 1 at high): that reproduces ISO 2631-1 Table 3 (:data:`ISO2631_WK_TABLE`);
the unit-low-frequency-gain variant is twice every tabulated factor.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from scipy.fft import next_fast_len
from numpy.typing import ArrayLike, NDArray

from halfcar_mj.errors import InputError, check_range

__all__ = [
    "band_rms",
    "WeightingParams",
    "WK_PARAMS",
    "ISO2631_WK_TABLE",
    "ComfortBoundaryTable",
    "ISO2631_1985_RMS_BOUNDARY",
    "ISO2631_1985_PSD_BOUNDARY",
    "COMFORT_SCALE",
    "wk_coefficients",
    "wk_transfer_function",
    "wk_magnitude",
    "we_magnitude",
    "wk_section_polynomials",
    "WE_PARAMS",
    "SEAT_FACTOR_Z",
    "SEAT_FACTOR_PITCH",
    "vibration_total_value",
    "wk_sos",
    "wk_filter",
    "weighted_rms",
    "vdv",
    "crest_factor",
    "comfort_rms_boundary",
    "comfort_psd_boundary",
    "psd_meets_boundary",
    "best_boundary_met",
    "comfort_scale",
    "welch_psd",
    "rms_from_psd",
]

Method = Literal["bilinear", "fft"]
_METHODS = ("bilinear", "fft")


# ------------------------------------------- W_k parameters and the continuous weighting


@dataclass(frozen=True)
class WeightingParams:
    """Parameters of an ISO 2631-1 frequency weighting (thesis Table 4.1), frequencies in Hz.

    ``f1``, ``f2``: band-limiting high- and low-pass corners; ``f3``, ``f4`` and ``q4``: the
    acceleration–velocity transition's zero, pole and pole quality factor; ``f5``, ``f6``,
    ``q5``, ``q6``: the upward step's zero and pole frequencies and quality factors.
    """

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None
    q5: float | None
    f6: float | None
    q6: float | None


#: W_k (vertical, seated) row of thesis Table 4.1 = ISO 2631-1:1997 Table A.1.
WK_PARAMS = WeightingParams(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91)
#: W_e (rotational, seated: roll, pitch, yaw) row of ISO 2631-1:1997 Table A.2 (= BS 6841's
#: W_e): band limits 0.4-100 Hz, a-v transition f3 = f4 = 1 Hz, Q4 = 0.63, no upward step.
WE_PARAMS = WeightingParams(f1=0.4, f2=100.0, f3=1.0, f4=1.0, q4=0.63, f5=None, q5=None, f6=None, q6=None)
#: ISO 2631-1:1997 §8.2.3 comfort factors, seated, seat surface: z 1.0 (W_k), pitch r_y 0.40 m/rad (W_e).
SEAT_FACTOR_Z = 1.0
SEAT_FACTOR_PITCH = 0.40

_TWO_PI = 2.0 * math.pi

# ISO 2631-1:1997 Table 3, W_k column as printed (factor x 1000), keyed by the *nominal*
# one-third-octave centre [Hz] (checked against transcriptions and Eq 4.1-4.5): |W_k| at
# the nominal frequencies, not the exact centres 10^(n/10) Hz.
_WK_TABLE_X1000 = (
    (0.1, 31.2), (0.125, 48.6), (0.16, 79.0), (0.2, 121.0), (0.25, 182.0), (0.315, 263.0),
    (0.4, 352.0), (0.5, 418.0), (0.63, 459.0), (0.8, 477.0), (1.0, 482.0), (1.25, 484.0),
    (1.6, 494.0), (2.0, 531.0), (2.5, 631.0), (3.15, 804.0), (4.0, 967.0), (5.0, 1039.0),
    (6.3, 1054.0), (8.0, 1036.0), (10.0, 988.0), (12.5, 902.0), (16.0, 768.0), (20.0, 636.0),
    (25.0, 513.0), (31.5, 405.0), (40.0, 314.0), (50.0, 246.0), (63.0, 186.0), (80.0, 132.0),
    (100.0, 88.7), (125.0, 54.0), (160.0, 28.5), (200.0, 15.2), (250.0, 7.90), (315.0, 3.98),
    (400.0, 1.95),
)

#: ISO 2631-1:1997 Table 3 W_k weighting factors (dimensionless, the printed value / 1000),
#: keyed by nominal one-third-octave band centre frequency in Hz (0.1-400 Hz). Read-only.
ISO2631_WK_TABLE: Mapping[float, float] = MappingProxyType({f: v / 1000.0 for f, v in _WK_TABLE_X1000})


def _analog_sections(
    omegas: tuple[float, float, float, float, float, float],
    p: WeightingParams,
    *,
    include_low_pass: bool,
) -> list[tuple[list[float], list[float]]]:
    """Return the weighting as (num, den) polynomials in s, one per factor of Eq 4.1.

    ``omegas``: (ω1, ..., ω6) [rad/s], prewarped for the digital design, true otherwise.
    """
    w1, w2, w3, w4, w5, w6 = omegas
    sections = [([1.0, 0.0, 0.0], [1.0, math.sqrt(2.0) * w1, w1 * w1])]  # H_h, Eq 4.2
    if include_low_pass:
        sections.append(([w2 * w2], [1.0, math.sqrt(2.0) * w2, w2 * w2]))  # H_l, Eq 4.3
    # H_t (Eq 4.4) multiplied through by ω4²: (ω4²/ω3 s + ω4²) / (s² + ω4/Q4 s + ω4²).
    sections.append(([w4 * w4 / w3, w4 * w4], [1.0, w4 / p.q4, w4 * w4]))
    # H_s (Eq 4.5): the (ω5/ω6)² factor cancels the ω6²/ω5² of the monic quadratics.
    if p.f5 is not None:
        sections.append(([1.0, w5 / p.q5, w5 * w5], [1.0, w6 / p.q6, w6 * w6]))
    return sections


def wk_section_polynomials() -> list[tuple[list[float], list[float]]]:
    """The factors of the continuous W_k weighting (Eq 4.2-4.5) as (num, den) polynomials in s.

    Their product is :func:`wk_coefficients`; kept apart, a state-space realisation in
    cascade stays well conditioned (the expanded degree-8 polynomial spans decades).
    """
    return _analog_sections(_true_omegas(WK_PARAMS), WK_PARAMS, include_low_pass=True)


def _true_omegas(p: WeightingParams) -> tuple[float, float, float, float, float, float]:
    return tuple(_TWO_PI * f if f is not None else 0.0  # type: ignore[return-value]
                 for f in (p.f1, p.f2, p.f3, p.f4, p.f5, p.f6))


def wk_coefficients() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator (degree 5) and monic denominator (degree 8) of the continuous W_k
    weighting H(s), Eq 4.1, in s [rad/s], highest power first. They span many decades:
    for magnitudes use :func:`wk_magnitude`, which evaluates the factors separately.
    """
    num = np.array([1.0])
    den = np.array([1.0])
    for b, a in _analog_sections(_true_omegas(WK_PARAMS), WK_PARAMS, include_low_pass=True):
        num = np.polymul(num, b)
        den = np.polymul(den, a)
    return num, den


def wk_transfer_function() -> control.TransferFunction:
    """The continuous W_k weighting H(s) (Eq 4.1-4.5) as a ``control.TransferFunction``
    (dimensionless, s in rad/s; the polynomials of :func:`wk_coefficients`).
    """
    import control

    num, den = wk_coefficients()
    return control.TransferFunction(num, den)


def wk_magnitude(freq_hz: ArrayLike) -> NDArray[np.float64]:
    """|W_k(j 2π f)|, the ISO 2631-1 W_k weighting factor at each frequency.

    ``freq_hz`` [Hz], any shape, finite (InputError otherwise; the sign is irrelevant).
    Returns dimensionless factors of the same shape: 0 at 0 Hz, about 1.05 at the 6.3 Hz peak.
    """
    return _magnitude(freq_hz, WK_PARAMS)


def we_magnitude(freq_hz: ArrayLike) -> NDArray[np.float64]:
    """|W_e(j 2π f)|, the ISO 2631-1 rotational weighting (Table A.2) at each frequency.

    As :func:`wk_magnitude`, for rotational accelerations [rad/s²]: about 0.63·…1 on
    0.5–1 Hz, falling as 1/f above 1 Hz (the acceleration–velocity transition).
    """
    return _magnitude(freq_hz, WE_PARAMS)


def _magnitude(freq_hz: ArrayLike, params: WeightingParams) -> NDArray[np.float64]:
    f = _as_float_array(freq_hz, "freq_hz")
    out = np.empty(f.shape)
    flat, res = f.reshape(-1), out.reshape(-1)
    sections = _analog_sections(_true_omegas(params), params, include_low_pass=True)
    # A chunk of frequencies at a time keeps the temporaries small (same numbers).
    for i in range(0, flat.size, 65536):
        s = 1j * _TWO_PI * flat[i: i + 65536]
        h = np.ones_like(s)
        # Factor by factor, so no polynomial of degree 8 is evaluated at s ~ 1e3 rad/s.
        for b, a in sections:
            h = h * np.polyval(b, s) / np.polyval(a, s)
        res[i: i + 65536] = np.abs(h)
    return out


# -------------------------------- The digital weighting filter and the weighted measures


def _drops_low_pass(fs_hz: float) -> bool:
    # A digital filter holds only 0..fs/2: H_l's prewarped corner is undefined at fs/2 <= f2
    # and cuts far too early for fs/2 <= 2 f2, so for fs <= 400 Hz dropping it errs less.
    return fs_hz / 2.0 <= 2.0 * WK_PARAMS.f2


@lru_cache(maxsize=32)
def _wk_sos_cached(fs_hz: float) -> NDArray[np.float64]:
    import scipy.signal

    p = WK_PARAMS
    include_low_pass = not _drops_low_pass(fs_hz)
    # Prewarp each corner to itself (ω -> 2 fs tan(ω / 2 fs)), so each factor keeps its
    # Table 4.1 corner (smaller errors than one prewarp for the whole filter, or none).
    omegas = tuple(
        2.0 * fs_hz * math.tan(w / (2.0 * fs_hz)) if w < math.pi * fs_hz else w
        for w in _true_omegas(p)
    )
    rows = []
    for b, a in _analog_sections(omegas, p, include_low_pass=include_low_pass):  # type: ignore[arg-type]
        bz, az = scipy.signal.bilinear(b, a, fs=fs_hz)
        bz = np.concatenate([bz, np.zeros(3 - bz.size)])
        az = np.concatenate([az, np.zeros(3 - az.size)])
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    sos = np.array(rows)
    sos.setflags(write=False)
    return sos


def wk_sos(fs_hz: float) -> NDArray[np.float64]:
    """Second-order sections of the digital W_k filter of ``wk_filter(method="bilinear")``.

    ``fs_hz`` > 2·f4 = 25 Hz. Returns a fresh ``scipy.signal`` SOS array, shape
    (n_sections, 6): 3 sections for fs <= 400 Hz (H_l dropped), 4 above.
    """
    fs = _check_fs(fs_hz)
    _check_bilinear_fs(fs)
    return np.array(_wk_sos_cached(fs))


def wk_filter(accel: ArrayLike, fs_hz: float, *, method: Method = "bilinear") -> NDArray[np.float64]:
    """Apply the ISO 2631-1 W_k weighting to a sampled acceleration, giving a_w(t).

    Parameters
    ----------
    accel : array_like, shape (..., n_samples)
        Acceleration in m/s², time along the last axis, uniformly sampled, n_samples >= 2.
    fs_hz : float
        Sampling rate in Hz, > 0 (> 25 Hz for ``"bilinear"``).
    method : {"bilinear", "fft"}, keyword-only
        ``"bilinear"``: causal IIR filter, as an instrument runs it, zero initial state.
        ``"fft"``: zero-phase weighting by |W_k| (rfft · :func:`wk_magnitude` · irfft), exact
        in magnitude at every bin.

    Returns
    -------
    ndarray, same shape as ``accel``
        Weighted acceleration a_w(t) in m/s². InputError for a bad ``fs_hz``, empty, scalar
        or non-finite data, or an unknown ``method``.

    Notes
    -----
    The bilinear filter maps each factor of Eq 4.1 with its own prewarped corner, as
    second-order sections (a degree-8 polynomial would lose accuracy). H_l is dropped when
    fs <= 400 Hz (its 100 Hz corner is beyond Nyquist; about 1 %). The bilinear map squeezes
    the response above fs/8 towards Nyquist (at 100 Hz, accurate to 10 Hz only): use
    ``"fft"`` when that content matters and causality does not. FFT pads the record to a
    2·3·5-smooth length (avoiding Bluestein) and treats it as one period.
    """
    x = _as_signal(accel, "accel")
    fs = _check_fs(fs_hz)
    m = _check_method(method)
    if m == "bilinear":
        import scipy.signal  # only here: a heavy import the FFT path needs none of

        _check_bilinear_fs(fs)
        # sosfilt wants a writable buffer; the cached design is read-only, copy 18 numbers.
        return scipy.signal.sosfilt(np.array(_wk_sos_cached(fs)), x, axis=-1)
    n = x.shape[-1]
    m = next_fast_len(n, real=True)
    spectrum = np.fft.rfft(x, n=m, axis=-1)
    spectrum *= _bin_magnitudes(m, fs, "k")
    return np.fft.irfft(spectrum, n=m, axis=-1)[..., :n]


@lru_cache(maxsize=16)
def _bin_magnitudes(m: int, fs: float, weighting: str) -> NDArray[np.float64]:
    """|W_k| (``"k"``) or |W_e| (``"e"``) at the rfft bins of an ``m``-point record
    sampled at ``fs`` [Hz] (read-only), kept: every run of a study has the same length."""
    f = np.fft.rfftfreq(m, d=1.0 / fs)
    out = wk_magnitude(f) if weighting == "k" else we_magnitude(f)
    out.flags.writeable = False
    return out


def _weighted(accel: ArrayLike, fs_hz: float, method: Method, weighted: bool) -> tuple[NDArray[np.float64], float]:
    fs = _check_fs(fs_hz)
    if weighted:
        _check_method(method)  # still reject a typo, even when it would not be used
        return _as_signal(accel, "accel"), fs
    return wk_filter(accel, fs, method=method), fs


def _scalar_or_array(v: NDArray[np.float64]) -> float | NDArray[np.float64]:
    return float(v) if v.ndim == 0 else v


def band_rms(accel: ArrayLike, fs_hz: float, *, f_max_hz: float) -> float | NDArray[np.float64]:
    """RMS of the part of ``accel`` below ``f_max_hz``: the record's own DFT bins under the
    cut-off (the mean included), by Parseval, so the band's mean square plus the rest's is
    the record's (no window, no filter transient). Shapes as :func:`weighted_rms`.

    Experimental active suspensions report body acceleration below 4 Hz, where the body's
    modes are (e.g. explicit MPC on an SUV: more than 40 % below passive).
    """
    x = _as_signal(accel, "accel")
    fs = _check_fs(fs_hz)
    check_range("f_max_hz", f_max_hz, 0.0, 0.5 * fs, low_inclusive=False, unit="Hz")
    n = x.shape[-1]
    X = np.fft.rfft(x, axis=-1)
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    # each bin but the mean (and an even record's Nyquist bin) stands for itself and its mirror
    w = np.where(f < f_max_hz, 2.0, 0.0)
    w[0] = 1.0 if f_max_hz > 0.0 else 0.0
    if n % 2 == 0:
        w[-1] = min(w[-1], 1.0)
    ms = np.sum(w * (X.real ** 2 + X.imag ** 2), axis=-1) / (n * n)
    return _scalar_or_array(np.sqrt(ms))


def weighted_rms(
    accel: ArrayLike, fs_hz: float, *, method: Method = "fft", weighted: bool = False, weighting: str = "k"
) -> float | NDArray[np.float64]:
    """Frequency-weighted RMS acceleration a_w, Eq 4.6 (ISO 2631-1 §6.1).

    Parameters
    ----------
    accel : array_like, shape (..., n_samples)
        Acceleration in m/s², time along the last axis.
    fs_hz : float
        Sampling rate in Hz, > 0.
    method : {"fft", "bilinear"}, keyword-only
        Weighting method (:func:`wk_filter`). Default ``"fft"``: the RMS ignores phase, and
        FFT weighting is exact in magnitude where the 100 Hz bilinear filter is low above 10 Hz.
    weighted : bool, keyword-only
        True if ``accel`` is already a_w(t): skip the weighting.
    weighting : {"k", "e"}, keyword-only
        W_k (vertical, default) or W_e (rotational, :data:`WE_PARAMS`, ``method="fft"`` only,
        rad/s²).

    Returns
    -------
    float or ndarray of shape (...)
        a_w in m/s² (rad/s² for W_e) over the whole record.
    """
    if weighting == "e" and not weighted:
        if method != "fft":
            raise InputError("method", method, "'fft' for the W_e weighting")
        x = _as_signal(accel, "accel")
        fs = _check_fs(fs_hz)
        n = x.shape[-1]
        m = next_fast_len(n, real=True)
        spectrum = np.fft.rfft(x, n=m, axis=-1)
        spectrum *= _bin_magnitudes(m, fs, "e")
        aw = np.fft.irfft(spectrum, n=m, axis=-1)[..., :n]
        return _scalar_or_array(np.sqrt(np.mean(aw * aw, axis=-1)))
    if weighting not in ("k", "e"):
        raise InputError("weighting", weighting, "'k' (W_k, vertical) or 'e' (W_e, rotational)")
    aw, _ = _weighted(accel, fs_hz, method, weighted)
    return _scalar_or_array(np.sqrt(np.mean(aw * aw, axis=-1)))


def vdv(
    accel: ArrayLike, fs_hz: float, *, method: Method = "bilinear", weighted: bool = False
) -> float | NDArray[np.float64]:
    """Fourth-power vibration dose value, ISO 2631-1 §6.3.2: (∫ a_w⁴ dt)^(1/4) [m/s^1.75].

    Parameters
    ----------
    accel : array_like, shape (..., n_samples)
        Acceleration in m/s², time along the last axis.
    fs_hz : float
        Sampling rate in Hz, > 0; the integral is the sum times 1/fs.
    method : {"bilinear", "fft"}, keyword-only
        Default ``"bilinear"``: the VDV is dominated by phase-dependent peaks, and ISO
        defines it on the causally weighted history.
    weighted : bool, keyword-only
        True if ``accel`` is already a_w(t).
    """
    aw, fs = _weighted(accel, fs_hz, method, weighted)
    return _scalar_or_array((np.sum(aw**4, axis=-1) / fs) ** 0.25)


def crest_factor(
    accel: ArrayLike, fs_hz: float, *, method: Method = "bilinear", weighted: bool = False
) -> float | NDArray[np.float64]:
    """Crest factor, ISO 2631-1 §6.2.1: max |a_w(t)| / a_w (RMS) of the weighted signal.

    Arguments as :func:`vdv`. Dimensionless (√2 for a sine; the basic RMS method suffices
    up to 9); InputError for a weighted signal that is identically zero.
    """
    aw, _ = _weighted(accel, fs_hz, method, weighted)
    rms = np.sqrt(np.mean(aw * aw, axis=-1))
    if np.any(rms == 0.0):
        raise InputError("accel", "a signal whose weighted RMS is 0", "a signal with non-zero weighted RMS")
    return _scalar_or_array(np.max(np.abs(aw), axis=-1) / rms)


# --------------------------- ISO 2631-1:1985 comfort boundaries (thesis Tables 4.2, 4.3)


@dataclass(frozen=True)
class ComfortBoundaryTable:
    """A tabulated comfort boundary: values at frequency nodes, one column per exposure.

    Attributes
    ----------
    freq_hz : tuple of float, shape (n_nodes,)
        Frequency nodes in Hz, strictly increasing.
    values : Mapping[str, tuple of float]
        Exposure name ("1h", ...) -> boundary value at each node, in ``unit``.
    unit, source : str
        Unit of the values; where the numbers come from.
    """

    freq_hz: tuple[float, ...]
    values: Mapping[str, tuple[float, ...]]
    unit: str
    source: str

    def __post_init__(self) -> None:
        # Frozen and read-only all the way down: a module constant must not be editable.
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))
        if any(b <= a for a, b in zip(self.freq_hz, self.freq_hz[1:])):
            raise ValueError("freq_hz nodes must be strictly increasing")
        for name, col in self.values.items():
            if len(col) != len(self.freq_hz) or any(v <= 0 for v in col):
                raise ValueError(f"column {name!r} must have one positive value per node")


#: Thesis Table 4.2 (ISO 2631-1:1985): limiting RMS vertical acceleration in m/s².
ISO2631_1985_RMS_BOUNDARY = ComfortBoundaryTable(
    freq_hz=(1.0, 4.0, 8.0, 80.0),
    values={
        "1min": (1.778, 0.889, 0.889, 8.89),
        "16min": (1.349, 0.673, 0.673, 6.73),
        "25min": (1.127, 0.571, 0.571, 5.71),
        "1h": (0.749, 0.375, 0.375, 3.75),
        "2.5h": (0.444, 0.225, 0.225, 2.25),
        "4h": (0.337, 0.168, 0.168, 1.68),
        "8h": (0.2, 0.1, 0.1, 1.0),
    },
    unit="m/s^2",
    source="thesis Table 4.2 (ISO 2631-1:1985 comfort boundaries, vertical vibration)",
)

#: Thesis Table 4.3 (ISO 2631-1:1985): limiting acceleration PSD. The thesis header says
#: (m/s²)²; a PSD is per Hz, so the unit is (m/s²)²/Hz.
ISO2631_1985_PSD_BOUNDARY = ComfortBoundaryTable(
    freq_hz=(1.0, 4.0, 8.0, 80.0),
    values={
        "1h": (2.42, 0.152, 0.076, 0.757),
        "4h": (0.489, 0.031, 0.015, 0.153),
        "8h": (0.173, 0.011, 0.005, 0.054),
    },
    unit="(m/s^2)^2/Hz",
    source="thesis Table 4.3 (ISO 2631-1:1985 comfort boundaries, vertical vibration, PSD)",
)


def _boundary(table: ComfortBoundaryTable, freq_hz: ArrayLike, exposure: str) -> NDArray[np.float64]:
    if not isinstance(exposure, str) or exposure not in table.values:
        raise InputError("exposure", exposure, "one of " + ", ".join(repr(k) for k in table.values))
    f = _as_float_array(freq_hz, "freq_hz")
    nodes = np.asarray(table.freq_hz)
    vals = np.asarray(table.values[exposure])
    out = np.full(f.shape, np.nan)
    inside = (f >= nodes[0]) & (f <= nodes[-1])
    fi = f[inside]
    # Segment i: nodes[i] <= f < nodes[i+1]; the last node gets slope 0, so every node
    # returns its table value exactly. Between nodes, power laws v = v_i (f / f_i)^k_i.
    i = np.searchsorted(nodes, fi, side="right") - 1
    slopes = np.append(np.diff(np.log(vals)) / np.diff(np.log(nodes)), 0.0)
    out[inside] = vals[i] * (fi / nodes[i]) ** slopes[i]
    return out


def comfort_rms_boundary(freq_hz: ArrayLike, exposure: str) -> NDArray[np.float64]:
    """ISO 2631-1:1985 comfort boundary for RMS vertical acceleration (thesis Table 4.2).

    Parameters
    ----------
    freq_hz : array_like, any shape
        Frequencies in Hz.
    exposure : str
        One of "1min", "16min", "25min", "1h", "2.5h", "4h", "8h" (InputError otherwise).

    Returns
    -------
    ndarray, same shape as ``freq_hz``
        Limiting RMS acceleration [m/s²]: table values at 1, 4, 8, 80 Hz, log-log linear
        between, NaN outside 1-80 Hz.
    """
    return _boundary(ISO2631_1985_RMS_BOUNDARY, freq_hz, exposure)


def comfort_psd_boundary(freq_hz: ArrayLike, exposure: str) -> NDArray[np.float64]:
    """ISO 2631-1:1985 comfort boundary for the acceleration PSD (thesis Table 4.3).

    As :func:`comfort_rms_boundary`, for the exposures "1h", "4h", "8h", in (m/s²)²/Hz.
    """
    return _boundary(ISO2631_1985_PSD_BOUNDARY, freq_hz, exposure)


def _check_psd_pair(freq_hz: ArrayLike, psd: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    f = _as_float_array(freq_hz, "freq_hz")
    p = _as_float_array(psd, "psd")
    if f.ndim != 1 or p.shape != f.shape:
        raise InputError("psd", f"shape {p.shape} with freq_hz shape {f.shape}", "1-D arrays of equal shape")
    if np.any(p < 0):
        raise InputError("psd", float(p.min()), "values >= 0 (a PSD is non-negative)")
    return f, p


def psd_meets_boundary(freq_hz: ArrayLike, psd: ArrayLike, exposure: str) -> bool:
    """Whether an acceleration PSD is at or under a 1985 comfort boundary over 1-80 Hz.

    Parameters
    ----------
    freq_hz, psd : array_like, shape (n,)
        Sampled frequencies [Hz] and the PSD [(m/s²)²/Hz], >= 0.
    exposure : str
        "1h", "4h" or "8h".

    Returns
    -------
    bool
        ``psd <= comfort_psd_boundary(f, exposure)`` at every sampled f in [1, 80] Hz (no
        interpolation). InputError for bad values or no sample in 1-80 Hz (not vacuous).
    """
    f, p = _check_psd_pair(freq_hz, psd)
    limit = comfort_psd_boundary(f, exposure)
    inside = ~np.isnan(limit)
    if not np.any(inside):
        raise InputError("freq_hz", f"range [{f.min():g}, {f.max():g}] Hz", "at least one frequency in [1, 80] Hz")
    return bool(np.all(p[inside] <= limit[inside]))


def best_boundary_met(freq_hz: ArrayLike, psd: ArrayLike) -> str | None:
    """The strictest 1985 PSD comfort boundary ("8h", then "4h", then "1h") the PSD meets.

    ``freq_hz`` [Hz] and ``psd`` [(m/s²)²/Hz], shape (n,). None if the PSD exceeds even the
    1 h boundary somewhere in 1-80 Hz.
    """
    for exposure in ("8h", "4h", "1h"):
        if psd_meets_boundary(freq_hz, psd, exposure):
            return exposure
    return None


# ----------------------------- ISO 2631-1:1997 Annex C comfort scale (thesis Figure 4.2)

#: ISO 2631-1:1997 Annex C (C.2.3) reactions to a_w in public transport, as (label, lower,
#: upper) in m/s², inclusive but for the open ends "less than 0.315" and "greater than 2";
#: overlapping as in the standard. Thesis Figure 4.2 (its text rounds 0.315 to 0.25 m/s²).
COMFORT_SCALE: tuple[tuple[str, float, float], ...] = (
    ("not uncomfortable", 0.0, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, math.inf),
)


def comfort_scale(a_w_rms: float) -> list[str]:
    """Labels of the ISO 2631-1 Annex C comfort scale that apply to a weighted RMS.

    ``a_w_rms`` [m/s²], finite, >= 0. Every label whose range holds it, mildest first (the
    ranges overlap: 0.6 m/s² is both "a little" and "fairly uncomfortable").
    """
    a = check_range("a_w_rms", _plain_number(a_w_rms), 0.0, math.inf, high_inclusive=False, unit="m/s^2")
    labels = []
    for label, low, high in COMFORT_SCALE:
        if label == "not uncomfortable":
            hit = a < high
        elif label == "extremely uncomfortable":
            hit = a > low
        else:
            hit = low <= a <= high
        if hit:
            labels.append(label)
    return labels


# --------------------------------------------------------------------------- PSD helpers


def welch_psd(
    signal: ArrayLike, fs_hz: float, *, nperseg: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided PSD by Welch's method with a Hann window (``scipy.signal.welch``).

    Parameters
    ----------
    signal : array_like, shape (..., n_samples)
        Sampled signal, time along the last axis, in any unit U (m/s² for SMA).
    fs_hz : float
        Sampling rate in Hz, > 0.
    nperseg : int, optional, keyword-only
        Segment length, 2 <= nperseg <= n_samples; default min(256, n_samples). Half overlap.

    Returns
    -------
    freq_hz : ndarray, shape (nperseg // 2 + 1,)
        Frequencies in Hz, 0 to fs/2, spacing fs/nperseg.
    psd : ndarray, shape (..., nperseg // 2 + 1)
        One-sided PSD in U²/Hz; each segment's mean is removed, so
        ``rms_from_psd(freq_hz, psd)`` is the RMS about the mean.
    """
    import scipy.signal

    x = _as_signal(signal, "signal")
    fs = _check_fs(fs_hz)
    n = x.shape[-1]
    if nperseg is None:
        seg = min(256, n)
    else:
        if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or not 2 <= nperseg <= n:
            raise InputError("nperseg", nperseg, f"an integer in [2, {n}] (the record length)")
        seg = int(nperseg)
    f, p = scipy.signal.welch(
        x, fs=fs, window="hann", nperseg=seg, detrend="constant", return_onesided=True, scaling="density", axis=-1
    )
    return f, p


def rms_from_psd(freq_hz: ArrayLike, psd: ArrayLike) -> float:
    """RMS from a one-sided PSD by trapezoidal integration: sqrt(∫ S(f) df).

    Parameters
    ----------
    freq_hz, psd : array_like, shape (n,)
        Frequencies [Hz], strictly increasing, n >= 2; one-sided PSD >= 0 [U²/Hz].

    Returns
    -------
    float
        RMS in U over the band spanned by ``freq_hz``.
    """
    f, p = _check_psd_pair(freq_hz, psd)
    if f.size < 2 or np.any(np.diff(f) <= 0):
        raise InputError("freq_hz", f"{f.size} values", "at least 2 strictly increasing frequencies")
    import scipy.integrate  # here: a second of import that a command without runs need not pay

    return float(np.sqrt(scipy.integrate.trapezoid(p, f)))


# -------------------------------------------------------------------------- Input checks


def _plain_number(value: Any) -> Any:
    # check_range accepts Python int/float only; numpy scalars are the same numbers.
    return value.item() if isinstance(value, np.generic) else value


def _check_fs(fs_hz: Any) -> float:
    return check_range(
        "fs_hz", _plain_number(fs_hz), 0.0, math.inf, low_inclusive=False, high_inclusive=False, unit="Hz"
    )


def _check_bilinear_fs(fs: float) -> None:
    # Prewarping needs mapped corners below Nyquist; the highest kept without H_l is the 12.5 Hz one.
    if fs <= 2.0 * WK_PARAMS.f4:
        raise InputError("fs_hz", fs, f"> {2.0 * WK_PARAMS.f4:g} Hz for method 'bilinear' (use 'fft' below)")


def _check_method(method: Any) -> str:
    if method not in _METHODS:
        raise InputError("method", method, " or ".join(repr(m) for m in _METHODS))
    return method


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, value, "an array of finite real numbers") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "non-finite values (NaN or inf)", "finite real numbers")
    return arr


def _as_signal(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = _as_float_array(value, name)
    if arr.ndim == 0 or arr.shape[-1] < 2:
        raise InputError(name, f"shape {arr.shape}", "an array with at least 2 samples along its last (time) axis")
    return arr


def vibration_total_value(a_wz: float, a_w_pitch: float) -> float:
    """Vibration total value at a seat, ISO 2631-1 §6.5: sqrt((k_z a_wz)² + (k_ry a_wry)²) [m/s²].

    ``a_wz``: W_k-weighted RMS vertical acceleration [m/s²]; ``a_w_pitch``: W_e-weighted RMS
    pitch acceleration [rad/s²]; factors :data:`SEAT_FACTOR_Z`, :data:`SEAT_FACTOR_PITCH`
    (§8.2.3, comfort, seated). A half car has no x, y, roll or yaw.
    """
    return math.hypot(SEAT_FACTOR_Z * a_wz, SEAT_FACTOR_PITCH * a_w_pitch)
