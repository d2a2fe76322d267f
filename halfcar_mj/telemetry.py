"""Telemetry logs of a run as MCAP files that Foxglove opens.

One ``run.mcap`` per run: JSON messages with JSON Schemas, one per controller tick per
channel, ``log_time = publish_time = t`` [ns] from the first tick (never wall-clock).
Channels (fields: ``docs/formats.md``): ``/state`` (true states, SMA, road, tire forces,
contact, lift-off), ``/sensors`` (noisy readings), ``/estimate`` (x̂, when given),
``/control`` (command, applied and per-motor force, saturation, active gain), ``/road`` and
``/events`` (the run's events in time order, plus derived ``saturation_start``/``_end``).

Metadata record ``run`` holds the run's inputs as a string map and, when given, attachment
``model.xml`` the compiled model, so a run can be rebuilt from its log. Chunk and
data-section CRCs are written and checked. Same inputs give the same bytes (no clock, fixed
record order, deterministic zstd); files are written under a temporary name and renamed.
"""

from __future__ import annotations

import heapq
import io
import json
import math
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.records import (Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema,
                          Statistics)
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer
from mcap.writer import __version__ as mcap_version

from halfcar_mj import __version__, atomic
from halfcar_mj.errors import InputError, oneline, path_name
from halfcar_mj.params import WHEELS_PER_AXLE
from halfcar_mj.runio import RunSeries
from halfcar_mj.states import STATES
from halfcar_mj.userfile import open_regular

__all__ = [
    "TOPICS",
    "McapLog",
    "LogFileError",
    "encode_mcap",
    "write_mcap",
    "read_mcap",
    "inspect_text",
    "cli_inspect",
]


_SENSOR_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("acc_unsprung_rear", "m/s^2", "rear unsprung vertical acceleration z''_r, noisy reading"),
    ("pitch_rate", "rad/s", "pitch rate, noisy gyro reading"),
    ("acc_sprung", "m/s^2", "sprung mass (CG) vertical acceleration z''_s (SMA), noisy reading"),
)
#: The ride-height preset's further channels (halfcar_mj.sensors.RIDE_HEIGHT).
_RIDE_HEIGHT_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("acc_unsprung_front", "m/s^2", "front unsprung vertical acceleration z''_f, noisy reading"),
    ("susp_defl_front", "m", "front suspension deflection x3 (> 0 compression), noisy ride-height reading"),
    ("susp_defl_rear", "m", "rear suspension deflection x4 (> 0 compression), noisy ride-height reading"),
)

#: Each topic's schema name (jsonschema): the writer registers these and the reader
#: expects them (one table for both). ``/estimate`` is logged for estimating controllers only.
_TOPIC_SCHEMAS: dict[str, str] = {"/state": "halfcar_mj.State", "/sensors": "halfcar_mj.Sensors",
                                  "/estimate": "halfcar_mj.Estimate", "/control": "halfcar_mj.Control",
                                  "/road": "halfcar_mj.Road", "/events": "halfcar_mj.Event"}
_OPTIONAL_TOPICS = frozenset({"/estimate"})
#: Topics in the order they are registered (channel ids 1..).
TOPICS: tuple[str, ...] = tuple(_TOPIC_SCHEMAS)

_COMPRESSIONS = ("zstd", "lz4", "none")
_NS = 1_000_000_000
_MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, record length, summary start, summary offset start, crc


class LogFileError(InputError):
    """A telemetry file that cannot be read: missing, truncated or corrupt.

    An :class:`~halfcar_mj.errors.InputError` (one line, exit 2). ``problem``: what is wrong
    (e.g. ``"truncated MCAP file"``); ``detail``: one line of detail.
    """

    def __init__(self, path: str | Path, problem: str, detail: str) -> None:
        self.parameter = "mcap file"
        self.value = str(path)
        self.allowed = "a complete MCAP file written by halfcar-mj"
        self.problem = problem
        # A long path is clipped at its front (path_name), so the line ends with the fault.
        ValueError.__init__(self, f"{problem} {path_name(str(path))!r}: {' '.join(detail.split())}")


# ------------------------------------------------------------------ schemas
def _num(title: str, unit: str, text: str) -> dict[str, Any]:
    return {"type": "number", "title": title, "description": f"{text} [{unit}]"}


def _bool(text: str) -> dict[str, Any]:
    return {"type": "boolean", "description": text}


def _schema(name: str, description: str, props: dict[str, dict[str, Any]], *, extra: bool = False) -> bytes:
    doc = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": name,
        "description": description,
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": extra,
    }
    return json.dumps(doc, indent=None, separators=(",", ":")).encode()


def _t_prop() -> dict[str, Any]:
    return _num("t", "s", "time from the start of the run")


def _state_props(prefix: str = "") -> dict[str, dict[str, Any]]:
    return {f"x{i + 1}": _num(f"x{i + 1} {prefix}{st.name}", st.unit, st.meaning) for i, st in enumerate(STATES)}


# ------------------------------------------------------------------ writing
def _ns(t: float) -> int:
    """Seconds → integer nanoseconds (ticks are exact multiples of 10 ms)."""
    return max(0, int(round(float(t) * _NS)))


def _jsonable(v: Any) -> Any:
    """Plain JSON value of an event field (numpy scalars and arrays converted)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v if v is None or isinstance(v, str) else str(v)


def _dumps(obj: dict[str, Any]) -> bytes:
    """Compact JSON of one message; NaN and ±inf become null.

    Bare ``NaN``/``Infinity`` are rejected by JSON parsers (Foxglove's too). NaN marks "not
    yet available" (e.g. a spectrum before its first window); :func:`read_mcap` reads null
    in a numeric field back as NaN.
    """
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in obj.items()}
        return json.dumps(clean, separators=(",", ":"), allow_nan=False).encode()


def _metadata_map(inputs: Mapping[str, Any]) -> dict[str, str]:
    """Inputs as MCAP's string map: strings as they are, everything else as JSON."""
    out: dict[str, str] = {}
    for k in sorted(inputs):
        v = inputs[k]
        out[str(k)] = v if isinstance(v, str) else json.dumps(_jsonable(v), sort_keys=True, separators=(",", ":"))
    return out


def saturation_edges(u_cmd: np.ndarray, t: np.ndarray, limit: float, previous: bool | None) -> list[dict[str, Any]]:
    """Warnings where the command starts and stops exceeding what the motors deliver.

    ``previous``: whether the tick before the block was saturated (None at the run's start).
    """
    sat = np.abs(np.asarray(u_cmd, float)) > limit
    out: list[dict[str, Any]] = []
    if sat.size and ((previous is None and sat[0]) or (previous is not None and bool(sat[0]) != previous)):
        out.append({"t": float(t[0]), "event": "saturation_start" if sat[0] else "saturation_end", "level": "warning"})
    for e in np.flatnonzero(np.diff(sat.astype(np.int8))):
        name = "saturation_start" if sat[e + 1] else "saturation_end"
        out.append({"t": float(t[e + 1]), "event": name, "level": "warning"})
    return out


def _check_rows(name: str, a: Any, n: int, width: int | None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    shape_ok = arr.ndim == (1 if width is None else 2) and arr.shape[0] == n and (width is None or arr.shape[1] == width)
    if not shape_ok:
        want = f"({n},)" if width is None else f"({n}, {width})"
        raise InputError(name, f"array of shape {arr.shape}", f"shape {want}: one row per controller tick")
    return arr


def _check_event(ev: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: _jsonable(v) for k, v in ev.items()}
    if "t" not in out or "event" not in out or not isinstance(out["t"], (int, float)) or isinstance(out["t"], bool):
        raise InputError("events", ev, "dicts with a time 't' [s] and a name 'event'")
    return out


#: Event groups: at equal times, lift-off events come first, then the controller's, then
#: the saturation warnings (the order of one stable sort by time of all of them).
EVENT_LIFTOFF, EVENT_CONTROLLER, EVENT_SATURATION = 0, 1, 2


class McapStream:
    """A run's MCAP log written tick by tick to a binary stream (see the module doc).

    Record order is independent of block boundaries, and events follow the messages of the
    first tick at or after their time, so streamed and all-at-once runs give the same bytes.

    Parameters
    ----------
    stream : binary file object
    n : int
        Ticks of the run (the last tick emits every event not yet emitted).
    inputs : mapping
        The run's inputs, stored as the metadata record ``run``.
    motor_force_max : float
        One motor's limit [N], for ``saturated``.
    bilateral_tire, estimate : bool
        The tire can pull; ``/estimate`` is logged (every block then carries x̂).
    extra : sequence of str
        Names of extra ``/state`` columns (``RunSeries.extra``).
    compression : {"zstd", "lz4", "none"}
    chunk_size : int
        Records per chunk before compression [bytes].
    """

    def __init__(self, stream, *, n: int, inputs: Mapping[str, Any], motor_force_max: float, bilateral_tire: bool,
                 estimate: bool, extra: Sequence[str] = (), compression: str = "zstd",
                 chunk_size: int = 1024 * 1024, sensor_channels: int = 3) -> None:
        if sensor_channels not in (3, 6):
            raise InputError("sensor_channels", sensor_channels, "3 (Table 3.1) or 6 (the ride-height preset)")
        self.sensor_fields = _SENSOR_FIELDS + (_RIDE_HEIGHT_FIELDS if sensor_channels == 6 else ())
        if compression not in _COMPRESSIONS:
            raise InputError("compression", compression, f"one of {list(_COMPRESSIONS)}")
        if not (isinstance(motor_force_max, (int, float)) and math.isfinite(motor_force_max) and motor_force_max > 0):
            raise InputError("motor_force_max", motor_force_max, "a finite force > 0 [N]")
        if n < 1:
            raise InputError("series", "0 samples", "a run with at least one tick")
        self.n = int(n)
        self.inputs = dict(inputs)
        self.u_limit = WHEELS_PER_AXLE * float(motor_force_max)
        self.bil = bool(bilateral_tire)
        self.estimate = bool(estimate)
        self.extra = list(extra)
        self.writer = Writer(
            stream,
            chunk_size=chunk_size,
            compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression],
            enable_crcs=True,  # chunk CRCs (over the uncompressed records) and the summary CRC
            enable_data_crcs=True,  # the data-section CRC in DataEnd: covers attachments and metadata too
        )
        # The library string goes into the file: name this package, never the host or a time.
        self.writer.start(profile="", library=f"halfcar-mj {__version__} (mcap-python/{mcap_version})")
        self.chan: dict[str, int] = {}
        self.gain_key: str | None = None
        self.k = 0
        self.queue: list[tuple[float, int, int, dict[str, Any]]] = []
        self.n_events = [0, 0, 0]
        self.sat_prev: bool | None = None
        self.seq: dict[str, int] = {}

    # -------------------------------------------------------------- channels
    def _register(self, gains: Sequence[Any] | None) -> None:
        state_props: dict[str, dict[str, Any]] = {"t": _t_prop(), **_state_props()}
        state_props.update(
            sma=_num("sma", "m/s^2", "sprung mass (CG) vertical acceleration, true"),
            z0f=_num("z0f", "m", "road height under the front wheel"),
            z0r=_num("z0r", "m", "road height under the rear wheel"),
            tire_force_front=_num("tire_force_front", "N", "front axle vertical tire force, compression > 0"),
            tire_force_rear=_num("tire_force_rear", "N", "rear axle vertical tire force, compression > 0"),
            contact_front=_bool("front tire touches the road"),
            contact_rear=_bool("rear tire touches the road"),
            liftoff_front=_bool("front wheel off the road (bilateral tire: pulling, where a real wheel would lift)"),
            liftoff_rear=_bool("rear wheel off the road (bilateral tire: pulling, where a real wheel would lift)"),
        )
        for k in self.extra:
            if k in state_props:
                raise InputError("series.extra", k, f"column names other than {list(state_props)}")
            state_props[k] = {"type": "number", "description": f"extra series column {k}"}
        control_props: dict[str, dict[str, Any]] = {
            "t": _t_prop(),
            "u_cmd": _num("u_cmd", "N", "total rear force commanded"),
            "u": _num("u", "N", "total rear force applied after the per-motor limit"),
            "motor_left": _num("motor_left", "N", "left rear motor force (u/2)"),
            "motor_right": _num("motor_right", "N", "right rear motor force (u/2)"),
            "saturated": _bool(f"|u_cmd| > {self.u_limit:g} N (both motors at their limit)"),
        }
        if gains is not None:
            kinds = {type(g) for g in gains}
            if kinds <= {str}:
                self.gain_key = "gain"
                control_props["gain"] = {"type": "string", "description": "name of the active gain"}
            elif all(isinstance(g, (int, np.integer)) and not isinstance(g, bool) for g in gains):
                self.gain_key = "gain_index"
                control_props["gain_index"] = {"type": "integer", "description": "index of the active gain"}
            else:
                raise InputError("active_gain", sorted(k.__name__ for k in kinds), "all gain names (str) or all indices (int)")
        schemas: dict[str, tuple[str, bytes]] = {
            "/state": (_TOPIC_SCHEMAS["/state"], _schema(_TOPIC_SCHEMAS["/state"], "True state of the half car at a controller tick", state_props)),
            "/sensors": (_TOPIC_SCHEMAS["/sensors"], _schema(
                _TOPIC_SCHEMAS["/sensors"], "Noisy measurements y = [z''_r, theta', z''_s] (Eq 2.6, Table 3.1)",
                {"t": _t_prop(), **{k: _num(k, u, d) for k, u, d in self.sensor_fields}})),
            "/estimate": (_TOPIC_SCHEMAS["/estimate"], _schema(
                _TOPIC_SCHEMAS["/estimate"], "Controller's state estimate x_hat", {"t": _t_prop(), **_state_props("estimated ")})),
            "/control": (_TOPIC_SCHEMAS["/control"], _schema(_TOPIC_SCHEMAS["/control"], "Rear motor command and applied force", control_props)),
            "/road": (_TOPIC_SCHEMAS["/road"], _schema(_TOPIC_SCHEMAS["/road"], "Road heights under the wheels", {
                "t": _t_prop(), "z0f": state_props["z0f"], "z0r": state_props["z0r"]})),
            "/events": (_TOPIC_SCHEMAS["/events"], _schema(_TOPIC_SCHEMAS["/events"], "A notable moment of the run", {
                "t": _t_prop(), "event": {"type": "string", "description": "what happened"}}, extra=True)),
        }
        for topic in TOPICS:
            if topic in _OPTIONAL_TOPICS and not self.estimate:
                continue
            name, data = schemas[topic]
            sid = self.writer.register_schema(name=name, encoding="jsonschema", data=data)
            self.chan[topic] = self.writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self.seq = dict.fromkeys(self.chan, 0)

    def _emit(self, topic: str, log_time: int, msg: dict[str, Any]) -> None:
        self.writer.add_message(channel_id=self.chan[topic], log_time=log_time, publish_time=log_time,
                                data=_dumps(msg), sequence=self.seq[topic])
        self.seq[topic] += 1

    def add_events(self, group: int, events: Iterable[Mapping[str, Any]]) -> None:
        """Queue events of a group (:data:`EVENT_LIFTOFF`, ...), in their order within it."""
        for ev in events:
            e = _check_event(ev)
            heapq.heappush(self.queue, (float(e["t"]), group, self.n_events[group], e))
            self.n_events[group] += 1

    # ----------------------------------------------------------------- ticks
    def add(self, series: RunSeries, y_meas: np.ndarray, *, x_hat: np.ndarray | None = None,
            gains: Sequence[Any] | None = None) -> None:
        """The messages of a block of consecutive ticks (events queued before are due)."""
        t = np.asarray(series.t, dtype=float)
        nb = int(t.size)
        if self.k + nb > self.n:
            raise InputError("series", f"{self.k + nb} ticks", f"at most the run's {self.n}")
        x = _check_rows("series.x", series.x, nb, 8)
        y = _check_rows("y_meas", y_meas, nb, len(self.sensor_fields))
        if self.estimate != (x_hat is not None):
            raise InputError("x_hat", "missing" if x_hat is None else "given",
                             "estimates in every block or in none")
        xh = None if x_hat is None else _check_rows("x_hat", np.asarray(x_hat, dtype=float), nb, 8)
        if gains is not None and len(gains) != nb:
            raise InputError("active_gain", f"{len(gains)} entries", f"{nb} entries: one per controller tick")
        cols = {name: _check_rows(f"series.{name}", getattr(series, name), nb, None)
                for name in ("z0f", "z0r", "sma", "u_cmd", "u", "tire_force_front", "tire_force_rear")}
        extra = {k: _check_rows(f"series.extra[{k!r}]", series.extra[k], nb, None) for k in self.extra}
        if not self.chan:
            self._register(gains)
        elif (gains is None) != (self.gain_key is None):
            raise InputError("active_gain", "given in some blocks only", "gains in every block or in none")
        self.add_events(EVENT_SATURATION, saturation_edges(cols["u_cmd"], t, self.u_limit, self.sat_prev))
        if nb:
            self.sat_prev = bool(abs(cols["u_cmd"][-1]) > self.u_limit)
        f_f, f_r = cols["tire_force_front"], cols["tire_force_rear"]
        bil = self.bil
        # As metrics.summarize: a contact tire at 0 N is off the road; a pulling bilateral one would lift.
        contact_f = np.ones(nb, bool) if bil else f_f > 0.0
        contact_r = np.ones(nb, bool) if bil else f_r > 0.0
        lift_f = f_f < 0.0 if bil else ~contact_f
        lift_r = f_r < 0.0 if bil else ~contact_r
        saturated = np.abs(cols["u_cmd"]) > self.u_limit
        # Python floats (tolist): json.dumps writes the shortest round-trip repr, exact float64.
        tl = t.tolist()
        xl, yl = x.tolist(), y.tolist()
        xhl = xh.tolist() if xh is not None else None
        c = {k: v.tolist() for k, v in cols.items()}
        ex = {k: v.tolist() for k, v in extra.items()}
        cf, cr, lf, lr, sat = (a.tolist() for a in (contact_f, contact_r, lift_f, lift_r, saturated))
        gl = None if gains is None else [g if isinstance(g, str) else int(g) for g in gains]
        xkeys = [f"x{i + 1}" for i in range(8)]
        ykeys = [f[0] for f in self.sensor_fields]
        emit, queue = self._emit, self.queue
        for j in range(nb):
            tk = tl[j]
            ns = _ns(tk)
            st = {"t": tk, **dict(zip(xkeys, xl[j]))}
            st.update(sma=c["sma"][j], z0f=c["z0f"][j], z0r=c["z0r"][j], tire_force_front=c["tire_force_front"][j],
                      tire_force_rear=c["tire_force_rear"][j], contact_front=cf[j], contact_rear=cr[j],
                      liftoff_front=lf[j], liftoff_rear=lr[j])
            for name, col in ex.items():
                st[name] = col[j]
            emit("/state", ns, st)
            emit("/sensors", ns, {"t": tk, **dict(zip(ykeys, yl[j]))})
            if xhl is not None:
                emit("/estimate", ns, {"t": tk, **dict(zip(xkeys, xhl[j]))})
            u = c["u"][j]
            ctl = {"t": tk, "u_cmd": c["u_cmd"][j], "u": u, "motor_left": 0.5 * u, "motor_right": 0.5 * u, "saturated": sat[j]}
            if gl is not None:
                ctl[self.gain_key] = gl[j]
            emit("/control", ns, ctl)
            emit("/road", ns, {"t": tk, "z0f": c["z0f"][j], "z0r": c["z0r"][j]})
            last = self.k + j == self.n - 1
            # Events up to this tick follow its messages, so the file stays in time order.
            while queue and (last or queue[0][0] <= tk):
                ev = heapq.heappop(queue)[3]
                emit("/events", _ns(ev["t"]), ev)
        self.k += nb

    def finish(self, *, attachments: Mapping[str, tuple[str, bytes]] = ()) -> None:
        """Write the metadata, the attachments (name → (media type, bytes)) and the summary."""
        if self.k != self.n:
            raise InputError("series", f"{self.k} ticks", f"the run's {self.n} ticks before finishing the log")
        self.writer.add_metadata("run", _metadata_map(self.inputs))
        for name, (media, data) in dict(attachments).items():
            self.writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media, data=data)
        self.writer.finish()


def encode_mcap(
    *,
    series: RunSeries,
    y_meas: np.ndarray,
    x_hat: np.ndarray | Sequence[np.ndarray] | None = None,
    events: Iterable[Mapping[str, Any]] = (),
    inputs: Mapping[str, Any],
    model_xml: str | None,
    motor_force_max: float,
    active_gain: Sequence[str | int] | None = None,
    compression: str = "zstd",
    chunk_size: int = 1024 * 1024,
    road_asset: bytes | None = None,
) -> bytes:
    """The MCAP log of a run, as bytes (:class:`McapStream` on a buffer, one block).

    Parameters as for :func:`write_mcap`, and ``chunk_size`` [bytes]. Raises InputError for
    arrays of the wrong shape, events without ``t``/``event`` or a bad compression name,
    before any record is encoded.
    """
    n = int(np.asarray(series.t).size)
    evs = [_check_event(ev) for ev in events]
    xh = None if x_hat is None else np.asarray(list(x_hat), dtype=float)
    buf = io.BytesIO()
    stream = McapStream(buf, n=n, inputs=inputs, motor_force_max=motor_force_max,
                        bilateral_tire=bool(series.bilateral_tire), estimate=xh is not None,
                        extra=list(series.extra), compression=compression, chunk_size=chunk_size,
                        sensor_channels=6 if np.ndim(y_meas) == 2 and np.shape(y_meas)[1] == 6 else 3)
    stream.add_events(EVENT_CONTROLLER, evs)
    stream.add(series, y_meas, x_hat=xh, gains=None if active_gain is None else list(active_gain))
    attachments = {} if model_xml is None else {"model.xml": ("application/xml", model_xml.encode("utf-8"))}
    if road_asset is not None:
        attachments["road.bin"] = ("application/octet-stream", road_asset)
    stream.finish(attachments=attachments)
    return buf.getvalue()


def write_mcap(
    path: str | Path,
    *,
    series: RunSeries,
    y_meas: np.ndarray,
    x_hat: np.ndarray | Sequence[np.ndarray] | None = None,
    events: Iterable[Mapping[str, Any]] = (),
    inputs: Mapping[str, Any],
    model_xml: str | None,
    motor_force_max: float,
    active_gain: Sequence[str | int] | None = None,
    compression: str = "zstd",
    road_asset: bytes | None = None,
) -> Path:
    """Write the MCAP log of a run at ``path`` (atomically, parents created); returns ``path``.

    Parameters
    ----------
    series : RunSeries
        True values at the controller rate, n ticks.
    y_meas : ndarray, shape (n, 3) or (n, 6) (the ride-height preset)
        Noisy [z̈_r, θ̇, z̈_s] the controller saw [m/s², rad/s, m/s²].
    x_hat : ndarray, shape (n, 8), or a sequence of n arrays (8,)
        The controller's estimates; None: no ``/estimate``.
    events : iterable of dict
        Each with ``t`` [s] and ``event`` (str); other keys are logged as they are.
    inputs : mapping
        The run's inputs, stored as the metadata record ``run``.
    model_xml, road_asset : str or None, bytes or None
        The compiled model (attachment ``model.xml``) and its heightfield (``road.bin``).
    motor_force_max : float
        One motor's limit [N], for ``saturated``.
    active_gain : sequence of str or of int, length n
        The gain active at each tick (switching controllers), on ``/control``.
    compression : {"zstd", "lz4", "none"}
    """
    data = encode_mcap(series=series, y_meas=y_meas, x_hat=x_hat, events=events, inputs=inputs,
                       model_xml=model_xml, motor_force_max=motor_force_max, active_gain=active_gain,
                       compression=compression, road_asset=road_asset)
    return atomic.write_bytes(path, data)


# ------------------------------------------------------------------ reading
@dataclass(frozen=True)
class McapLog:
    """A telemetry log read back.

    Attributes
    ----------
    path : str
    channels : dict[str, dict[str, ndarray]]
        Topic → field → values in message order: float64 for numbers (NaN where null or
        missing), int64, bool, str; object arrays (None where missing) for fields not in
        every message (``/events``).
    log_time_ns : dict[str, ndarray]
        Topic → message log times [ns], int64.
    counts, statistics_counts : dict[str, int]
        Messages read per topic, and as the file's Statistics record states them.
    message_count, duration_s, start_s : int, float, float
        Total messages, last minus first message time [s], first message time [s].
    metadata : dict[str, dict[str, str]]
        Metadata records by name (``"run"``: the run's inputs).
    attachments, attachment_media_types : dict[str, bytes], dict[str, str]
    channel_info : dict[str, dict[str, str]]
        Topic → ``message_encoding``, ``schema_name``, ``schema_encoding``.
    library, profile : str
        From the Header record.
    events, size_bytes : list of dict, int
    """

    path: str
    channels: dict[str, dict[str, np.ndarray]]
    log_time_ns: dict[str, np.ndarray]
    counts: dict[str, int]
    statistics_counts: dict[str, int]
    message_count: int
    duration_s: float
    start_s: float
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    attachment_media_types: dict[str, str]
    channel_info: dict[str, dict[str, str]]
    library: str
    profile: str
    events: list[dict[str, Any]] = field(default_factory=list)
    size_bytes: int = 0

    @property
    def inputs(self) -> dict[str, str]:
        """The run's inputs (metadata record ``run``), values as stored (strings)."""
        return dict(self.metadata.get("run", {}))


def _column(values: list[Any]) -> np.ndarray:
    numbers = [v for v in values if v is not None]
    if numbers and len(numbers) < len(values) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers):
        # A numeric field with nulls (non-finite values, or absent in some messages).
        return np.array([math.nan if v is None else v for v in values], dtype=float)
    if any(v is None for v in values):
        return np.array(values, dtype=object)
    if all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=float)
    if all(isinstance(v, str) for v in values):
        return np.array(values, dtype=str)
    return np.array(values, dtype=object)


def _open_checked(p: Path):
    """The file, opened, after the cheap checks: readable, MCAP magic at both ends."""
    # The shared opener refuses a FIFO (opening blocks), a directory and a too-long name.
    fh = open_regular(p, lambda reason: LogFileError(p, "cannot read MCAP file", reason))
    try:
        size = os.fstat(fh.fileno()).st_size
    except OSError as exc:
        fh.close()
        raise LogFileError(p, "cannot read MCAP file", exc.strerror or str(exc)) from None
    try:
        head = fh.read(len(_MAGIC))
        if len(head) < len(_MAGIC) or head != _MAGIC:
            raise LogFileError(p, "not an MCAP file", "it does not start with the MCAP magic bytes")
        if size < 2 * len(_MAGIC) + _FOOTER_LEN:
            raise LogFileError(p, "truncated MCAP file", f"{size} bytes and no footer: the writer did not finish "
                               "or the file was cut short")
        fh.seek(size - len(_MAGIC))
        if fh.read(len(_MAGIC)) != _MAGIC:
            raise LogFileError(p, "truncated MCAP file", f"{size} bytes and no footer: the writer did not finish "
                               "or the file was cut short")
        fh.seek(0)
    except BaseException:
        fh.close()
        raise
    return fh, size


def _scan(p: Path, on_message) -> dict[str, Any]:
    """Read every record of a log from its file, verifying every CRC; messages go to
    ``on_message(record, topic)``, everything else is returned. Memory: one chunk at a time."""
    fh, size = _open_checked(p)
    out: dict[str, Any] = {"header": None, "footer": None, "stats": None, "schemas": {}, "channels": {},
                           "metadata": {}, "attachments": {}, "media": {}, "size": size}
    last = "the opening magic bytes"  # the last record read, to say where damage starts
    with fh:
        reader = StreamReader(fh, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    ch = out["channels"].get(rec.channel_id)
                    on_message(rec, ch.topic if ch is not None else "")
                    continue
                last = f"the {type(rec).__name__} record"
                if isinstance(rec, Header):
                    out["header"] = rec
                elif isinstance(rec, Schema):
                    out["schemas"][rec.id] = rec
                elif isinstance(rec, Channel):
                    out["channels"][rec.id] = rec
                elif isinstance(rec, Metadata):
                    out["metadata"][rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    out["attachments"][rec.name] = bytes(rec.data)
                    out["media"][rec.name] = rec.media_type
                elif isinstance(rec, Statistics):
                    out["stats"] = rec
                elif isinstance(rec, Footer):
                    out["footer"] = rec
        except CRCValidationError as exc:
            what = ("a chunk" if isinstance(exc.record, Chunk) else "the data section" if isinstance(exc.record, DataEnd)
                    else type(exc.record).__name__)
            where = ""
            if isinstance(exc.record, Chunk):
                where = f" (messages {exc.record.message_start_time / _NS:.3f}-{exc.record.message_end_time / _NS:.3f} s)"
            raise LogFileError(p, "corrupt MCAP file", f"CRC error in {what}{where}: stored 0x{exc.expected:08x}, "
                               f"computed 0x{exc.actual:08x}") from None
        except EndOfFile:
            raise LogFileError(p, "truncated MCAP file", f"the file ({size} bytes) ends inside the record after "
                               f"{last} (or that record's length is corrupt)") from None
        except LogFileError:
            raise
        except Exception as exc:  # noqa: BLE001
            # McapError, struct.error, zstandard/lz4 errors: the bytes are not what was written.
            raise LogFileError(p, "corrupt MCAP file", f"cannot decode the record after {last} "
                               f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else '-'})") from None
        footer = out["footer"]
        if footer is None or out["header"] is None:
            raise LogFileError(p, "truncated MCAP file", "no header or footer record was found")
        if footer.summary_crc != 0 and footer.summary_start != 0:
            # The stream reader does not check the summary CRC: summary records + footer prefix.
            footer_at = size - len(_MAGIC) - _FOOTER_LEN
            fh.seek(footer.summary_start)
            crc = zlib.crc32(fh.read(footer_at - footer.summary_start))
            crc = zlib.crc32(fh.read(1 + 8 + 8 + 8), crc)
            if crc != footer.summary_crc:
                raise LogFileError(p, "corrupt MCAP file", f"CRC error in the summary section: stored "
                                   f"0x{footer.summary_crc:08x}, computed 0x{crc:08x}")
    return out


def _json_row(p: Path, topic: str, m: Message) -> dict[str, Any]:
    try:
        row = json.loads(m.data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LogFileError(p, "corrupt MCAP file", f"a {topic} message at {m.log_time / _NS:.3f} s is not "
                           f"JSON ({exc})") from None
    except RecursionError:
        raise LogFileError(p, "corrupt MCAP file", f"a {topic} message at {m.log_time / _NS:.3f} s nests "
                           "deeper than Python's recursion limit") from None
    if not isinstance(row, dict):  # the writer sends one JSON object per message
        raise LogFileError(p, "not a halfcar-mj MCAP log", f"a {topic} message at {m.log_time / _NS:.3f} s is "
                           f"JSON {type(row).__name__}, not an object of fields")
    return row


def _check_layout(p: Path, schemas: Mapping[int, Schema], channels: Mapping[int, Channel],
                  message_channels: Iterable[int]) -> None:
    """Refuse a well-formed MCAP file that is not a halfcar-mj log, on one line.

    Another program's MCAP passes every CRC, so the channels are held to what
    :class:`McapStream` registers: the project's topics once each, JSON with its jsonschema
    schema, every topic but ``/estimate`` present, no message on an undeclared channel.
    """
    expected = ", ".join(_TOPIC_SCHEMAS)
    seen: set[str] = set()
    for ch in channels.values():
        topic = ch.topic
        if topic not in _TOPIC_SCHEMAS:
            raise LogFileError(p, "not a halfcar-mj MCAP log", f"channel {oneline(repr(topic))} is not one of its "
                               f"topics ({expected})")
        if topic in seen:
            raise LogFileError(p, "not a halfcar-mj MCAP log", f"topic {topic} has more than one channel")
        seen.add(topic)
        sch = schemas.get(ch.schema_id)
        if ch.message_encoding != "json":
            raise LogFileError(p, "not a halfcar-mj MCAP log", f"channel {topic} has message encoding "
                               f"{oneline(repr(ch.message_encoding))}, not 'json'")
        if sch is None or sch.encoding != "jsonschema" or sch.name != _TOPIC_SCHEMAS[topic]:
            found = "no schema" if sch is None else f"schema {oneline(repr(sch.name))} ({oneline(repr(sch.encoding))})"
            raise LogFileError(p, "not a halfcar-mj MCAP log", f"channel {topic} has {found}, not "
                               f"'{_TOPIC_SCHEMAS[topic]}' (jsonschema)")
    missing = [t for t in _TOPIC_SCHEMAS if t not in seen and t not in _OPTIONAL_TOPICS]
    if missing:
        raise LogFileError(p, "not a halfcar-mj MCAP log", f"no channel for {', '.join(missing)}")
    stray = sorted(set(message_channels) - set(channels))
    if stray:
        raise LogFileError(p, "not a halfcar-mj MCAP log", f"messages on channel id {stray[0]}, which the file "
                           "does not declare")


def read_mcap(path: str | Path, *, messages: bool = True) -> McapLog:
    """Read and verify a telemetry log, a chunk at a time, every CRC checked.

    Parameters
    ----------
    path : str or Path
    messages : bool, keyword-only
        False reads the structure only (what ``inspect`` shows); ``channels`` then holds
        empty arrays.

    Returns
    -------
    McapLog

    Raises
    ------
    LogFileError
        (an :class:`~halfcar_mj.errors.InputError`) one line naming the file: missing, not a
        regular file, not MCAP, truncated, corrupt, or not a halfcar-mj log.
    """
    p = Path(path)
    rows: dict[int, list[Message]] = {}
    times: dict[int, list[int]] = {}
    first: dict[int, Message] = {}
    counts: dict[int, int] = {}
    span: list[int | None] = [None, None]
    events_rows: list[Message] = []

    def on_message(m: Message, topic: str) -> None:
        cid = m.channel_id
        counts[cid] = counts.get(cid, 0) + 1
        t = m.log_time
        span[0] = t if span[0] is None or t < span[0] else span[0]
        span[1] = t if span[1] is None or t > span[1] else span[1]
        if messages:
            rows.setdefault(cid, []).append(m)
            times.setdefault(cid, []).append(t)
            return
        # Decoded after the layout check, so another program's MCAP is refused as such.
        if cid not in first:
            first[cid] = m
        if topic == "/events":
            events_rows.append(m)

    scanned = _scan(p, on_message)
    schemas, channels, stats = scanned["schemas"], scanned["channels"], scanned["stats"]
    _check_layout(p, schemas, channels, counts)
    out: dict[str, dict[str, np.ndarray]] = {}
    log_times: dict[str, np.ndarray] = {}
    topic_counts: dict[str, int] = {}
    info: dict[str, dict[str, str]] = {}
    events: list[dict[str, Any]] = []
    for cid, ch in channels.items():
        sch = schemas.get(ch.schema_id)
        info[ch.topic] = {"message_encoding": ch.message_encoding, "schema_name": sch.name if sch else "",
                          "schema_encoding": sch.encoding if sch else ""}
        topic_counts[ch.topic] = counts.get(cid, 0)
        if messages:
            decoded = [_json_row(p, ch.topic, m) for m in rows.get(cid, [])]
            keys: dict[str, None] = {}
            for r in decoded:
                keys.update(dict.fromkeys(r))
            out[ch.topic] = {k: _column([r.get(k) for r in decoded]) for k in keys}
            log_times[ch.topic] = np.array(times.get(cid, []), dtype=np.int64)
            if ch.topic == "/events":
                events = decoded
        else:
            out[ch.topic] = {k: np.empty(0) for k in (_json_row(p, ch.topic, first[cid]) if cid in first else {})}
            log_times[ch.topic] = np.empty(0, dtype=np.int64)
            if ch.topic == "/events":
                events = [_json_row(p, ch.topic, m) for m in events_rows]
    stat_counts: dict[str, int] = {}
    if stats is not None:
        # The Statistics record lists only channels that have messages.
        stat_counts = {ch.topic: 0 for ch in channels.values()}
        for cid, cnt in stats.channel_message_counts.items():
            if cid in channels:
                stat_counts[channels[cid].topic] = int(cnt)
    n_msgs = int(stats.message_count) if stats is not None else sum(counts.values())
    if stats is not None and stats.message_count:
        start, end = stats.message_start_time, stats.message_end_time
    else:
        start, end = (span[0] or 0), (span[1] or 0)
    header = scanned["header"]
    return McapLog(
        path=str(p), channels=out, log_time_ns=log_times, counts=topic_counts, statistics_counts=stat_counts,
        message_count=n_msgs, duration_s=(end - start) / _NS, start_s=start / _NS, metadata=scanned["metadata"],
        attachments=scanned["attachments"], attachment_media_types=scanned["media"], channel_info=info,
        library=header.library, profile=header.profile, events=events, size_bytes=scanned["size"],
    )


# ------------------------------------------------------------------ inspecting
def inspect_text(path: str | Path) -> str:
    """What ``halfcar-mj inspect run.mcap`` prints: channels, counts, duration, inputs.

    The file is read and verified first (:func:`read_mcap`): a corrupt one fails on one line.
    """
    log = read_mcap(path, messages=False)
    lines = [
        f"{log.path}: MCAP, {log.size_bytes} bytes, written by {log.library or '?'}",
        f"duration: {log.duration_s:.3f} s ({log.start_s:.3f} to {log.start_s + log.duration_s:.3f} s), "
        f"{log.message_count} messages",
        "channels:",
    ]
    width = max((len(t) for t in log.channel_info), default=0)
    for topic, ci in log.channel_info.items():
        fields = ", ".join(log.channels.get(topic, {}))
        lines.append(f"  {topic:<{width}}  {log.counts.get(topic, 0):>7} messages  {ci['message_encoding']} "
                     f"({ci['schema_encoding']} {ci['schema_name']})  fields: {fields or '-'}")
    if log.events:
        kinds: dict[str, int] = {}
        for ev in log.events:
            kinds[str(ev.get("event"))] = kinds.get(str(ev.get("event")), 0) + 1
        lines.append("events: " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
    if log.attachments:
        lines.append("attachments: " + ", ".join(
            f"{name} ({log.attachment_media_types.get(name, '?')}, {len(b)} bytes)" for name, b in log.attachments.items()))
    for name, md in log.metadata.items():
        lines.append(f"{'run inputs' if name == 'run' else 'metadata ' + repr(name)}:")
        kw = max((len(k) for k in md), default=0)
        lines.extend(f"  {k:<{kw}} = {v}" for k, v in md.items())
    return "\n".join(lines)


def cli_inspect(path: str | Path) -> int:
    """Print :func:`inspect_text` and return 0; a bad file raises :class:`LogFileError`."""
    print(inspect_text(path))
    return 0
