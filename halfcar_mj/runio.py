"""Run outputs: the controller-rate series, handed on in blocks, and the CSV format.

Both engines produce a run's :class:`RunSeries` block by block (each a ``RunSeries`` of
:data:`halfcar_mj.loop.BLOCK_TICKS` consecutive ticks) and hand each to a :class:`RunSink`:
:class:`MemorySink` gathers the run in memory, :class:`halfcar_mj.rundir.RunDirWriter`
streams it to a run directory so memory does not grow with length. ``timeseries.csv``
follows ``docs/formats.md``; :func:`halfcar_mj.metrics.summarize` gives the metrics.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from halfcar_mj.errors import SimulationError
from halfcar_mj.states import N_STATES

__all__ = ["first_non_finite", "finite_json", "RunSeries", "RunSink", "MemorySink", "take_logs", "concat_series", "timeseries_csv",
           "timeseries_header", "timeseries_rows", "summary_json", "liftoff_edges", "TIMESERIES_COLUMNS",
           "RUN_FILES", "LOG_ATTRS", "BODY_COLUMNS"]

#: The files of a run directory.
RUN_FILES: tuple[str, ...] = ("summary.json", "timeseries.csv", "run.mcap")

#: Columns every timeseries.csv starts with (docs/formats.md), all true values, SI.
TIMESERIES_COLUMNS: tuple[str, ...] = (
    "t", "z0f", "z0r", "x1", "x2", "x3", "x4", "x5", "x6", "x7", "x8", "sma", "u_cmd", "u",
)

#: Columns every engine adds to a run's series (``RunSeries.extra``, appended to
#: timeseries.csv in this order), true values, SI: pitch acceleration θ̈ [rad/s²] (> 0
#: nose-down), body vertical accelerations [m/s²] at the strut tops and seats
#: (``VehicleParams.driver_seat_x``, ``rear_seat_x``), strut extension rates [m/s] (> 0 longer).
BODY_COLUMNS: tuple[str, ...] = ("pitch_acc", "acc_front_body", "acc_rear_body", "acc_driver_seat", "acc_rear_seat",
                                 "strut_vel_front", "strut_vel_rear")

#: Per-tick logs a runtime controller may keep (one entry per tick): its state estimate,
#: its active gain, and (switching controllers) the dominant frequency it saw.
LOG_ATTRS: tuple[str, ...] = ("x_hat_log", "gain_log", "dominant_log")


@dataclass(frozen=True)
class RunSeries:
    """True values of one run (or of a block of consecutive ticks) at the controller rate.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s], uniform.
    z0f, z0r : ndarray, shape (n,)
        Road heights under the front and rear wheels [m].
    x : ndarray, shape (n, 8)
        States x1..x8 (Eq 2.5), SI.
    sma : ndarray, shape (n,)
        Sprung mass (CG) vertical acceleration [m/s²].
    u_cmd, u : ndarray, shape (n,)
        Total rear force the controller asked for, and applied after the per-motor limit [N].
    tire_force_front, tire_force_rear : ndarray, shape (n,)
        Total vertical tire force of each axle (both tires), compression > 0 [N].
    bilateral_tire : bool
        True for a tire that can pull (the linear model's, MuJoCo ``--tire linear``): a
        negative force marks where a real wheel would leave the road. False for the
        unilateral contact tire: force 0 means off the road.
    extra : dict[str, ndarray]
        Further columns appended to timeseries.csv after the contract's columns.
    """

    t: np.ndarray
    z0f: np.ndarray
    z0r: np.ndarray
    x: np.ndarray
    sma: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    tire_force_front: np.ndarray
    tire_force_rear: np.ndarray
    bilateral_tire: bool
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def fs_hz(self) -> float:
        return 1.0 / float(self.t[1] - self.t[0])

    def __len__(self) -> int:
        return int(np.asarray(self.t).size)

    def slice(self, k0: int, k1: int) -> "RunSeries":
        """Ticks [k0, k1) of the series (views, not copies)."""
        return RunSeries(t=self.t[k0:k1], z0f=self.z0f[k0:k1], z0r=self.z0r[k0:k1], x=self.x[k0:k1],
                         sma=self.sma[k0:k1], u_cmd=self.u_cmd[k0:k1], u=self.u[k0:k1],
                         tire_force_front=self.tire_force_front[k0:k1], tire_force_rear=self.tire_force_rear[k0:k1],
                         bilateral_tire=self.bilateral_tire, extra={k: v[k0:k1] for k, v in self.extra.items()})


_COLUMNS_1D = ("t", "z0f", "z0r", "sma", "u_cmd", "u", "tire_force_front", "tire_force_rear")


def concat_series(blocks: list[RunSeries]) -> RunSeries:
    """One series from consecutive blocks."""
    b0 = blocks[0]
    cols = {name: np.concatenate([getattr(b, name) for b in blocks]) for name in _COLUMNS_1D}
    return RunSeries(x=np.concatenate([b.x for b in blocks]), bilateral_tire=b0.bilateral_tire,
                     extra={k: np.concatenate([b.extra[k] for b in blocks]) for k in b0.extra}, **cols)


class RunSink(Protocol):
    """Where an engine hands a run's blocks, in tick order."""

    def add(self, series: RunSeries, y_meas: np.ndarray, controller: Any) -> None:
        """One block: its true series, the readings the controller saw, the controller
        (whose per-tick logs, :data:`LOG_ATTRS`, have grown by the block's ticks)."""


def take_logs(controller: Any, n: int, *, drain: bool) -> dict[str, list]:
    """The controller's per-tick logs of the last ``n`` ticks (:data:`LOG_ATTRS`).

    ``drain`` removes them from the controller, so a streamed run keeps none beyond its
    block. A log that is not a list of one entry per tick is left alone.
    """
    out: dict[str, list] = {}
    for name in LOG_ATTRS:
        log = getattr(controller, name, None)
        if not isinstance(log, list) or len(log) < n:
            continue
        out[name] = log[len(log) - n:]
        if drain:
            del log[len(log) - n:]
    return out


class MemorySink:
    """Gathers a run's blocks in memory (the run API's :class:`RunResult` path)."""

    def __init__(self) -> None:
        self.blocks: list[RunSeries] = []
        self.y: list[np.ndarray] = []

    def add(self, series: RunSeries, y_meas: np.ndarray, controller: Any) -> None:  # noqa: ARG002
        self.blocks.append(series)
        self.y.append(y_meas)

    def result(self) -> tuple[RunSeries, np.ndarray]:
        """The whole series and readings (one block: no copy)."""
        if len(self.blocks) == 1:
            return self.blocks[0], self.y[0]
        return concat_series(self.blocks), np.concatenate(self.y)


def liftoff_edges(off: np.ndarray, t: np.ndarray, previous: bool | None) -> list[tuple[float, bool]]:
    """(time, off) of every change of ``off`` in a block; ``previous``: the last tick before it."""
    off = np.asarray(off, bool)
    out = []
    if previous is not None and off.size and bool(off[0]) != previous:
        out.append((float(t[0]), bool(off[0])))
    for e in np.flatnonzero(np.diff(off.astype(np.int8))):
        out.append((float(t[e + 1]), bool(off[e + 1])))
    return out


def timeseries_header(series: RunSeries) -> str:
    """The header line of ``timeseries.csv`` (no newline)."""
    return ",".join([*TIMESERIES_COLUMNS, *series.extra])


def timeseries_rows(series: RunSeries) -> bytes:
    """The data rows of ``timeseries.csv`` for a series or a block of one."""
    cols = [series.t, series.z0f, series.z0r, *series.x.T, series.sma, series.u_cmd, series.u]
    cols += [np.asarray(v, dtype=float) for v in series.extra.values()]
    if series.x.shape[1] != N_STATES:
        raise ValueError(f"series.x has {series.x.shape[1]} columns, not {N_STATES}")
    buf = io.StringIO()
    # %.17g round-trips every float64 exactly, so the file is the data (and deterministic).
    np.savetxt(buf, np.column_stack(cols), delimiter=",", comments="", fmt="%.17g")
    return buf.getvalue().encode("ascii")


def timeseries_csv(series: RunSeries) -> bytes:
    """``timeseries.csv`` of a run: the contract's columns, then ``series.extra``."""
    return (timeseries_header(series) + "\n").encode("ascii") + timeseries_rows(series)


def first_non_finite(obj: Any, path: str = "") -> tuple[str, float] | None:
    """The first number in ``obj`` (nested dicts, lists, tuples, arrays) that is not
    finite, as (its key path, e.g. ``ratio_to_passive.heave`` or ``K[3]``, its value),
    or None. Keys are visited in insertion order (sorted where the writer sorts)."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return None
    if isinstance(obj, (float, np.floating)):
        return None if math.isfinite(obj) else (path or "(top level)", float(obj))
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    if isinstance(obj, dict):
        for k, v in obj.items():
            hit = first_non_finite(v, f"{path}.{k}" if path else str(k))
            if hit is not None:
                return hit
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            hit = first_non_finite(v, f"{path}[{i}]")
            if hit is not None:
                return hit
    return None


def finite_json(obj: Any, *, fail: Callable[[str, float], Exception], **dumps: Any) -> str:
    """``json.dumps(obj, **dumps)`` for a file: strict JSON, never ``NaN`` or ``Infinity``.

    A non-finite number raises ``fail(key_path, value)`` (the writer's one-line error) before
    anything is written; ``allow_nan=False`` is the backstop for what the walk does not see.
    """
    hit = first_non_finite(obj)
    if hit is not None:
        raise fail(*hit)
    return json.dumps(obj, allow_nan=False, **dumps)


def _summary_fail(key: str, value: float) -> Exception:
    return SimulationError(f"summary.json key {key} is {value!r}, not a finite number: the run overflowed "
                           "(nothing written)")


def summary_json(summary: dict[str, Any]) -> bytes:
    """``summary.json``: sorted keys, two-space indent, a final newline; strict JSON (a
    non-finite number raises :class:`~halfcar_mj.errors.SimulationError` naming its key)."""
    return (finite_json(summary, fail=_summary_fail, indent=2, sort_keys=True) + "\n").encode()
