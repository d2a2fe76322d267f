"""Linearisation of the MuJoCo half car at static equilibrium, in the thesis' coordinates.

``mujoco.mjd_transitionFD`` gives the discrete transition of the compiled model at the
``static`` keyframe (centred differences); the real car's elements (``docs/car.md``) are
linearised as MuJoCo sees them at rest (stops and envelope not engaged, a kinked damper
the mean of its slopes, a lagged motor through its steady-state gain). The model is
compiled with semi-implicit Euler and implicit damping off (``mjDSBL_EULERDAMP``), whose
one-step map v' = v + dt·(A_q q + A_v v + B_c u), q' = q + dt·v' gives the continuous
Jacobians exactly (A_q = A_d[v, q]/dt, A_v = (A_d[v, v] − I)/dt, B_c = B_d[v, :]/dt). The
tire actuators' control is the road height, so the same call yields the road input.

MuJoCo's s = [z_s, θ, z_f, z_r, ż_s, θ̇, ż_f, ż_r] maps to the thesis states and the road
heights as x = T s + S z0, so A = T A_s T⁻¹, B = T B_s, G = S, and the road-height term
T E_s − T A_s T⁻¹ S must vanish (:class:`Linearization` reports its size).
``coupling="thesis"``: the heave force M_s·V_x·θ̇ the simulator applies is installed as
MuJoCo's passive-force callback while ``mjd_transitionFD`` runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from halfcar_mj import model as model_mod
from halfcar_mj.errors import check_range
from halfcar_mj.params import VehicleParams

__all__ = ["Linearization", "linearize"]


@dataclass(frozen=True)
class Linearization:
    """Continuous linear model of the MuJoCo car in the thesis coordinates.

    Attributes
    ----------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 1)
        Total rear motor force [N] (both motors, equal split).
    G : ndarray, shape (8, 2)
        Road velocities [ż0f, ż0r].
    road_height_residual : float
        max |T E_s − T A_s T⁻¹ S|: how much the road *height* enters other than through
        the tire deflection (0 for a consistent model) [1/s² units of A].
    dt_s : float
        Step used for the finite differences [s].
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    road_height_residual: float
    dt_s: float


def linearize(
    params: VehicleParams,
    *,
    speed_mps: float,
    coupling: str = "physical",
    active: bool = True,
    dt_s: float = 1e-3,
    eps: float = 1e-6,
) -> Linearization:
    """Linearise the MuJoCo car (linear tire) about its static equilibrium.

    Parameters
    ----------
    params : VehicleParams
    speed_mps : float, keyword-only
        [m/s]; enters only through the thesis coupling.
    coupling : {"physical", "thesis"}, keyword-only
    active : bool, keyword-only
        Active rear damper or passive.
    dt_s : float, keyword-only
        Step of the Euler transition that is differentiated [s]; the conversion to
        continuous time is exact for any step.
    eps : float, keyword-only
        Finite-difference perturbation (MuJoCo's ``eps``).
    """
    check_range("dt_s", dt_s, 0.0, 1e-2, low_inclusive=False, unit="s")
    # A flat 4 m road covers the wheels at the keyframe; the linear tire is the smooth one.
    x = np.arange(0.0, 4.0 + 1e-9, 0.05) - 0.5
    car = model_mod.build(
        params, x, np.zeros_like(x), speed_mps=speed_mps, active=active,
        options=model_mod.ModelOptions(tire="linear", timestep=dt_s, integrator="Euler"),
    )
    m = car.model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("static").id)
    d.qvel[:] = 0.0  # linearise about rest (the carrier's speed does not enter)
    heave = car.dadr("heave")
    pitch = car.dadr("pitch")
    gain = params.sprung_mass * speed_mps

    def coupling_force(mm: mujoco.MjModel, dd: mujoco.MjData) -> None:
        dd.qfrc_passive[heave] += gain * dd.qvel[pitch]

    nv, nu, na = m.nv, m.nu, m.na
    Ad = np.zeros((2 * nv + na, 2 * nv + na))
    Bd = np.zeros((2 * nv + na, nu))
    if coupling == "thesis":
        mujoco.set_mjcb_passive(coupling_force)
    try:
        mujoco.mjd_transitionFD(m, d, eps, True, Ad, Bd, None, None)
    finally:
        if coupling == "thesis":
            mujoco.set_mjcb_passive(None)

    # Invert the semi-implicit Euler map (see module doc).
    Aq = Ad[nv:2 * nv, :nv] / dt_s
    Av = (Ad[nv:2 * nv, nv:2 * nv] - np.eye(nv)) / dt_s
    Ac_full = np.block([[np.zeros((nv, nv)), np.eye(nv)], [Aq, Av]])
    Bc_full = np.vstack([np.zeros((nv, nu)), Bd[nv:2 * nv, :] / dt_s])

    q_names = ("heave", "pitch", "hub_front_z", "hub_rear_z")
    q_idx = [car.dadr(n) for n in q_names]
    s_idx = q_idx + [nv + i for i in q_idx]
    As = Ac_full[np.ix_(s_idx, s_idx)]
    motors = [m.actuator("motor_rear_left").id, m.actuator("motor_rear_right").id]
    tires = [m.actuator("tire_front").id, m.actuator("tire_rear").id]
    if m.actuator_dyntype[motors[0]] == mujoco.mjtDyn.mjDYN_NONE:
        Bs = 0.5 * Bc_full[np.ix_(s_idx, motors)].sum(axis=1, keepdims=True)  # u split equally
    else:
        # A lagged motor: the command acts through its activation, whose steady state is
        # the command; the lag itself (1/τ = 500 rad/s for 2 ms, far above the wheel hop
        # at 64 rad/s) is folded in as that static gain, so the model keeps 8 states.
        act_cols = [2 * nv + int(m.actuator_actadr[i]) for i in motors]
        Bv = Ad[nv:2 * nv, act_cols] / dt_s
        Bs = 0.5 * np.vstack([np.zeros((nv, 2)), Bv])[s_idx].sum(axis=1, keepdims=True)
    Es = Bc_full[np.ix_(s_idx, tires)]

    a, b = params.a, params.b
    # s = [zs, th, zf, zr, vzs, vth, vzf, vzr]
    T = np.zeros((8, 8))
    S = np.zeros((8, 2))
    T[0, 2], S[0, 0] = -1.0, 1.0  # x1 = z0f - zf
    T[1, 3], S[1, 1] = -1.0, 1.0  # x2 = z0r - zr
    T[2, [2, 0, 1]] = [1.0, -1.0, a]  # x3 = zf - zs + a th
    T[3, [3, 0, 1]] = [1.0, -1.0, -b]  # x4 = zr - zs - b th
    T[4, 6] = T[5, 7] = T[6, 5] = T[7, 4] = 1.0
    Ti = np.linalg.inv(T)
    A = T @ As @ Ti
    B = T @ Bs
    resid = T @ Es - A @ S
    return Linearization(A=A, B=B, G=S, road_height_residual=float(np.max(np.abs(resid))), dt_s=dt_s)
