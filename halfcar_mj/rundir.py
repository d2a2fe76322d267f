"""The run directory (``summary.json``, ``timeseries.csv``, ``run.mcap``), written as a
run streams its blocks.

:class:`RunDirWriter` is a :class:`~halfcar_mj.runio.RunSink`: each block's rows go to
``timeseries.csv`` and its messages to ``run.mcap`` at once, the metrics are accumulated
(:class:`~halfcar_mj.metrics.MetricsAccumulator`), ``summary.json`` is written at the end;
nothing of a block is kept, so memory does not grow with the run. All goes into a staged
directory replacing the output whole on completion (:func:`halfcar_mj.atomic.staged_dir`),
so a failed run leaves the previous output. A run held in memory is written by the same
class: the same bytes.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from halfcar_mj import atomic
from halfcar_mj.metrics import Metrics, MetricsAccumulator
from halfcar_mj.params import VehicleParams
from halfcar_mj.runio import RUN_FILES, RunSeries, liftoff_edges, summary_json, take_logs, timeseries_header, timeseries_rows
from halfcar_mj.telemetry import EVENT_CONTROLLER, EVENT_LIFTOFF, McapStream

__all__ = ["RunDirWriter", "liftoff_events"]


def liftoff_events(series: RunSeries, previous: tuple[bool, bool] | None = None) -> list[dict[str, Any]]:
    """Lift-off and touchdown events of the contact tire in a series or a block (none for a
    bilateral tire), front axle before rear at equal times; ``previous``: whether each
    axle was off the road at the tick before the block."""
    if series.bilateral_tire:
        return []
    events = []
    for i, (axle, f) in enumerate((("front", series.tire_force_front), ("rear", series.tire_force_rear))):
        for t, off in liftoff_edges(np.asarray(f) <= 0.0, series.t, None if previous is None else previous[i]):
            events.append({"t": t, "event": "liftoff" if off else "touchdown", "axle": axle})
    events.sort(key=lambda ev: ev["t"])
    return events


class RunDirWriter:
    """Streams a run into its directory (see the module doc).

    Parameters
    ----------
    out_dir : str or Path
        The run directory: new, empty or a previous run directory (checked here,
        :func:`halfcar_mj.atomic.staged_dir`; anything else raises ``InputError``).
    params : VehicleParams
        The simulated car (motor limit for the metrics and the log).
    n : int
        Ticks of the run.
    bilateral_tire, estimate, stops_modelled : bool
        Whether the tire can pull, the controller logs an estimate (``/estimate``), and the
        car has bump and rebound stops.
    inputs : mapping
        The run's inputs for the MCAP metadata.
    summary : callable (Metrics, events, validity) -> dict
        Builds ``summary.json`` at the end from the metrics, the events and the notes on
        where the run left the model's range (:meth:`MetricsAccumulator.validity`).
    drain : bool
        Take the controller's per-tick logs out block by block (streamed runs); False
        leaves them (a run held in memory, written afterwards).
    """

    def __init__(self, out_dir: str | Path, *, params: VehicleParams, n: int, bilateral_tire: bool, estimate: bool,
                 inputs: Mapping[str, Any],
                 summary: Callable[[Metrics, list[dict[str, Any]], list[str]], dict[str, Any]],
                 stops_modelled: bool = False, drain: bool = True, sensor_channels: int = 3) -> None:
        self.n, self.summary, self.drain = int(n), summary, drain
        self.stops_modelled = stops_modelled
        self.estimate = estimate
        self._stack = contextlib.ExitStack()
        # Checked (the command line's rules) and locked against other writers here, before the run.
        self.dir = self._stack.enter_context(atomic.staged_dir(out_dir, expected=RUN_FILES))
        try:
            self.csv = self._stack.enter_context((self.dir / "timeseries.csv").open("wb"))
            mcap = self._stack.enter_context((self.dir / "run.mcap").open("wb"))
            self.mcap = McapStream(mcap, n=self.n, inputs=inputs, motor_force_max=params.motor_force_max,
                                   bilateral_tire=bilateral_tire, estimate=estimate, sensor_channels=sensor_channels)
        except BaseException:
            self.abort()
            raise
        self.metrics = MetricsAccumulator(params, self.n, bilateral_tire=bilateral_tire)
        self.liftoff: list[dict[str, Any]] = []
        self.controller_events: list[dict[str, Any]] = []
        self._off: tuple[bool, bool] | None = None
        self._seen_events = 0
        self._header = False
        self.fs_hz: float | None = None

    # RunSink
    def add(self, series: RunSeries, y_meas: np.ndarray, controller: Any) -> None:
        """One block of the run."""
        logs = take_logs(controller, len(series), drain=self.drain)
        events = getattr(controller, "events", None) or []
        new = [dict(ev) for ev in events[self._seen_events:]]
        self._seen_events = len(events)
        self.add_block(series, y_meas, x_hat=logs.get("x_hat_log") if self.estimate else None,
                       gains=logs.get("gain_log"), controller_events=new)

    def add_block(self, series: RunSeries, y_meas: np.ndarray, *, x_hat: Any = None, gains: Any = None,
                  controller_events: list[dict[str, Any]] = ()) -> None:
        """One block, with the controller's estimates, gains and new events given directly."""
        if not self._header:
            self.csv.write((timeseries_header(series) + "\n").encode("ascii"))
            self._header = True
            if len(series) > 1:
                self.fs_hz = series.fs_hz
        elif self.fs_hz is None and len(series):
            self.fs_hz = 1.0 / float(series.t[0] - self._t_last)
        self.csv.write(timeseries_rows(series))
        lift = liftoff_events(series, self._off)
        if not series.bilateral_tire and len(series):
            self._off = (bool(series.tire_force_front[-1] <= 0.0), bool(series.tire_force_rear[-1] <= 0.0))
        self.liftoff.extend(lift)
        self.controller_events.extend(controller_events)
        self.mcap.add_events(EVENT_LIFTOFF, lift)
        self.mcap.add_events(EVENT_CONTROLLER, controller_events)
        self.mcap.add(series, y_meas, x_hat=None if x_hat is None else np.asarray(x_hat, float),
                      gains=None if gains is None else list(gains))
        self.metrics.add(series)
        if len(series):
            self._t_last = float(series.t[-1])

    def finish(self, *, attachments: Callable[[], Mapping[str, tuple[str, bytes]]] | None = None
               ) -> tuple[Metrics, dict[str, Any]]:
        """Write the summary and the log's end; the directory replaces the output whole.

        ``attachments`` makes the log's attachments (name → (media type, bytes)) once the
        metrics' temporaries are gone. Returns the metrics and the summary.
        """
        try:
            if self.fs_hz is None:
                raise ValueError("a run needs at least two ticks")
            metrics = self.metrics.metrics(self.fs_hz)
            validity = self.metrics.validity(stops_modelled=self.stops_modelled)
            self.metrics = None  # its columns are not needed any more
            self.liftoff.sort(key=lambda ev: ev["t"])
            summary = self.summary(metrics, self.liftoff + self.controller_events, validity)
            (self.dir / "summary.json").write_bytes(summary_json(summary))
            self.mcap.finish(attachments=attachments() if attachments is not None else {})
        except BaseException:
            self.abort()
            raise
        self._stack.close()  # closes the files, then renames the staged directory into place
        return metrics, summary

    def abort(self) -> None:
        """Discard the staged directory: the output stays as it was."""
        if getattr(self, "metrics", None) is not None:  # a long run's columns are in a temporary file
            with contextlib.suppress(Exception):
                self.metrics.close()
        with contextlib.suppress(Exception):
            self._stack.__exit__(RuntimeError, RuntimeError("aborted"), None)
