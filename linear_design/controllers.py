"""Runtime controllers that both simulators drive (``halfcar_mj.protocol.Controller``).

:class:`StateFeedback` applies u = −K x̂ every tick, x̂ from :mod:`linear_design.kalman`
or the true states (``oracle``), the filter told the force really applied.

Controller names (``--controller``, :func:`controller_names`): ``passive``; the printed
gains ``thesis-lqr-ga``, ``thesis-lqr-gd``, ``thesis-hinf-k1``, ``thesis-hinf-k2``
(Tables 5.1, 5.2, on the thesis' plant) and ``thesis-hinf-switch`` (Section 7.2.2); the
committed designs (``designs/``); or a path to a design JSON. ``oracle:`` feeds true states.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_mj import road as road_mod
from halfcar_mj.errors import InputError, oneline, path_name, show, show_path
from halfcar_mj.laws import FeedbackLaw
from halfcar_mj.params import VehicleParams
from halfcar_mj.protocol import Passive
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_mj.userfile import read_regular
from linear_design import kalman, loop_lqg, policy, smc, thesis
from linear_design.estimating import EstimatingController
from linear_design.loop_plant import ROADS
from linear_design.mpc import PreviewMPC
from linear_design.plant import COUPLINGS, plant
from linear_design.switching import GainSwitching

__all__ = ["StateFeedback", "resolve", "DESIGNS_DIR", "THESIS_NAMES", "load_design", "ControllerSpec",
           "design_names", "committed_names", "controller_names", "DesignKey", "DESIGN_COMMON", "DESIGN_SCHEMA",
           "design_kind", "check_design_schema"]

#: The committed designs (package data; ``designs/`` in the repository).
DESIGNS_DIR: Traversable = resources.files("linear_design.designs")
THESIS_NAMES: tuple[str, ...] = (*(f"thesis-{k}" for k in thesis.PRINTED_GAINS), "thesis-hinf-switch")


@dataclass
class StateFeedback(EstimatingController):
    """u = −K x̂ with a Kalman estimate (or the true state).

    Parameters
    ----------
    K : ndarray, shape (8,)
        Gain for u = −K x [N per SI state unit].
    estimator : kalman.KalmanEstimator or None
        None: oracle (true states).
    force_limit_per_motor : float
        Each motor's limit [N], to know what was applied.
    name : str
    """

    K: np.ndarray
    estimator: Any
    force_limit_per_motor: float
    name: str = "state-feedback"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    x_hat_log: list[np.ndarray] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=float).reshape(8)
        if not np.all(np.isfinite(self.K)):
            raise InputError("K", self.K.tolist(), "8 finite gains")
        self._u_applied = 0.0

    def reset(self) -> None:
        """Zero the estimate and the remembered force."""
        self._reset_estimation()

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        """Total force command [N] (see :class:`halfcar_mj.protocol.Controller`)."""
        return self._remember(-float(self.K @ self._estimate(y, x_true)))

    def compiled_law(self) -> FeedbackLaw | None:
        """This controller as :mod:`halfcar_mj.compiled` runs it (None: a filterpy filter,
        whose own tick the kernel calls, or a subclass with a law of its own)."""
        if type(self).tick is not StateFeedback.tick:
            return None
        return self._feedback_law(self.K)


@dataclass(frozen=True)
class ControllerSpec:
    """A resolved ``--controller``: what to build and where it came from.

    Attributes
    ----------
    name, source : str
        The name, and where it came from ("Table 5.1", a design file path, ...).
    K : ndarray or None
        None for passive.
    coupling : str
        The coupling of the plant the gain was designed on (the Kalman model uses it).
    oracle : bool
    design : dict or None
        The design file's content.
    """

    name: str
    K: np.ndarray | None
    coupling: str
    oracle: bool
    source: str
    design: dict | None = None
    kind: str = "state-feedback"  # | "passive" | "smc" | "switching" | "mpc" | "mlp-policy" | "loop-lqg"
    K2: np.ndarray | None = None
    #: The Kalman filter's road noise matched to the run's road class and speed (``matched:``
    #: prefix, or ``kalman_q`` ``"matched"``) instead of the thesis' q = 0.076.
    matched: bool = False

    @property
    def active(self) -> bool:
        return self.kind != "passive"

    def filter_q(self, road: "road_mod.RoadSpec | str | None", speed_mps: float) -> float:
        """The Kalman filter's road-velocity intensity q [m²/s] for a run on ``road`` at ``speed_mps``.

        Matched: the two-sided road-velocity intensity of the run's ISO class
        (:func:`halfcar_mj.road.velocity_intensity`; a non-``iso:`` road takes the design's
        road). Otherwise the design's numeric ``kalman_q``, or the thesis' 0.076 (Table 5.3).
        """
        want = self.matched or (self.design or {}).get("kalman_q") == "matched"
        if not want:
            q = (self.design or {}).get("kalman_q", thesis.ROAD_PROCESS_NOISE_Q)
            return float(q)
        rs = road_mod.parse_spec(road.canonical() if isinstance(road, road_mod.RoadSpec) else road) if road else None
        if rs is None or rs.kind != "iso":
            own = (self.design or {}).get("road")
            rs = road_mod.parse_spec(own) if own else None
        if rs is None or rs.kind != "iso":
            raise InputError("controller", self.name, "a road-matched filter on an iso: road (or a design with one)")
        return road_mod.velocity_intensity(rs.option("road_class"), speed_mps, level=rs.option("level"))

    def build(self, params: VehicleParams, *, speed_mps: float, dt: float = TABLE_3_1.period_s,
              road: "road_mod.RoadSpec | str | None" = None, noise: SensorNoise | None = None) -> Any:
        """Instantiate the runtime controller for a parameter set, speed and (matched filters) road.

        ``noise``: the run's sensors, whose channels and variances the filter is designed for
        (None: Table 3.1's).
        """
        if self.kind == "passive":
            return Passive()
        if self.kind == "mlp-policy":
            d = self.design or {}
            observer = policy.Observer(d["observation"], params, speed_mps=speed_mps, dt=dt, noise=noise or TABLE_3_1,
                                       q=self.filter_q(road, speed_mps))
            return policy.PolicyController(policy.MLP.from_design(d), observer,
                                           force_limit_per_motor=params.motor_force_max, name=self.name)
        if self.kind == loop_lqg.KIND:
            return loop_lqg.build(self.design or {}, params, speed_mps=speed_mps, q=self.filter_q(road, speed_mps),
                                  noise=noise, name=self.name)
        design_plant = plant(params, speed_mps=speed_mps, coupling=self.coupling, active=True)
        est = None if self.oracle else kalman.KalmanEstimator(
            kalman.design(design_plant, dt=dt, q=self.filter_q(road, speed_mps), noise=noise or TABLE_3_1))
        f = params.motor_force_max
        if self.kind == "smc":
            d = self.design or {}
            surf = smc.sliding_surface(design_plant, deltas=tuple(d.get("deltas", smc.TABLE_5_3_DELTAS)))
            return smc.SlidingMode(surf, est, eta=float(d["eta"]), boundary_layer=d.get("boundary_layer"),
                                   force_limit_per_motor=f, name=self.name)
        if self.kind == "switching":
            return GainSwitching(self.K, self.K2, est, force_limit_per_motor=f, name=self.name)
        if self.kind == "mpc":
            d = self.design or {}
            w = d["weights"]
            return PreviewMPC(design_plant, est, force_limit_per_motor=f,
                              weights=(float(w["pitch"]), float(w["travel_rear"]), float(w["tire_rear"])),
                              rho=float(d["R"]), dt=dt, horizon=int(d.get("horizon", 20)),
                              travel_limit=float(d.get("travel_limit_m", 0.05)), preview=bool(d.get("preview", True)),
                              name=self.name)
        return StateFeedback(K=self.K, estimator=est, force_limit_per_motor=f, name=self.name)


def design_names() -> list[str]:
    """Names of the committed design files (``lqr-ga``, ``hinf-k1``, ...), sorted."""
    return sorted(e.name.removesuffix(".json") for e in DESIGNS_DIR.iterdir() if e.name.endswith(".json"))


#: Names :func:`resolve` builds from committed designs without a file of their own.
_COMPOSED_NAMES: tuple[str, ...] = ("hinf-switch",)


def committed_names() -> list[str]:
    """Names that run a committed design: every design file and ``hinf-switch``, sorted."""
    return sorted([*design_names(), *_COMPOSED_NAMES])


def controller_names() -> tuple[str, ...]:
    """Every controller name :func:`resolve` accepts besides a design path, in help order.

    ``passive``, the printed gains (:data:`THESIS_NAMES`), then the committed designs
    (:func:`committed_names`); the command line's help and errors and the README use it.
    """
    return ("passive", *THESIS_NAMES, *committed_names())


#: Largest design file [bytes] (4 MiB), refused before it is read.
MAX_DESIGN_FILE_BYTES = 4 * 2**20


def _read_design_bytes(path: Path | Traversable, shown: str) -> bytes:
    """The bytes of a design file; InputError ``controller`` for what cannot be one.

    A path's type is checked before opening (a FIFO would block); at most
    ``MAX_DESIGN_FILE_BYTES + 1`` bytes are read.
    """
    allowed = f"a readable design JSON file of at most {MAX_DESIGN_FILE_BYTES // 2**20} MiB"

    def fail(reason: str) -> InputError:
        return InputError("controller", show_path(shown), f"{allowed} ({reason})")

    if isinstance(path, (str, os.PathLike)):
        return read_regular(path, MAX_DESIGN_FILE_BYTES, fail)
    try:  # package data (a committed design): no FIFO can be there
        with path.open("rb") as fh:
            data = fh.read(MAX_DESIGN_FILE_BYTES + 1)
    except OSError as exc:
        raise fail(exc.strerror or type(exc).__name__) from None
    if len(data) > MAX_DESIGN_FILE_BYTES:
        raise fail("it is larger")
    return data


_JSON_WS = re.compile(r"[ \t\n\r]*")


def _json_key_lines(text: str) -> dict[str, int]:
    """Line of each top-level key of a JSON object (the last of duplicates, as json.loads).

    Uses the json module's own scanners, so it agrees with :func:`json.loads` on keys; on
    anything unexpected returns what it found (the message then names the key, no line).
    """
    lines: dict[str, int] = {}
    decoder = json.JSONDecoder()
    line, counted = 1, 0  # running line count: counting from 0 per key would be quadratic
    try:
        i = _JSON_WS.match(text, 0).end()
        if text[i] != "{":
            return lines
        i = _JSON_WS.match(text, i + 1).end()
        while text[i] == '"':
            key, end = json.decoder.scanstring(text, i + 1)
            line += text.count("\n", counted, i)
            counted = i
            lines[key] = line
            i = _JSON_WS.match(text, end).end()
            if text[i] != ":":
                break
            _, i = decoder.raw_decode(text, _JSON_WS.match(text, i + 1).end())
            i = _JSON_WS.match(text, i).end()
            if text[i] != ",":
                break
            i = _JSON_WS.match(text, i + 1).end()
    except (ValueError, IndexError, RecursionError):
        pass
    return lines


def _real(value: Any) -> bool:
    """True for a finite real number: not a bool, not an int beyond the float range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # math.isfinite(10**400)
        return False


# ---------------------------------------------------------------- design schema
@dataclass(frozen=True)
class DesignKey:
    """One key of a design kind's schema (:data:`DESIGN_SCHEMA`).

    Attributes
    ----------
    type : {"number", "integer", "numbers", "string", "boolean", "weights", "layers"}
        ``number``: a finite real (not a boolean, not an integer beyond the float range);
        ``integer``: a whole ``number``; ``numbers``: a list of ``shape`` of them;
        ``string``: one of ``choices`` (any if empty); ``boolean``; ``weights``: an object
        with a ``number`` for each of ``fields``; ``layers``: a learned policy's network
        (:func:`linear_design.policy.check_policy_design`).
    required, nullable, marks : bool
        The key must be present; JSON null is allowed too; the key belongs to this kind
        alone (a file that has it must name this kind).
    low, high, low_open : float, float, bool
        Range of every number (``±inf``: unbounded); ``low_open``: ``low`` itself refused.
    alternatives, meaning : tuple of str, str
        Strings allowed instead of a ``number`` (``kalman_q``'s ``"matched"``); what the value
        is, for the message.
    """

    type: str
    required: bool = False
    shape: int | None = None
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple[str, ...] = ()
    nullable: bool = False
    alternatives: tuple[str, ...] = ()
    fields: tuple[str, ...] = ()
    marks: bool = False
    meaning: str = ""

    def in_range(self, v: Any) -> bool:
        """A real ``v`` within this key's range."""
        return (v > self.low if self.low_open else v >= self.low) and v <= self.high

    def number_ok(self, v: Any) -> bool:
        """``v`` is an allowed number of this key (type, integrality, range)."""
        if not _real(v) or not self.in_range(v):
            return False
        return self.type != "integer" or float(v).is_integer()

    def allowed(self) -> str:
        """What the key allows, in words (the message's ``allowed:`` part)."""
        rng = ""
        if self.low > -math.inf and self.high < math.inf:
            rng = f" in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"
        elif self.low > -math.inf:
            rng = f" {'>' if self.low_open else '>='} {self.low:g}"
        elif self.high < math.inf:
            rng = f" <= {self.high:g}"
        if self.type == "numbers":
            text = f"{self.shape} numbers (finite{',' + rng if rng else ''}, not booleans)"
        elif self.type == "integer":
            text = f"an integer{rng}"
        elif self.type == "number":
            text = f"a finite number{rng}"
        elif self.type == "string":
            text = f"one of {list(self.choices)}" if self.choices else "a string"
        elif self.type == "boolean":
            text = "true or false"
        elif self.type == "weights":
            text = f"an object with a finite number{rng} for each of {', '.join(self.fields)}"
        else:  # layers: the policy module words its own message
            text = "a list of layers"
        if self.alternatives:
            text += " or " + " or ".join(repr(a) for a in self.alternatives)
        if self.nullable:
            text = "null or " + text
        return f"{text} ({self.meaning})" if self.meaning else text


_GAINS = DesignKey("numbers", shape=8, meaning="u = -K x")
#: The road process noise of the Kalman filter (every estimating kind).
_KALMAN_Q = DesignKey("number", low=0.0, low_open=True, alternatives=("matched",),
                      meaning="the filter's road process noise q [m^2/s]; 'matched': the run's road")

#: Keys every design may have, whatever its kind.
DESIGN_COMMON: dict[str, DesignKey] = {
    "controller": DesignKey("string", meaning="the design's name; 'smc' for sliding mode"),
    "coupling": DesignKey("string", choices=COUPLINGS, meaning="the plant the design was made on"),
    "kind": DesignKey("string", choices=("mpc", "mlp-policy", loop_lqg.KIND),
                      meaning="absent: state feedback, or sliding mode when controller is 'smc'"),
}

#: What the runtime reads of each kind of design file, key by key: docs/formats.md Section
#: 3's table, checked by :func:`load_design` (unlisted keys are for people, unchecked).
DESIGN_SCHEMA: dict[str, dict[str, DesignKey]] = {
    "state-feedback": {
        "K": dataclasses.replace(_GAINS, required=True),
        "gamma": DesignKey("number", meaning="H-infinity bound"),
        "R": DesignKey("number", meaning="LQ force weight"),
        "Q": DesignKey("numbers", shape=8, meaning="the diagonal of Q"),
        "log10_Q": DesignKey("numbers", shape=8, meaning="log10 of the diagonal of Q"),
        "kalman_q": _KALMAN_Q,
    },
    "smc": {
        "Ka": DesignKey("numbers", shape=8, required=True, marks=True, meaning="the sliding surface S = Ka x"),
        "eta": DesignKey("number", required=True, low=0.0, marks=True, meaning="reaching rate [m/s^2]"),
        "boundary_layer": DesignKey("number", low=0.0, low_open=True, nullable=True,
                                    meaning="[m/s]; null: pure sign(S)"),
        "deltas": DesignKey("numbers", shape=4, low=0.0, low_open=True, meaning="Table 5.3 weights"),
        "K": _GAINS,
        "kalman_q": _KALMAN_Q,
    },
    "mpc": {
        "K": dataclasses.replace(_GAINS, required=True, meaning="the unconstrained fallback u = -K x"),
        "weights": DesignKey("weights", required=True, low=0.0, fields=("pitch", "travel_rear", "tire_rear"),
                             meaning="the LQ cost's output weights"),
        "R": DesignKey("number", required=True, low=0.0, low_open=True, meaning="the force weight"),
        "horizon": DesignKey("integer", required=True, low=1, high=200, marks=True, meaning="QP horizon [ticks]"),
        "travel_limit_m": DesignKey("number", required=True, low=0.0, low_open=True, high=1.0, marks=True,
                                    meaning="hard travel bound [m]"),
        "preview": DesignKey("boolean", meaning="wheelbase preview"),
        "kalman_q": _KALMAN_Q,
    },
    loop_lqg.KIND: {
        "weights": DesignKey("weights", required=True, low=0.0, fields=("pitch", "travel_rear", "tire_rear"),
                             meaning="the loop's LQ cost's output weights"),
        "R": DesignKey("number", required=True, low=0.0, low_open=True, meaning="the force weight [1/N^2]"),
        "kalman_q": dataclasses.replace(_KALMAN_Q, required=True),
        "supervisor": DesignKey("weights", low=0.0, fields=tuple(loop_lqg.Supervisor.__dataclass_fields__),
                                marks=True, meaning="the supervisor (linear_design.loop_lqg.Supervisor)"),
        "rough_weights": DesignKey("weights", low=0.0, fields=("pitch", "travel_rear", "tire_rear"), marks=True,
                                   meaning="the rough road design's output weights"),
        "rough_R": DesignKey("number", low=0.0, low_open=True, meaning="its force weight [1/N^2]"),
        "rough_q": DesignKey("number", low=0.0, low_open=True, meaning="its filter's road noise [m^2/s]"),
        "roughness_estimate": DesignKey("string", choices=tuple(loop_lqg.ROUGHNESS_MEANING), marks=True,
                                        meaning="how the supervisor reads the roughness (absent: nis)"),
        "road_model": DesignKey("string", choices=ROADS, marks=True,
                                meaning="the road the filter and gain assume (absent: independent)"),
        "road_meaning": DesignKey("string", marks=True, meaning="the road model in words"),
        "pade_order": DesignKey("integer", low=2.0, high=200.0, marks=True,
                                meaning="the wheelbase delay's Padé order"),
    },
    "mlp-policy": {
        "observation": DesignKey("string", required=True, choices=policy.OBSERVATIONS, marks=True,
                                 meaning="what the policy sees"),
        "activation": DesignKey("string", choices=policy.ACTIVATIONS, meaning="absent: tanh"),
        "layers": DesignKey("layers", required=True, marks=True, meaning="input to output"),
        "kalman_q": _KALMAN_Q,
    },
}
#: How a message names each kind.
_KIND_WORDS = {"state-feedback": "a state-feedback design", "smc": "a sliding-mode design",
               "mpc": "an MPC design", "mlp-policy": "a learned policy", loop_lqg.KIND: "a loop-aware LQG design"}


def design_kind(data: dict) -> str:
    """The kind a design file names: its ``kind``, else ``smc`` for ``controller`` ``"smc"``,
    else ``state-feedback`` (a key of :data:`DESIGN_SCHEMA`; the file is not checked)."""
    kind = data.get("kind")
    if kind in DESIGN_SCHEMA:
        return kind
    return "smc" if data.get("controller") == "smc" else "state-feedback"


def _check_key(data: dict, key: str, spec: DesignKey, fail: Any) -> None:
    """Raise ``fail(key, value, allowed)`` unless ``data[key]`` fits ``spec`` (absent: unless required)."""
    if key not in data:
        if spec.required:
            raise fail(key, "missing", spec.allowed())
        return
    v = data[key]
    if v is None and spec.nullable:
        return
    if isinstance(v, str) and v in spec.alternatives:
        return
    t = spec.type
    if t in ("number", "integer"):
        ok = spec.number_ok(v)
    elif t == "numbers":
        ok = isinstance(v, list) and len(v) == spec.shape and all(spec.number_ok(e) for e in v)
    elif t == "string":
        ok = isinstance(v, str) and (not spec.choices or v in spec.choices)
    elif t == "boolean":
        ok = isinstance(v, bool)
    elif t == "weights":
        ok = isinstance(v, dict)
        for f in spec.fields if ok else ():
            if f not in v or not spec.number_ok(v[f]):
                # Name the weight inside the object: "a weight that is a string" is one line.
                raise fail(key, f"{f}: {'missing' if f not in v else show(v[f])!r}", spec.allowed())
    elif t == "layers":
        policy.check_policy_design(data, fail, _real)
        return
    else:  # a schema entry of a type this function does not know: a bug here, not in the file
        raise AssertionError(f"design schema type {t!r}")
    if not ok:
        raise fail(key, v, spec.allowed())


def check_design_schema(data: dict, fail: Any) -> str:
    """Check a design file's object against :data:`DESIGN_SCHEMA`; return its kind.

    Common keys first, then that the named kind is its keys' kind (else an smc file saying
    ``"lqg"`` would silently run as state feedback), then that kind's keys in table order.
    ``fail(key, value, allowed)`` builds the InputError (naming file, line and key).
    """
    for key, spec in DESIGN_COMMON.items():
        _check_key(data, key, spec, fail)
    kind = design_kind(data)
    if kind != "smc" and data.get("controller") == "smc":  # kind "mpc" or "mlp-policy" with controller "smc"
        raise fail("controller", "smc", f"a name other than 'smc' for {_KIND_WORDS[kind]} (kind "
                                        f"{data['kind']!r}); 'smc' names a sliding-mode design, without 'kind'")
    for other, table in DESIGN_SCHEMA.items():
        marked = [k for k, spec in table.items() if spec.marks and k in data]
        if other == kind or not marked:
            continue
        keys = ", ".join(repr(k) for k in marked)
        if other == "smc":
            raise fail("controller", data.get("controller", "missing"),
                       f"'smc' (without 'kind'): the file has the keys of a sliding-mode design ({keys})")
        raise fail("kind", data.get("kind", "missing"), f"{other!r}: the file has the keys of {_KIND_WORDS[other]} "
                                                        f"({keys})")
    for key, spec in DESIGN_SCHEMA[kind].items():
        _check_key(data, key, spec, fail)
    return kind



#: SHA-256 digests of design files' bytes that passed :func:`load_design`'s checks, so a
#: file read again is only parsed. At most :data:`_VALID_DESIGNS_MAX`, then forgotten at once.
_VALID_DESIGNS: set[bytes] = set()
_VALID_DESIGNS_MAX = 1024


def load_design(path: str | Path | Traversable) -> dict:
    """Read and validate a design JSON (``docs/formats.md``, Section 3).

    Every key the runtime reads is checked against :data:`DESIGN_SCHEMA`, and the kind
    the file names must be its keys' kind (:func:`check_design_schema`).

    Parameters
    ----------
    path : str, Path or Traversable
        A design file (a committed one is a Traversable of the package data).

    Returns
    -------
    dict
        The file's top-level object, as :func:`json.loads` gives it. InputError naming
        ``controller`` (unreadable or too large file) or ``design file PATH`` with the line
        and key where known (any failed check).
    """
    if not isinstance(path, (str, os.PathLike, Traversable)):  # os.stat would take an int as a descriptor
        raise InputError("controller", show(path), "a path to a design .json file")
    p = Path(path) if isinstance(path, str) else path
    shown = str(path)
    name = f"design file {path_name(shown)}"
    raw = _read_design_bytes(p, shown)
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{name} line {line}", show(raw[exc.start:exc.start + 8]), "UTF-8 text") from None
    try:
        # json.loads accepts NaN and Infinity; the checks below refuse them.
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        lo = max(exc.pos - 20, text.rfind("\n", 0, exc.pos) + 1)
        hi = text.find("\n", exc.pos)
        excerpt = text[lo:hi if hi >= 0 else len(text)][:40]
        raise InputError(f"{name} line {exc.lineno}", show(excerpt),
                         f"valid JSON ({exc.msg} at column {exc.colno})") from None
    except ValueError as exc:  # an integer over Python's 4300-digit limit
        digits = re.search(r"[0-9]{4300,}", text)
        where = f" line {text.count(chr(10), 0, digits.start()) + 1}" if digits else ""
        raise InputError(f"{name}{where}", "an integer of over 4300 digits", "valid JSON numbers") from None
    except RecursionError:
        raise InputError(name, "nesting deeper than Python's recursion limit", "valid JSON") from None
    if not isinstance(data, dict):
        raise InputError(name, show(data), "a JSON object {\"controller\": ..., \"K\": [8 numbers], ...}")
    digest = hashlib.sha256(raw).digest()
    if digest in _VALID_DESIGNS:
        # These bytes passed the checks before (a function of the bytes alone); parsed anew.
        return data

    def fail(key: str, value: Any, allowed: str) -> InputError:
        key_lines = _json_key_lines(text)  # only for the message: a walk of the whole text
        line = f" line {key_lines[key]}" if key in key_lines else ""
        return InputError(f"{name}{line} key '{key}'", show(value), allowed)

    check_design_schema(data, fail)
    if len(_VALID_DESIGNS) >= _VALID_DESIGNS_MAX:
        _VALID_DESIGNS.clear()
    _VALID_DESIGNS.add(digest)
    return data


def resolve(spec: str) -> ControllerSpec:
    """Resolve a ``--controller`` value (see the module docstring)."""
    if isinstance(spec, str) and spec.startswith("matched:"):
        inner = resolve(spec.removeprefix("matched:"))
        if inner.kind == "passive" or inner.oracle:
            raise InputError("controller", spec, "matched: only with a controller that estimates (not passive, "
                                                 "not oracle:)")
        return dataclasses.replace(inner, name=spec, matched=True, source=f"{inner.source}, road-matched filter")
    oracle = spec.startswith("oracle:")
    name = spec.removeprefix("oracle:")
    if name == "passive":
        if oracle:
            raise InputError("controller", spec, "oracle: only with a state-feedback controller")
        return ControllerSpec("passive", None, "physical", False, "passive", kind="passive")
    if name == "thesis-hinf-switch":
        # Section 7.2.2: the printed K1/K2 switched on the dominant SMA frequency (3 Hz).
        return ControllerSpec(spec, thesis.gain("hinf-k1"), "thesis", oracle, "Table 5.2 K1/K2, switched (Section 7.2.2)",
                              kind="switching", K2=thesis.gain("hinf-k2"))
    if name == "hinf-switch":
        k1, k2 = (resolve(k) for k in ("hinf-k1", "hinf-k2"))
        if k1.coupling != k2.coupling:
            raise InputError("controller", spec, "hinf-k1 and hinf-k2 designs on the same coupling")
        return ControllerSpec(spec, k1.K, k1.coupling, oracle, f"{k1.source} + {k2.source}, switched",
                              kind="switching", K2=k2.K)
    if name in THESIS_NAMES:
        key = name.removeprefix("thesis-")
        table = "Table 5.1" if key.startswith("lqr") else "Table 5.2"
        return ControllerSpec(spec, thesis.gain(key), "thesis", oracle, f"{table} (printed gains)")
    if name.endswith(".json"):
        # A path: load_design names what is wrong with it rather than listing the names.
        path: Path | Traversable = Path(name)
        source = name
    else:
        path = DESIGNS_DIR / f"{name}.json"
        source = f"designs/{name}.json"  # the committed design: the same on every machine
        # Looked up in the list, not on the file system ('../x' would leave the package).
        if name not in design_names():
            raise InputError(
                "controller", show(spec),
                f"passive, {', '.join(THESIS_NAMES)}, a committed design ({', '.join(committed_names()) or 'none'}) "
                "or a path to a design .json, optionally prefixed 'oracle:' or 'matched:'",
            )
    data = load_design(path)
    if data.get("controller") == "smc":
        return ControllerSpec(spec, None, data.get("coupling", "physical"), oracle, source, data, kind="smc")
    if data.get("kind") == "mlp-policy":
        if oracle:
            raise InputError("controller", spec, "a learned policy without 'oracle:' (it sees what it was trained on: "
                                                 f"its observation '{data['observation']}')")
        return ControllerSpec(spec, None, "physical", False, source, data, kind="mlp-policy")
    if data.get("kind") == "mpc":
        return ControllerSpec(spec, np.asarray(data["K"], float), data.get("coupling", "physical"), oracle, source, data,
                              kind="mpc")
    if data.get("kind") == loop_lqg.KIND:
        if oracle:
            raise InputError("controller", spec, "a loop-aware LQG design without 'oracle:' (its filter estimates the "
                                                 "loop's own states: motor, sensor filter, delay, bias)")
        return ControllerSpec(spec, None, data.get("coupling", "physical"), False, source, data, kind=loop_lqg.KIND)
    return ControllerSpec(spec, np.asarray(data["K"], float), data.get("coupling", "physical"), oracle, source, data)
