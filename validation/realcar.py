"""What a real car changes: the realistic car in the study.

The ``realistic`` set adds to the thesis car what real cars have and the linear model
lacks (docs/car.md): nonlinear dampers, a lagged motor with a force-velocity envelope,
tire damping and an enveloping tire, real sensors. This module holds the study's pieces
for that car: the engines (:data:`CAR_ENGINES`: ``mujoco-realistic`` and one per element
alone on the thesis car), the events table (:data:`EVENT_ROADS`: a speed hump, a
pothole and a cleat at several speeds) and designs on the right plant
(:func:`realistic_designs`: ``lqr-ga``'s weights on the realistic car's own MuJoCo
linearisation and on Eq 2.9).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

from halfcar_mj import params as params_mod
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_mj.linearize import linearize
from halfcar_mj.params import ELEMENTS, VehicleParams
from halfcar_mj.road import parse_spec
from linear_design.controllers import DESIGNS_DIR, ControllerSpec, load_design
from linear_design.lqr import lqr_gain
from linear_design.plant import plant
from validation.experiment import RunConfig, as_controller, simulate

__all__ = ["REALISTIC", "CAR_ENGINES", "SENSOR_VARIANTS", "Perturbation", "ROBUSTNESS", "perturbed_run", "ELEMENT_ENGINES", "EVENT_ROADS", "EVENT_SPEEDS_KMH", "EVENT_ENGINES",
           "car_of", "event_duration", "realistic_designs"]

#: The realistic car's engine.
REALISTIC = "mujoco-realistic"


def _realistic(p: VehicleParams) -> VehicleParams:
    """``p`` with every element of the realistic set (its masses, geometry, springs kept)."""
    for element in ELEMENTS:
        p = params_mod.with_element(p, element)
    return p


#: The element each decomposition engine switches, and how (on the thesis car).
ELEMENT_ENGINES: dict[str, str] = {
    "stops": "mujoco-nostops",
    "dampers": "mujoco+dampers",
    "actuator": "mujoco+actuator",
    "tire": "mujoco+tire",
    "sensors": "mujoco+sensors",
}

#: Engines whose car is not the thesis car: engine name → the car, from the thesis car.
CAR_ENGINES: dict[str, Callable[[VehicleParams], VehicleParams]] = {
    REALISTIC: _realistic,
    "mujoco-nostops": params_mod.without_stops,
    **{ELEMENT_ENGINES[e]: (lambda p, e=e: params_mod.with_element(p, e)) for e in ELEMENTS if e != "stops"},
}


def car_of(engine: str, base: VehicleParams) -> VehicleParams:
    """The car an engine simulates, from the study's thesis car ``base``."""
    make = CAR_ENGINES.get(engine)
    return base if make is None else make(base)


#: Short obstacles of the events table. A speed hump of the UK "Watts" profile (75 mm
#: high, 3.7 m long; here the cosine bump of that size), a pothole and a cleat with
#: vertical edges; each 5 m after the rear wheel's start.
EVENT_ROADS: dict[str, str] = {
    "speed hump": "bump:height=0.075,length=3.7,start=5",
    "pothole": "pothole:depth=0.05,length=0.4,start=5",
    "cleat": "cleat:height=0.02,length=0.3,start=5",
}
EVENT_SPEEDS_KMH: tuple[float, ...] = (20.0, 40.0, 60.0)
EVENT_ENGINES: tuple[str, ...] = ("linear-physical", "mujoco-physical", REALISTIC)
#: Sensor variants of the sensitivity table (on the thesis car): label, anti-aliasing
#: cut-off [Hz] (0: none), latency [s]. The realistic set's sensors are 40 Hz and 1 ms.
SENSOR_VARIANTS: tuple[tuple[str, float, float], ...] = (
    ("ideal", 0.0, 0.0), ("40 Hz", 40.0, 0.0), ("40 Hz + 1 ms", 40.0, 0.001), ("23 Hz", 23.0, 0.0),
    ("23 Hz + 1 ms", 23.0, 0.001), ("1 ms", 0.0, 0.001), ("2 ms", 0.0, 0.002),
)
#: The study engine of the thesis car with the ride-height sensor preset
#: (:data:`halfcar_mj.sensors.RIDE_HEIGHT`: a front hub accelerometer and both
#: suspension deflections besides Table 3.1's three).
RIDE_HEIGHT_ENGINE = "mujoco-physical-rideheight"
#: Time after the rear wheel has left the obstacle that an event run goes on [s]: the
#: body's slowest mode (≈ 1 Hz) has decayed by then.
EVENT_SETTLE_S = 1.5


@dataclass(frozen=True)
class Perturbation:
    """One case of the robustness table: the realistic car with some numbers scaled, driven
    at ``speed_kmh`` with ``latency_s`` of sensor latency and the sensors' white noise
    ``noise_scale`` times Table 3.1's (standard deviation); the controllers stay built for
    the nominal car, sensors and latency (at the run's speed, which a car knows)."""

    label: str
    scale: tuple[tuple[str, float], ...] = ()
    speed_kmh: float = 40.0
    latency_s: float | None = None
    noise_scale: float = 1.0

    def car(self) -> VehicleParams:
        p = params_mod.named("realistic")
        p = p.replace(**{k: getattr(p, k) * f for k, f in self.scale})
        return p if self.latency_s is None else p.replace(sensor_latency=self.latency_s)

    def sensors(self) -> SensorNoise:
        f = self.noise_scale ** 2
        t = TABLE_3_1
        return SensorNoise(var_unsprung_acc_rear=t.var_unsprung_acc_rear * f, var_pitch_rate=t.var_pitch_rate * f,
                           var_sma=t.var_sma * f, period_s=t.period_s)


def _pm(label: str, fields: tuple[str, ...], f: float) -> Perturbation:
    return Perturbation(f"{label} {'+' if f > 1 else '−'}{abs(f - 1) * 100:.0f} %", tuple((k, f) for k in fields))


#: The robustness set: the sprung mass and pitch inertia ±20 %, springs and dampers ±15 %,
#: tire stiffness ±10 %, 20 and 100 km/h, 5 ms of latency, the sensors' noise × 2.
ROBUSTNESS: tuple[Perturbation, ...] = (
    Perturbation("nominal"),
    *(_pm(lab, f, x) for lab, f, d in (("sprung mass", ("sprung_mass",), 0.2), ("pitch inertia", ("pitch_inertia",), 0.2),
                                        ("springs", ("k_sf", "k_sr"), 0.15),
                                        ("dampers", ("c_f", "c_r_passive", "c_r_active"), 0.15),
                                        ("tire stiffness", ("k_t",), 0.1))
      for x in (1 - d, 1 + d)),
    Perturbation("20 km/h", speed_kmh=20.0), Perturbation("100 km/h", speed_kmh=100.0),
    Perturbation("latency 5 ms", latency_s=0.005), Perturbation("sensor noise × 2", noise_scale=2.0),
)


#: The metrics a robustness row keeps (:func:`perturbed_run`), besides ``max_travel``.
ROBUST_KEYS = ("rms_sma", "rms_sma_lt4hz", "rms_pitch_acc", "max_sma")


def perturbed_run(controller: str, case: Perturbation, road: str, seed: int, duration_s: float, *,
                  keys: tuple[str, ...] = ROBUST_KEYS) -> dict:
    """One run of the robustness table: ``controller`` built for the nominal realistic car
    and Table 3.1's sensors, driving ``case``'s car (passive: the perturbed car's own);
    ``keys``: the metrics its row keeps."""
    config = RunConfig(params=case.car(), road=road, speed_kmh=case.speed_kmh, duration_s=duration_s, seed=seed,
                       sensors=case.sensors())
    row = {"controller": controller, "case": case.label, "seed": seed, "road": road, "speed_kmh": case.speed_kmh}
    if controller == "passive":
        ctrl: object = "passive"
    else:
        spec = as_controller(controller)
        ctrl = spec.build(params_mod.named("realistic"), speed_mps=case.speed_kmh / 3.6, dt=TABLE_3_1.period_s,
                          road=road, noise=TABLE_3_1)
    try:
        m = simulate(config, ctrl).metrics
    except (SimulationError, InputError) as exc:
        return {**row, "ok": False, "error": f"{type(exc).__name__}: {exc}"}
    return {**row, "ok": True, **{k: getattr(m, k) for k in keys}, "max_travel": m.max_travel}


def event_duration(road: str, speed_kmh: float, wheelbase_m: float, *, period_s: float = 0.01) -> float:
    """Run length [s] that takes both wheels over an event road and lets the body settle."""
    rs = parse_spec(road)
    end = rs.option("start") + rs.option("length") + wheelbase_m
    t = end / (speed_kmh / 3.6) + EVENT_SETTLE_S
    return math.ceil(t / period_s) * period_s


def realistic_designs(speed_mps: float) -> dict:
    """Two LQRs with ``lqr-ga``'s weights: on the realistic car's MuJoCo linearisation and on Eq 2.9.

    Returns the two :class:`~linear_design.controllers.ControllerSpec` and what differs
    between the plants (the largest |ΔA| entry and its place).
    """
    design = load_design(DESIGNS_DIR / "lqr-ga.json")
    q = [float(v) for v in design["Q"]]
    rho = float(design["R"])
    car = params_mod.named("realistic")
    P = plant(car, speed_mps=speed_mps, coupling="physical", active=True)
    lin = linearize(car, speed_mps=speed_mps, coupling="physical", active=True)
    P_lin = dataclasses.replace(P, A=lin.A, B=lin.B)
    dA = abs(lin.A - P.A)
    i, j = divmod(int(dA.argmax()), dA.shape[1])
    specs = {
        "lqr-realistic-lin": ControllerSpec("lqr-realistic-lin", lqr_gain(P_lin, q, rho=rho), "physical", False,
                                            "LQR, lqr-ga's weights, on the realistic car's MuJoCo linearisation"),
        "lqr-realistic-eq29": ControllerSpec("lqr-realistic-eq29", lqr_gain(P, q, rho=rho), "physical", False,
                                             "LQR, lqr-ga's weights, on Eq 2.9 (physical coupling)"),
    }
    return {"specs": specs, "max_abs_dA": float(dA.max()), "dA_at": [i + 1, j + 1],
            "max_abs_dB": float(abs(lin.B - P.B).max())}
