"""The compiled tick loop of :mod:`halfcar_mj.compiled` (imported on first use: it loads Numba).

Kept apart so that the command line does not pay Numba's import, and at module level
so that Numba caches the machine code (``cache=True``) between processes. MuJoCo's C
functions are external symbols of that code, registered with LLVM under their own
names from the shared library the Python bindings are linked to.
"""

from __future__ import annotations

import ctypes

import mujoco
import numba
import numpy as np
from llvmlite import binding, ir
from numba import types
from numba.extending import intrinsic

from halfcar_mj.compiled import (LAW_M, LAW_X, LAW_Y, PL_ACTION, PL_LAYER0, PL_LAYERS, PL_SCALE, PL_TANH_AUX,
                                  PL_TANH_CTX, PL_TANH_FN, QP_AT_FRAC, QP_AT_FRAC_RIGHT, QP_AT_J, QP_AT_KIND, QP_DT,
                                  QP_FRONT, QP_FW, QP_FX, QP_HAS_PREV, QP_L, QP_L0, QP_M, QP_N, QP_PREVIEW, QP_Q,
                                  QP_TW, QP_TX, QP_U, QP_U0, QP_X1_PREV, SW_COUNT, SW_DOM, SW_DWELL, SW_HALF_H,
                                  SW_HOP, SW_N, SW_RING, SW_THR, SW_TSW, SW_WHICH, shared_library)
from halfcar_mj.preview_qp import qp_vectors

_LIB = shared_library()
if _LIB is None:  # compiled.available() checks this before importing the module
    raise ImportError("MuJoCo's shared library was not found beside its bindings")

# Pointers travel as intp: the addresses of the bindings' structs (`MjModel._address`).
_p, _i32 = types.intp, types.int32
_SIGS = {"mj_forward": types.void(_p, _p), "mj_step": types.void(_p, _p), "mj_Euler": types.void(_p, _p),
         "mj_implicit": types.void(_p, _p), "mj_forwardSkip": types.void(_p, _p, _i32, _i32)}
for _name in _SIGS:
    binding.add_symbol(_name, ctypes.cast(getattr(_LIB, _name), ctypes.c_void_p).value)
forward, step, euler, implicit, forward_skip = (types.ExternalFunction(n, s) for n, s in _SIGS.items())
SKIP_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


@intrinsic
def call_tick(typingctx, address, i, k):
    """``double f(int64 i, int64 k)`` at ``address`` (:data:`halfcar_mj.compiled.KERNEL_TICK`,
    a ctypes callback into :func:`halfcar_mj.compiled.kernel_tick`). The address is an
    argument, not a constant of the machine code, so Numba still caches the kernels."""
    sig = types.float64(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.IntType(64), ir.IntType(64)])
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [args[1], args[2]])

    return sig, codegen


@intrinsic
def call_strided(typingctx, address, context, data, dimensions, strides, auxdata):
    """NumPy's strided loop at ``address`` (``int loop(context, char **data, npy_intp
    *dimensions, npy_intp *strides, auxdata)``, :func:`halfcar_mj.compiled.numpy_tanh_loop`),
    every argument an address (int64); returns the loop's status (0: done)."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context_, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [ptr] * 5)
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [builder.inttoptr(a, ptr) for a in args[1:]])

    return sig, codegen


def _pointer_at(of: types.Type):
    """An intrinsic: the pointer to ``of`` at an address (an int64: an array a controller
    keeps, :class:`halfcar_mj.compiled.PreviewQPLaw`), for ``numba.carray``."""

    @intrinsic
    def at(typingctx, address):
        sig = types.CPointer(of)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return at


_f64_at, _i64_at = _pointer_at(types.float64), _pointer_at(types.int64)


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
def chain_reading(y, k, ci, sos, zi_unit, zi, line, bias, walk, walk_eps, j, rows, n_sub, seq):
    """The sensor chain's reading of tick k from its true reading ``y`` (3,), in place:
    ``sensors.SensorChain.start`` at k = 0 and ``tick`` after (scipy's ``sosfilt``
    direct form II transposed, its operation order; the delay line; the bias walk).

    ci: needs_steps, delay, sections, walks. rows (n_sub, 3): the true readings of the
    steps since the last tick (the last row is this tick's, written here); seq
    (delay + n_sub,): scratch for a channel's delay line and filtered samples.
    """
    needs_steps, delay, n_sec, walks = ci[0], ci[1], ci[2], ci[3]
    if k == 0:
        for c in range(3):
            for s_ in range(n_sec):
                zi[c, s_, 0] = zi_unit[s_, 0] * y[c]
                zi[c, s_, 1] = zi_unit[s_, 1] * y[c]
            for d in range(delay):
                line[d, c] = y[c]
            y[c] = y[c] + bias[c]
        return
    n_in = n_sub if needs_steps else 1
    for c in range(3):
        rows[n_sub - 1, c] = y[c]
    for c in range(3):
        # the filter over this tick's samples, oldest first
        for d in range(delay):
            seq[d] = line[d, c]
        for r in range(n_in):
            x_n = rows[n_sub - n_in + r, c]
            for s_ in range(n_sec):
                y_n = sos[s_, 0] * x_n + zi[c, s_, 0]
                zi[c, s_, 0] = sos[s_, 1] * x_n - sos[s_, 4] * y_n + zi[c, s_, 1]
                zi[c, s_, 1] = sos[s_, 2] * x_n - sos[s_, 5] * y_n
                x_n = y_n
            seq[delay + r] = x_n
        # the delay line: the reading `delay` samples back; the line keeps the last `delay`
        y[c] = seq[delay + n_in - 1 - delay]
        for d in range(delay):
            line[d, c] = seq[n_in + d]
    if walks:
        for c in range(3):
            bias[c] = bias[c] + walk[c] * walk_eps[j, c]
    for c in range(3):
        y[c] = y[c] + bias[c]


@numba.njit(cache=True)
def noisy(y, eps, j, quantised, lsb, y_log):
    """Tick j's reading ``y`` (3,) or, with the ride-height preset, (6,) with its white
    noise, quantised (``lsb``, Table 3.1's three channels; a step of 0: not) and logged,
    in place, as ``loop.run_ticks`` takes it; False if it is not finite (the loop's test:
    the sum of the first three, then each further channel)."""
    m = y.shape[0]
    for c in range(m):
        y[c] = y[c] + eps[j, c]
        if quantised and c < lsb.shape[0] and lsb[c] > 0.0:  # sensors.quantise
            y[c] = np.rint(y[c] / lsb[c]) * lsb[c]
        y_log[j, c] = y[c]
    ok = np.isfinite(y[0] + y[1] + y[2])
    for c in range(3, m):
        ok = ok and np.isfinite(y[c])
    return ok


@numba.njit(cache=True)
def switching(y, x_hat, K1, law, K2, j, rows, k):
    """Tick k of :class:`linear_design.switching.GainSwitching` (kind 4,
    :class:`halfcar_mj.compiled.SwitchingLaw`): the SMA reading into the ring buffer, the
    window's dominant frequency from the controller's own analysis (called back when a
    window completes), the gain decided as ``GainSwitching._decide`` decides it (the
    same comparisons on the same floats), u = −K x̂ with the gain in use. Row j of
    ``rows``: the dominant frequency (NaN before the first window), the gain, t.
    A NaN from the analysis (it raised) is the command, which stops the kernel."""
    N = int(law[SW_N])
    n = int(law[SW_COUNT])
    law[SW_RING + n % N] = y[2]  # StreamingSpectrum.push: oldest at index n mod N
    n += 1
    law[SW_COUNT] = n
    t = k * law[2]
    if n >= N and (n - N) % int(law[SW_HOP]) == 0:
        f_new = call_tick(np.int64(law[3]), np.int64(law[1]), k)
        if not np.isfinite(f_new):
            return np.nan
        law[SW_DOM] = f_new
    f = law[SW_DOM]
    if f == f:  # a window has been analysed
        h = law[SW_HALF_H]
        if law[SW_WHICH] == 0.0:
            want = 1.0 if f >= law[SW_THR] + h else 0.0
        else:
            want = 0.0 if f < law[SW_THR] - h else 1.0
        if want != law[SW_WHICH] and t - law[SW_TSW] >= law[SW_DWELL] - 1e-9:
            law[SW_WHICH] = want
            law[SW_TSW] = t
    rows[j, 0] = f
    rows[j, 1] = law[SW_WHICH]
    rows[j, 2] = t
    if law[SW_WHICH] == 0.0:
        return -np.dot(K1, x_hat)
    return -np.dot(K2, x_hat)


@numba.njit(cache=True)
def preview_qp(x_hat, law, k):
    """Tick k of a preview MPC (kind 5, :class:`halfcar_mj.compiled.PreviewQPLaw`): the
    front road velocity from the estimate as ``PreviewMPC._command`` forms it, the QP's
    vectors (:func:`halfcar_mj.preview_qp.qp_vectors`) written into the controller's own
    arrays, whose addresses ``law`` holds, then its solve, called back (the command)."""
    N, m = int(law[QP_N]), int(law[QP_M])
    x0 = x_hat[0]
    v_front = 0.0
    if law[QP_HAS_PREV] != 0.0:
        v_front = (x0 - law[QP_X1_PREV]) / law[QP_DT] + x_hat[4]
    law[QP_HAS_PREV] = 1.0
    law[QP_X1_PREV] = x0
    n = x_hat.shape[0]
    qp_vectors(x_hat, v_front,
               numba.carray(_f64_at(np.int64(law[QP_FRONT])), (m,)),
               numba.carray(_i64_at(np.int64(law[QP_AT_J])), (N,)),
               numba.carray(_f64_at(np.int64(law[QP_AT_FRAC])), (N,)),
               numba.carray(_f64_at(np.int64(law[QP_AT_FRAC_RIGHT])), (N,)),
               numba.carray(_i64_at(np.int64(law[QP_AT_KIND])), (N,)),
               law[QP_PREVIEW] != 0.0,
               numba.carray(_f64_at(np.int64(law[QP_FX])), (N, n)),
               numba.carray(_f64_at(np.int64(law[QP_FW])), (N, N)),
               numba.carray(_f64_at(np.int64(law[QP_TX])), (2 * N, n)),
               numba.carray(_f64_at(np.int64(law[QP_TW])), (2 * N, N)),
               numba.carray(_f64_at(np.int64(law[QP_L0])), (3 * N,)),
               numba.carray(_f64_at(np.int64(law[QP_U0])), (3 * N,)),
               numba.carray(_f64_at(np.int64(law[QP_Q])), (N,)),
               numba.carray(_f64_at(np.int64(law[QP_L])), (3 * N,)),
               numba.carray(_f64_at(np.int64(law[QP_U])), (3 * N,)))
    return call_tick(np.int64(law[3]), np.int64(law[1]), k)


@numba.njit(cache=True)
def policy(x_hat, law):
    """A learned policy's command of the estimate (kind 6, :class:`halfcar_mj.compiled.PolicyLaw`):
    ``PolicyController``'s 2·F_max·clip(π(x̂ / scale), −1, 1) with its operations: each
    layer W h + b (``np.dot``: BLAS ``dgemv``, or ``ddot`` for one output, as NumPy's
    ``h @ W.T``), NumPy's own tanh loop between the layers."""
    n_layers = int(law[PL_LAYERS])
    h = x_hat / numba.carray(_f64_at(np.int64(law[PL_SCALE])), (8,))
    ptrs = np.empty(2, np.int64)
    dims = np.empty(1, np.int64)
    strides = np.full(2, 8, np.int64)
    for i in range(n_layers):
        at = PL_LAYER0 + 4 * i
        n_out, n_in = int(law[at]), int(law[at + 1])
        W = numba.carray(_f64_at(np.int64(law[at + 2])), (n_out, n_in))
        b = numba.carray(_f64_at(np.int64(law[at + 3])), (n_out,))
        if n_out == 1:
            # NumPy's vector-by-vector product: a sum from 0.0 of BLAS ddot (-0.0 becomes 0.0)
            z = np.empty(1)
            z[0] = (0.0 + np.dot(W[0], h)) + b[0]
        else:
            z = np.dot(W, h) + b
        if i < n_layers - 1:
            out = np.empty(n_out)
            ptrs[0], ptrs[1], dims[0] = z.ctypes.data, out.ctypes.data, n_out
            if call_strided(np.int64(law[PL_TANH_FN]), np.int64(law[PL_TANH_CTX]), ptrs.ctypes.data,
                            dims.ctypes.data, strides.ctypes.data, np.int64(law[PL_TANH_AUX])) != 0:
                return np.nan  # BAD_COMMAND; not expected of NumPy's float64 tanh
            h = out
        else:
            h = z
    a = h[0]
    # min(max(a, -1.0), 1.0) as Python takes it (NaN stays NaN)
    if a < -1.0:
        a = -1.0
    elif a > 1.0:
        a = 1.0
    return law[PL_ACTION] * a


@numba.njit(cache=True)
def policy_forces(law, xs):
    """:func:`policy` of each row of ``xs`` (n, 8): :class:`halfcar_mj.compiled.LawState`'s check."""
    out = np.empty(xs.shape[0])
    for r in range(xs.shape[0]):
        out[r] = policy(xs[r].copy(), law)
    return out


@numba.njit(cache=True)
def control(y, x, u_applied, x_hat, ek, has_filter, Ad, Bd1, C, D1, gains, K, law, Ka, j, xh_rows, surf_rows, k):
    """A controller's tick k: ``KalmanEstimator.step`` on the readings ``y`` (or the true
    state ``x``: no filter), then u = −K x̂ or the sliding-mode law (``law``; see
    :func:`block`), with the same ``dot`` calls in the same order as the Python classes.
    Writes row j of the estimates (and of the surface); returns (x̂, filter steps, u).
    Law kind 2: the controller's own tick, called in Python (``compiled.kernel_tick``);
    kind 3: the filter here, then the controller's own law of x̂ in Python; kind 4: the
    filter here, then gain switching (:func:`switching`, ``K`` and ``Ka`` its two gains);
    kind 5: the filter here, then a preview MPC's QP vectors (:func:`preview_qp`); kind 6:
    the filter here, then a learned policy (:func:`policy`)."""
    if law[0] != 2.0:
        if has_filter:
            if ek:
                xp = Ad.dot(x_hat) + Bd1 * u_applied
            else:
                xp = x_hat
            n_gain = gains.shape[0]
            Kk = gains[ek] if ek < n_gain else gains[n_gain - 1]
            x_hat = xp + Kk.dot((y - D1 * u_applied) - C.dot(xp))
            ek += 1
        else:
            x_hat = x.copy()
        xh_rows[j] = x_hat
    if law[0] == 2.0 or law[0] == 3.0:
        # The reading and the true state (kind 2) or the estimate (kind 3) into the law's
        # own slots, where kernel_tick hands them on as fresh arrays (the Python loop's).
        m = y.shape[0]
        law[LAW_M] = m
        for c in range(m):
            law[LAW_Y + c] = y[c]
        xs = x if law[0] == 2.0 else x_hat
        for c in range(8):
            law[LAW_X + c] = xs[c]
        u = call_tick(np.int64(law[3]), np.int64(law[1]), k)
        return x_hat, ek, u
    if law[0] == 4.0:
        return x_hat, ek, switching(y, x_hat, K, law, Ka, j, surf_rows, k)
    if law[0] == 5.0:
        return x_hat, ek, preview_qp(x_hat, law, k)
    if law[0] == 6.0:
        return x_hat, ek, policy(x_hat, law)
    if law[0] == 0.0:
        u = -np.dot(K, x_hat)
    else:  # smc.reaching_law: K holds K_a A here
        S = np.dot(Ka, x_hat)
        surf_rows[j, 0] = S
        phi = law[3]
        if phi == 0.0:
            psi = np.sign(S)
        else:
            psi = S / phi
            if psi < -1.0:
                psi = -1.0
            elif psi > 1.0:
                psi = 1.0
        u = -(np.dot(K, x_hat) + law[2] * psi) / law[1]
    return x_hat, ek, u


@numba.njit(cache=True)
def reading_and_command(y, x, eps, j, k, quantised, lsb, y_log, active, u_applied, x_hat, ek, has_filter, Ad, Bd1,
                        C, D1, gains, K, law, Ka, xh_rows, surf_rows, u_log, flim, u_out, where):
    """Tick k (row j of its block): the reading (:func:`noisy`), then, with a controller,
    its command (:func:`control`), logged and split between the motors, each clipped to
    ±``flim``. Returns (status, x̂, filter steps, applied force): status 0, or
    ``BAD_READING`` / ``BAD_COMMAND`` with the tick in ``where[0]`` (and the command in
    ``u_out[1]``)."""
    if not noisy(y, eps, j, quantised, lsb, y_log):
        where[0] = k
        return 2, x_hat, ek, u_applied
    if not active:
        return 0, x_hat, ek, u_applied
    x_hat, ek, u = control(y, x, u_applied, x_hat, ek, has_filter, Ad, Bd1, C, D1, gains, K, law, Ka, j, xh_rows,
                           surf_rows, k)
    u_log[j] = u
    if not np.isfinite(u):
        where[0] = k
        u_out[1] = u
        return 3, x_hat, ek, u_applied
    return 0, x_hat, ek, 2 * min(max(u / 2, -flim), flim)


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
    (:class:`halfcar_mj.compiled.LawState`, called through :func:`call_tick`); kind 4 is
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
    seq = np.empty(ci[1] + n_sub)  # the sensor chain's scratch (chain_reading)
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
            chain_reading(y, k, ci, sos, zi_unit, zi, line, bias, walk, walk_eps, j, rows, n_sub, seq)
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


@numba.njit(cache=True)
def linear_block(Phi, gam, Cy, Dy, xu, r, eps, k0, nb, n, flim, bound, active, K, has_filter, Ad, Bd1, C, D1,
                 gains, est, u_out, law, Ka, lsb, quantised, y_log, u_log, X_rows, u_rows, xh_rows, surf_rows, where):
    """Ticks k0 … k0 + nb − 1 of a linear-engine run (``linear_design.engine``): its
    sampled plant's ``sample/act/advance`` and the controller's tick of
    :func:`halfcar_mj.loop.run_ticks`, in their order and with the same operations.

    Between ticks x ← Φ x + Γ u_held + r_j; the readings are y = C_y x + D_y u_held.
    ``xu`` (9,): the plant's state x and its held force, carried from block to block
    (as ``est`` and ``u_out[0]`` carry the controller's; the other arguments as in
    :func:`block`). ``bound`` [m]: the divergence bound on x1 … x4, tested when a tick's
    state is sampled (``_SampledPlant.sample``). Returns ``OK``; ``DIVERGED`` with the
    tick in ``where[0]`` and that tick's state in ``xu[:8]``; or ``BAD_READING`` /
    ``BAD_COMMAND`` with the tick in ``where[0]`` (and the command in ``u_out[1]``).
    """
    x = xu[:8].copy()
    u_held = xu[8]
    x_hat = est[:8].copy()
    ek = int(est[8])
    u_applied = u_out[0]
    for j in range(nb):
        k = k0 + j
        if abs(x[0]) > bound or abs(x[1]) > bound or abs(x[2]) > bound or abs(x[3]) > bound:
            xu[:8] = x
            where[0] = k
            return 4
        y = Cy.dot(x) + Dy * u_held
        status, x_hat, ek, u_applied = reading_and_command(
            y, x, eps, j, k, quantised, lsb, y_log, active, u_applied, x_hat, ek, has_filter, Ad, Bd1, C, D1, gains,
            K, law, Ka, xh_rows, surf_rows, u_log, flim, u_out, where)
        if status:
            return status
        if active:
            u_held = u_applied
        X_rows[j] = x
        u_rows[j] = u_held
        if k < n - 1:
            x = Phi.dot(x) + gam * u_held + r[j]
    xu[:8] = x
    xu[8] = u_held
    est[:8] = x_hat
    est[8] = ek
    u_out[0] = u_applied
    return 0
