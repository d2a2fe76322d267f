"""The compiled tick shared by both engines' closed loops (imported on first use: it loads Numba).

The readings' noise, the controller's tick (its filter and law, :mod:`halfcar_mj.laws`'
steps compiled once through :func:`halfcar_mj.jit.compiled`, or a Python law called back
through :data:`halfcar_mj.compiled.KERNEL_TICK`) and the linear engine's block of ticks.
MuJoCo's car block (:mod:`halfcar_mj.car_kernel`) calls the same tick. Nothing here
imports MuJoCo. At module level so that Numba caches the machine code between processes.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from halfcar_mj import laws
from halfcar_mj.compiled import (LAW_M, LAW_X, LAW_Y, PL_ACTION, PL_LAYER0, PL_LAYERS, PL_SCALE, QP_AT_FRAC,
                                  QP_AT_FRAC_RIGHT, QP_AT_J, QP_AT_KIND, QP_DT, QP_FRONT, QP_FW, QP_FX, QP_HAS_PREV,
                                  QP_L, QP_L0, QP_M, QP_N, QP_PREVIEW, QP_Q, QP_TW, QP_TX, QP_U, QP_U0, QP_X1_PREV,
                                  SW_COUNT, SW_DOM, SW_DWELL, SW_HALF_H, SW_HOP, SW_N, SW_RING, SW_THR, SW_TSW,
                                  SW_WHICH)
from halfcar_mj.jit import compiled
from halfcar_mj.sensors import chain_start, chain_step

# The laws' steps, one dispatcher each (the controllers' Python ticks call the same ones).
_kalman_update = compiled(laws.kalman_update)
_sliding_command = compiled(laws.sliding_command)
_switch_choice = compiled(laws.switch_choice)
_qp_vectors = compiled(laws.qp_vectors)
_mlp_layer = compiled(laws.mlp_layer)
_clipped_action = compiled(laws.clipped_action)
_chain_start = compiled(chain_start)
_chain_step = compiled(chain_step)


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
def chain_reading(y, k, chain, sos, zi_unit, zi, line, bias, walk, walk_eps, j, rows, n_sub):
    """The sensor chain's reading of tick k from its true reading ``y`` (3,), in place:
    :func:`halfcar_mj.sensors.chain_start` at k = 0, :func:`halfcar_mj.sensors.chain_step`
    after, over this tick's sample or (``chain[0]``: needs_steps) the samples of the
    period, whose last row (this tick's) is written here. ``chain[3]``: the bias walks."""
    if k == 0:
        _chain_start(y, zi_unit, zi, line, bias)
        return
    for c in range(3):
        rows[n_sub - 1, c] = y[c]
    samples = rows if chain[0] else rows[n_sub - 1:]
    _chain_step(samples, sos, zi, line, bias, walk, walk_eps[j], chain[3] != 0, y)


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
    window completes), the gain chosen by :func:`halfcar_mj.laws.switch_choice` (as
    ``GainSwitching._decide`` chooses it), u = −K x̂ with the gain in use. Row j of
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
        which, t_switch = _switch_choice(int(law[SW_WHICH]), f, t, law[SW_TSW], law[SW_THR], law[SW_HALF_H],
                                         law[SW_DWELL])
        law[SW_WHICH] = which
        law[SW_TSW] = t_switch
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
    vectors (:func:`halfcar_mj.laws.qp_vectors`) written into the controller's own
    arrays, whose addresses ``law`` holds, then its solve, called back (the command)."""
    N, m = int(law[QP_N]), int(law[QP_M])
    x0 = x_hat[0]
    v_front = 0.0
    if law[QP_HAS_PREV] != 0.0:
        v_front = (x0 - law[QP_X1_PREV]) / law[QP_DT] + x_hat[4]
    law[QP_HAS_PREV] = 1.0
    law[QP_X1_PREV] = x0
    n = x_hat.shape[0]
    _qp_vectors(x_hat, v_front,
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
    """A learned policy's command of the estimate (kind 6, :class:`halfcar_mj.laws.PolicyLaw`):
    ``PolicyController``'s 2·F_max·clip(π(x̂ / scale), −1, 1), each layer
    :func:`halfcar_mj.laws.mlp_layer`, the output :func:`halfcar_mj.laws.clipped_action`."""
    n_layers = int(law[PL_LAYERS])
    h = x_hat / numba.carray(_f64_at(np.int64(law[PL_SCALE])), (8,))
    for i in range(n_layers):
        at = PL_LAYER0 + 4 * i
        n_out, n_in = int(law[at]), int(law[at + 1])
        W = numba.carray(_f64_at(np.int64(law[at + 2])), (n_out, n_in))
        b = numba.carray(_f64_at(np.int64(law[at + 3])), (n_out,))
        h = _mlp_layer(W, b, h, 1 if i < n_layers - 1 else 0)
    return _clipped_action(h[0], law[PL_ACTION])


@numba.njit(cache=True)
def control(y, x, u_applied, x_hat, ek, has_filter, Ad, Bd1, C, D1, gains, K, law, Ka, j, xh_rows, surf_rows, k):
    """A controller's tick k: the Kalman update (:func:`halfcar_mj.laws.kalman_update`) of
    the readings ``y`` (or the true state ``x``: no filter), then u = −K x̂ or the
    sliding-mode law (:func:`halfcar_mj.laws.sliding_command`; ``law``, see :func:`block`).
    Writes row j of the estimates (and of the surface); returns (x̂, filter steps, u).
    Law kind 2: the controller's own tick, called in Python (``compiled.kernel_tick``);
    kind 3: the filter here, then the controller's own law of x̂ in Python; kind 4: the
    filter here, then gain switching (:func:`switching`, ``K`` and ``Ka`` its two gains);
    kind 5: the filter here, then a preview MPC's QP vectors (:func:`preview_qp`); kind 6:
    the filter here, then a learned policy (:func:`policy`)."""
    if law[0] != 2.0:
        if has_filter:
            n_gain = gains.shape[0]
            x_hat = _kalman_update(Ad, Bd1, C, D1, gains[ek] if ek < n_gain else gains[n_gain - 1], x_hat, y,
                                   u_applied, ek > 0)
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
    else:  # the sliding-mode law: K holds K_a A here
        u, S = _sliding_command(Ka, K, law[1], law[2], law[3], x_hat)
        surf_rows[j, 0] = S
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
