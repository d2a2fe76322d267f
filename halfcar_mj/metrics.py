"""The metrics of a run: one dataclass whose fields are the summary keys.

:func:`summarize` turns either engine's :class:`~halfcar_mj.runio.RunSeries` into
:class:`Metrics`, so engine comparisons, the study's tables, the sweeps' CSV columns and
``summary.json`` share one list, computed one way. All values SI, maxima as absolute values.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from halfcar_mj import comfort
from halfcar_mj.errors import SimulationError
from halfcar_mj.limits import BODY_ACCEL_BOUND_M_S2, DIVERGENCE_BOUND_M, STANDARD_GRAVITY, THESIS_LIMITS
from halfcar_mj.loop import BLOCK_TICKS
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.runio import RunSeries

__all__ = ["Metrics", "METRIC_KEYS", "MetricsAccumulator", "summarize", "check_finite", "TRAVEL_KEYS", "max_travel_of"]


@dataclass(frozen=True, kw_only=True)
class Metrics:
    """Summary metrics of one run (the metric keys of ``summary.json``).

    RMS values are over the controller-rate samples, as the thesis computed them; ``*_wk``
    and ``*_we`` are ISO 2631-1 W_k / W_e weighted (:mod:`halfcar_mj.comfort`).

    Attributes
    ----------
    rms_sma, rms_sma_wk, max_sma : float
        Sprung mass (CG) vertical acceleration [m/s²]: RMS, weighted RMS, peak |·| (the
        events' figure of merit: a pothole is a peak, not an RMS).
    rms_pitch_rate, max_pitch_rate : float
        [rad/s]
    max_susp_defl_front, max_susp_defl_rear, rms_susp_defl_front, rms_susp_defl_rear : float
        Strut deflection from static, x3, x4 [m].
    max_wheel_travel_front, max_wheel_travel_rear : float
        Peak tire deflection x1, x2 [m].
    rms_force, max_force : float
        Total rear motor force applied [N].
    saturated_fraction : float
        Fraction of ticks whose command exceeded the motors' limit.
    liftoff_fraction_front, liftoff_fraction_rear : float
        Fraction of samples with the axle's wheels off the road (0 for a bilateral tire).
    tension_fraction_front, tension_fraction_rear : float
        Fraction of samples a bilateral tire pulled, where a real wheel would have left the
        road (0 for the contact tire).
    stop_fraction_front, stop_fraction_rear : float
        Fraction of samples with the strut beyond a stop's clearance (or where it would be).
    rms_pitch_acc, max_pitch_acc, rms_pitch_acc_we : float
        Pitch acceleration θ̈ [rad/s²].
    rms_acc_front_body, rms_acc_rear_body : float
        Vertical acceleration of the body at the strut tops [m/s²].
    rms_acc_driver_seat, rms_acc_rear_seat (and ``*_wk``) : float
        At the seats (``VehicleParams.driver_seat_x``, ``rear_seat_x``) [m/s²].
    vibration_total_value : float
        Driver's seat, ISO 2631-1 §6.5 seated factors (z 1.0, pitch 0.40 m/rad;
        :func:`halfcar_mj.comfort.vibration_total_value`) [m/s²].
    vdv_driver_seat : float
        Vibration dose value of the weighted driver's seat acceleration [m/s^1.75].
    rms_tire_load_ratio_front, rms_tire_load_ratio_rear : float
        RMS dynamic tire load over the static load (a lifted wheel: the whole load lost).
    travel_used : float
        The largest peak deflection or wheel travel over the thesis' limit (0.05 m).
    mean_actuator_power, max_actuator_power : float
        Mean and peak |·| of the motors' power u·(rear strut extension rate) [W]; positive
        mean: the motors put energy into the car.
    rms_sma_lt4hz : float
        RMS sprung mass acceleration below 4 Hz (:func:`halfcar_mj.comfort.band_rms`, the
        band experimental active suspensions report) [m/s²].
    """

    rms_sma: float
    rms_sma_wk: float
    rms_pitch_rate: float
    max_pitch_rate: float
    max_susp_defl_front: float
    max_susp_defl_rear: float
    max_wheel_travel_front: float
    max_wheel_travel_rear: float
    rms_force: float
    max_force: float
    saturated_fraction: float
    liftoff_fraction_front: float
    liftoff_fraction_rear: float
    tension_fraction_front: float
    tension_fraction_rear: float
    max_sma: float = 0.0
    stop_fraction_front: float = 0.0
    stop_fraction_rear: float = 0.0
    rms_pitch_acc: float = 0.0
    max_pitch_acc: float = 0.0
    rms_acc_front_body: float = 0.0
    rms_acc_rear_body: float = 0.0
    rms_acc_driver_seat: float = 0.0
    rms_acc_driver_seat_wk: float = 0.0
    rms_acc_rear_seat: float = 0.0
    rms_acc_rear_seat_wk: float = 0.0
    rms_pitch_acc_we: float = 0.0
    vibration_total_value: float = 0.0
    vdv_driver_seat: float = 0.0
    rms_tire_load_ratio_front: float = 0.0
    rms_tire_load_ratio_rear: float = 0.0
    rms_susp_defl_front: float = 0.0
    rms_susp_defl_rear: float = 0.0
    travel_used: float = 0.0
    mean_actuator_power: float = 0.0
    max_actuator_power: float = 0.0
    rms_sma_lt4hz: float = 0.0

    def to_dict(self) -> dict[str, float]:
        """Metric key → value, in :data:`METRIC_KEYS` order."""
        return {k: getattr(self, k) for k in METRIC_KEYS}

    @property
    def max_travel(self) -> float:
        """Largest peak deflection or wheel travel of either axle [m] (:data:`TRAVEL_KEYS`)."""
        return max(getattr(self, k) for k in TRAVEL_KEYS)


#: The peak travels of a run: both struts' deflections and both wheels' travel [m].
TRAVEL_KEYS: tuple[str, ...] = ("max_susp_defl_front", "max_susp_defl_rear", "max_wheel_travel_front",
                                "max_wheel_travel_rear")


def max_travel_of(summary: "dict[str, float]") -> float:
    """The largest of :data:`TRAVEL_KEYS` in a summary or run record (:attr:`Metrics.max_travel`)."""
    return max(summary[k] for k in TRAVEL_KEYS)


#: The upper edge of ``rms_sma_lt4hz``'s band [Hz].
BAND_HZ = 4.0

#: The metric keys, in order: the one list of the summary, the study and the sweeps.
METRIC_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Metrics))


#: The chunk of the block-aligned sums (halfcar_mj.loop.BLOCK_TICKS).
_CHUNK = BLOCK_TICKS
_SUM_KEYS = ("pitch_acc_sq", "front_body_sq", "rear_body_sq", "seat_d_sq", "seat_r_sq", "tire_f_sq", "tire_r_sq",
             "defl_f_sq", "defl_r_sq", "power")


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


#: The longest record whose full-record columns stay in memory [ticks]; a longer one
#: keeps them in a temporary file (655 s at 100 Hz: six columns of 0.5 MB).
SPILL_TICKS = 65536


class _Columns:
    """Named float64 columns of a whole run, filled block by block, read back one at a time.

    The W_k/W_e weightings, the VDV and three plain RMS values need whole columns (an FFT,
    and numpy's pairwise sums). So that memory does not grow with the run, a record longer
    than :data:`SPILL_TICKS` spills them to an unlinked temporary file at fixed offsets and
    :meth:`column` reads one back whole: same bytes, same numbers, one column in memory.
    """

    def __init__(self, names: tuple[str, ...], n: int) -> None:
        self.n = n
        self.slot = {name: i for i, name in enumerate(names)}
        self.file = tempfile.TemporaryFile(prefix="halfcar-mj-columns-") if n > SPILL_TICKS else None
        self.mem = None if self.file else {name: np.empty(n) for name in names}

    def put(self, name: str, k0: int, values: np.ndarray) -> None:
        """Ticks ``k0 .. k0 + len(values)`` of column ``name``."""
        if self.mem is not None:
            self.mem[name][k0:k0 + len(values)] = values
            return
        data = np.ascontiguousarray(values, dtype=np.float64).tobytes()
        offset = (self.slot[name] * self.n + k0) * 8
        while data:  # pwrite may write less than asked
            done = os.pwrite(self.file.fileno(), data, offset)
            data, offset = data[done:], offset + done

    def column(self, name: str) -> np.ndarray:
        """The whole column, shape (n,)."""
        if self.mem is not None:
            return self.mem[name]
        self.file.seek(self.slot[name] * self.n * 8)
        col = np.fromfile(self.file, dtype=np.float64, count=self.n)
        if col.size != self.n:
            raise OSError(f"the temporary file of the run's columns was cut short ({col.size} of {self.n} ticks)")
        return col

    def close(self) -> None:
        if self.file is not None:
            self.file.close()


class MetricsAccumulator:
    """The metrics of a run handed on block by block; the same numbers as on the whole.

    Maxima and tick fractions are exact whatever the blocks; RMS values and weightings need
    whole columns, so it keeps those six (in a temporary file beyond :data:`SPILL_TICKS`).
    ``params``: the car (its motors' limit); ``n``: the run's ticks.
    """

    def __init__(self, params: VehicleParams, n: int, *, bilateral_tire: bool) -> None:
        self.u_limit = WHEELS_PER_AXLE * params.motor_force_max
        self.bil = bool(bilateral_tire)
        self.n = int(n)
        # Whole-record columns: the weighted measures' FFTs and three RMS values' numpy sums.
        self.cols = _Columns(("sma", "pitch_rate", "u", "seat_d", "seat_r", "pitch_acc"), self.n)
        self.static = params.static_axle_load()
        # Plain RMS and means from block-aligned chunk sums added exactly (math.fsum):
        # blocks and whole give the same numbers without keeping these columns.
        self.sums: dict[str, list[float]] = {k: [] for k in _SUM_KEYS}
        self.k = 0
        self.peak = dict.fromkeys(("max_pitch_rate", "max_susp_defl_front", "max_susp_defl_rear",
                                   "max_wheel_travel_front", "max_wheel_travel_rear", "max_force", "max_sma",
                                   "max_pitch_acc", "max_actuator_power"), 0.0)
        self.count = dict.fromkeys(("saturated", "off_front", "off_rear", "pull_front", "pull_rear",
                                    "stop_front", "stop_rear"), 0)
        # Strut travel beyond the stops' clearances: peak and first time, per axle and side.
        self.clear = {"compression": params.bump_stop_clearance, "extension": params.rebound_stop_clearance}
        self.beyond: dict[tuple[str, str], tuple[float, float]] = {}  # (axle, side) -> (peak, first t)
        # Outside the model's range (halfcar_mj.limits): a wheel beyond the divergence bound, a
        # body acceleration beyond the ride model's bound. Key -> (signed peak, first t).
        self.outside: dict[str, tuple[float, float]] = {}

    def add(self, series: RunSeries) -> None:
        """One block of consecutive ticks."""
        x = series.x
        nb = x.shape[0]
        k0, k1 = self.k, self.k + nb
        if k1 > self.n:
            raise ValueError(f"more ticks ({k1}) than the run's {self.n}")
        body = series.extra
        for name, col in (("sma", series.sma), ("pitch_rate", x[:, 6]), ("u", series.u),
                          ("seat_d", body["acc_driver_seat"]), ("seat_r", body["acc_rear_seat"]),
                          ("pitch_acc", body["pitch_acc"])):
            self.cols.put(name, k0, col)
        power = series.u * body["strut_vel_rear"]
        columns = {
            "pitch_acc_sq": body["pitch_acc"] ** 2, "front_body_sq": body["acc_front_body"] ** 2,
            "rear_body_sq": body["acc_rear_body"] ** 2, "seat_d_sq": body["acc_driver_seat"] ** 2,
            "seat_r_sq": body["acc_rear_seat"] ** 2,
            "tire_f_sq": ((series.tire_force_front - self.static[0]) / self.static[0]) ** 2,
            "tire_r_sq": ((series.tire_force_rear - self.static[1]) / self.static[1]) ** 2,
            "defl_f_sq": x[:, 2] ** 2, "defl_r_sq": x[:, 3] ** 2, "power": power,
        }
        # Chunks aligned to multiples of _CHUNK ticks of the run.
        edges = sorted({0, nb, *range(-k0 % _CHUNK, nb, _CHUNK)})
        for a, b in zip(edges[:-1], edges[1:]):
            for key, col in columns.items():
                self.sums[key].append(float(np.sum(col[a:b])))
        self.peak["max_pitch_acc"] = max(self.peak["max_pitch_acc"], float(np.max(np.abs(body["pitch_acc"]))))
        self.peak["max_actuator_power"] = max(self.peak["max_actuator_power"], float(np.max(np.abs(power))))
        for key, col in (("max_pitch_rate", x[:, 6]), ("max_susp_defl_front", x[:, 2]),
                         ("max_susp_defl_rear", x[:, 3]), ("max_wheel_travel_front", x[:, 0]),
                         ("max_wheel_travel_rear", x[:, 1]), ("max_force", series.u), ("max_sma", series.sma)):
            self.peak[key] = max(self.peak[key], float(np.max(np.abs(col))))
        c = self.count
        c["saturated"] += int(np.count_nonzero(np.abs(series.u_cmd) > self.u_limit))
        c["off_front"] += int(np.count_nonzero(series.tire_force_front <= 0.0))
        c["off_rear"] += int(np.count_nonzero(series.tire_force_rear <= 0.0))
        c["pull_front"] += int(np.count_nonzero(series.tire_force_front < 0.0))
        c["pull_rear"] += int(np.count_nonzero(series.tire_force_rear < 0.0))
        for axle, col in (("front", x[:, 2]), ("rear", x[:, 3])):
            c[f"stop_{axle}"] += int(np.count_nonzero((col > self.clear["compression"])
                                                      | (-col > self.clear["extension"])))
            for side, v in (("compression", col), ("extension", -col)):
                over = v > self.clear[side]
                if over.any():
                    peak = float(np.max(v))
                    prev = self.beyond.get((axle, side))
                    first = prev[1] if prev else float(series.t[int(np.argmax(over))])
                    self.beyond[(axle, side)] = (max(peak, prev[0]) if prev else peak, first)
        for key, col, bound in (("wheel_front", x[:, 0], DIVERGENCE_BOUND_M),
                                ("wheel_rear", x[:, 1], DIVERGENCE_BOUND_M),
                                ("body_accel", series.sma, BODY_ACCEL_BOUND_M_S2)):
            self._outside(key, col, bound, series.t)
        self.k = k1

    def _outside(self, key: str, col: np.ndarray, bound: float, t: np.ndarray) -> None:
        """Keep the signed peak of ``col`` and the first time |col| > ``bound`` (NaN is
        never beyond: a non-finite value fails the run, :func:`check_finite`)."""
        over = np.abs(col) > bound
        if not over.any():
            return
        i = int(np.argmax(np.abs(np.where(over, col, 0.0))))
        prev = self.outside.get(key)
        peak = float(col[i]) if prev is None or abs(col[i]) > abs(prev[0]) else prev[0]
        self.outside[key] = (peak, prev[1] if prev else float(t[int(np.argmax(over))]))

    def validity(self, *, stops_modelled: bool) -> list[str]:
        """Where the run left the model's range of validity, one note each (empty: it did not).

        A strut beyond a stop's clearance (outside a model without stops); a bilateral tire
        in tension (a real wheel would have left the road).
        """
        notes = []
        for (axle, side), (peak, first) in sorted(self.beyond.items()):
            stop = "bump" if side == "compression" else "rebound"
            if not stops_modelled:
                notes.append(f"{axle} strut {peak:.3g} m of {side}, beyond the {self.clear[side]:g} m {stop}-stop "
                             f"clearance from t = {first:.2f} s: outside the model, which has no stops")
        if self.bil:
            for axle in ("front", "rear"):
                c = self.count[f"pull_{axle}"]
                if c:
                    notes.append(f"{axle} tire in tension {100.0 * c / self.n:.3g} % of the time (a bilateral tire; "
                                 "a real wheel would have left the road)")
        for axle in ("front", "rear"):
            if f"wheel_{axle}" in self.outside:
                peak, first = self.outside[f"wheel_{axle}"]
                where = "above its static height over the road" if peak < 0 else "into the road"
                notes.append(f"{axle} wheel {abs(peak):.3g} m {where} from t = {first:.2f} s, beyond the "
                             f"{DIVERGENCE_BOUND_M:g} m divergence bound (limits.DIVERGENCE_BOUND_M): outside the "
                             "model, a car on the road (the linear engines stop there)")
        if "body_accel" in self.outside:
            peak, first = self.outside["body_accel"]
            notes.append(f"body acceleration {abs(peak):.4g} m/s^2 ({abs(peak) / STANDARD_GRAVITY:.3g} g) from "
                         f"t = {first:.2f} s, beyond the {BODY_ACCEL_BOUND_M_S2 / STANDARD_GRAVITY:g} g bound "
                         "(limits.BODY_ACCEL_BOUND_M_S2): outside the model, a body in ride, not in impact")
        return notes

    def close(self) -> None:
        """Drop the columns' temporary file now (a run that stops before its metrics:
        otherwise it is closed only when collected, with a ResourceWarning)."""
        self.cols.close()

    def metrics(self, fs_hz: float) -> Metrics:
        """The metrics once every tick has been added (``fs_hz``: the tick rate [Hz]).

        Raises SimulationError for a metric that is not finite (:func:`check_finite`).
        """
        if self.k != self.n:
            raise ValueError(f"{self.k} of {self.n} ticks added")
        n, c, bil = self.n, self.count, self.bil

        def mean(key: str) -> float:
            return math.fsum(self.sums[key]) / n

        def root(key: str) -> float:
            return math.sqrt(mean(key))

        col = self.cols.column
        # One column at a time: each is read, used and dropped before the next.
        seat_d = col("seat_d")
        seat_wk = float(comfort.weighted_rms(seat_d, fs_hz))
        vdv = float(comfort.vdv(seat_d, fs_hz)) if fs_hz > 25.0 else float(comfort.vdv(seat_d, fs_hz, method="fft"))
        del seat_d
        seat_r_wk = float(comfort.weighted_rms(col("seat_r"), fs_hz))
        pitch_we = float(comfort.weighted_rms(col("pitch_acc"), fs_hz, weighting="e"))
        sma = col("sma")
        rms_sma, rms_sma_wk = _rms(sma), float(comfort.weighted_rms(sma, fs_hz))
        rms_sma_lt4hz = float(comfort.band_rms(sma, fs_hz, f_max_hz=BAND_HZ)) if fs_hz > 2 * BAND_HZ else rms_sma
        del sma
        rms_pitch_rate, rms_force = _rms(col("pitch_rate")), _rms(col("u"))
        self.cols.close()
        travel = max_travel_of(self.peak)
        # A non-finite metric fails the run here, before any summary is written.
        return check_finite(Metrics(
            rms_pitch_acc=root("pitch_acc_sq"),
            rms_acc_front_body=root("front_body_sq"),
            rms_acc_rear_body=root("rear_body_sq"),
            rms_acc_driver_seat=root("seat_d_sq"),
            rms_acc_driver_seat_wk=seat_wk,
            rms_acc_rear_seat=root("seat_r_sq"),
            rms_acc_rear_seat_wk=seat_r_wk,
            rms_pitch_acc_we=pitch_we,
            vibration_total_value=comfort.vibration_total_value(seat_wk, pitch_we),
            vdv_driver_seat=vdv,
            rms_tire_load_ratio_front=root("tire_f_sq"),
            rms_tire_load_ratio_rear=root("tire_r_sq"),
            rms_susp_defl_front=root("defl_f_sq"),
            rms_susp_defl_rear=root("defl_r_sq"),
            travel_used=travel / THESIS_LIMITS.travel_m,
            mean_actuator_power=mean("power"),
            rms_sma=rms_sma,
            rms_sma_wk=rms_sma_wk,
            rms_sma_lt4hz=rms_sma_lt4hz,
            rms_pitch_rate=rms_pitch_rate,
            rms_force=rms_force,
            saturated_fraction=c["saturated"] / n,
            liftoff_fraction_front=0.0 if bil else c["off_front"] / n,
            liftoff_fraction_rear=0.0 if bil else c["off_rear"] / n,
            tension_fraction_front=c["pull_front"] / n if bil else 0.0,
            tension_fraction_rear=c["pull_rear"] / n if bil else 0.0,
            stop_fraction_front=c["stop_front"] / n,
            stop_fraction_rear=c["stop_rear"] / n,
            **self.peak,
        ))


def check_finite(metrics: Metrics) -> Metrics:
    """``metrics`` if every value is finite, else a SimulationError naming the first that is
    not (``summary.json`` is strict JSON), raised before anything is written."""
    for key in METRIC_KEYS:
        v = getattr(metrics, key)
        if not math.isfinite(v):
            raise SimulationError(f"metric {key} is {v!r}, not a finite number: the run overflowed "
                                  "(nothing written)")
    return metrics


def summarize(series: RunSeries, params: VehicleParams) -> Metrics:
    """The metrics of a run (see :class:`Metrics`).

    ``saturated_fraction`` compares the command with ``WHEELS_PER_AXLE · motor_force_max``
    of ``params``. Computed as a streamed run (:class:`MetricsAccumulator`): same numbers.
    """
    acc = MetricsAccumulator(params, len(series), bilateral_tire=series.bilateral_tire)
    acc.add(series)
    return acc.metrics(series.fs_hz)
