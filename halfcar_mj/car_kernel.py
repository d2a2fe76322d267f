"""The compiled closed loop of the MuJoCo car (imported on first use: it loads Numba).

One block of ticks of :func:`halfcar_mj.loop.run_ticks` over the car: MuJoCo's C
functions (``mj_forward``, ``mj_forwardSkip``, the integrator, ``mj_step``) called on the
very ``mjModel``/``mjData`` the Python bindings hold, registered with LLVM under their own
names from the shared library the bindings are linked to, and the tick of
:mod:`halfcar_mj.tick_kernel`. At module level so that Numba caches the machine code.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco
import numba
import numpy as np
from llvmlite import binding
from numba import types

from halfcar_mj.tick_kernel import chain_reading, reading_and_command


def shared_library() -> ctypes.CDLL | None:
    """MuJoCo's shared library beside its bindings (the one they are linked to), or None."""
    here = os.path.dirname(mujoco.__file__)
    names = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(here, "mujoco.dll")))
    for name in names:
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        lib.mj_version.restype = ctypes.c_int
        if lib.mj_version() == mujoco.mj_version():  # the same build the bindings use
            return lib
    return None


_LIB = shared_library()
if _LIB is None:
    raise ImportError("MuJoCo's shared library was not found beside its Python bindings")

# Pointers travel as intp: the addresses of the bindings' structs (`MjModel._address`).
_p, _i32 = types.intp, types.int32
_SIGS = {"mj_forward": types.void(_p, _p), "mj_step": types.void(_p, _p), "mj_Euler": types.void(_p, _p),
         "mj_implicit": types.void(_p, _p), "mj_forwardSkip": types.void(_p, _p, _i32, _i32)}
for _name in _SIGS:
    binding.add_symbol(_name, ctypes.cast(getattr(_LIB, _name), ctypes.c_void_p).value)
forward, step, euler, implicit, forward_skip = (types.ExternalFunction(n, s) for n, s in _SIGS.items())
SKIP_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


@numba.njit(cache=True)
def integrate(code, mp, dp):
    """The step after an up-to-date forward pass (``compiled.integrator_code``)."""
    if code == 0:
        euler(mp, dp)
    elif code == 1:
        implicit(mp, dp)
    else:
        step(mp, dp)


@numba.njit(cache=True)
def road_and_coupling(ctrl, qfrc, qvel, feed, i, tire_f, tire_r, heave, pitch, thesis, hf):
    """Before a physics step: the tires' road feed of step i and, with the thesis coupling,
    the heave force M_s·V_x·θ̇ from the current pitch rate (``sim._Plant``)."""
    ctrl[tire_f] = feed[i, 0]
    ctrl[tire_r] = feed[i, 1]
    if thesis:
        qfrc[heave] = hf * qvel[pitch]


@numba.njit(cache=True)
def block(mp, dp, qpos, qvel, ctrl, qfrc, sens, warn, ix, env_cmd, geo,
          feed, z0, eps, k0, nb, n, n_sub, steps0, integ, thesis, flim,
          active, K, has_filter, Ad, Bd1, C, D1, gains, est, u_out, law, Ka,
          ci, sos, zi_unit, zi, line, bias, walk, walk_eps, rows, lsb,
          y_log, u_log, q_rows, v_rows, s_rows, xh_rows, surf_rows, where):
    """Ticks k0 … k0 + nb − 1 of a run: ``sim._Plant.sample/act/advance``, the sensors
    and the controller's ``tick`` of :func:`halfcar_mj.loop.run_ticks`, in their order.

    ``active`` False: a passive car (no controller, no motors). ``law``: [kind, K_a B, η,
    φ]; kind 1 is the sliding-mode law on the surface ``Ka`` with ``K`` = K_a A (φ = 0:
    ψ = sign), kind 0 is u = −K x̂, kind 2 the controller's own Python tick, kind 3 the
    filter here and the controller's own Python law of x̂ (``FeedbackLaw.command``);
    kinds 2 and 3 are [kind, id, period, callback address, m, reading slots, state slots]
    (:class:`halfcar_mj.compiled.LawState`, called through ``tick_kernel.call_tick``); kind 4 is
    gain switching (:func:`switching`; ``K``, ``Ka``: K1, K2; its state in ``law``), kind 5
    a preview MPC's QP vectors formed here and its solve called back (:func:`preview_qp`), kind 6
    a learned policy of x̂ (:func:`policy`).
    ``ci[4]``: the run has a sensor chain (:func:`chain_reading`); ``ci[5]``: quantised
    readings (``lsb``).

    Returns :data:`halfcar_mj.compiled.OK` (``where[0]``: the step count after the
    block), ``WARNED`` (``where[0]``: the step the warning arose in, from t = where[0]·dt: the
    forward pass of the current state, or the step just taken), ``BAD_READING`` or
    ``BAD_COMMAND`` (``where[0]``: the tick; ``u_out[1]``: the command). ``est`` (x̂,
    filter steps), ``u_out[0]`` (last applied force) and the chain's arrays carry the
    run's state from block to block; the other outputs are the block's rows.
    """
    # ix: hub_f, hub_r, strut_f, strut_r, pitch, heave, acc_hub_r_z, gyro_y, acc_cg_z,
    #     tire_f, tire_r, act_l, act_r, acc_hub_f_z; geo: strut0_f, strut0_r, gravity, heave
    #     force per rad/s.
    hub_f, hub_r, strut_f, strut_r, pitch, heave = ix[0], ix[1], ix[2], ix[3], ix[4], ix[5]
    a_hub, gyro, a_cg, tire_f, tire_r, act_l, act_r = ix[6], ix[7], ix[8], ix[9], ix[10], ix[11], ix[12]
    a_hub_f = ix[13]
    s0f, s0r, g, hf = geo[0], geo[1], geo[2], geo[3]
    chain, quantised = ci[4], ci[5]
    w0 = warn.sum()
    steps = steps0
    x_hat = est[:8].copy()
    ek = int(est[8])
    u_applied = u_out[0]
    x = np.empty(8)
    y = np.empty(eps.shape[1])  # Table 3.1's three readings, or the ride-height preset's six
    for j in range(nb):
        k = k0 + j
        # sample: the state at t_k with the command held since t_{k-1}
        road_and_coupling(ctrl, qfrc, qvel, feed, steps - k0 * n_sub, tire_f, tire_r, heave, pitch, thesis, hf)
        forward(mp, dp)
        if warn.sum() != w0:
            where[0] = steps
            return 1
        x[0] = z0[j, 0] - qpos[hub_f]
        x[1] = z0[j, 1] - qpos[hub_r]
        x[2] = s0f - sens[strut_f]
        x[3] = s0r - sens[strut_r]
        x[4] = qvel[hub_f]
        x[5] = qvel[hub_r]
        x[6] = qvel[pitch]
        x[7] = qvel[heave]
        y[0] = sens[a_hub] - g
        y[1] = sens[gyro]
        y[2] = sens[a_cg] - g
        if chain:
            chain_reading(y, k, ci, sos, zi_unit, zi, line, bias, walk, walk_eps, j, rows, n_sub)
        if y.shape[0] == 6:  # the ride-height preset: front hub accelerometer, x3, x4 (sim._Plant.sample)
            y[3] = sens[a_hub_f] - g
            y[4] = x[2]
            y[5] = x[3]
        status, x_hat, ek, u_applied = reading_and_command(
            y, x, eps, j, k, quantised, lsb, y_log, active, u_applied, x_hat, ek, has_filter, Ad, Bd1, C, D1, gains,
            K, law, Ka, xh_rows, surf_rows, u_log, flim, u_out, where)
        if status:
            return status
        if active:
            # act: the motors hold the new force from t_k on; the tick's log with it
            f_half = 0.5 * u_applied
            if f_half != ctrl[act_l] or f_half != ctrl[act_r]:
                ctrl[act_l] = f_half
                ctrl[act_r] = f_half
                for e in env_cmd:
                    ctrl[e] = 2.0 * f_half
                forward_skip(mp, dp, SKIP_VEL, 0)
        q_rows[j] = qpos
        v_rows[j] = qvel
        s_rows[j] = sens
        if k < n - 1:
            # advance: integrate the step sampled above, then the period's other steps
            integrate(integ, mp, dp)
            steps += 1
            if warn.sum() != w0:
                where[0] = steps - 1  # the step the warning arose in (it began there)
                return 1
            for r in range(n_sub - 1):
                road_and_coupling(ctrl, qfrc, qvel, feed, steps - k0 * n_sub, tire_f, tire_r, heave, pitch, thesis,
                                  hf)
                step(mp, dp)
                steps += 1
                if warn.sum() != w0:
                    where[0] = steps - 1
                    return 1
                if chain:  # the sensors see the steps between ticks (their true readings)
                    rows[r, 0] = sens[a_hub] - g
                    rows[r, 1] = sens[gyro]
                    rows[r, 2] = sens[a_cg] - g
        est[:8] = x_hat
        est[8] = ek
        u_out[0] = u_applied
        where[0] = steps
    return 0


