"""Domain randomisation of the environment's episodes: a policy for the car as it varies.

Each episode draws its car's masses, its speed and its road from :class:`DomainRandomization`
(the environment's own generator, so a seed gives the same episodes). The draws are
levels, not a continuum: five mass scales and five speeds, so the environment compiles
at most 25 cars and then only writes each episode's road into one of them. The policy's
observation filter stays the nominal car's at the nominal speed, as on the car it is
deployed on. The reward is scaled by the episode's road (:meth:`DomainRandomization.reward_scale`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from halfcar_mj.errors import InputError
from halfcar_mj.params import VehicleParams
from halfcar_mj.road import parse_spec, velocity_intensity
from validation import realcar

__all__ = ["DomainRandomization", "STUDY_RANDOMIZATION"]


@dataclass(frozen=True, kw_only=True)
class DomainRandomization:
    """What an episode draws, each uniformly from its levels.

    Attributes
    ----------
    mass_scales : tuple of float
        Factors of the sprung and unsprung masses and the pitch inertia (one factor for all).
    speeds_kmh : tuple of float
    roads : tuple of str
        Road specs (ISO classes and the study's events).
    """

    mass_scales: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.2)
    speeds_kmh: tuple[float, ...] = (20.0, 40.0, 60.0, 80.0, 100.0)
    roads: tuple[str, ...] = (*(f"iso:{c}" for c in "ABCDEF"), *realcar.EVENT_ROADS.values())

    def __post_init__(self) -> None:
        for name, low, high in (("mass_scales", 0.1, 10.0), ("speeds_kmh", 1.0, 300.0)):
            v = getattr(self, name)
            if not v or not all(isinstance(x, (int, float)) and low <= x <= high for x in v):
                raise InputError(f"randomize.{name}", v, f"a non-empty tuple of numbers in [{low:g}, {high:g}]")
        if not self.roads or not all(isinstance(r, str) for r in self.roads):
            raise InputError("randomize.roads", self.roads, "a non-empty tuple of road specs")

    def reward_scale(self, road: str, speed_kmh: float) -> float:
        """The factor an episode's reward is scaled by: the design road's (iso:B at 40 km/h)
        road-velocity intensity over this road's, so that a class F episode at 100 km/h
        (10⁴ × the intensity, the car in the air) does not drown the rest of the batch;
        1 for the events (flat but for one obstacle)."""
        rs = parse_spec(road)
        if rs.kind != "iso":
            return 1.0
        return velocity_intensity("B", 40.0 / 3.6) / velocity_intensity(rs.option("road_class"), speed_kmh / 3.6,
                                                                         level=rs.option("level"))

    def draw(self, rng: np.random.Generator, base: VehicleParams) -> tuple[VehicleParams, float, str]:
        """One episode's car (``base`` with its masses scaled), speed [km/h] and road."""
        f = float(self.mass_scales[int(rng.integers(len(self.mass_scales)))])
        v = float(self.speeds_kmh[int(rng.integers(len(self.speeds_kmh)))])
        road = self.roads[int(rng.integers(len(self.roads)))]
        car = base.replace(sprung_mass=base.sprung_mass * f, unsprung_mass=base.unsprung_mass * f,
                           pitch_inertia=base.pitch_inertia * f)
        return car, v, road


#: The randomisation of the issue's learned policy for the real car: masses ±20 %, 20–100
#: km/h, ISO classes A–F and the study's events.
STUDY_RANDOMIZATION = DomainRandomization()
