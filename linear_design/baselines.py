"""Controllers beyond the thesis: skyhook, groundhook and an output-weighted LQG, designed exactly.

All three are full-state feedback u = −K x on the Eq 2.9 plant (physical coupling),
run with a Kalman filter like the thesis' designs, and tuned on the LQ frontier's exact
machinery (:mod:`linear_design.frontier`: Lyapunov RMS under the unlimited ISO road with
the wheelbase delay, the force limit as 3σ of the force):

``skyhook``
    u = −c_sky·(ż_s + b·θ̇): a damper to the sky at the rear body point, the only one the
    rear motors can push (Karnopp, Crosby & Harwood 1974). c_sky minimises the RMS heave
    with the rear travel's 3σ within the thesis' 0.05 m, the force's 3σ within
    2·2150 N, and the loop sampled at 10 ms stable (spectral radius ≤ 0.99).
``groundhook``
    A damper from the rear wheel to the ground, for road holding (Valášek et al. 1997),
    on top of the passive rear damper the active car had removed (the motors stand in for
    it: without it the body is left at 50 N·s/m and no ground damper keeps the travel
    within the limit): u = −Δc·v_ext + c_gh·ż_ur, with Δc = 2(c_r_passive − c_r_active)
    and v_ext the rear strut's extension rate. c_gh minimises the rear dynamic tire load
    under the same bounds.
``mpc-preview``
    Constrained MPC with wheelbase preview (:mod:`linear_design.mpc`) on ``lqg``'s
    weights, hard force and travel constraints, the road-matched filter.
``lqg``
    The LQR on weighted outputs (heave, pitch, rear travel, rear tire load) instead of the
    thesis' diagonal state weights: the frontier's design with the least heave at pitch
    ≤ passive and the rear travel's 3σ at the thesis' 0.05 m, with a Kalman filter whose
    process noise matches the road class and speed (``kalman_q: "matched"``).

The design records follow ``docs/formats.md`` (``K`` for u = −K x, the weights, the
constraints that held, the command that regenerates them).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from halfcar_mj.provenance import library_versions
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.road import parse_spec
from halfcar_mj.sensors import TABLE_3_1
from linear_design import frontier
from linear_design.engine import discretize
from linear_design.mpc import HORIZON

__all__ = ["BASELINES", "design_record", "skyhook_gain", "groundhook_gain"]

#: The controllers this module designs.
BASELINES: tuple[str, ...] = ("skyhook", "groundhook", "lqg", "mpc-preview")
#: Margins of the lqg design inside the thesis' limits (pitch ≤ passive, 3σ rear travel
#: ≤ 0.05 m): the frontier is exact for full state on a white-velocity road, and the
#: study's runs are not: the estimator costs a few percent of pitch, and a run's peak
#: travel exceeds its 3σ (the peak of 2000 Gaussian samples is about 3.5σ). Hence 5 % of
#: pitch and 10 % of travel.
LQG_PITCH_MARGIN = 0.05
LQG_TRAVEL_MARGIN = 0.10


def skyhook_gain(params: VehicleParams, c: float) -> np.ndarray:
    """K of u = −c·(ż_s + b·θ̇) (x8 = ż_s, x7 = θ̇), shape (8,)."""
    K = np.zeros(8)
    K[7], K[6] = c, c * params.b
    return K


def groundhook_gain(params: VehicleParams, c: float) -> np.ndarray:
    """K of u = −Δc·v_ext + c·ż_ur, shape (8,) (module doc).

    x4 = z_r − z_s − b·θ is the rear compression, so v_ext = −ẋ4 = −(x6 − x8 − b·x7); a
    damper's lengthening force is −Δc·v_ext = Δc·(x6 − x8 − b·x7).
    """
    dc = WHEELS_PER_AXLE * (params.c_r_passive - params.c_r_active)
    K = np.zeros(8)
    K[5] = -dc - c
    K[7] = dc
    K[6] = dc * params.b
    return K


#: Largest spectral radius allowed of a tuned damper's sampled closed loop (10 ms ZOH).
SAMPLED_RADIUS = 0.99


def _pad(prob: frontier.FrontierProblem, K8: np.ndarray) -> np.ndarray:
    return np.concatenate([K8, np.zeros(prob.A.shape[0] - 8)])


def _tune_damper(prob, passive, gain, objective: int) -> tuple[float, np.ndarray, float]:
    """The damper rate c in [1, 1e6] N·s/m minimising output ``objective``'s RMS within the bounds."""
    travel_bound = THESIS_LIMITS.travel_m / 3.0
    force_bound = prob.force_limit / frontier.SIGMA_FORCE

    disc = discretize(prob.plant, TABLE_3_1.period_s)

    def cost(log_c: float) -> float:
        K = gain(10.0 ** log_c)
        # The loop is sampled: u_k = −K x_k held over the 10 ms tick. A rate that is
        # stable in continuous time can be unstable sampled (c/M_s·dt ~ 1 for a skyhook
        # of 1e5 N·s/m), so the sampled closed loop must be stable with margin.
        if max(abs(np.linalg.eigvals(disc.Ad - disc.Bd @ K[None, :]))) > SAMPLED_RADIUS:
            return 1e9
        rms, su = frontier.exact_rms(prob, _pad(prob, K))
        if not np.all(np.isfinite(rms)):
            return 1e9
        over = max(rms[2] / travel_bound - 1.0, 0.0) + max(su / force_bound - 1.0, 0.0)
        return rms[objective] / passive[objective] + 100.0 * over

    grid = np.arange(0.0, 6.01, 0.25)
    best = grid[int(np.argmin([cost(g) for g in grid]))]
    res = scipy.optimize.minimize_scalar(cost, bounds=(best - 0.25, best + 0.25), method="bounded",
                                         options={"xatol": 1e-4})
    c = 10.0 ** float(res.x)
    rms, su = frontier.exact_rms(prob, _pad(prob, gain(c)))
    return c, rms, su


def design_record(params: VehicleParams, kind: str, *, params_name: str, speed_mps: float, road_spec: str,
                  command: str) -> dict:
    """The design file of ``skyhook``, ``groundhook`` or ``lqg`` (module doc) on an ISO road."""
    if kind not in BASELINES:
        raise InputError("design", kind, f"one of {list(BASELINES)}")
    rs = parse_spec(road_spec)
    if rs.kind != "iso":
        raise InputError("road", road_spec, "an iso:<class> spec (the design road's spectrum)")
    prob = frontier.problem(params, speed_mps=speed_mps, road_class=rs.option("road_class"), level=rs.option("level"))
    passive = frontier.passive_point(params, speed_mps=speed_mps, road_class=rs.option("road_class"),
                                     level=rs.option("level"))
    # Every figure of these designs is relative to the passive car's RMS outputs: a car on
    # which one of them is 0, inf or NaN (masses of 1e-6 kg) has no design to write.
    for name, v in zip(frontier.OUTPUTS, passive):
        if not (math.isfinite(float(v)) and float(v) > 0.0):
            raise InputError("params", params_name, f"a car whose passive RMS outputs on the design road are finite "
                                                    f"and > 0 (its {name} is {float(v)!r}): the {kind} design is "
                                                    "relative to them")
    record: dict = {"controller": kind, "K_convention": "u = -K x, x = thesis states x1..x8 (SI), u = total rear "
                                                       "force [N]",
                    "params": params_name, "params_values": params.to_dict(), "coupling": "physical",
                    "speed_kmh": speed_mps * 3.6, "road": rs.canonical(), "command": command,
                    "versions": library_versions()}
    travel_bound = THESIS_LIMITS.travel_m / 3.0
    if kind in ("skyhook", "groundhook"):
        gain = (lambda c: skyhook_gain(params, c)) if kind == "skyhook" else (lambda c: groundhook_gain(params, c))
        c, rms, su = _tune_damper(prob, passive, gain, objective=0 if kind == "skyhook" else 3)
        K = gain(c)
        record.update({"c": c, "objective": "RMS heave" if kind == "skyhook" else "RMS rear dynamic tire load",
                       "solver": {"method": "grid in log10 c (0.25) then bounded Brent", "bounds_N_s_per_m": [1, 1e6]}})
    elif kind == "mpc-preview":
        lqg = design_record(params, "lqg", params_name=params_name, speed_mps=speed_mps, road_spec=road_spec,
                            command=command)
        w = lqg["weights"]
        record.update({"kind": "mpc", "weights": w, "R": lqg["R"], "horizon": HORIZON, "preview": True,
                       "kalman_q": "matched", "travel_limit_m": THESIS_LIMITS.travel_m,
                       "objective": "lqg's stage cost over the horizon, the discrete Riccati cost-to-go after it",
                       "solver": {"qp": "DAQP (dual active set, warm-started), condensed in the forces",
                                  "horizon_ticks": HORIZON}})
        record["K"] = lqg["K"]  # the unconstrained first move's gain (continuous LQR of the same weights)
        record.update({k: lqg[k] for k in ("rms_exact", "ratio_to_passive", "rms_force_exact", "constraints")})
        record["constraints"] = {**record["constraints"], "note": "exact values of the unconstrained LQR (lqg); the "
                                 "MPC's own are measured in the runs"}
        return record
    else:
        pitch_max = 1.0 - LQG_PITCH_MARGIN
        travel_max = travel_bound * (1.0 - LQG_TRAVEL_MARGIN) / passive[2]
        grid = frontier.weight_grid(prob, preview=False, log_pitch=np.arange(-3.0, 3.01, 0.5),
                                    log_travel=np.arange(-1.0, 7.01, 0.5))
        best = frontier.constrained_best(prob, passive, preview=False, pitch_max=pitch_max, travel_max=travel_max,
                                         grid=grid)
        if best is None:
            raise InputError("lqg", "no weighting", "a design with pitch <= passive within the thesis' travel limit")
        K = best.K[:8]
        rms, su = np.array(best.rms), best.rms_force
        record.update({"weights": {"heave": 1.0, "pitch": best.weights[0], "travel_rear": best.weights[1],
                                   "tire_rear": best.weights[2]}, "R": best.rho, "kalman_q": "matched",
                       "objective": f"least RMS heave at RMS pitch acceleration <= {pitch_max:g} x passive and 3 "
                                    f"sigma of the rear travel <= {3 * travel_bound * (1 - LQG_TRAVEL_MARGIN):g} m "
                                    "(the LQ frontier, no preview, inside the thesis' limits by the margins)",
                       "margins": {"pitch": LQG_PITCH_MARGIN, "travel": LQG_TRAVEL_MARGIN,
                                   "why": "what the frontier's assumptions leave out: the matched Kalman filter "
                                          "adds 3 % to the RMS pitch acceleration, and the worst of 5 x 20 s runs "
                                          "peaks near 3.5 sigma of the travel"},
                       "solver": {"method": "frontier grid, bisection along the travel bound, Nelder-Mead polish (linear_design.frontier.constrained_best)",
                                  "pade_order": frontier.PADE_ORDER}})
    record["K"] = [float(k) for k in K]
    record["rms_exact"] = dict(zip(frontier.OUTPUTS, (float(x) for x in rms)))
    record["ratio_to_passive"] = dict(zip(frontier.OUTPUTS, (float(r / p) for r, p in zip(rms, passive))))
    record["rms_force_exact"] = float(su)
    record["constraints"] = {"travel_rear_3sigma_m": float(3.0 * rms[2]), "travel_limit_m": THESIS_LIMITS.travel_m,
                             "force_3sigma_N": float(frontier.SIGMA_FORCE * su), "force_limit_N": prob.force_limit,
                             "met": bool(3.0 * rms[2] <= THESIS_LIMITS.travel_m * (1 + 1e-6)
                                         and frontier.SIGMA_FORCE * su <= prob.force_limit * (1 + 1e-3))}
    if not math.isfinite(record["rms_force_exact"]):
        raise InputError("design", kind, "a gain that stabilises the plant")
    return record
