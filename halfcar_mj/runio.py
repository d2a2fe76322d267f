"""Run outputs: the controller-rate series, the summary, and atomic writing.

``DIR/summary.json`` and ``DIR/timeseries.csv`` follow the contract in ``DESIGN.md``.
Both engines produce a :class:`RunSeries`, and :func:`summarize` turns it into the
summary's metrics, so every comparison between engines is computed the same way.
Files are written under temporary names and renamed into place when complete, so a
failed run never leaves a half-written output.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_mj import comfort
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams

__all__ = ["RunSeries", "summarize", "write_run", "TIMESERIES_COLUMNS"]

#: Columns every timeseries.csv starts with (DESIGN.md), all true values, SI.
TIMESERIES_COLUMNS: tuple[str, ...] = (
    "t", "z0f", "z0r", "x1", "x2", "x3", "x4", "x5", "x6", "x7", "x8", "sma", "u_cmd", "u",
)


@dataclass(frozen=True)
class RunSeries:
    """True values of one run at the controller rate.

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
    u_cmd : ndarray, shape (n,)
        Total rear force the controller asked for [N].
    u : ndarray, shape (n,)
        Total rear force applied after the per-motor limit [N].
    tire_force_front, tire_force_rear : ndarray, shape (n,)
        Total vertical tire force of each axle (both tires), compression > 0 [N].
    bilateral_tire : bool
        True for a tire that can pull (the linear model's, MuJoCo ``--tire linear``):
        its wheels never leave the road, and a negative force marks where a real wheel
        would have. False for the unilateral contact tire: force 0 means off the road.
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


def summarize(series: RunSeries, params: VehicleParams) -> dict[str, float]:
    """The summary metrics of a run (SI; maxima as absolute values).

    RMS values are over the controller-rate samples, as the thesis computed them
    (``lsim`` on a 10 ms grid). ``rms_sma_wk`` is the ISO 2631-1 W_k weighted RMS
    (:func:`halfcar_mj.comfort.weighted_rms`). ``saturated_fraction`` is the fraction of
    ticks whose command exceeded a motor's limit; ``liftoff_fraction_*`` the fraction of
    samples with the axle's wheels off the road (always 0 for a bilateral tire), and
    ``tension_fraction_*`` the fraction in which a bilateral tire pulled (where a real
    wheel would have left the road; 0 for the contact tire).
    """
    x = series.x
    u_limit = WHEELS_PER_AXLE * params.motor_force_max
    bil = series.bilateral_tire

    def rms(v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(v))))

    return {
        "rms_sma": rms(series.sma),
        "rms_sma_wk": float(comfort.weighted_rms(series.sma, series.fs_hz)),
        "rms_pitch_rate": rms(x[:, 6]),
        "max_pitch_rate": float(np.max(np.abs(x[:, 6]))),
        "max_susp_defl_front": float(np.max(np.abs(x[:, 2]))),
        "max_susp_defl_rear": float(np.max(np.abs(x[:, 3]))),
        "max_wheel_travel_front": float(np.max(np.abs(x[:, 0]))),
        "max_wheel_travel_rear": float(np.max(np.abs(x[:, 1]))),
        "rms_force": rms(series.u),
        "max_force": float(np.max(np.abs(series.u))),
        "saturated_fraction": float(np.mean(np.abs(series.u_cmd) > u_limit)),
        "liftoff_fraction_front": 0.0 if bil else float(np.mean(series.tire_force_front <= 0.0)),
        "liftoff_fraction_rear": 0.0 if bil else float(np.mean(series.tire_force_rear <= 0.0)),
        "tension_fraction_front": float(np.mean(series.tire_force_front < 0.0)) if bil else 0.0,
        "tension_fraction_rear": float(np.mean(series.tire_force_rear < 0.0)) if bil else 0.0,
    }


def _csv_bytes(series: RunSeries) -> bytes:
    cols = [series.t, series.z0f, series.z0r, *series.x.T, series.sma, series.u_cmd, series.u]
    names = list(TIMESERIES_COLUMNS)
    for k, v in series.extra.items():
        names.append(k)
        cols.append(np.asarray(v, dtype=float))
    data = np.column_stack(cols)
    buf = io.StringIO()
    # %.17g round-trips every float64 exactly, so the file is the data (and deterministic).
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return buf.getvalue().encode("ascii")


def write_run(out_dir: str | Path, summary: dict[str, Any], series: RunSeries, *, extra_files: dict[str, bytes] | None = None) -> Path:
    """Write summary.json and timeseries.csv (and extra files) into ``out_dir``.

    Everything is first written into a temporary sibling directory; files are then
    moved into ``out_dir`` (created if missing) one ``os.replace`` each. If anything
    fails before the move, nothing named ``out_dir`` is created.
    """
    out = Path(out_dir)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    try:
        files = {
            "summary.json": (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode(),
            "timeseries.csv": _csv_bytes(series),
            **(extra_files or {}),
        }
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        created = not out.exists()
        out.mkdir(exist_ok=True)
        try:
            for name in files:
                os.replace(tmp / name, out / name)
        except BaseException:
            if created:
                shutil.rmtree(out, ignore_errors=True)
            raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out
