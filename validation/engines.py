"""The study's named engines: what each runs, and the lists the study and its report share.

All run at 40 km/h on the ``thesis_code`` parameters:

=================  ========  ========  =========  =========================
name               engine    coupling  tire       notes
=================  ========  ========  =========  =========================
linear-thesis      linear    thesis    linear     Eq 2.1 with the V_x·θ̇ term
linear-physical    linear    physical  linear
mujoco-physical    mujoco    physical  contact    the nonlinear model
mujoco-thesis      mujoco    thesis    linear     thesis' heave term in MuJoCo
=================  ========  ========  =========  =========================

plus, for the gap decomposition, ``mujoco-physical-lintire`` (linear tire),
``mujoco-physical-nosat`` / ``linear-physical-nosat`` (motor limit 1e6 N) and
``linear-physical-continuous`` (u = −K x with true states, no sampling), and the
realistic car's engines (:mod:`validation.realcar`).
"""

from __future__ import annotations

from halfcar_mj.sensors import RIDE_HEIGHT, SensorNoise
from validation import realcar

__all__ = ["ENGINES", "ENGINE_SENSORS", "MAIN_ENGINES", "SWEEP_ENGINES", "RIDE_HEIGHT_ENGINE"]

RIDE_HEIGHT_ENGINE = realcar.RIDE_HEIGHT_ENGINE
#: name -> (run API engine, coupling, tire, motor_force_max override or None)
ENGINES: dict[str, tuple[str, str, str, float | None]] = {
    "linear-thesis": ("linear", "thesis", "linear", None),
    "linear-physical": ("linear", "physical", "linear", None),
    "mujoco-physical": ("mujoco", "physical", "contact", None),
    "mujoco-thesis": ("mujoco", "thesis", "linear", None),
    "mujoco-physical-lintire": ("mujoco", "physical", "linear", None),
    "mujoco-physical-nosat": ("mujoco", "physical", "contact", 1e6),
    "linear-physical-nosat": ("linear", "physical", "linear", 1e6),
    "linear-physical-continuous": ("continuous", "physical", "linear", None),
    # The realistic car with every element, and each element alone on the thesis car.
    realcar.REALISTIC: ("mujoco", "physical", "contact", None),
    **{e: ("mujoco", "physical", "contact", None) for e in realcar.ELEMENT_ENGINES.values()},
    # The thesis car with the ride-height sensor preset (halfcar_mj.sensors.RIDE_HEIGHT).
    RIDE_HEIGHT_ENGINE: ("mujoco", "physical", "contact", None),
}
#: Engines whose runs measure more than Table 3.1's channels.
ENGINE_SENSORS: dict[str, SensorNoise] = {RIDE_HEIGHT_ENGINE: RIDE_HEIGHT}
#: The engines of the main tables.
MAIN_ENGINES = ("linear-thesis", "linear-physical", "mujoco-physical", "mujoco-thesis", realcar.REALISTIC)
#: Engines of the amplitude sweep: the linear reference first.
SWEEP_ENGINES = ("linear-physical", "mujoco-physical-lintire", "mujoco-physical", realcar.REALISTIC)
