"""Sampled, noisy measurements y = [z̈_r, θ̇, z̈_s] (Eq 2.6, Table 3.1).

Accelerometers read specific force f = a − g along their own axes (MuJoCo's
``accelerometer`` in the site frame); :func:`vertical_accel_from_specific_force` gives
the vertical acceleration the controllers expect: exact on the hub, O(θ²)·g off on the
pitching body (:func:`conversion_error_bound`). White Gaussian noise of the Table 3.1
variances, seeded, once per sample; optional MEMS imperfections (:class:`SensorChain`).
See docs/conventions.md, Section 7.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from halfcar_mj import jit
from halfcar_mj.errors import InputError, check_range

__all__ = [
    "chain_start",
    "chain_step",
    "SensorImperfections",
    "SensorChain",
    "ChainDesign",
    "chain_design",
    "quantise",
    "SensorNoise",
    "TABLE_3_1",
    "RIDE_HEIGHT",
    "SENSOR_SETS",
    "MEASURED_CHANNELS",
    "RIDE_HEIGHT_CHANNELS",
    "vertical_accel_from_specific_force",
    "conversion_error_bound",
]


@dataclass(frozen=True, kw_only=True)
class SensorNoise:
    """Noise variances of the three measurements and the sampling period.

    Attributes
    ----------
    var_unsprung_acc_rear, var_pitch_rate, var_sma : float
        [m²/s⁴], [rad²/s²], [m²/s⁴]
    period_s : float
        Sampling period [s].
    """

    var_unsprung_acc_rear: float
    var_pitch_rate: float
    var_sma: float
    period_s: float
    #: The optional ride-height preset (:data:`RIDE_HEIGHT`): a front hub accelerometer
    #: [m²/s⁴] and two suspension-deflection sensors [m²]; both None (Table 3.1) or both set.
    var_unsprung_acc_front: float | None = None
    var_susp_defl: float | None = None

    def __post_init__(self) -> None:
        for name in ("var_unsprung_acc_rear", "var_pitch_rate", "var_sma"):
            check_range(name, getattr(self, name), 0.0, 1e6)
        check_range("period_s", self.period_s, 0.0, 10.0, low_inclusive=False, unit="s")
        extra = (self.var_unsprung_acc_front, self.var_susp_defl)
        if (extra[0] is None) != (extra[1] is None):
            raise InputError("sensors", extra, "both var_unsprung_acc_front and var_susp_defl, or neither")
        if self.extended:
            check_range("var_unsprung_acc_front", self.var_unsprung_acc_front, 0.0, 1e6, low_inclusive=False)
            check_range("var_susp_defl", self.var_susp_defl, 0.0, 1.0, low_inclusive=False)

    @property
    def extended(self) -> bool:
        """Whether the ride-height channels (z̈_f, x3, x4) are measured too."""
        return self.var_susp_defl is not None

    @property
    def channels(self) -> tuple[str, ...]:
        """The measured outputs in order (``linear_design.plant`` output names)."""
        return MEASURED_CHANNELS + (RIDE_HEIGHT_CHANNELS if self.extended else ())

    @property
    def variances(self) -> np.ndarray:
        """Variances in the order of y = [z̈_r, θ̇, z̈_s(, z̈_f, x3, x4)], shape (3,) or (6,)."""
        v = [self.var_unsprung_acc_rear, self.var_pitch_rate, self.var_sma]
        if self.extended:
            v += [self.var_unsprung_acc_front, self.var_susp_defl, self.var_susp_defl]
        return np.array(v)

    @property
    def R(self) -> np.ndarray:
        """Measurement covariance, shape (m, m), m = len(channels)."""
        return np.diag(self.variances)


#: The measured outputs of Eq 2.6 (``linear_design.plant.MEASURED_OUTPUTS``): z̈_r, θ̇, z̈_s.
MEASURED_CHANNELS: tuple[str, ...] = ("unsprung_acc_rear", "pitch_rate", "sma")
#: The ride-height preset's further channels: front hub acceleration, front and rear
#: suspension deflection (x3, x4, > 0 compression).
RIDE_HEIGHT_CHANNELS: tuple[str, ...] = ("unsprung_acc_front", "susp_defl_front", "susp_defl_rear")

#: Table 3.1 (and Table 5.3): z̈_u 0.4 m²/s⁴, θ̇ 0.0001 rad²/s², z̈_s 0.001 m²/s⁴, 10 ms.
TABLE_3_1 = SensorNoise(var_unsprung_acc_rear=0.4, var_pitch_rate=0.0001, var_sma=0.001, period_s=0.01)

#: Table 3.1 plus a front hub accelerometer (Table 3.1's unsprung variance, 0.4 m²/s⁴)
#: and two ride-height sensors, σ = 0.5 mm (var 2.5e-7 m²: ±0.5 % of a 100 mm span, what
#: a Hall-effect angle sensor on the control arm gives). CLI ``--sensors ride_height``.
RIDE_HEIGHT = SensorNoise(var_unsprung_acc_rear=0.4, var_pitch_rate=0.0001, var_sma=0.001, period_s=0.01,
                          var_unsprung_acc_front=0.4, var_susp_defl=2.5e-7)

#: Named sensor sets (the CLI's ``--sensors``).
SENSOR_SETS: dict[str, SensorNoise] = {"table_3_1": TABLE_3_1, "ride_height": RIDE_HEIGHT}


def vertical_accel_from_specific_force(f_axis_z: np.ndarray | float, gravity: float) -> np.ndarray | float:
    """Vertical acceleration z̈ = f_z − g from an accelerometer's z-axis specific force
    (exact for a vertical axis; O(θ²) off on a pitching body).

    Parameters
    ----------
    f_axis_z : float or ndarray
        Specific force along the sensor's z axis [m/s²] (reads +g at rest).
    gravity : float
        [m/s²]
    """
    return f_axis_z - gravity


def conversion_error_bound(theta_max: float, accel_x_max: float, gravity: float) -> float:
    """Bound on |z̈_true − (f_z' − g)| for a body-fixed accelerometer [m/s²].

    f_z' = (z̈ + g)·cos θ + ẍ·sin θ, so the error is at most
    (|z̈| + g)(1 − cos θ) + |ẍ| |sin θ| ≈ g θ²/2 + |ẍ| θ; ``accel_x_max`` bounds the
    sensor point's horizontal acceleration.
    """
    th = abs(theta_max)
    return 2.0 * gravity * (1.0 - np.cos(th)) + abs(accel_x_max) * np.sin(th)


@dataclass(frozen=True, kw_only=True)
class SensorImperfections:
    """What real MEMS sensors add to a reading beyond white noise (VehicleParams ``sensor_*``).

    Attributes
    ----------
    acc_bias, gyro_bias : float
        Standard deviation of the turn-on bias, once per run and channel [m/s², rad/s].
    acc_bias_walk, gyro_bias_walk : float
        Bias random-walk intensity [m/s²/√s, rad/s/√s] (a step of intensity·√period a sample).
    acc_lsb, gyro_lsb : float
        Quantisation step [m/s², rad/s]; 0: none.
    filter_cutoff_hz : float
        Anti-aliasing cut-off [Hz] (second-order Butterworth at the physics rate); 0: none.
    latency_s : float
        Delay from sensing to the controller's reading [s], whole physics steps.
    """

    acc_bias: float = 0.0
    acc_bias_walk: float = 0.0
    acc_lsb: float = 0.0
    gyro_bias: float = 0.0
    gyro_bias_walk: float = 0.0
    gyro_lsb: float = 0.0
    filter_cutoff_hz: float = 0.0
    latency_s: float = 0.0

    @classmethod
    def of(cls, params) -> "SensorImperfections":
        """From a :class:`~halfcar_mj.params.VehicleParams`' ``sensor_*`` fields."""
        return cls(acc_bias=params.sensor_acc_bias, acc_bias_walk=params.sensor_acc_bias_walk,
                   acc_lsb=params.sensor_acc_lsb, gyro_bias=params.sensor_gyro_bias,
                   gyro_bias_walk=params.sensor_gyro_bias_walk, gyro_lsb=params.sensor_gyro_lsb,
                   filter_cutoff_hz=params.sensor_filter_cutoff, latency_s=params.sensor_latency)

    @property
    def neutral(self) -> bool:
        """No imperfection: the readings are Table 3.1's (true value plus white noise)."""
        return not any(getattr(self, f) for f in self.__dataclass_fields__)

    @property
    def needs_steps(self) -> bool:
        """Whether the reading depends on the signal between samples (filter or latency)."""
        return self.filter_cutoff_hz > 0.0 or self.latency_s > 0.0

    @property
    def lsb(self) -> np.ndarray | None:
        """Quantisation step per channel of y = [z̈_r, θ̇, z̈_s], or None without quantisation."""
        if self.acc_lsb == 0.0 and self.gyro_lsb == 0.0:
            return None
        return np.array([self.acc_lsb, self.gyro_lsb, self.acc_lsb])


def quantise(y: np.ndarray, lsb: np.ndarray | None) -> np.ndarray:
    """Round readings to their channel's quantisation step (channels with step 0 untouched)."""
    if lsb is None:
        return y
    step = np.where(lsb > 0.0, lsb, 1.0)
    return np.where(lsb > 0.0, np.round(y / step) * step, y)


@dataclass(frozen=True)
class ChainDesign:
    """The constants of a sensor chain (:func:`chain_design`).

    Attributes
    ----------
    delay : int
        Latency in physics steps.
    sigma0, walk : ndarray, shape (3,)
        Turn-on bias standard deviations [m/s², rad/s, m/s²] and walk step per sample.
    sos, zi_unit : ndarray, shapes (sections, 6), (sections, 2), or None
        The anti-aliasing filter and its unit-input steady state; None: no filter.
    """

    delay: int
    sigma0: np.ndarray
    walk: np.ndarray
    sos: np.ndarray | None
    zi_unit: np.ndarray | None


def chain_design(imperfections: SensorImperfections, *, dt: float, period: float) -> ChainDesign:
    """The filter, delay and bias constants of :class:`SensorChain` (and the compiled
    chain) for a physics step ``dt`` and a sampling ``period`` [s].

    Raises ValueError for a latency that is not whole steps or a cut-off at or above Nyquist.
    """
    delay = int(round(imperfections.latency_s / dt))
    if abs(delay * dt - imperfections.latency_s) > 1e-9:
        raise ValueError(f"sensor latency {imperfections.latency_s} s is not a whole number of {dt} s steps")
    sigma0 = np.array([imperfections.acc_bias, imperfections.gyro_bias, imperfections.acc_bias])
    walk = np.sqrt(period) * np.array([imperfections.acc_bias_walk, imperfections.gyro_bias_walk,
                                       imperfections.acc_bias_walk])
    sos = zi_unit = None
    if imperfections.filter_cutoff_hz > 0.0:
        from scipy.signal import butter, sosfilt_zi  # heavy; only real sensors need it

        fs = 1.0 / dt
        if not imperfections.filter_cutoff_hz < 0.5 * fs:
            raise ValueError(f"sensor filter cut-off {imperfections.filter_cutoff_hz} Hz is not below the "
                             f"physics rate's Nyquist frequency {0.5 * fs:g} Hz")
        sos = butter(2, imperfections.filter_cutoff_hz, fs=fs, output="sos")
        zi_unit = sosfilt_zi(sos)  # (sections, 2): steady state for a unit input
    return ChainDesign(delay=delay, sigma0=sigma0, walk=walk, sos=sos, zi_unit=zi_unit)


def chain_start(y, zi_unit, zi, line, bias):
    """The sensor chain at t = 0, in place: its filter (``zi`` (3, sections, 2), from the
    unit steady state ``zi_unit`` (sections, 2)) and delay line (``line`` (delay, 3)) in
    the steady state of the true reading ``y`` (3,), which becomes the reading y + b."""
    for c in range(3):
        for s in range(zi.shape[1]):
            zi[c, s, 0] = zi_unit[s, 0] * y[c]
            zi[c, s, 1] = zi_unit[s, 1] * y[c]
        for d in range(line.shape[0]):
            line[d, c] = y[c]
        y[c] = y[c] + bias[c]


def chain_step(samples, sos, zi, line, bias, walk, eps, walks, y):
    """One tick of the sensor chain, in place: ``samples`` (n, 3), oldest first, through
    the anti-aliasing filter (``sos`` (sections, 6), as SciPy's ``sosfilt``; state ``zi``
    (3, sections, 2)), the latency (``line`` (delay, 3)) and the bias (walking by
    ``walk`` · ``eps`` first where ``walks``); the reading into ``y`` (3,)."""
    n_in = samples.shape[0]
    delay = line.shape[0]
    n_sec = sos.shape[0]
    seq = np.empty(delay + n_in)
    for c in range(3):
        for d in range(delay):
            seq[d] = line[d, c]
        for r in range(n_in):
            x_n = samples[r, c]
            for s in range(n_sec):
                y_n = sos[s, 0] * x_n + zi[c, s, 0]
                zi[c, s, 0] = sos[s, 1] * x_n - sos[s, 4] * y_n + zi[c, s, 1]
                zi[c, s, 1] = sos[s, 2] * x_n - sos[s, 5] * y_n
                x_n = y_n
            seq[delay + r] = x_n
        # the reading `delay` samples back; the line keeps the last `delay`
        y[c] = seq[n_in - 1]
        for d in range(delay):
            line[d, c] = seq[n_in + d]
    if walks:
        for c in range(3):
            bias[c] = bias[c] + walk[c] * eps[c]
    for c in range(3):
        y[c] = y[c] + bias[c]


class SensorChain:
    """The sensors of one run, or of B runs: filter, latency, bias (white noise and
    quantisation are added by :class:`halfcar_mj.loop.NoiseStream`).

    From the true readings of every physics step, the reading of each tick
    (:func:`chain_step`)::

        y_k = delay_L(butter2(y_true))(t_k) + b_k,    b_{k+1} = b_k + σ_w·√T·N(0, 1)

    Parameters
    ----------
    imperfections : SensorImperfections
    dt, period : float
        Physics step, sampling period [s].
    rngs : numpy.random.Generator or list of them
        For the biases and their walks: one per run (a list for a batch), apart from
        the white-noise generators.
    y0 : ndarray, shape (3,) or (B, 3)
        The true reading at t = 0 (filter and delay line start in its steady state).
    """

    def __init__(self, imperfections: SensorImperfections, *, dt: float, period: float,
                 rngs: np.random.Generator | list[np.random.Generator], y0: np.ndarray) -> None:
        self.imp = imperfections
        self.batched = isinstance(rngs, (list, tuple))
        self.rngs = list(rngs) if self.batched else [rngs]
        B = len(self.rngs)
        y0 = np.asarray(y0, dtype=float).reshape(B, 3)
        design = chain_design(imperfections, dt=dt, period=period)
        self.delay, self.walk = design.delay, np.array(design.walk, dtype=float)
        self.walks = bool(self.walk.any())
        self.bias = np.stack([design.sigma0 * r.standard_normal(3) for r in self.rngs])
        self.sos = np.zeros((0, 6)) if design.sos is None else np.ascontiguousarray(design.sos, dtype=float)
        zi_unit = np.zeros((0, 2)) if design.sos is None else np.ascontiguousarray(design.zi_unit, dtype=float)
        self.zi = np.zeros((B, 3, self.sos.shape[0], 2))
        self.line = np.zeros((B, self.delay, 3))
        self._y0 = y0.copy()
        start = jit.fast(chain_start)
        for b in range(B):
            start(self._y0[b], zi_unit, self.zi[b], self.line[b], self.bias[b])
        self._no_walk = np.zeros(3)

    def start(self) -> np.ndarray:
        """The reading at t = 0: (3,) or (B, 3)."""
        return self._out(self._y0.copy())

    def tick(self, samples: np.ndarray) -> np.ndarray:
        """The reading at the next tick from the true readings of the physics steps since the last.

        ``samples``: (n_sub, 3), or (B, n_sub, 3) for a batch: the steps' times after
        the previous tick up to and including this one.
        """
        s = np.ascontiguousarray(np.asarray(samples, dtype=float).reshape(len(self.rngs), -1, 3))
        y = np.empty((len(self.rngs), 3))
        step = jit.fast(chain_step)
        for b, r in enumerate(self.rngs):
            eps = r.standard_normal(3) if self.walks else self._no_walk
            step(s[b], self.sos, self.zi[b], self.line[b], self.bias[b], self.walk, eps, self.walks, y[b])
        return self._out(y)

    def _out(self, y: np.ndarray) -> np.ndarray:
        return y if self.batched else y[0]
