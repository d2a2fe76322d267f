"""H∞ gain switching by the real-time spectrum of the sprung mass acceleration.

Thesis Sections 5.3 (Figure 5.5), 6.3 and 7.2.2: the entire-frequency gain K1 below the
crossover, the finite-frequency (4–8 Hz) gain K2 above; a Hamming-windowed time-dependent
Fourier transform of the measured SMA y[2] (Eq 2.6) picks the dominant frequency, K1 below
3 Hz, K2 above. Window, hop, padding, peak search: ours (:class:`StftConfig`, docs/controllers.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from halfcar_mj.laws import FeedbackLaw, SwitchingLaw, switch_choice
from halfcar_mj.errors import InputError, check_range
from linear_design import analysis
from linear_design.estimating import EstimatingController
from linear_design.plant import Plant

__all__ = [
    "StftConfig",
    "spectrum_magnitude",
    "dominant_frequency",
    "dominant_frequency_track",
    "StreamingSpectrum",
    "GainSwitching",
    "Crossover",
    "crossover_frequency",
    "THRESHOLD_HZ",
]

#: Section 7.2.2: dominant SMA frequency below 3 Hz → K1, else K2. **Paper**.
THRESHOLD_HZ = 3.0


@dataclass(frozen=True)
class StftConfig:
    """Time-dependent Fourier transform settings (the reasons: docs/controllers.md).

    Attributes
    ----------
    fs_hz : float
        Sample rate [Hz] (the controller rate).
    window_len, hop, nfft : int
        Window length N, samples between windows, FFT length ≥ N (zero padding).
    f_min_hz, f_max_hz : float, float or None
        Peak search band [Hz]; f_max None = Nyquist. Default 20 Hz: the modes lie below
        11 Hz, and above 20 Hz accelerometer noise (Table 3.1) dominates a quiet window.
    window : str
        ``scipy.signal.get_window`` name.
    """

    fs_hz: float = 100.0
    window_len: int = 128
    hop: int = 10
    nfft: int = 512
    f_min_hz: float = 0.5
    f_max_hz: float | None = 20.0
    window: str = "hamming"

    def __post_init__(self) -> None:
        import scipy.signal

        check_range("fs_hz", self.fs_hz, 0.0, 1e6, low_inclusive=False, unit="Hz")
        for name in ("window_len", "hop", "nfft"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(name, v, "a positive integer number of samples")
        if self.window_len < 4:
            raise InputError("window_len", self.window_len, "at least 4 samples")
        if self.nfft < self.window_len:
            raise InputError("nfft", self.nfft, f"an FFT length >= window_len ({self.window_len})")
        nyq = self.fs_hz / 2
        check_range("f_min_hz", self.f_min_hz, 0.0, nyq, high_inclusive=False, unit="Hz")
        if self.f_max_hz is not None:
            check_range("f_max_hz", self.f_max_hz, self.f_min_hz, nyq, low_inclusive=False, unit="Hz")
        try:
            scipy.signal.get_window(self.window, 8)
        except ValueError:
            raise InputError("window", self.window, "a scipy.signal.get_window name (e.g. 'hamming')") from None

    @property
    def resolution_hz(self) -> float:
        """fs / N [Hz]: the DFT resolution of one window."""
        return self.fs_hz / self.window_len

    @property
    def bin_hz(self) -> float:
        """fs / nfft [Hz]: spacing of the (zero-padded) frequency grid."""
        return self.fs_hz / self.nfft

    @property
    def window_s(self) -> float:
        """Window duration [s]."""
        return self.window_len / self.fs_hz

    def freqs_hz(self) -> np.ndarray:
        """Frequencies of the one-sided spectrum, shape (nfft//2 + 1,) [Hz]."""
        return np.fft.rfftfreq(self.nfft, d=1.0 / self.fs_hz)

    def window_array(self) -> np.ndarray:
        """The periodic window, shape (N,)."""
        import scipy.signal

        return scipy.signal.get_window(self.window, self.window_len, fftbins=True)

    def search_mask(self) -> np.ndarray:
        """Bins considered by the peak search, shape (nfft//2 + 1,) bool."""
        f = self.freqs_hz()
        hi = self.fs_hz / 2 if self.f_max_hz is None else self.f_max_hz
        return (f >= self.f_min_hz) & (f <= hi)

    def search_band(self) -> slice:
        """The same bins as a slice: the mask is a band of a rising frequency grid, so its
        bins are consecutive (an empty slice where no bin lies in the band)."""
        idx = np.flatnonzero(self.search_mask())
        return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)


def spectrum_magnitude(segment: np.ndarray, config: StftConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """|DFT| of one mean-removed, windowed segment.

    ``segment``: the last N = ``config.window_len`` samples, shape (N,) [signal unit].
    Returns ``freqs_hz`` [Hz] and |Σ w[n] (x[n] − mean x) e^{−j2πkn/nfft}| [signal unit],
    shape (nfft//2 + 1,).
    """
    config = config or StftConfig()
    x = np.asarray(segment, float)
    if x.shape != (config.window_len,):
        raise InputError("segment", x.shape, f"shape ({config.window_len},)")
    X = np.fft.rfft((x - x.mean()) * config.window_array(), n=config.nfft)
    return config.freqs_hz(), np.abs(X)


def _peak(freqs: np.ndarray, mag: np.ndarray, band: slice) -> float:
    """Frequency of the largest magnitude within ``band`` (:meth:`StftConfig.search_band`)."""
    return float(freqs[band.start + int(np.argmax(mag[band]))])


def dominant_frequency(segment: np.ndarray, config: StftConfig | None = None) -> float:
    """Frequency [Hz] of the largest spectral magnitude above ``config.f_min_hz``."""
    config = config or StftConfig()
    f, mag = spectrum_magnitude(segment, config)
    return _peak(f, mag, config.search_band())


def dominant_frequency_track(signal: np.ndarray, config: StftConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Dominant frequency of every full window of a recorded signal, as the stream sees it.

    Windows end at samples N − 1, N − 1 + hop, ... Returns ``t_end_s`` (each window's last
    sample [s], sample 0 at t = 0) and ``dominant_hz``, shape (n_windows,).
    """
    config = config or StftConfig()
    x = np.asarray(signal, float).reshape(-1)
    N, hop = config.window_len, config.hop
    if x.size < N:
        return np.zeros(0), np.zeros(0)
    frames = np.lib.stride_tricks.sliding_window_view(x, N)[::hop]
    frames = frames - frames.mean(axis=1, keepdims=True)
    mag = np.abs(np.fft.rfft(frames * config.window_array()[None, :], n=config.nfft, axis=1))
    band = config.search_band()
    f = config.freqs_hz()
    dom = f[band.start + np.argmax(mag[:, band], axis=1)]
    ends = N - 1 + hop * np.arange(frames.shape[0])
    return ends / config.fs_hz, dom


class StreamingSpectrum:
    """Causal sliding-window spectrum: push one sample at a time.

    After the N-th sample, then every ``hop``, :meth:`push` returns the new dominant frequency
    (kept in :attr:`dominant_hz`); otherwise None.
    """

    def __init__(self, config: StftConfig | None = None) -> None:
        config = config or StftConfig()
        self.config = config
        self._win = config.window_array()
        self._freqs = config.freqs_hz()
        self._band = config.search_band()
        self._buf = np.zeros(config.window_len)
        self._seg = np.empty(config.window_len)  # the window in time order, oldest first
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self._buf[:] = 0.0
        self._n = 0
        self.dominant_hz: float | None = None
        self.magnitude: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        """Samples pushed since the last reset."""
        return self._n

    def push(self, sample: float) -> float | None:
        """Add one sample; the new dominant frequency [Hz] when a window completes."""
        N, hop = self.config.window_len, self.config.hop
        self._buf[self._n % N] = float(sample)  # ring buffer, oldest at index n % N
        self._n += 1
        if self._n < N or (self._n - N) % hop:
            return None
        return self._analyse()

    def _analyse(self) -> float:
        """The dominant frequency [Hz] of the window in the ring buffer (set
        :attr:`magnitude` and :attr:`dominant_hz`)."""
        N = self.config.window_len
        # The ring buffer in time order (np.roll's values, into a kept array), less its mean.
        i, buf, seg = self._n % N, self._buf, self._seg
        seg[:N - i] = buf[i:]
        seg[N - i:] = buf[:i]
        seg = seg - seg.sum() / N
        self.magnitude = np.abs(np.fft.rfft(seg * self._win, n=self.config.nfft))
        self.dominant_hz = _peak(self._freqs, self.magnitude, self._band)
        return self.dominant_hz

    def _analyse_ring(self, ring: np.ndarray, n: int) -> float:
        """:meth:`_analyse` of a ring buffer kept elsewhere (the compiled loop's) after
        ``n`` samples: it becomes this analyser's."""
        self._buf[:] = ring
        self._n = n
        return self._analyse()


@dataclass
class GainSwitching(EstimatingController):
    """Runtime H∞ gain switching: u = −K x̂ with K ∈ {K1, K2} chosen by the SMA spectrum.

    A :class:`halfcar_mj.protocol.Controller`. One estimator (or the true state,
    ``estimator=None``) serves both gains, fed the force really delivered, as in
    :class:`linear_design.controllers.StateFeedback`. K1 while y[2]'s dominant frequency is
    below ``threshold_hz`` (± ``hysteresis_hz``/2), else K2; at most one switch per
    ``dwell_s``; K1 before the first full window (Section 7.2.2; docs/controllers.md). Each
    switch appends ``{"t", "event": "gain_switch", "from", "to", "dominant_hz"}`` to :attr:`events`.

    Parameters
    ----------
    K1, K2 : ndarray, shape (8,)
        Gains for u = −K x [N per SI state unit].
    estimator : kalman.KalmanEstimator or None
    force_limit_per_motor, threshold_hz, dwell_s, hysteresis_hz : float, keyword-only
        [N], [Hz], minimum time between switches [s], [Hz].
    stft : StftConfig, keyword-only
        Its ``fs_hz`` must be the tick rate.
    gain_names : (str, str), keyword-only
    name : str, keyword-only

    Attributes
    ----------
    active_gain : str
        Name of the gain in use (telemetry).
    dominant_log, gain_log : list of float, list of str
        At each tick: latest dominant frequency [Hz] (NaN before the first window), gain.
    """

    K1: np.ndarray
    K2: np.ndarray
    estimator: Any
    _: KW_ONLY
    force_limit_per_motor: float
    threshold_hz: float = THRESHOLD_HZ
    dwell_s: float = 0.5
    hysteresis_hz: float = 0.0
    stft: StftConfig = field(default_factory=StftConfig)
    gain_names: tuple[str, str] = ("K1", "K2")
    name: str = "hinf-switch"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    x_hat_log: list[np.ndarray] = field(default_factory=list, repr=False)
    dominant_log: list[float] = field(default_factory=list, repr=False)
    gain_log: list[str] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.K1 = self._gain("K1", self.K1)
        self.K2 = self._gain("K2", self.K2)
        check_range("force_limit_per_motor", self.force_limit_per_motor, 0.0, math.inf, unit="N")
        check_range("threshold_hz", self.threshold_hz, 0.0, self.stft.fs_hz / 2, low_inclusive=False, unit="Hz")
        check_range("dwell_s", self.dwell_s, 0.0, 1e6, unit="s")
        check_range("hysteresis_hz", self.hysteresis_hz, 0.0, 2 * self.threshold_hz, high_inclusive=False, unit="Hz")
        if len(self.gain_names) != 2 or self.gain_names[0] == self.gain_names[1]:
            raise InputError("gain_names", self.gain_names, "two distinct names")
        self._spec = StreamingSpectrum(self.stft)
        self._reset_state()

    @staticmethod
    def _gain(name: str, K: Any) -> np.ndarray:
        k = np.asarray(K, dtype=float).reshape(-1)
        if k.shape != (8,) or not np.all(np.isfinite(k)):
            raise InputError(name, np.asarray(K).tolist(), "8 finite gains for u = -K x")
        return k

    def _reset_state(self) -> None:
        self._u_applied = 0.0
        self._which = 0
        self._t_switch = -math.inf
        self._t_prev: float | None = None
        self.active_gain = self.gain_names[0]

    @property
    def K(self) -> np.ndarray:
        """The gain in use, shape (8,)."""
        return self.K2 if self._which else self.K1

    def reset(self) -> None:
        """Back to K1, empty spectrum, zero estimate and remembered force, logs cleared."""
        self._reset_state()
        self._spec.reset()
        self._reset_estimation()
        self.dominant_log.clear()
        self.gain_log.clear()

    def _check_rate(self, t: float) -> None:
        # The analyser counts samples: ticks at another rate would scale every frequency.
        if self._t_prev is not None:
            dt = t - self._t_prev
            if abs(dt * self.stft.fs_hz - 1.0) > 1e-3:
                raise InputError("control_dt", dt, f"ticks every 1/fs = {1 / self.stft.fs_hz:g} s (StftConfig.fs_hz)")
        self._t_prev = t

    def _decide(self, t: float) -> None:
        f = self._spec.dominant_hz
        if f is None:
            return
        want, _ = switch_choice(self._which, f, t, self._t_switch, self.threshold_hz, 0.5 * self.hysteresis_hz,
                                self.dwell_s)
        if want != self._which:
            self.events.append({"t": float(t), "event": "gain_switch", "from": self.gain_names[self._which],
                                "to": self.gain_names[want], "dominant_hz": float(f)})
            self._which = want
            self._t_switch = t
            self.active_gain = self.gain_names[want]

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        """Total force command [N] (see :class:`halfcar_mj.protocol.Controller`)."""
        self._listen(t, y)
        return self._command(self._estimate(y, x_true))

    def _listen(self, t: float, y: np.ndarray) -> None:
        """The tick's reading into the spectrum, and the gain it decides."""
        self._check_rate(float(t))
        self._spec.push(float(y[2]))
        self._decide(float(t))

    def _command(self, x_hat: np.ndarray) -> float:
        d = self._spec.dominant_hz
        self.dominant_log.append(math.nan if d is None else d)
        self.gain_log.append(self.active_gain)
        return self._remember(-float(self.K @ x_hat))

    def _compiled_command(self, t: float, y: np.ndarray, x_hat: np.ndarray) -> float:
        self._listen(t, y)
        return self._command(x_hat)

    def compiled_law(self) -> FeedbackLaw | None:
        """For :mod:`halfcar_mj.compiled`: the filter, the ring buffer, the gain choice and
        u = −K x̂ in the kernel, and each complete window's spectrum here
        (:class:`halfcar_mj.laws.SwitchingLaw`); the whole law here for a subclass
        that listens, decides or commands otherwise, or another analyser (None: a
        subclass with its own tick, estimate or applied force, or a filterpy filter)."""
        cls = type(self)
        if cls.tick is not GainSwitching.tick:
            return None
        fb = self._command_law(self._compiled_command)
        if fb is None or any(getattr(cls, name) is not getattr(GainSwitching, name)
                             for name in ("_listen", "_decide", "_command", "_check_rate", "_compiled_command")) \
                or type(self._spec) is not StreamingSpectrum:
            return fb
        spec, cfg = self._spec, self.stft
        law = SwitchingLaw(
            K1=self.K1, K2=self.K2, threshold_hz=float(self.threshold_hz),
            half_hysteresis_hz=0.5 * self.hysteresis_hz, dwell_s=float(self.dwell_s),
            hop=cfg.hop, fs_hz=float(cfg.fs_hz), analyse=spec._analyse_ring,
            state=lambda: (spec._buf.copy(), spec._n, math.nan if spec.dominant_hz is None else spec.dominant_hz,
                           self._which, self._t_switch),
            commit=self._commit_switching)
        return dataclasses.replace(fb, switching=law)

    def _commit_switching(self, rows: np.ndarray, ring: np.ndarray, n: int, dominant: float, in_use: int,
                          t_switch: float) -> None:
        """A compiled block's ticks (dominant frequency or NaN, gain, t: rows (nb, 3)) and the
        law's state after it (the ring buffer, the samples taken, the dominant frequency, the
        gain in use, the time of the last switch): the logs, the switch events and the
        analyser as the Python ticks leave them."""
        names = self.gain_names
        which = rows[:, 1].astype(np.int64)
        before = np.concatenate(([self._which], which[:-1]))
        for j in np.flatnonzero(which != before):
            self.events.append({"t": float(rows[j, 2]), "event": "gain_switch", "from": names[before[j]],
                                "to": names[which[j]], "dominant_hz": float(rows[j, 0])})
        self.dominant_log.extend(rows[:, 0].tolist())
        self.gain_log.extend([names[w] for w in which.tolist()])
        spec = self._spec
        spec._buf[:] = ring
        spec._n = n
        spec.dominant_hz = None if math.isnan(dominant) else dominant
        self._which = in_use
        self._t_switch = t_switch
        self.active_gain = names[self._which]
        self._t_prev = float(rows[-1, 2])


@dataclass(frozen=True)
class Crossover:
    """One crossing of the closed-loop SMA PSDs of two gains: ``freq_hz`` [Hz], and
    ``k2_better_above`` (K2's PSD drops below K1's with increasing frequency)."""

    freq_hz: float
    k2_better_above: bool


def crossover_frequency(
    plant: Plant,
    K1: np.ndarray,
    K2: np.ndarray,
    spectrum: analysis.RoadSpectrum,
    *,
    f_range: tuple[float, float] = (0.5, 20.0),
    n_grid: int = 4000,
) -> tuple[Crossover, ...]:
    """Frequencies where the SMA PSDs of u = −K1 x and u = −K2 x cross (Figure 5.5).

    Sign changes of d(f) = ln PSD₂(f) − ln PSD₁(f) on a log grid, refined by Brent's
    method to 1e-10 Hz. The road spectrum cancels in d; the delayed rear input puts
    notches into both PSDs, so several crossings are normal.

    Parameters
    ----------
    plant : Plant
    K1, K2 : ndarray, shape (8,)
        u = −K x, true states; both loops must be stable.
    spectrum : RoadSpectrum
    f_range, n_grid : (float, float), int, keyword-only
        The search band [Hz], 0 < low < high, and its grid's points.

    Returns
    -------
    tuple of Crossover
        Sorted by frequency; empty if the curves do not cross in the range.
    """
    lo, hi = (float(v) for v in f_range)
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise InputError("f_range", f_range, "0 < low < high, finite [Hz]")
    if n_grid < 10:
        raise InputError("n_grid", n_grid, "at least 10 points")
    for name, K in (("K1", K1), ("K2", K2)):
        if not analysis.is_stable(plant, K):
            raise InputError(name, "unstable closed loop", "a gain that stabilises the plant (a PSD needs a stable loop)")

    def d(f: np.ndarray | float) -> np.ndarray:
        fa = np.atleast_1d(np.asarray(f, float))
        p1 = analysis.output_psd(plant, "sma", fa, spectrum, K=K1)
        p2 = analysis.output_psd(plant, "sma", fa, spectrum, K=K2)
        tiny = np.finfo(float).tiny
        return np.log(np.maximum(p2, tiny)) - np.log(np.maximum(p1, tiny))

    f = np.geomspace(lo, hi, n_grid)
    v = d(f)
    out: list[Crossover] = []
    for i in np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0):
        r = scipy.optimize.brentq(lambda z: float(d(z)[0]), f[i], f[i + 1], xtol=1e-10)
        out.append(Crossover(freq_hz=float(r), k2_better_above=bool(v[i] > 0 > v[i + 1])))
    for i in np.flatnonzero(v == 0.0):  # exact grid hits (rare)
        if 0 < i < n_grid - 1 and np.sign(v[i - 1]) * np.sign(v[i + 1]) < 0:
            out.append(Crossover(freq_hz=float(f[i]), k2_better_above=bool(v[i - 1] > 0)))
    return tuple(sorted(out, key=lambda c: c.freq_hz))
