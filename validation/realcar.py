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
from typing import Callable

from halfcar_mj import params as params_mod
from halfcar_mj.linearize import linearize
from halfcar_mj.params import ELEMENTS, VehicleParams
from halfcar_mj.road import parse_spec
from linear_design.controllers import DESIGNS_DIR, ControllerSpec, load_design
from linear_design.lqr import lqr_gain
from linear_design.plant import plant

__all__ = ["REALISTIC", "CAR_ENGINES", "SENSOR_VARIANTS", "ELEMENT_ENGINES", "EVENT_ROADS", "EVENT_SPEEDS_KMH", "EVENT_ENGINES",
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
