"""The public run API: a run as data, either engine, a frozen result.

One run is a :class:`RunConfig` and a controller. :func:`simulate` builds the road
profile, the car (MuJoCo) or the plant (linear) and the runtime controller, runs the
closed loop and returns a :class:`RunResult`: the series at the controller rate, the
readings the controller saw, its estimates and events, the
:class:`~halfcar_mj.metrics.Metrics` and the compiled model; :meth:`RunResult.write`
produces the run directory of ``halfcar-mj simulate``. :func:`simulate_many` runs many,
optionally through the batched MuJoCo engine. The command line, the study, the sweeps,
the video, the nonlinear tuning and the benchmarks all run through this module.

A controller is given as a name (``passive``, ``thesis-lqr-ga``, ``lqr-ga``,
``oracle:lqr-ga``, ...), a path to a design JSON file, a
:class:`linear_design.controllers.ControllerSpec`, or any object with the
:class:`halfcar_mj.protocol.Controller` protocol (a ``tick(t, y, x_true)`` method
returning the total rear force [N]; ``active``, ``reset()`` and ``events`` optional),
or a user's class by name, ``module:Class`` or ``file.py:Class`` (:mod:`validation.usercode`:
a fresh instance each run).

Example::

    from validation.experiment import RunConfig, simulate
    result = simulate(RunConfig(road="iso:B", duration_s=5.0, engine="linear"), "lqr-ga")
    result.metrics.rms_sma
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from halfcar_mj import atomic, model, road as road_mod, seeding, sim
from halfcar_mj.batch import run_batch
from halfcar_mj.kept import Kept
from halfcar_mj.errors import InputError, SimulationError, check_range, show
from halfcar_mj.limits import DIVERGENCE_BOUND_M, WHEEL_TRAVEL_BOUND_M
from halfcar_mj.loop import BLOCK_TICKS, check_mujoco_divergence
from halfcar_mj.metrics import METRIC_KEYS, Metrics, MetricsAccumulator, summarize
from halfcar_mj.params import NAMED_SETS, VehicleParams, load as load_params
from halfcar_mj.protocol import Passive
from halfcar_mj.provenance import library_versions
from halfcar_mj.rundir import RunDirWriter, liftoff_events
from halfcar_mj.runio import RUN_FILES, MemorySink, RunSeries, RunSink
from halfcar_mj.sensors import SENSOR_SETS, TABLE_3_1, SensorNoise
from halfcar_mj.timing import ROAD_DX_M, Timing
from linear_design import kalman
from linear_design.batch_control import BatchStateFeedback
from linear_design.controllers import ControllerSpec, resolve
from linear_design.engine import run_continuous, run_sampled_blocks
from linear_design.plant import COUPLINGS, plant as make_plant
from validation.usercode import UserClass, UserObject, is_class_spec

__all__ = [
    "ENGINES",
    "RunConfig",
    "ControllerInfo",
    "RunResult",
    "RunCar",
    "PreparedRun",
    "mujoco_car",
    "road_profile",
    "as_controller",
    "prepare",
    "simulate",
    "simulate_many",
    "versions",
    "kmh_to_mps",
    "simulate_to",
    "MAX_ROAD_SAMPLES",
]

#: ``mujoco``: the multibody car; ``linear``: the Eq 2.9 plant with the same sampled
#: loop; ``continuous``: an analysis engine, u = −K x with true states folded into the
#: linear dynamics (no sampling, noise or motor limit; state-feedback gains only).
ENGINES: tuple[str, ...] = ("mujoco", "linear", "continuous")

ControllerLike = Any  # str | os.PathLike | ControllerSpec | an object with tick()

#: Whether each engine's car has bump and rebound stops: the MuJoCo car has them in every
#: parameter set; the linear model never will, so there a strut beyond a stop's
#: clearance is outside the model (a validity note in the summary).
STOPS_MODELLED = {"mujoco": True, "linear": False, "continuous": False}

#: Longest road a run may drive, in profile samples (110 km at 5 cm, e.g. 3600 s at
#: 100 km/h): the road, its heightfield and their temporaries take ~60 bytes a sample,
#: so the largest run stays within 400 MB (benchmarks/memory.py).
MAX_ROAD_SAMPLES = 2_200_000


def versions() -> dict[str, str]:
    """Versions recorded with every run: Python, this package and every library that can
    move a number (:func:`halfcar_mj.provenance.library_versions`)."""
    return library_versions()


def kmh_to_mps(speed_kmh: float) -> float:
    """A user's speed [km/h], checked to be in (0, 400], in m/s."""
    return check_range("speed", speed_kmh, 0.0, 400.0, low_inclusive=False, unit="km/h") / 3.6


def _params_of(value: Any, parameter: str) -> VehicleParams:
    if isinstance(value, VehicleParams):
        return value
    if isinstance(value, (str, os.PathLike)):
        return load_params(os.fspath(value))
    raise InputError(parameter, value, f"one of {sorted(NAMED_SETS)}, a .toml path or a VehicleParams")


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """Everything that defines one run, validated on construction.

    Attributes
    ----------
    params : str or VehicleParams
        The simulated car: a named set (``thesis_code``, ``thesis_table``), a TOML
        path, or a :class:`~halfcar_mj.params.VehicleParams`.
    road : str
        Road spec as on the command line (``iso:C``, ``bump:height=0.05,length=0.5``, ...).
    speed_kmh : float
        Forward speed [km/h], in (0, 400].
    duration_s : float
        Run length [s], in (0, 3600], a whole number of sensor periods.
    seed : int
        Seed of the road (random roads) and of the sensor noise, >= 0.
    engine : {"mujoco", "linear", "continuous"}
    tire : {"contact", "linear"}
        MuJoCo tire; the linear engines' tire is always the bilateral spring.
    coupling : {"physical", "thesis"}
        ``thesis`` keeps Eq 2.1's V_x·θ̇ heave term (in the plant, and as a force in MuJoCo).
    timing : Timing or None
        Physics step and road grid; None: the defaults, the road grid refined for a
        pothole or cleat (:func:`halfcar_mj.road.feature_dx`). Use :meth:`replace` (not
        ``dataclasses.replace``) so a new road resolves it again.
    sensors : SensorNoise
        Sensor specification; its period is the controller period.
    design_params : str or VehicleParams or None
        The car the controller is built for (its Kalman model and force limit); None: the
        simulated car (robustness sweeps build for the nominal one).
    """

    params: str | VehicleParams = "thesis_code"
    road: str = "iso:C"
    speed_kmh: float = 40.0
    duration_s: float = 20.0
    seed: int = 0
    engine: str = "mujoco"
    tire: str = "contact"
    coupling: str = "physical"
    timing: Timing | None = None
    sensors: SensorNoise = TABLE_3_1
    design_params: str | VehicleParams | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "_vehicle", _params_of(self.params, "params"))
        set_(self, "_design_vehicle", self._vehicle if self.design_params is None
             else _params_of(self.design_params, "design_params"))
        if not isinstance(self.road, str):
            raise InputError("road", self.road, "a road spec string such as 'iso:C'")
        set_(self, "_road", road_mod.parse_spec(self.road))
        set_(self, "speed_kmh", check_range("speed", self.speed_kmh, 0.0, 400.0, low_inclusive=False, unit="km/h"))
        set_(self, "duration_s", check_range("duration", self.duration_s, 0.0, 3600.0, low_inclusive=False,
                                             unit="s"))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2**63:
            raise InputError("seed", self.seed, "an integer in [0, 2**63)")
        set_(self, "seed", int(self.seed))
        # isinstance first: `in` on a NumPy array (or any object with an odd __eq__) is
        # not a yes or no.
        if not isinstance(self.engine, str) or self.engine not in ENGINES:
            raise InputError("engine", show(self.engine), f"one of {list(ENGINES)}")
        if not isinstance(self.tire, str) or self.tire not in model.TIRES:
            raise InputError("tire", show(self.tire), f"one of {list(model.TIRES)}")
        if not isinstance(self.coupling, str) or self.coupling not in COUPLINGS:
            raise InputError("coupling", show(self.coupling), f"one of {list(COUPLINGS)}")
        # What was given: a timing resolved from the road is resolved again from the
        # road a replace() gives, not carried over as if it had been asked for (a pothole
        # reached by replace would run on the 5 cm grid, not its fine one). Kept out of
        # the fields, so equality, hashing and pickling see the run, not how it was spelled.
        set_(self, "_timing_given", self.timing)
        if self.timing is None:
            set_(self, "timing", Timing(road_dx_m=road_mod.feature_dx(self._road, ROAD_DX_M)))
        if not isinstance(self.timing, Timing):
            raise InputError("timing", self.timing, "a halfcar_mj.timing.Timing")
        if not isinstance(self.sensors, SensorNoise):
            raise InputError("sensors", self.sensors, "a halfcar_mj.sensors.SensorNoise")
        self.timing.steps_per_tick(self.control_dt_s)
        # Both engines run whole sensor periods: a duration between two ticks is refused
        # (not rounded), with one message for both.
        period = self.control_dt_s
        ticks = self.duration_s / period
        if round(ticks) < 1 or abs(ticks - round(ticks)) > 1e-9 * max(1.0, ticks):
            raise InputError("duration", self.duration_s,
                             f"a whole number of sensor periods ({period:g} s), at least one")
        length = road_mod.required_length(self.duration_s, self.speed_mps, self.vehicle.wheelbase)
        if length / self.timing.road_dx_m > MAX_ROAD_SAMPLES:
            raise InputError("duration × speed", f"{self.duration_s:g} s at {self.speed_kmh:g} km/h "
                             f"({length / 1000:.4g} km of road)",
                             f"at most {MAX_ROAD_SAMPLES * self.timing.road_dx_m / 1000:g} km of road "
                             f"({MAX_ROAD_SAMPLES:,} samples of {self.timing.road_dx_m:g} m), so a run fits in memory")
        record = road_mod.generator_samples(self._road, length, self.timing.road_dx_m)
        if record > MAX_ROAD_SAMPLES:  # only a spectral road's nmin can pad it beyond the road
            raise InputError("road option 'nmin'", self._road.option("nmin"),
                             f"a lower band edge whose spectral record fits {MAX_ROAD_SAMPLES:,} samples of "
                             f"{self.timing.road_dx_m:g} m (>= {2.0 / (self.timing.road_dx_m * MAX_ROAD_SAMPLES):.3g} "
                             "cycles/m), so a run fits in memory")

    # ------------------------------------------------------------------ derived
    @property
    def vehicle(self) -> VehicleParams:
        """The simulated car's parameters."""
        return self._vehicle  # type: ignore[attr-defined]

    @property
    def design_vehicle(self) -> VehicleParams:
        """The parameters the controller is built for."""
        return self._design_vehicle  # type: ignore[attr-defined]

    @property
    def road_spec(self) -> road_mod.RoadSpec:
        """The parsed road spec."""
        return self._road  # type: ignore[attr-defined]

    @property
    def params_label(self) -> str:
        """``params`` as the summary records it: the name or path given, or ``custom``."""
        return os.fspath(self.params) if isinstance(self.params, (str, os.PathLike)) else "custom"

    @property
    def speed_mps(self) -> float:
        """[m/s]"""
        return self.speed_kmh / 3.6

    @property
    def control_dt_s(self) -> float:
        """Controller and sensor period [s]: the sensor specification's."""
        return self.sensors.period_s

    @property
    def n_ticks(self) -> int:
        """Controller periods of the run (the run has ``n_ticks + 1`` ticks, both ends)."""
        return int(round(self.duration_s / self.control_dt_s))

    @property
    def effective_tire(self) -> str:
        """The tire the run has: ``linear`` (bilateral) on the linear engines."""
        return self.tire if self.engine == "mujoco" else "linear"

    @property
    def run_id(self) -> str:
        """A stable identity of the run: a hash of every input that changes its result."""
        text = json.dumps({
            "params": self.vehicle.to_dict(), "design_params": self.design_vehicle.to_dict(),
            "road": self.road_spec.canonical(), "speed_kmh": self.speed_kmh, "duration_s": self.duration_s,
            "seed": self.seed, "engine": self.engine, "tire": self.effective_tire, "coupling": self.coupling,
            "timing": dataclasses.asdict(self.timing), "sensors": {k: v for k, v in dataclasses.asdict(self.sensors).items() if v is not None},
        }, sort_keys=True)  # (the ride-height preset's fields only when set: older runs keep their ids)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> "RunConfig":
        """A copy with some fields changed, validated again: ``RunConfig(**given, **changes)``
        with ``given`` the fields this configuration was made from, so everything derived from
        them (the timing a road refines, the parsed road, the vehicles) is derived anew.
        TypeError for a name that is not a field, InputError for a value not allowed.
        """
        given = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        given["timing"] = self._timing_given  # type: ignore[attr-defined]
        return type(self)(**{**given, **changes})


@dataclass(frozen=True)
class ControllerInfo:
    """Where a run's controller came from (the summary's controller fields).

    Attributes
    ----------
    name : str
        As given (``lqr-ga``, ``oracle:hinf-k1``, a path, or the class name of a user object).
    source : str
        ``Table 5.1 (printed gains)``, ``designs/lqr-ga.json``, ``python:module.Class``, ...
    design_coupling : str or None
        Coupling of the plant the controller was designed on (None for a user object).
    oracle : bool
        Whether it is fed true states.
    """

    name: str
    source: str
    design_coupling: str | None
    oracle: bool


def as_controller(controller: ControllerLike) -> ControllerSpec | UserObject | UserClass:
    """Resolve what :func:`simulate` accepts as a controller (see the module doc).

    Idempotent: a resolved controller is returned as it is (``simulate_many`` resolves
    each controller once and hands the result to ``simulate``, which resolves again; a
    user's object was wrapped twice, and the outer wrapper has no ``tick``).
    """
    if isinstance(controller, (ControllerSpec, UserObject, UserClass)):
        return controller
    if isinstance(controller, str) and is_class_spec(controller):
        return UserClass(controller)
    if isinstance(controller, (str, os.PathLike)):
        return resolve(os.fspath(controller))
    return UserObject(controller)


#: What a run configuration may be, for the messages of :func:`simulate` and its kin.
_CONFIG_ALLOWED = ("a validation.experiment.RunConfig, e.g. RunConfig(road='iso:C', speed_kmh=40, duration_s=20) "
                   "(a dict of its fields: RunConfig(**d))")


def _check_config(config: Any, parameter: str = "config") -> RunConfig:
    """``config`` if it is a RunConfig, else the one-line InputError naming ``parameter``."""
    if not isinstance(config, RunConfig):
        raise InputError(parameter, show(config) if isinstance(config, (str, int, float, dict, list, tuple))
                         else type(config).__name__, _CONFIG_ALLOWED)
    return config


def _info(spec: ControllerSpec | UserObject | UserClass) -> ControllerInfo:
    return ControllerInfo(name=spec.name, source=spec.source, design_coupling=spec.coupling, oracle=spec.oracle)


# ------------------------------------------------------------------------ result
def _summary(config: RunConfig, info: ControllerInfo, metrics: Metrics, events: list[dict[str, Any]],
             validity: list[str]) -> dict[str, Any]:
    """The content of ``summary.json``: the metrics, the notes on where the run left the
    model's range (``validity``, empty when it did not), the run's inputs and versions."""
    c = config
    out: dict[str, Any] = metrics.to_dict()
    out.update(
        validity=list(validity),
        engine=c.engine,
        params=c.params_label,
        params_values=c.vehicle.to_dict(),
        controller=info.name,
        controller_source=info.source,
        controller_design_coupling=info.design_coupling,
        oracle=info.oracle,
        events=list(events),
        road=c.road_spec.canonical(),
        speed_kmh=c.speed_kmh,
        duration_s=c.duration_s,
        seed=c.seed,
        tire=c.effective_tire,
        sensors=next((k for k, v in SENSOR_SETS.items() if v == c.sensors), "custom"),
        coupling=c.coupling,
        physics_dt_s=c.timing.physics_dt_s,
        control_dt_s=c.control_dt_s,
        road_dx_m=c.timing.road_dx_m,
        versions=versions(),
    )
    return out


#: The summary's input keys the MCAP metadata record ``run`` carries (with the versions
#: and the parameter values).
_MCAP_INPUTS = ("engine", "params", "controller", "controller_source", "controller_design_coupling", "road",
                "speed_kmh", "duration_s", "seed", "tire", "coupling", "oracle", "physics_dt_s", "control_dt_s",
                "road_dx_m")


def _mcap_inputs(config: RunConfig, info: ControllerInfo) -> dict[str, Any]:
    s = _summary(config, info, _NO_METRICS, [], [])
    return {**{k: s[k] for k in _MCAP_INPUTS}, "versions": s["versions"], "params_values": s["params_values"]}


_NO_METRICS = Metrics(**dict.fromkeys(METRIC_KEYS, 0.0))


def _attachments(car: model.HalfCar | None) -> dict[str, tuple[str, bytes]]:
    """The compiled model and its road heightfield file, for the log (none without a car)."""
    if car is None:
        return {}
    return {"model.xml": ("application/xml", car.xml.encode("utf-8")),
            model.ROAD_ASSET: ("application/octet-stream", car.road_asset)}


class RunCar:
    """The compiled MuJoCo car of a run (:attr:`RunResult.car`), picklable.

    ``source()`` is the run's car, or None on the linear engines: in the process that ran
    it, the car the run drove (or, for a batch's runs that shared one, built when first
    asked for). Pickled, only the recipe crosses (the configuration and the rear damper);
    :func:`halfcar_mj.model.build` gives the same model from the same inputs, so the
    unpickled result's ``write()`` and ``model_xml`` are the same bytes.

    Parameters
    ----------
    config : RunConfig or None
        The run's configuration (None, or an engine other than ``mujoco``: no car).
    active : bool, keyword-only
        Whether the car has the active rear damper (the controller's ``active``).
    car : HalfCar or None, keyword-only
        The car already built, if any.
    """

    __slots__ = ("config", "active", "_car")

    def __init__(self, config: RunConfig | None, *, active: bool = True, car: model.HalfCar | None = None) -> None:
        self.config = config
        self.active = bool(active)
        self._car = car

    def __call__(self) -> model.HalfCar | None:
        if self._car is None and self.config is not None and self.config.engine == "mujoco":
            self._car = mujoco_car(self.config, active=self.active)
        return self._car

    def __getstate__(self) -> tuple[RunConfig | None, bool]:
        return self.config, self.active  # the recipe; the car is built again where it is asked for

    def __setstate__(self, state: tuple[RunConfig | None, bool]) -> None:
        self.config, self.active = state
        self._car = None

    def __repr__(self) -> str:
        return f"RunCar({'no car' if self.config is None else self.config.run_id}, active={self.active})"


@dataclass(frozen=True, eq=False)
class RunResult:
    """A finished run.

    Picklable: its compiled car, which holds MuJoCo's structs, is left out and built again
    where it is first asked for (:class:`RunCar`).

    Attributes
    ----------
    config : RunConfig
    controller : ControllerInfo
    series : RunSeries
        True values at the controller rate.
    y_meas : ndarray, shape (n, 3) (or (n, 6): the ride-height preset), or None
        The noisy readings the controller saw (None on the ``continuous`` engine).
    metrics : Metrics
    controller_events : tuple of dict
        The controller's events (gain switches, ...).
    x_hat : ndarray, shape (n, 8) or None
        The controller's state estimates, when it logs them.
    gain_log : tuple or None
        The active gain per tick (switching controllers).
    car_source : callable () -> HalfCar or None
        Gives the run's car (:attr:`car`); the default gives None. The result is only as
        picklable as this callable.
    """

    config: RunConfig
    controller: ControllerInfo
    series: RunSeries
    y_meas: np.ndarray | None
    metrics: Metrics
    controller_events: tuple[dict[str, Any], ...] = ()
    x_hat: np.ndarray | None = None
    gain_log: tuple | None = None
    car_source: Callable[[], Any] = field(default_factory=lambda: RunCar(None), repr=False)

    def __getstate__(self) -> dict[str, Any]:
        # The compiled car (a cached property) stays behind: car_source builds it again.
        return {k: v for k, v in self.__dict__.items() if k != "car"}

    @cached_property
    def car(self) -> Any:
        """The compiled MuJoCo car of the run (None on the linear engines)."""
        return self.car_source()

    @property
    def model_xml(self) -> str | None:
        """The compiled MuJoCo model as MJCF text (None on the linear engines)."""
        return None if self.car is None else self.car.xml

    @cached_property
    def events(self) -> tuple[dict[str, Any], ...]:
        """Lift-off and touchdown (contact tire), then the controller's events."""
        return tuple(liftoff_events(self.series)) + tuple(self.controller_events)

    @cached_property
    def validity(self) -> tuple[str, ...]:
        """Where the run left the model's range of validity, one note each (empty: it did not)."""
        acc = MetricsAccumulator(self.config.vehicle, len(self.series), bilateral_tire=self.series.bilateral_tire)
        acc.add(self.series)
        return tuple(acc.validity(stops_modelled=STOPS_MODELLED[self.config.engine]))

    def summary(self) -> dict[str, Any]:
        """The content of ``summary.json``: the metrics, then the run's inputs and versions."""
        return _summary(self.config, self.controller, self.metrics, list(self.events), list(self.validity))

    def mcap(self) -> bytes:
        """The run's telemetry log (``run.mcap``) as bytes: the file :meth:`write` writes."""
        with tempfile.TemporaryDirectory() as tmp:
            return (self.write(Path(tmp) / "run") / "run.mcap").read_bytes()

    def write(self, out_dir: str | Path) -> Path:
        """Write the run directory: ``summary.json``, ``timeseries.csv`` and ``run.mcap``.

        The same bytes as the run streamed to the directory (:func:`simulate_to`), appearing
        whole or not at all; the ``continuous`` engine (no sensors, no log) has none.
        ``out_dir`` must be new, empty or a previous run directory that no other process is
        writing (:func:`halfcar_mj.atomic.check_output_dir`, :func:`halfcar_mj.atomic.locked`);
        otherwise an InputError naming ``out`` and nothing is written.
        """
        if self.y_meas is None:
            raise InputError("engine", self.config.engine, "an engine with sensors (mujoco, linear) for a run directory")
        atomic.check_output_dir(out_dir, expected=RUN_FILES)  # again, under its lock, by the writer
        car = self.car
        writer = _writer(out_dir, self.config, self.controller, n=len(self.series), estimate=self.x_hat is not None,
                         bilateral=self.series.bilateral_tire, drain=False)
        try:
            for k0 in range(0, len(self.series), BLOCK_TICKS):
                k1 = min(k0 + BLOCK_TICKS, len(self.series))
                writer.add_block(self.series.slice(k0, k1), self.y_meas[k0:k1],
                                 x_hat=None if self.x_hat is None else self.x_hat[k0:k1],
                                 gains=None if self.gain_log is None else self.gain_log[k0:k1],
                                 controller_events=list(self.controller_events) if k0 == 0 else [])
        except BaseException:
            writer.abort()
            raise
        writer.finish(attachments=lambda: _attachments(car))
        return Path(out_dir)


def _writer(out_dir: str | Path, config: RunConfig, info: ControllerInfo, *, n: int, estimate: bool, bilateral: bool,
            drain: bool) -> RunDirWriter:
    return RunDirWriter(out_dir, params=config.vehicle, n=n, bilateral_tire=bilateral, estimate=estimate,
                        inputs=_mcap_inputs(config, info), summary=lambda m, ev, v: _summary(config, info, m, ev, v),
                        stops_modelled=STOPS_MODELLED[config.engine], drain=drain,
                        sensor_channels=len(config.sensors.channels))


# ------------------------------------------------------------------------- runs
#: What a run's failure may be, for callers that record it as the run's outcome (the
#: study, a sweep: a diverging thesis gain is a finding, not a crash): the physics
#: failed, the configuration does not fit, the run diverged, a design's algebra failed.
#: Anything else is a fault of the code and should stop them.
RUN_FAILURES = (SimulationError, InputError, FloatingPointError, np.linalg.LinAlgError)
#: Compiled cars kept for reuse (:func:`_build_car`): at most this many, each on a road
#: of at most :data:`CAR_CACHE_MAX_POINTS` points (a study's 20 s roads have ~4,500).
CAR_CACHE_SIZE = 64
CAR_CACHE_MAX_POINTS = 100_000
_CARS = Kept(CAR_CACHE_SIZE)
#: A compiled car of each road grid: a new road on it is written into a copy of its model
#: (:func:`halfcar_mj.model.with_road`) instead of compiled.
_GRIDS = Kept(CAR_CACHE_SIZE)


def _build_car(config: RunConfig, x: np.ndarray, h: np.ndarray, *, active: bool, share: bool = False
               ) -> model.HalfCar:
    """The compiled car of a run, from the cache when the same car was compiled before.

    Compiling the car costs a noticeable share of a run, and a study runs each road
    under some thirty controllers. A hit returns a copy of the compiled model
    (``mj_copyModel``), so each run owns its model; with ``share`` the run takes the
    cache's own car (for callers that only read the model, also from several threads).
    The key is everything :func:`halfcar_mj.model.build` reads: the parameters, the
    options, the speed, the damper and the road profile's bytes; a new road on a known grid
    is written into a copy of that grid's car (:data:`_GRIDS`). Long roads are not kept.
    """
    opts = model.ModelOptions(tire=config.tire, timestep=config.timing.physics_dt_s)
    key = grid = car = None
    if x.size <= CAR_CACHE_MAX_POINTS:
        digest = hashlib.blake2b(np.ascontiguousarray(x).tobytes(), digest_size=16)
        grid = (config.vehicle, opts, float(config.speed_mps), bool(active), x.size, digest.copy().digest())
        digest.update(np.ascontiguousarray(h).tobytes())
        key = (*grid[:5], digest.digest())
        car = _CARS.get(key)
    if car is None:
        template = None if grid is None else _GRIDS.get(grid)
        car = None if template is None else model.with_road(template, x, h)
        if car is None:
            car = model.build(config.vehicle, x, h, speed_mps=config.speed_mps, active=active, options=opts)
        if key is None:
            return car
        _CARS.put(key, car)
        _GRIDS.put(grid, car)
    return car if share else dataclasses.replace(car, model=copy.copy(car.model))


def road_profile(config: RunConfig) -> tuple[np.ndarray, np.ndarray]:
    """The road profile (x, h) [m] of a run: its road spec and seed, long enough for its
    duration and speed (both axles), on its road grid."""
    c = config
    return road_mod.profile(c.road_spec, road_mod.required_length(c.duration_s, c.speed_mps, c.vehicle.wheelbase),
                            c.timing.road_dx_m, c.seed)


def mujoco_car(config: RunConfig, *, active: bool = True) -> model.HalfCar:
    """The MuJoCo car of a run configuration, on its own road (as :func:`simulate` builds it).

    For code that drives the car itself, one tick at a time
    (:class:`halfcar_mj.sim.Stepper`, the Gymnasium environment of :mod:`halfcar_gym`).
    """
    if config.engine != "mujoco":
        raise InputError("engine", config.engine, "mujoco (the car is MuJoCo's)")
    return _build_car(config, *road_profile(config), active=active)


class PreparedRun:
    """A run with its road, car or plant and controller built, ready to :meth:`run`.

    :func:`simulate` is ``prepare(config, controller).run()``; a prepared run can be run
    again (the controller is reset, the noise drawn anew from the seed) and gives the
    same result, which is what the benchmarks time. :meth:`run_to` streams the run to a
    run directory instead, keeping nothing of it in memory beyond a block of ticks.
    """

    def __init__(self, config: RunConfig, controller: ControllerLike, *, share_car: bool = False) -> None:
        self.config = c = _check_config(config)
        self.spec = as_controller(controller)
        if c.engine == "continuous" and (getattr(self.spec, "kind", None) != "state-feedback"):
            raise InputError("controller", self.spec.name, "a state-feedback gain on the continuous engine")
        prm = c.vehicle
        V = c.speed_mps
        self.x, self.h = road_profile(c)
        self.runtime = self.spec.build(c.design_vehicle, speed_mps=V, dt=c.control_dt_s, road=c.road_spec,
                                       noise=c.sensors)
        self.active = bool(self.runtime.active)
        self.car = None
        dt = c.timing.physics_dt_s
        self.n_steps = c.n_ticks * c.timing.steps_per_tick(c.control_dt_s)
        if c.engine == "mujoco":
            self.car = _build_car(c, self.x, self.h, active=self.active, share=share_car)
            self.x = self.h = None  # the heightfield is the road now: no second copy of a long one
        else:
            self.plant = make_plant(prm, speed_mps=V, coupling=c.coupling, active=self.active)

    def _wheel_inputs(self, i0: int, i1: int) -> tuple[np.ndarray, np.ndarray]:
        """Road heights under the wheels at physics steps i0 … i1 − 1 (linear engines)."""
        dt = self.config.timing.physics_dt_s
        t = np.arange(i0, i1) * dt
        return road_mod.wheel_inputs(self.x, self.h, t, speed_mps=self.config.speed_mps,
                                     wheelbase_m=self.config.vehicle.wheelbase)

    def _run(self, sink: RunSink | None) -> tuple[RunSeries | None, np.ndarray | None]:
        c, prm = self.config, self.config.vehicle
        # The seed's noise and sensor-chain streams (halfcar_mj.seeding): never the road's.
        rng = seeding.stream(c.seed, seeding.SENSOR_NOISE)
        if c.engine == "mujoco":
            res = sim.run(self.car, self.runtime, duration_s=c.duration_s, coupling=c.coupling, rng=rng,
                          chain_rng=seeding.stream(c.seed, seeding.SENSOR_CHAIN),
                          noise=c.sensors, sink=sink)
            return res.series, res.y_meas
        if c.engine == "linear":
            out = MemorySink() if sink is None else sink
            run_sampled_blocks(self.plant, self._wheel_inputs, self.runtime, n_steps=self.n_steps,
                               dt=c.timing.physics_dt_s, rng=rng, noise=c.sensors,
                               force_limit_per_motor=prm.motor_force_max, tire_static=prm.static_axle_load(),
                               sink=out)
            return out.result() if sink is None else (None, None)
        if sink is not None:
            raise InputError("engine", c.engine, "an engine with sensors (mujoco, linear) for a run directory")
        z0f, z0r = self._wheel_inputs(0, self.n_steps + 1)
        t = np.arange(self.n_steps + 1) * c.timing.physics_dt_s
        series = run_continuous(self.plant, t, z0f, z0r, self.spec.K, tire_static=prm.static_axle_load(),
                                sample_every=c.timing.steps_per_tick(c.control_dt_s))
        return series, None

    def run(self) -> RunResult:
        """Run the closed loop and return the result (the whole run in memory)."""
        c, prm = self.config, self.config.vehicle
        series, y_meas = self._run(None)
        x_hat = getattr(self.runtime, "x_hat_log", None)
        gains = getattr(self.runtime, "gain_log", None)
        return RunResult(
            config=c, controller=_info(self.spec), series=series, y_meas=y_meas, metrics=summarize(series, prm),
            controller_events=tuple(getattr(self.runtime, "events", []) or []),
            x_hat=np.array(x_hat) if x_hat else None, gain_log=tuple(gains) if gains else None,
            car_source=RunCar(c, active=self.active, car=self.car),
        )

    def run_to(self, out_dir: str | Path) -> tuple[Metrics, dict[str, Any]]:
        """Run the closed loop streaming it to the run directory ``out_dir``.

        The same files, byte for byte, as ``run().write(out_dir)``; nothing of the run
        is kept in memory beyond a block of ticks (and the three columns the RMS
        metrics and the W_k weighting need). Returns the metrics and the summary.
        """
        c = self.config
        # Every estimating controller (the oracle ones log the true states) logs one x̂ per tick.
        estimate = isinstance(getattr(self.runtime, "x_hat_log", None), list) and self.active
        writer = _writer(out_dir, c, _info(self.spec), n=c.n_ticks + 1, estimate=estimate,
                         bilateral=c.effective_tire == "linear", drain=True)
        try:
            self._run(writer)
        except BaseException:
            writer.abort()
            raise
        car = self.car
        return writer.finish(attachments=lambda: _attachments(car))


def prepare(config: RunConfig, controller: ControllerLike, *, share_car: bool = False) -> PreparedRun:
    """Build a run without running it (see :class:`PreparedRun`; ``share_car``: as
    :func:`simulate`'s)."""
    return PreparedRun(config, controller, share_car=share_car)


def simulate(config: RunConfig, controller: ControllerLike = "passive", *, share_car: bool = False) -> RunResult:
    """Run one closed loop.

    Parameters
    ----------
    config : RunConfig
    controller : str, path, ControllerSpec or an object with ``tick(t, y, x_true)``
        See the module doc.
    share_car : bool, keyword-only
        Run on the car cache's own compiled model instead of a copy: only for a caller
        that does not change the result's car.

    Returns
    -------
    RunResult

    Raises
    ------
    InputError
        A ``config`` that is not a RunConfig, a controller that is none of the above or
        does not fit the engine, or bad input found while building: one line naming the
        parameter, before any work.
    SimulationError
        The run failed (a MuJoCo warning, a non-finite state, reading or command, or a
        state beyond :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`), naming the tick and time.
    """
    return prepare(config, controller, share_car=share_car).run()


def simulate_to(config: RunConfig, controller: ControllerLike, out_dir: str | Path) -> tuple[Metrics, dict[str, Any]]:
    """Run one closed loop streaming it to the run directory ``out_dir``.

    What ``halfcar-mj simulate`` does: the same files as ``simulate(...).write(out_dir)``,
    byte for byte, with a run's memory independent of its length. The directory
    appears whole or not at all. Returns the metrics and the summary.

    ``out_dir`` is checked before any work, as on the command line: new, empty or a
    previous run directory, and written by no other process (``InputError`` naming
    ``out`` otherwise, and nothing is written).
    """
    atomic.check_output_dir(out_dir, expected=RUN_FILES)  # before the car is built; again under the lock
    return prepare(config, controller).run_to(out_dir)


# -------------------------------------------------------------------- many runs
def batch_key(config: RunConfig, spec: Any) -> tuple | None:
    """Runs with equal keys share a compiled car and a filter design: one batch of
    :func:`simulate_many` (None: a run the batched engine does not take)."""
    if (config.engine != "mujoco" or config.coupling != "physical" or not isinstance(spec, ControllerSpec)
            or config.sensors.extended):  # the batched engine has Table 3.1's channels only
        return None
    if spec.kind == "passive":
        kind: tuple = ("passive",)
    elif spec.kind == "state-feedback" and not spec.oracle:
        kind = ("state-feedback", spec.coupling, spec.filter_q(config.road_spec, config.speed_mps))
    else:
        return None
    return (kind, config.vehicle, config.design_vehicle, config.tire, config.speed_kmh, config.duration_s,
            config.timing, config.sensors)


def simulate_many(configs: Sequence[RunConfig], controller: ControllerLike | Sequence[ControllerLike] = "passive",
                  *, batch: bool = False, nthread: int = 2) -> list[RunResult]:
    """Run many closed loops; results in the order of ``configs``.

    Parameters
    ----------
    configs : sequence of RunConfig
    controller : a controller, or a sequence of one controller per configuration
        As for :func:`simulate`.
    batch : bool, keyword-only
        False (default): every run through :func:`simulate`, bit for bit the single path.
        True: MuJoCo runs that share a compiled car and a Kalman filter design (same
        parameters, tire, speed, duration, timing and sensors; physical coupling; passive,
        or state feedback with an estimator) run as one batch
        (:func:`halfcar_mj.batch.run_batch`), the rest one by one. Passive runs stay
        bitwise; the batch's (B, 8) Kalman products round differently in the last bit,
        which a stable loop damps but a limit-cycling or diverging one amplifies (the
        study runs alone for that reason).
    nthread : int, keyword-only
        Threads of the batched rollout.

    Raises
    ------
    InputError
        As :func:`simulate`, and naming ``configs``, ``configs[i]``, ``controller`` or
        ``nthread``, before any run.
    SimulationError
        As :func:`simulate`; a batch stops at its first failure.
    """
    if isinstance(configs, (str, bytes, dict, RunConfig)) or not isinstance(configs, Iterable):
        raise InputError("configs", show(configs) if isinstance(configs, (str, bytes, dict)) else type(configs).__name__,
                         "a sequence of RunConfig (one run each); a single run: simulate(config)")
    configs = [_check_config(c, f"configs[{i}]") for i, c in enumerate(configs)]
    if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or not 1 <= nthread <= 1024:
        raise InputError("nthread", show(nthread), "an integer in [1, 1024] (threads of the batched rollout)")
    if isinstance(controller, (list, tuple)):
        if len(controller) != len(configs):
            raise InputError("controller", f"{len(controller)} controllers", f"one per configuration ({len(configs)})")
        specs = [as_controller(c) for c in controller]
    else:
        specs = [as_controller(controller)] * len(configs)
    results: list[RunResult | None] = [None] * len(configs)
    groups: dict[tuple, list[int]] = {}
    for i, (c, s) in enumerate(zip(configs, specs)):
        key = batch_key(c, s) if batch else None
        if key is None:
            results[i] = simulate(c, s)
        else:
            groups.setdefault(key, []).append(i)
    for idx in groups.values():
        for i, r in zip(idx, _run_group([configs[i] for i in idx], [specs[i] for i in idx], nthread=nthread)):
            results[i] = r
    return results  # type: ignore[return-value]


def _run_group(configs: list[RunConfig], specs: list[ControllerSpec], *, nthread: int) -> list[RunResult]:
    """One batch: configurations of one :func:`batch_key`."""
    c0, s0 = configs[0], specs[0]
    prm, V = c0.vehicle, c0.speed_mps
    length = road_mod.required_length(c0.duration_s, V, prm.wheelbase)
    profiles: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
    roads = []
    for c in configs:
        rs = c.road_spec
        key = (rs.canonical(), (rs.seed if rs.seed is not None else c.seed) if rs.kind == "iso" else 0)
        if key not in profiles:  # runs on the same road share its arrays (and the batch their work)
            profiles[key] = road_mod.profile(c.road_spec, length, c.timing.road_dx_m, c.seed)
        roads.append(profiles[key])
    active = s0.kind != "passive"
    opts = model.ModelOptions(tire=c0.tire, timestep=c0.timing.physics_dt_s)
    car = model.build(prm, *roads[0], speed_mps=V, active=active, options=opts)
    B = len(configs)
    if active:
        design_plant = make_plant(c0.design_vehicle, speed_mps=V, coupling=s0.coupling, active=True)
        q = s0.filter_q(c0.road_spec, V)  # the same for the whole batch (its key)
        ctrl: Any = BatchStateFeedback(np.stack([s.K for s in specs]),
                                       kalman.design(design_plant, dt=c0.control_dt_s, q=q, noise=c0.sensors),
                                       B, force_limit_per_motor=c0.design_vehicle.motor_force_max)
    else:
        ctrl = Passive()
    res = run_batch(car, roads, ctrl, duration_s=c0.duration_s, seeds=[c.seed for c in configs],
                    noise=c0.sensors, nthread=nthread)
    # The single path's divergence test (sim.run's): the batch stops at its first run
    # with a strut beyond the divergence bound or a wheel beyond the wheel-travel bound.
    for series in res.series:
        check_mujoco_divergence(series.x, series.t, 0, DIVERGENCE_BOUND_M, WHEEL_TRAVEL_BOUND_M)
    x_hat = np.stack(ctrl.x_hat_log, axis=1) if active else None
    out = []
    for b, (c, s) in enumerate(zip(configs, specs)):
        series = res.series[b]

        out.append(RunResult(
            config=c, controller=_info(s), series=series, y_meas=res.y_meas[b], metrics=summarize(series, prm),
            # the run's own car (its heightfield is its road), built only when asked for
            x_hat=None if x_hat is None else x_hat[b], car_source=RunCar(c, active=active),
        ))
    return out
