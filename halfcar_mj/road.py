"""Road profiles h(x) and the inputs both wheels of the half car see.

Road specs are strings as on the command line (grammar and options: ``docs/formats.md``,
:func:`parse_spec`)::

    iso:C                       ISO 8608 class C, all defaults
    iso:D:gen=shape:alpha=0.1   first-order shape filter (Eq 2.12-2.13) instead
    bump:height=0.05,length=0.5[,start=10]
    sine:amplitude=0.01,wavelength=5[,start=10]
    pothole:depth=0.05,length=0.3[,start=10]
    cleat:height=0.02,length=0.3[,start=10]
    flat
    file:PATH.csv               two columns x,h [m], optional header row

An option of one generator given to the other (``nmin``/``nmax`` to ``shape``,
``alpha`` to ``spectral``) is an error, not silently ignored; :meth:`RoadSpec.canonical`
always names the Table 2.2 level (sources disagree on what a "class C road" means).

Conventions: x [m] along the road from the rear wheel's starting point, h [m] up.
Spatial PSDs are one-sided in n [cycles/m] [m³]; temporal PSDs one-sided in f [Hz]
[m²/Hz]. Bad input raises :class:`~halfcar_mj.errors.InputError` on one line, checked
against the stated limits (the ``MAX_*`` constants) before anything is allocated.
"""

from __future__ import annotations

import array
import csv
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from numbers import Integral
from typing import Any, BinaryIO

import numpy as np
from scipy.fft import next_fast_len

from halfcar_mj import seeding
from halfcar_mj.errors import SHOW_MAX, InputError, check_range, oneline, path_name, show, show_path
from halfcar_mj.userfile import open_regular

__all__ = [
    "generator_samples",
    "feature_dx",
    "OBSTACLE_STEPS",
    "ISO8608_CLASSES",
    "ISO8608_N0",
    "ISO8608_W",
    "DEFAULT_N_MIN",
    "DEFAULT_N_MAX",
    "DEFAULT_ALPHA",
    "DEFAULT_START_M",
    "MAX_PROFILE_SAMPLES",
    "MAX_SPECTRAL_FFT",
    "MIN_SPATIAL_FREQ",
    "MAX_SPATIAL_FREQ",
    "MAX_FEATURE_HEIGHT_M",
    "MAX_ROAD_DISTANCE_M",
    "MAX_SEED",
    "MAX_ROAD_FILE_BYTES",
    "LEVELS",
    "GENERATORS",
    "ISO8608Spectrum",
    "ShapeFilterSpectrum",
    "RoadSpec",
    "parse_spec",
    "profile",
    "road_height_at",
    "road_slope_at",
    "wheel_inputs",
    "wheel_velocities",
    "required_length",
    "velocity_intensity",
]

#: Table 2.2 (from ISO 8608): geometric mean of G_d(n0) per class [m³]; class limits are
#: /2 and ×2 (the neighbours' boundaries), none below A or above H.
ISO8608_CLASSES: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}
#: Reference spatial frequency n0 of Eq 2.10 / ISO 8608 [cycles/m].
ISO8608_N0 = 0.1
#: Waviness w of Eq 2.10 (ISO 8608 classification uses w = 2) [-].
ISO8608_W = 2.0
#: Default band of the spectral generator [cycles/m] (ISO 8608 classification range).
DEFAULT_N_MIN = 0.011
DEFAULT_N_MAX = 2.83
#: Default breakaway of the shape filter [rad/m]: 2π·DEFAULT_N_MIN, the spectral lower band edge.
DEFAULT_ALPHA = 2.0 * math.pi * DEFAULT_N_MIN
#: Default start of bump and sine roads [m]: 10 m of flat road to settle the car first.
DEFAULT_START_M = 10.0
#: Table 2.2 columns.
LEVELS = ("mean", "lower", "upper")
#: Random road generators.
GENERATORS = ("spectral", "shape")

#: Most grid points of one profile, and most data rows of a road file [samples]: 500 km at
#: the default 5 cm grid, beyond any run configuration (guards the Python API's memory).
MAX_PROFILE_SAMPLES = 10_000_000
#: Longest record the spectral generator pads to [points] (2**23, 64 MiB per float64
#: array): padding beyond the profile itself is only for the resolution nmin/2.
MAX_SPECTRAL_FFT = 2**23
#: Band of the spatial-frequency options nmin, nmax [cycles/m]: wavelengths 1000 km (longer
#: than any run) to 1 mm (finer than a contact patch); alpha [rad/m] in 2π times this band.
MIN_SPATIAL_FREQ = 1e-6
MAX_SPATIAL_FREQ = 1e3
#: Largest bump height and sine amplitude [m]: road features beyond ±2 m are not roads.
MAX_FEATURE_HEIGHT_M = 2.0
#: Largest bump length, sine wavelength and start [m]: 1000 km, 2.5 times the longest run.
MAX_ROAD_DISTANCE_M = 1.0e6
#: Largest seed [-]: seeds are recorded as int64.
MAX_SEED = 2**63 - 1
#: Largest road file [bytes] (256 MiB), refused unread; shorter ones hit the sample limit first.
MAX_ROAD_FILE_BYTES = 256 * 2**20
#: Longest line of a road file [bytes] (2 MiB): two fields of at most
#: csv.field_size_limit() = 128 Ki characters of at most 4 UTF-8 bytes each.
_MAX_LINE_BYTES = 2 * 2**20
#: A carriage return not followed by a newline: a line end in old Mac files, as for
#: Python's universal newlines (which the csv module relies on).
_LONE_CR = re.compile(r"(?<=\r)(?!\n)")

_LEVEL_FACTOR = {"lower": 0.5, "mean": 1.0, "upper": 2.0}


def _check_speed(speed_mps: Any) -> float:
    return check_range("speed_mps", speed_mps, 0.0, math.inf, low_inclusive=False,
                       high_inclusive=False, unit="m/s")


def _iso_gd0(road_class: str, level: str) -> float:
    """G_d(n0) [m³] of a class at a level of Table 2.2; raises for a missing limit."""
    if road_class not in ISO8608_CLASSES:
        raise InputError("road class", road_class, "one of A, B, C, D, E, F, G, H (ISO 8608, Table 2.2)")
    if level not in LEVELS:
        raise InputError("road option 'level'", level, "one of mean, lower, upper (Table 2.2 columns)")
    if road_class == "A" and level == "lower":
        raise InputError("road option 'level'", level,
                         "mean or upper for class A (Table 2.2 gives class A no lower limit)")
    if road_class == "H" and level == "upper":
        raise InputError("road option 'level'", level,
                         "mean or lower for class H (Table 2.2 gives class H no upper limit)")
    return ISO8608_CLASSES[road_class] * _LEVEL_FACTOR[level]


# ------------------------------------------------------------------------------- Spectra


@dataclass(frozen=True)
class ISO8608Spectrum:
    """ISO 8608 displacement PSD of one road class (Eq 2.10 with w = 2, n0 = 0.1).

    G_d(n) = G_d(n0)·(n/n0)^(-2) for n_min <= n <= n_max, 0 outside.

    Parameters
    ----------
    road_class : str
        "A" .. "H" (Table 2.2).
    level : str
        "mean" (geometric mean, default), "lower" or "upper" limit of the class.
    n_min, n_max : float
        Band, 0 <= n_min < n_max <= inf [cycles/m]; the default (0, inf) has infinite variance.
    """

    road_class: str
    level: str = "mean"
    n_min: float = 0.0
    n_max: float = math.inf

    def __post_init__(self) -> None:
        _iso_gd0(self.road_class, self.level)
        n_min = check_range("n_min", self.n_min, 0.0, math.inf, high_inclusive=False, unit="cycles/m")
        if isinstance(self.n_max, (int, float)) and not isinstance(self.n_max, bool) and self.n_max == math.inf:
            n_max = math.inf
        else:
            n_max = check_range("n_max", self.n_max, 0.0, math.inf, low_inclusive=False,
                                high_inclusive=False, unit="cycles/m")
        if not n_min < n_max:
            raise InputError("n_max", self.n_max, f"> n_min = {n_min:g} cycles/m")
        object.__setattr__(self, "n_min", n_min)
        object.__setattr__(self, "n_max", n_max)

    @property
    def gd0(self) -> float:
        """G_d(n0) [m³] for this class and level (Table 2.2)."""
        return _iso_gd0(self.road_class, self.level)

    def psd(self, n: Any) -> np.ndarray:
        """One-sided spatial displacement PSD G_d(n) [m³ = m²/(cycles/m)] at ``n`` [cycles/m]
        (any shape): 0 outside [n_min, n_max] and for n < 0, inf at n = 0 when n_min = 0.
        """
        n = np.asarray(n, dtype=float)
        inside = (n >= self.n_min) & (n <= self.n_max) & (n >= 0.0)
        with np.errstate(divide="ignore"):
            g = self.gd0 * (n / ISO8608_N0) ** (-ISO8608_W)
        return np.where(inside, g, 0.0)

    def integral(self, n_lo: Any, n_hi: Any) -> np.ndarray:
        """∫ G_d(n) dn over [n_lo, n_hi] ∩ [n_min, n_max] [m²] (elementwise).

        With w = 2 the antiderivative is −G_d(n0)·n0²/n.
        """
        lo = np.maximum(np.asarray(n_lo, dtype=float), self.n_min)
        hi = np.minimum(np.asarray(n_hi, dtype=float), self.n_max)
        c = self.gd0 * ISO8608_N0**2
        with np.errstate(divide="ignore", invalid="ignore"):
            val = c * (1.0 / lo - 1.0 / hi)
        return np.where(hi > lo, val, 0.0)

    def variance(self) -> float:
        """Variance of the road height over the band, ∫ G_d dn [m²] (inf if n_min = 0)."""
        if self.n_min == 0.0:
            return math.inf
        return float(self.integral(self.n_min, self.n_max))

    def temporal_psd(self, f_hz: Any, speed_mps: float) -> np.ndarray:
        """One-sided PSD [m²/Hz] of the road height under a wheel at speed V > 0 [m/s],
        G_d(f/V)/V, at ``f_hz`` [Hz] (any shape).
        """
        v = _check_speed(speed_mps)
        return self.psd(np.asarray(f_hz, dtype=float) / v) / v

    def velocity_psd(self, f_hz: Any, speed_mps: float) -> np.ndarray:
        """One-sided PSD [(m/s)²/Hz] of the road velocity ż0 under a wheel, (2πf)²·G_d(f/V)/V."""
        f = np.asarray(f_hz, dtype=float)
        with np.errstate(invalid="ignore"):
            out = (2.0 * math.pi * f) ** 2 * self.temporal_psd(f, speed_mps)
        # With w = 2 the velocity PSD is white, (2π)²·G_d(n0)·n0²·V; at f = 0 in an
        # unbounded band the product above is 0·inf, so use that limit there.
        if self.n_min == 0.0:
            white = (2.0 * math.pi) ** 2 * self.gd0 * ISO8608_N0**2 * float(speed_mps)
            out = np.where(f == 0.0, white, out)
        return out


@dataclass(frozen=True)
class ShapeFilterSpectrum:
    r"""First-order shape filter road spectrum (Eq 2.12-2.13).

    S(Ω) = (2ασ²/π) / (α² + Ω²), one-sided in Ω [rad/m], ∫₀^∞ S dΩ = σ²; G(n) = 2π·S(2πn)
    [m³]. At speed V: ż0 = −αV z0 + w, an Ornstein-Uhlenbeck process (correlation length 1/α).

    :meth:`from_iso` matches the high-frequency asymptotes, σ² = π²·G_d(n0)·n0²/α. The
    default α = 2π·0.011 rad/m puts the breakaway at the spectral generator's lower band
    edge; below it the shape filter stays finite where Eq 2.10 diverges.

    Parameters
    ----------
    alpha, sigma2 : float
        Breakaway spatial frequency α > 0 [rad/m]; road height variance σ² > 0 [m²].
    """

    alpha: float
    sigma2: float

    def __post_init__(self) -> None:
        a = check_range("alpha", self.alpha, 0.0, math.inf, low_inclusive=False,
                        high_inclusive=False, unit="rad/m")
        s = check_range("sigma2", self.sigma2, 0.0, math.inf, low_inclusive=False,
                        high_inclusive=False, unit="m^2")
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "sigma2", s)

    @classmethod
    def from_iso(cls, road_class: str, level: str = "mean", *, alpha: float = DEFAULT_ALPHA) -> ShapeFilterSpectrum:
        """Shape filter with the high-frequency asymptote of ISO 8608 class ``road_class``
        ("A" .. "H") at ``level`` ("mean", "lower", "upper"); ``alpha`` [rad/m], default
        :data:`DEFAULT_ALPHA`.
        """
        a = check_range("alpha", alpha, 0.0, math.inf, low_inclusive=False,
                        high_inclusive=False, unit="rad/m")
        gd0 = _iso_gd0(road_class, level)
        return cls(alpha=a, sigma2=math.pi**2 * gd0 * ISO8608_N0**2 / a)

    def psd_angular(self, omega: Any) -> np.ndarray:
        """S(Ω) of Eq 2.12, one-sided in Ω [rad/m]; returns [m²/(rad/m)], shape of ``omega``."""
        om = np.asarray(omega, dtype=float)
        s = (2.0 * self.alpha * self.sigma2 / math.pi) / (self.alpha**2 + om**2)
        return np.where(om >= 0.0, s, 0.0)

    def psd(self, n: Any) -> np.ndarray:
        """One-sided spatial PSD G(n) = 2π·S(2πn) [m³] at ``n`` [cycles/m] (any shape)."""
        n = np.asarray(n, dtype=float)
        return 2.0 * math.pi * self.psd_angular(2.0 * math.pi * n)

    def integral(self, n_lo: Any, n_hi: Any) -> np.ndarray:
        """∫ G(n) dn over [n_lo, n_hi] ∩ [0, inf) [m²]: (2σ²/π)·[atan(2πn/α)]."""
        lo = np.maximum(np.asarray(n_lo, dtype=float), 0.0)
        hi = np.asarray(n_hi, dtype=float)
        k = 2.0 * math.pi / self.alpha
        val = (2.0 * self.sigma2 / math.pi) * (np.arctan(k * hi) - np.arctan(k * lo))
        return np.where(hi > lo, val, 0.0)

    def variance(self) -> float:
        """σ² [m²]."""
        return self.sigma2

    def temporal_psd(self, f_hz: Any, speed_mps: float) -> np.ndarray:
        """One-sided PSD under a wheel at speed V, G(f/V)/V [m²/Hz], shape of ``f_hz``."""
        v = _check_speed(speed_mps)
        return self.psd(np.asarray(f_hz, dtype=float) / v) / v

    def velocity_psd(self, f_hz: Any, speed_mps: float) -> np.ndarray:
        """One-sided PSD of the road velocity, (2πf)²·G(f/V)/V [(m/s)²/Hz], shape of ``f_hz``."""
        f = np.asarray(f_hz, dtype=float)
        return (2.0 * math.pi * f) ** 2 * self.temporal_psd(f, speed_mps)


# -------------------------------------------------------------------------- Spec parsing

_ROAD_ALLOWED = (
    "iso:A..H[:seed=N][:gen=spectral|shape][:level=mean|lower|upper][:nmin=F][:nmax=F][:alpha=F], "
    "bump:height=H,length=L[,start=X0], sine:amplitude=A,wavelength=W[,start=X0], "
    "pothole:depth=D,length=L[,start=X0], cleat:height=H,length=L[,start=X0], flat, file:PATH.csv"
)
_ISO_KEYS = ("seed", "gen", "level", "nmin", "nmax", "alpha")
_DET_KEYS = {
    "bump": ("height", "length", "start"),
    "sine": ("amplitude", "wavelength", "start"),
    "pothole": ("depth", "length", "start"),
    "cleat": ("height", "length", "start"),
}
_REQUIRED = {"bump": ("height", "length"), "sine": ("amplitude", "wavelength"), "pothole": ("depth", "length"),
             "cleat": ("height", "length")}
#: Road steps across the shortest obstacle (pothole or cleat length) at least: the
#: run's road grid is refined to resolve it (:func:`feature_dx`).
OBSTACLE_STEPS = 30
_SEP = re.compile(r"[:,]")


def _fmt(v: Any) -> str:
    """Shortest round-trip text of a number (10.0 → '10', 0.011 → '0.011')."""
    if isinstance(v, float):
        s = repr(v)
        return s[:-2] if s.endswith(".0") else s
    return str(v)


def _opt_float(key: str, text: str, *, unit: str, low: float, high: float, low_inclusive: bool,
               note: str = "") -> float:
    """A numeric option: finite, in ``low < v <= high`` (``low <= v`` if ``low_inclusive``)."""
    lo = "[" if low_inclusive else "("
    allowed = f"a finite number in {lo}{low:g}, {high:g}] {unit}" + (f" ({note})" if note else "")
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"road option '{key}'", show(text), allowed) from None
    # float() never overflows on text ('1e999' is inf), so isfinite covers huge values.
    if not math.isfinite(v) or v > high or v < low or (v == low and not low_inclusive):
        raise InputError(f"road option '{key}'", show(text), allowed)
    return v


def _check_seed(parameter: str, value: Any, shown: Any) -> int:
    """``value`` as a seed in [0, MAX_SEED], else an InputError naming ``parameter``."""
    if isinstance(value, bool) or not isinstance(value, Integral) or not 0 <= value <= MAX_SEED:
        raise InputError(parameter, show(shown), "an integer in [0, 2**63 - 1]")
    return int(value)


def _opt_seed(text: str) -> int:
    try:
        # int() refuses text over 4300 digits with a ValueError, so this is bounded too.
        v = int(text)
    except ValueError:
        v = None
    return _check_seed("road option 'seed'", v, text)


def _split_options(kind: str, tokens: list[str], keys: tuple[str, ...], spec: str) -> dict[str, str]:
    raw: dict[str, str] = {}
    for tok in tokens:
        tok = tok.strip()
        if not tok:
            raise InputError("road", show(spec), f"no empty option between separators; {_ROAD_ALLOWED}")
        if "=" not in tok:
            raise InputError("road", show(spec), f"options as key=value after '{kind}:'; {_ROAD_ALLOWED}")
        key, _, val = tok.partition("=")
        key, val = key.strip().lower(), val.strip()
        if key not in keys:
            # The key is the user's text: escaped and clipped, it may hold a newline.
            raise InputError(f"road option '{oneline(key, 30)}'", show(tok),
                             f"for {kind} roads one of {', '.join(keys)}")
        if key in raw:
            raise InputError(f"road option '{key}'", show(tok), "each option at most once")
        raw[key] = val
    return raw


@dataclass(frozen=True)
class RoadSpec:
    """A parsed road spec, every default resolved; ``parse_spec(s.canonical()) == s``.

    Attributes
    ----------
    kind : str
        "iso", "bump", "sine", "pothole", "cleat", "flat" or "file".
    options : tuple of (str, value)
        Resolved options in canonical order. iso: ``road_class``, ``gen``, ``level``,
        ``nmin``, ``nmax`` [cycles/m] (spectral) or ``alpha`` [rad/m] (shape), ``seed`` if
        given. bump, cleat: ``height``, ``length``, ``start``; sine: ``amplitude``,
        ``wavelength``, ``start``; pothole: ``depth``, ``length``, ``start`` [m]. file: ``path``.
    """

    kind: str
    options: tuple[tuple[str, Any], ...] = ()

    def option(self, key: str, default: Any = None) -> Any:
        """Value of one option, or ``default`` when absent."""
        for k, v in self.options:
            if k == key:
                return v
        return default

    @property
    def seed(self) -> int | None:
        """Seed given inside the spec (overrides :func:`profile`'s argument), or None."""
        return self.option("seed")

    def canonical(self) -> str:
        """Normalised spec naming the road exactly, defaults included.

        Examples: ``iso:C:gen=spectral:level=mean:nmin=0.011:nmax=2.83``,
        ``iso:D:gen=shape:level=mean:alpha=0.06911503837897544:seed=3``,
        ``bump:height=0.05,length=0.5,start=10``, ``flat``, ``file:road.csv``.
        """
        if self.kind == "flat":
            return "flat"
        if self.kind == "file":
            return f"file:{self.option('path')}"
        if self.kind == "iso":
            parts = [f"iso:{self.option('road_class')}"]
            parts += [f"{k}={_fmt(v)}" for k, v in self.options if k != "road_class"]
            return ":".join(parts)
        body = ",".join(f"{k}={_fmt(v)}" for k, v in self.options)
        return f"{self.kind}:{body}"

    def spectrum(self) -> ISO8608Spectrum | ShapeFilterSpectrum | None:
        """Spectrum the generated road follows (iso specs), else None.

        ``gen=spectral``: the band-limited :class:`ISO8608Spectrum`;
        ``gen=shape``: :meth:`ShapeFilterSpectrum.from_iso` with the spec's α.
        """
        if self.kind != "iso":
            return None
        cls, level = self.option("road_class"), self.option("level")
        if self.option("gen") == "shape":
            return ShapeFilterSpectrum.from_iso(cls, level, alpha=self.option("alpha"))
        return ISO8608Spectrum(cls, level, self.option("nmin"), self.option("nmax"))

    def iso_spectrum(self) -> ISO8608Spectrum | None:
        """The ISO 8608 target spectrum of an iso spec over its band (both generators), else None.

        For ``gen=shape`` the band is the default 0.011-2.83 cycles/m.
        """
        if self.kind != "iso":
            return None
        return ISO8608Spectrum(self.option("road_class"), self.option("level"),
                               self.option("nmin", DEFAULT_N_MIN), self.option("nmax", DEFAULT_N_MAX))


def velocity_intensity(road_class: str, speed_mps: float, *, level: str = "mean") -> float:
    """Two-sided white-noise intensity of the road velocity under a wheel [m²/s].

    For unlimited ISO 8608 G_d(n) = G_d(n0)(n/n0)⁻², the one-sided velocity PSD is
    (2π n0)² G_d(n0) V; W (E[ż0(t) ż0(s)] = W δ(t − s)) is half of it. Used by the LQ
    frontier's road and the road-matched Kalman filter.
    """
    speed = _check_speed(speed_mps)
    return 0.5 * (2.0 * math.pi * ISO8608_N0) ** 2 * _iso_gd0(road_class, level) * speed


def parse_spec(spec: str) -> RoadSpec:
    """Parse a road spec string, e.g. ``"iso:C:seed=3"``, into a :class:`RoadSpec`.

    Raises InputError for an unknown kind, class or option, a duplicated or missing option,
    a non-numeric, non-finite or non-positive value, a missing Table 2.2 limit, or an option
    of the other generator.
    """
    if not isinstance(spec, str):
        raise InputError("road", show(spec), _ROAD_ALLOWED)
    s = spec.strip()
    kind, sep, rest = s.partition(":")
    kind = kind.strip().lower()
    if kind == "flat":
        if sep and rest.strip():
            raise InputError("road", show(spec), "'flat' takes no options")
        return RoadSpec("flat")
    if kind == "file":
        path = rest.strip()
        if not path:
            raise InputError("road", show(spec), "file:PATH.csv with a non-empty path")
        return RoadSpec("file", (("path", path),))
    if kind == "iso":
        return _parse_iso(spec, rest)
    if kind in _DET_KEYS:
        return _parse_deterministic(spec, kind, rest)
    raise InputError("road", show(spec), _ROAD_ALLOWED)


def _parse_iso(spec: str, rest: str) -> RoadSpec:
    tokens = _SEP.split(rest) if rest else [""]
    road_class = tokens[0].strip().upper()
    if road_class not in ISO8608_CLASSES:
        raise InputError("road", show(spec),
                         "iso:CLASS with CLASS one of A, B, C, D, E, F, G, H (ISO 8608, Table 2.2)")
    raw = _split_options("iso", tokens[1:], _ISO_KEYS, spec)
    gen = raw.get("gen", "spectral").lower()
    if gen not in GENERATORS:
        raise InputError("road option 'gen'", show(raw["gen"]), "spectral or shape")
    level = raw.get("level", "mean").lower()
    if level not in LEVELS:
        raise InputError("road option 'level'", show(raw["level"]), "mean, lower or upper (Table 2.2 columns)")
    _iso_gd0(road_class, level)  # raises for A/lower and H/upper
    opts: list[tuple[str, Any]] = [("road_class", road_class), ("gen", gen), ("level", level)]
    band = dict(unit="cycles/m", low=MIN_SPATIAL_FREQ, high=MAX_SPATIAL_FREQ, low_inclusive=True,
                note="wavelengths 1000 km to 1 mm")
    if gen == "spectral":
        if "alpha" in raw:
            raise InputError("road option 'alpha'", show(raw["alpha"]), "only with gen=shape")
        nmin = _opt_float("nmin", raw["nmin"], **band) if "nmin" in raw else DEFAULT_N_MIN
        nmax = _opt_float("nmax", raw["nmax"], **band) if "nmax" in raw else DEFAULT_N_MAX
        if not nmin < nmax:
            raise InputError("road option 'nmax'", _fmt(nmax), f"> nmin = {_fmt(nmin)} cycles/m")
        opts += [("nmin", nmin), ("nmax", nmax)]
    else:
        for k in ("nmin", "nmax"):
            if k in raw:
                raise InputError(f"road option '{k}'", show(raw[k]),
                                 "only with gen=spectral (the shape filter is not band-limited; set alpha)")
        alpha = (_opt_float("alpha", raw["alpha"], unit="rad/m", low=2.0 * math.pi * MIN_SPATIAL_FREQ,
                            high=2.0 * math.pi * MAX_SPATIAL_FREQ, low_inclusive=True,
                            note="2π·[1e-06, 1000] cycles/m")
                 if "alpha" in raw else DEFAULT_ALPHA)
        opts.append(("alpha", alpha))
    if "seed" in raw:
        opts.append(("seed", _opt_seed(raw["seed"])))
    return RoadSpec("iso", tuple(opts))


def _parse_deterministic(spec: str, kind: str, rest: str) -> RoadSpec:
    keys = _DET_KEYS[kind]
    tokens = _SEP.split(rest) if rest.strip() else []
    raw = _split_options(kind, tokens, keys, spec)
    # Check given values before a missing key, so "bump:height=abc" names the bad height.
    vals: dict[str, float] = {}
    for k in keys:
        if k in raw:
            if k in ("height", "amplitude", "depth"):
                vals[k] = _opt_float(k, raw[k], unit="m", low=0.0, high=MAX_FEATURE_HEIGHT_M, low_inclusive=False,
                                     note="road features beyond 2 m are not roads")
            else:
                vals[k] = _opt_float(k, raw[k], unit="m", low=0.0, high=MAX_ROAD_DISTANCE_M,
                                     low_inclusive=(k == "start"))
    for k in _REQUIRED[kind]:
        if k not in vals:
            raise InputError(f"road option '{k}'", "missing", f"{kind} needs {' and '.join(_REQUIRED[kind])} [m]")
    vals.setdefault("start", DEFAULT_START_M)
    return RoadSpec(kind, tuple((k, vals[k]) for k in keys))


# ---------------------------------------------------------------------------- Generators


def generator_samples(spec: str | RoadSpec, length_m: float, dx_m: float) -> int:
    """Samples of the largest array :func:`profile` allocates for these arguments.

    The grid points, or a spectral road's padded record (:func:`_spectral_fft_length`), so a
    caller can bound memory first; raises as :func:`profile` would.
    """
    rs = parse_spec(spec.canonical() if isinstance(spec, RoadSpec) else spec)
    n = _grid_size(length_m, dx_m)
    spectrum = rs.spectrum() if rs.kind == "iso" else None
    if isinstance(spectrum, ISO8608Spectrum):
        return _spectral_fft_length(spectrum, n, float(dx_m))
    return n


def feature_dx(spec: str | RoadSpec, default_dx_m: float) -> float:
    """The road grid a run over this road needs [m]: ``default_dx_m``, or finer for an obstacle.

    A pothole's or cleat's vertical edges become one-step ramps, so its length gets at least
    :data:`OBSTACLE_STEPS` steps (1 cm for a 0.3 m pothole); other roads keep the default.
    """
    rs = parse_spec(spec.canonical() if isinstance(spec, RoadSpec) else spec)
    if rs.kind in ("pothole", "cleat"):
        return min(float(default_dx_m), rs.option("length") / OBSTACLE_STEPS)
    return float(default_dx_m)


def _grid(length_m: Any, dx_m: Any) -> np.ndarray:
    """Uniform grid 0, dx, ..., covering [0, length_m] (last point >= length_m).

    At most :data:`MAX_PROFILE_SAMPLES` points, checked before the grid is allocated.
    """
    return np.arange(_grid_size(length_m, dx_m), dtype=float) * float(dx_m)


def _grid_size(length_m: Any, dx_m: Any) -> int:
    """Points of :func:`_grid`, checked against :data:`MAX_PROFILE_SAMPLES`."""
    length = _checked("length_m", length_m, 0.0, math.inf, low_inclusive=False, high_inclusive=False, unit="m")
    dx = _checked("dx_m", dx_m, 0.0, math.inf, low_inclusive=False, high_inclusive=False, unit="m")
    ratio = length / dx  # may be inf (1e300 m on a 1e-300 m grid): compared, never rounded
    if not ratio <= MAX_PROFILE_SAMPLES - 1 + 1e-9 * MAX_PROFILE_SAMPLES:
        raise InputError("length_m", show(length_m),
                         f"<= {MAX_PROFILE_SAMPLES - 1}·dx_m = {(MAX_PROFILE_SAMPLES - 1) * dx:g} m for dx_m = "
                         f"{dx:g} m (at most MAX_PROFILE_SAMPLES = {MAX_PROFILE_SAMPLES} road samples)")
    # length/dx = 4000.0000000001 should give 4000 intervals, not 4001.
    n_int = round(ratio)
    if abs(n_int - ratio) > 1e-9 * max(1.0, ratio):
        n_int = math.ceil(ratio)
    n_int = max(n_int, 1)
    return n_int + 1


def _checked(parameter: str, value: Any, low: float, high: float, **kw: Any) -> float:
    """:func:`check_range`, with the value clipped in the message and huge ints refused.

    An int beyond the float range (10**400) makes ``float()`` overflow; it is out of range.
    """
    try:
        return check_range(parameter, value, low, high, **kw)
    except InputError as exc:
        raise InputError(parameter, show(value), exc.allowed) from None
    except OverflowError:
        pass
    try:
        check_range(parameter, math.inf, low, high, **kw)  # only for its allowed-text
    except InputError as exc:
        raise InputError(parameter, show(value), exc.allowed) from None
    raise AssertionError("unreachable: inf is outside every range check_range accepts")


def _spectral_fft_length(spectrum: ISO8608Spectrum, n_points: int, dx: float) -> int:
    """Length N_fft of the spectral generator's record, or an InputError naming nmin.

    N_fft = next_fast_len(max(n_points, ceil(2/(n_min·dx)))): line spacing <= n_min/2, and
    2·3·5-smooth (a large prime sends the FFT to Bluestein, whose memory grows with the
    road). At most ``max(n_points, MAX_SPECTRAL_FFT)``.
    """
    need = 2.0 / (spectrum.n_min * dx)  # float: inf for a denormal nmin, never ceil'ed then
    limit = max(n_points, MAX_SPECTRAL_FFT)
    if not need <= limit:
        raise InputError("road option 'nmin'", _fmt(spectrum.n_min),
                         f">= 2/({_fmt(dx)} m × {limit}) = {2.0 / (dx * limit):.3g} cycles/m on the {_fmt(dx)} m road grid "
                         f"(the spectral record, padded to resolve nmin/2, has at most {limit} points)")
    need_int = math.ceil(need)
    return next_fast_len(max(n_points, need_int), real=True)


#: Spectral bins per chunk of the generator's amplitude and phase computation.
_SPECTRAL_CHUNK = 65536


def _spectral(spectrum: ISO8608Spectrum, n_points: int, dx: float, rng: np.random.Generator) -> np.ndarray:
    """Sum of cosines h(x) = Σ A_k cos(2π n_k x + φ_k) on x_j = j·dx, by inverse FFT.

    n_k = k/(N_fft·dx), on a padded record (:func:`_spectral_fft_length`) whose window is the
    profile. A_k = sqrt(2·Ḡ_k·Δn), Ḡ_k the bin average of G_d over [n_min, n_max], so
    Σ A_k²/2 = ∫ G_d exactly (a point value misstates n^-2's low-frequency power by tens of
    percent). Nyquist bin empty; phases φ_k ~ U[0, 2π), one draw per bin in increasing k.
    """
    n_fft = _spectral_fft_length(spectrum, n_points, dx)  # Δn <= n_min/2, bounded
    dn = 1.0 / (n_fft * dx)
    k_max = (n_fft - 1) // 2  # strictly below Nyquist
    c = np.zeros(n_fft // 2 + 1, dtype=complex)
    # A chunk of bins at a time keeps temporaries small; same numbers, same phase order.
    for a in range(1, k_max + 1, _SPECTRAL_CHUNK):
        k = np.arange(a, min(a + _SPECTRAL_CHUNK, k_max + 1))
        power = spectrum.integral((k - 0.5) * dn, (k + 0.5) * dn)
        phases = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
        c[k] = (n_fft / 2.0) * np.sqrt(2.0 * power) * np.exp(1j * phases)
    h = np.fft.irfft(c, n=n_fft)
    del c
    return h if n_points == n_fft else h[:n_points].copy()


def _shape(spectrum: ShapeFilterSpectrum, n_points: int, dx: float, rng: np.random.Generator) -> np.ndarray:
    """Exact discretisation of dz/dx = −α z + white noise (variance σ²) on the grid.

    z[k+1] = ρ z[k] + sqrt(σ²(1 − ρ²))·ξ_k with ρ = e^{−α dx}, ξ_k ~ N(0, 1);
    z[0] ~ N(0, σ²), the stationary law, so the profile has no start-up transient.
    """
    from scipy.signal import lfilter

    rho = math.exp(-spectrum.alpha * dx)
    xi = rng.standard_normal(n_points)
    z = np.empty(n_points)
    z[0] = math.sqrt(spectrum.sigma2) * xi[0]
    if n_points > 1:
        gain = math.sqrt(spectrum.sigma2 * -math.expm1(-2.0 * spectrum.alpha * dx))
        # y[j] = gain·ξ[j] + ρ·y[j−1], started from y[−1] = z[0]
        z[1:], _ = lfilter([gain], [1.0, -rho], xi[1:], zi=[rho * z[0]])
    return z


def _open_road_file(path_text: str) -> BinaryIO:
    """Open a road file for reading bytes, refusing what is not a regular file <= 256 MiB.

    Type checked before opening (a FIFO would block), size from the open file: nothing is
    read of a file over :data:`MAX_ROAD_FILE_BYTES`.
    """
    allowed = f"a readable CSV file of at most {MAX_ROAD_FILE_BYTES // 2**20} MiB"
    fh = open_regular(path_text, lambda reason: InputError("road file", show_path(path_text), f"{allowed} ({reason})"))
    size = os.fstat(fh.fileno()).st_size
    if size > MAX_ROAD_FILE_BYTES:
        fh.close()
        raise InputError("road file", show_path(path_text), f"{allowed} (it has {size} bytes)")
    return fh


def _utf8_lines(fh: BinaryIO, name: str, where: list[int]) -> Iterator[str]:
    """The file's lines decoded one by one, so a decoding error knows its line.

    ``where[0]`` is the line being read. Universal-newline line ends (exact on bytes: UTF-8
    never has 0x0A or 0x0D inside a character); a BOM is dropped; a line over
    :data:`_MAX_LINE_BYTES` is refused unread.
    """
    n = 0
    while raw := fh.readline(_MAX_LINE_BYTES + 1):
        where[0] = n + 1
        if len(raw) > _MAX_LINE_BYTES:
            raise InputError(f"{name} line {n + 1}", "a longer line",
                             f"lines of at most {_MAX_LINE_BYTES // 2**20} MiB (rows of two numbers x,h [m])")
        text = raw.decode("utf-8")
        if n == 0:
            text = text.removeprefix("\ufeff")
        for piece in _LONE_CR.split(text):
            if piece:
                n += 1
                where[0] = n
                yield piece


def _row_text(row: list[str]) -> str:
    """A row as the user wrote it, built from its first cells only (a row may be huge)."""
    text = ",".join(c[:SHOW_MAX] for c in row[:4])
    return text + (",..." if len(row) > 4 else "")


def _read_csv(path_text: str) -> tuple[np.ndarray, np.ndarray]:
    """Read two columns x,h [m]; an optional non-numeric header row; blank lines skipped.

    Returns strictly increasing x [m] and heights h [m], shape (N,), 2 <= N <=
    MAX_PROFILE_SAMPLES. Raises InputError ``road file PATH`` for a file that cannot be
    read or is too large or short; ``road file PATH line N`` for a line that is not UTF-8,
    not CSV, not two finite numbers, whose x does not increase, or beyond the row limit.
    """
    name = f"road file {path_name(path_text)}"
    allowed = "rows of two finite numbers x,h [m], optionally one header row first"
    xs, hs = array.array("d"), array.array("d")
    where = [0]
    with _open_road_file(path_text) as fh:
        reader = csv.reader(_utf8_lines(fh, name, where))
        rows = iter(reader)
        last_line = 0  # line the previous record ended on
        header_possible = True
        while True:
            try:
                row = next(rows)
            except StopIteration:
                break
            except csv.Error as exc:
                raise InputError(f"{name} line {reader.line_num}", show(str(exc)),
                                 f"CSV with fields of at most {csv.field_size_limit()} characters") from None
            except UnicodeDecodeError as exc:
                raise InputError(f"{name} line {where[0]}", show(exc.object[exc.start:exc.start + 8]),
                                 "UTF-8 text") from None
            except OSError as exc:
                raise InputError("road file", show_path(path_text),
                                 f"a readable CSV file ({exc.strerror or type(exc).__name__})") from None
            line, last_line = last_line + 1, reader.line_num
            if not any(c.strip() for c in row):
                continue
            try:
                if len(row) != 2:
                    raise ValueError
                x, h = float(row[0]), float(row[1])
            except ValueError:
                if header_possible and len(row) == 2:
                    header_possible = False
                    continue  # header row
                raise InputError(f"{name} line {line}", show(_row_text(row)), allowed) from None
            header_possible = False
            if not (math.isfinite(x) and math.isfinite(h)):
                raise InputError(f"{name} line {line}", show(_row_text(row)), allowed)
            if xs and not x > xs[-1]:
                raise InputError(f"{name} line {line}", f"x = {x:g} after x = {xs[-1]:g}", "strictly increasing x")
            if len(xs) == MAX_PROFILE_SAMPLES:
                raise InputError(f"{name} line {line}", "one data row too many",
                                 f"at most MAX_PROFILE_SAMPLES = {MAX_PROFILE_SAMPLES} data rows")
            xs.append(x)
            hs.append(h)
    if len(xs) < 2:
        raise InputError(name, f"{len(xs)} data row{'' if len(xs) == 1 else 's'}", "at least two data rows x,h [m]")
    return np.frombuffer(xs, dtype=float), np.frombuffer(hs, dtype=float)


def profile(spec: str | RoadSpec, length_m: float, dx_m: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Road profile h(x) of a spec on a uniform grid.

    Parameters
    ----------
    spec : str or RoadSpec
        Road spec as on the command line.
    length_m, dx_m : float
        Length to cover and grid step, > 0 [m]; length at most (MAX_PROFILE_SAMPLES − 1)·dx.
        The spectral generator needs dx <= 1/(2·nmax); bump length and sine wavelength >= 2·dx.
    seed : int
        Seed in [0, :data:`MAX_SEED`] of random roads (their ``road`` stream,
        :func:`halfcar_mj.seeding.stream`); a ``seed=N`` in the spec overrides it.

    Returns
    -------
    x, h : ndarray, shape (N,)
        Grid 0, dx, ..., the first point at or past length_m, and road height [m]; a feature
        starting beyond the end is cut off there.

    Raises
    ------
    InputError
        Malformed spec, bad length, step or seed, a profile beyond the limits, or an
        unreadable or short road file.
    """
    # A RoadSpec goes through its canonical text so a hand-built one is validated too.
    rs = parse_spec(spec.canonical() if isinstance(spec, RoadSpec) else spec)
    _check_seed("seed", seed, seed)
    x = _grid(length_m, dx_m)
    dx = float(dx_m)
    n = x.size

    if rs.kind == "flat":
        return x, np.zeros(n)
    if rs.kind == "bump":
        height, length, start = rs.option("height"), rs.option("length"), rs.option("start")
        if length < 2.0 * dx:
            raise InputError("road option 'length'", _fmt(length), f">= 2·dx = {_fmt(2 * dx)} m (grid resolves it)")
        u = (x - start) / length
        inside = (u >= 0.0) & (u <= 1.0)
        return x, np.where(inside, 0.5 * height * (1.0 - np.cos(2.0 * math.pi * u)), 0.0)
    if rs.kind in ("pothole", "cleat"):
        depth = -rs.option("depth") if rs.kind == "pothole" else rs.option("height")
        length, start = rs.option("length"), rs.option("start")
        if length < 2.0 * dx:
            raise InputError("road option 'length'", _fmt(length), f">= 2·dx = {_fmt(2 * dx)} m (grid resolves it)")
        # Rectangular; the grid and heightfield interpolation turn the edges into one-step ramps.
        return x, np.where((x >= start) & (x <= start + length), depth, 0.0)
    if rs.kind == "sine":
        amp, wl, start = rs.option("amplitude"), rs.option("wavelength"), rs.option("start")
        if wl < 2.0 * dx:
            raise InputError("road option 'wavelength'", _fmt(wl), f">= 2·dx = {_fmt(2 * dx)} m (Nyquist)")
        # sin from the start point: continuous height (0 at start), flat before it.
        return x, np.where(x >= start, amp * np.sin(2.0 * math.pi * (x - start) / wl), 0.0)
    if rs.kind == "file":
        path = rs.option("path")
        xf, hf = _read_csv(path)
        if xf[0] > 0.0 or xf[-1] < x[-1]:
            raise InputError(f"road file {path_name(path)}", f"x from {xf[0]:g} to {xf[-1]:g} m",
                             f"x covering [0, {x[-1]:g}] m (length {_fmt(float(length_m))} m on a {_fmt(dx)} m grid)")
        return x, np.interp(x, xf, hf)

    # iso: the road's own seed stream (halfcar_mj.seeding), independent of sensor noise.
    rng = seeding.stream(rs.seed if rs.seed is not None else int(seed), seeding.ROAD)
    spectrum = rs.spectrum()
    if isinstance(spectrum, ShapeFilterSpectrum):
        return x, _shape(spectrum, n, dx, rng)
    assert isinstance(spectrum, ISO8608Spectrum)
    # Nyquist: the road grid is the run's (dx_m), the band is the user's road option.
    if dx > 1.0 / (2.0 * spectrum.n_max):
        raise InputError("road option 'nmax'", _fmt(spectrum.n_max),
                         f"<= 1/(2·dx_m) = {1.0 / (2.0 * dx):g} cycles/m on the {_fmt(dx)} m road grid "
                         f"(dx_m; Nyquist)")
    return x, _spectral(spectrum, n, dx, rng)


# -------------------------------------------------------------------------- Wheel inputs


def _check_profile(x: Any, h: Any) -> tuple[np.ndarray, np.ndarray]:
    xa = np.asarray(x, dtype=float)
    ha = np.asarray(h, dtype=float)
    if xa.ndim != 1 or ha.shape != xa.shape or xa.size < 2:
        raise InputError("road profile", f"x shape {xa.shape}, h shape {ha.shape}",
                         "1-D x and h of the same length >= 2")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ha))):
        raise InputError("road profile", "non-finite values", "finite x and h")
    if np.any(np.diff(xa) <= 0.0):
        raise InputError("road profile", "non-increasing x", "strictly increasing x")
    return xa, ha


def _check_position(xa: np.ndarray, pos: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(pos)):
        raise InputError(what, "non-finite position", "finite positions (finite t, speed, wheelbase)")
    lo, hi = float(np.min(pos)), float(np.max(pos))
    # Positions carry roundings (−4e-16 at t = 0): accept such an overshoot; interpolation clamps it.
    tol = 1e-12 * (1.0 + max(abs(float(xa[0])), abs(float(xa[-1]))))
    if lo < xa[0] - tol or hi > xa[-1] + tol:
        raise InputError(
            "road length", f"profile x in [{xa[0]:g}, {xa[-1]:g}] m",
            f"a profile covering the {what} positions [{lo:g}, {hi:g}] m: at least {hi:g} m long "
            f"from x = {min(lo, 0.0):g} (see required_length)")


def road_height_at(x: Any, h: Any, position: Any) -> np.ndarray:
    """Height [m] of the piecewise-linear profile (x, h) (x strictly increasing) at
    ``position`` [m], any shape, inside [x[0], x[-1]].
    """
    xa, ha = _check_profile(x, h)
    pos = np.asarray(position, dtype=float)
    _check_position(xa, pos, "wheel")
    return np.interp(pos, xa, ha)


def road_slope_at(x: Any, h: Any, position: Any) -> np.ndarray:
    """Slope dh/dx of the piecewise-linear profile at positions [m/m], shape of ``position``.

    At a node, the slope of the segment to its right (the last segment at the end point).
    """
    xa, ha = _check_profile(x, h)
    pos = np.asarray(position, dtype=float)
    _check_position(xa, pos, "wheel")
    seg = np.clip(np.searchsorted(xa, pos, side="right") - 1, 0, xa.size - 2)
    return (ha[seg + 1] - ha[seg]) / (xa[seg + 1] - xa[seg])


def _positions(t: Any, speed_mps: Any, wheelbase_m: Any, x_rear0: Any) -> tuple[np.ndarray, np.ndarray, float]:
    v = _check_speed(speed_mps)
    wb = check_range("wheelbase_m", wheelbase_m, 0.0, math.inf, low_inclusive=False,
                     high_inclusive=False, unit="m")
    x0 = check_range("x_rear0", x_rear0, -math.inf, math.inf, low_inclusive=False,
                     high_inclusive=False, unit="m")
    ta = np.asarray(t, dtype=float)
    tau = wb / v
    # Rear = front's position at t − τ, not x0 + V·t: one rounding apart can land across a
    # grid node, so this keeps z0r(t) bitwise z0f(t − τ) when t − τ is t − wheelbase/V.
    return x0 + (wb + v * ta), x0 + (wb + v * (ta - tau)), v


def wheel_inputs(
    x: Any, h: Any, t: Any, *, speed_mps: float, wheelbase_m: float, x_rear0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Road heights under the front and rear wheels at times t.

    The rear wheel is at x_rear0 + V·t, the front one wheelbase ahead; the rear is evaluated
    as the front at t − τ (τ = wheelbase/V), so z0r(t) = z0f(t − τ) bitwise.

    Parameters
    ----------
    x, h : array_like, shape (N,)
        Road profile [m].
    t : array_like
        Times [s], any shape.
    speed_mps, wheelbase_m, x_rear0 : float
        V > 0 [m/s], a + b > 0 [m], rear wheel position at t = 0 [m].

    Returns
    -------
    z0f, z0r : ndarray, shape of ``t``
        [m]. Raises InputError ("road length") if a wheel runs off the profile.
    """
    xa, ha = _check_profile(x, h)
    front, rear, _ = _positions(t, speed_mps, wheelbase_m, x_rear0)
    return road_height_at(xa, ha, front), road_height_at(xa, ha, rear)


def wheel_velocities(
    x: Any, h: Any, t: Any, *, speed_mps: float, wheelbase_m: float, x_rear0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Road vertical velocities [m/s] under the wheels, ż0 = V·dh/dx at the positions of
    :func:`wheel_inputs` (the profile's exact slope between nodes, :func:`road_slope_at`).
    Returns dz0f, dz0r, shape of ``t``.
    """
    xa, ha = _check_profile(x, h)
    front, rear, v = _positions(t, speed_mps, wheelbase_m, x_rear0)
    return v * road_slope_at(xa, ha, front), v * road_slope_at(xa, ha, rear)


def required_length(
    duration_s: float, speed_mps: float, wheelbase_m: float, *, x_rear0: float = 0.0, margin_m: float = 1.0
) -> float:
    """Profile length a run needs: x_rear0 + wheelbase + V·duration + margin [m].

    ``margin_m`` (default 1 m) covers a last tick and the end's grid rounding; all >= 0.
    """
    d = check_range("duration_s", duration_s, 0.0, math.inf, high_inclusive=False, unit="s")
    v = _check_speed(speed_mps)
    wb = check_range("wheelbase_m", wheelbase_m, 0.0, math.inf, low_inclusive=False,
                     high_inclusive=False, unit="m")
    x0 = check_range("x_rear0", x_rear0, 0.0, math.inf, high_inclusive=False, unit="m")
    m = check_range("margin_m", margin_m, 0.0, math.inf, high_inclusive=False, unit="m")
    return x0 + wb + v * d + m
