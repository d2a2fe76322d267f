"""The design limits every controller is judged against (thesis Section 7.2).

The peak suspension deflection and wheel travel must stay within 0.05 m and the peak
pitch rate within 0.2 rad/s; the motor force limit is a vehicle parameter
(:attr:`halfcar_mj.params.VehicleParams.motor_force_max`, 2150 N per motor, so 4300 N
for the two rear motors together) and is read from the parameter set, never copied.

The same travel limit sets where a run counts as diverged (:data:`DIVERGENCE_BOUND_M`):
both engines stop a run whose state passes that bound, with one
:class:`~halfcar_mj.errors.SimulationError`, and the study records it as it does every
other failed run.

The model's range of validity, and what a run that leaves it gets (every exit 0 is
physical; docs/conventions.md section 11):

* a strut x3, x4 beyond :data:`DIVERGENCE_BOUND_M`: fails (status 3), either engine;
* a wheel x1, x2 beyond :data:`DIVERGENCE_BOUND_M`: fails on the linear engines; a
  validity note on MuJoCo, where a wheel may leave the road, which fails beyond
  :data:`WHEEL_TRAVEL_BOUND_M`;
* a strut beyond a stop's clearance: a validity note on the linear engines (MuJoCo's car
  has the stops);
* a bilateral tire in tension: a validity note, either engine;
* a body acceleration |z̈_s| beyond :data:`BODY_ACCEL_BOUND_M_S2`: a validity note,
  either engine;
* a metric that is not finite: fails (status 3), either engine, before anything is
  written (:func:`halfcar_mj.metrics.check_finite`).
"""

from __future__ import annotations

from dataclasses import dataclass

from halfcar_mj.errors import check_range

__all__ = ["DesignLimits", "THESIS_LIMITS", "DIVERGENCE_BOUND_M", "WHEEL_TRAVEL_BOUND_M", "BODY_ACCEL_BOUND_M_S2",
           "STANDARD_GRAVITY"]


@dataclass(frozen=True, kw_only=True)
class DesignLimits:
    """Peak limits of a run (absolute values).

    Attributes
    ----------
    travel_m : float
        Suspension deflection x3, x4 and wheel travel x1, x2 [m].
    pitch_rate_rad_s : float
        Pitch rate x7 [rad/s].
    """

    travel_m: float = 0.05
    pitch_rate_rad_s: float = 0.2

    def __post_init__(self) -> None:
        check_range("travel_m", self.travel_m, 0.0, 1.0, low_inclusive=False, unit="m")
        check_range("pitch_rate_rad_s", self.pitch_rate_rad_s, 0.0, 100.0, low_inclusive=False, unit="rad/s")

    def missed(self, *, travel_m: float, pitch_rate_rad_s: float, force_n: float, force_max_n: float) -> list[str]:
        """The limits a run's peaks miss, of ``travel``, ``pitch rate`` and ``force`` (the
        motors' total ``force_max_n``, to 1e-6 N: a clipped command is at it exactly)."""
        return [name for name, bad in (("travel", travel_m > self.travel_m),
                                       ("pitch rate", pitch_rate_rad_s > self.pitch_rate_rad_s),
                                       ("force", force_n > force_max_n + 1e-6)) if bad]


#: Section 7.2 of the thesis.
THESIS_LIMITS = DesignLimits()

#: A tire or strut deflection beyond this [m] is a run that diverged: 10 × the 0.05 m
#: design travel (a car's suspension has about 0.1 m of travel, so a linear car this
#: far out is nothing the model can stand for). A bound on the amplitude, not a test of
#: stability: a stable car on a road tall enough to drive it beyond 0.5 m is stopped as
#: well. Between the stops' clearances and this bound a linear run completes, with a
#: validity note.
DIVERGENCE_BOUND_M = 10 * THESIS_LIMITS.travel_m


#: A wheel farther than this [m] from its static height over the road, above it (the
#: contact tire: the car is in the air) or into it, stops a MuJoCo run as diverged (x1,
#: x2; the struts have :data:`DIVERGENCE_BOUND_M`). A MuJoCo wheel may leave the road and
#: a car may fly (the extreme roads of ``tests/test_realistic_car.py`` throw it tens of
#: metres up): such runs are MuJoCo's physics and complete with a validity note. 100 m is
#: well above the highest of those flights: a wheel beyond it is the integration running
#: away (e.g. a step too long for the tires' stiffness), not a car on a road. Like
#: :data:`DIVERGENCE_BOUND_M` it bounds the amplitude, not the physics.
WHEEL_TRAVEL_BOUND_M = 100.0

#: Standard gravity [m/s²] (ISO 80000-3), the unit of :data:`BODY_ACCEL_BOUND_M_S2`; not
#: a run's ``VehicleParams.gravity``, which may be anything in [0, 100].
STANDARD_GRAVITY = 9.80665

#: A body (CG) vertical acceleration |z̈_s| beyond this [m/s²], 5 g, is outside the
#: model's range: the run completes with a validity note (either engine). The model is a
#: rigid body on springs and dampers for ride, and a road car's body stays within 1–2 g
#: over anything it can drive (the study's potholes and cleats included); 5 g is the
#: start of crash and off-road-impact loads the model does not describe. A note, not a
#: failure: limit-cycling runs far beyond it are findings the report discusses.
BODY_ACCEL_BOUND_M_S2 = 5.0 * STANDARD_GRAVITY
