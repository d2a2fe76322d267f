"""The design limits every controller is judged against (thesis Section 7.2).

The peak suspension deflection and wheel travel must stay within 0.05 m and the peak
pitch rate within 0.2 rad/s; the motor force limit is a vehicle parameter
(:attr:`halfcar_mj.params.VehicleParams.motor_force_max`, 2150 N per motor, so 4300 N
for the two rear motors together) and is read from the parameter set, never copied.

The same travel limit sets where a run counts as diverged (:data:`DIVERGENCE_BOUND_M`):
both engines stop a run whose state passes that bound, with one
:class:`~halfcar_mj.errors.SimulationError`, and the study records it as it does every
other failed run.
"""

from __future__ import annotations

from dataclasses import dataclass

from halfcar_mj.errors import check_range

__all__ = ["DesignLimits", "THESIS_LIMITS", "DIVERGENCE_BOUND_M"]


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


#: Section 7.2 of the thesis.
THESIS_LIMITS = DesignLimits()

#: A tire or strut deflection beyond this [m] is a run that diverged: 10 × the 0.05 m
#: design travel, the bound the validation study has always used (a car's suspension
#: has about 0.1 m of travel, so a linear car this far out is nothing the model can
#: stand for, whether its loop runs away or a bounded input, such as a policy's
#: saturated command without the motor limit, drives it metres out of shape). It is a
#: bound on the amplitude, not a test of stability: a stable car on a road rough or
#: tall enough to drive it beyond 0.5 m (ISO 8608 classes F–H at 40 km/h in the study's
#: amplitude sweep, the passive linear car on a bump of about 0.6 m) is stopped as
#: well, as the study has always counted such runs. Between the stops' clearances and
#: this bound a linear run completes, with a validity note (0.26 m on a 0.3 m bump).
DIVERGENCE_BOUND_M = 10 * THESIS_LIMITS.travel_m
