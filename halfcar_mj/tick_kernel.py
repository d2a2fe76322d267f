"""The compiled tick both engines' closed loops share (imported on first use: it loads Numba).

A tick: the reading's noise, the estimate and the law by its kind (:func:`law_command`,
the steps of :mod:`halfcar_mj.laws`, or a Python function called back through
:data:`halfcar_mj.compiled.KERNEL_TICK`); the linear engine's :func:`linear_block` and
MuJoCo's :mod:`halfcar_mj.car_kernel` run it. Nothing here imports MuJoCo.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from halfcar_mj import compiled as c
from halfcar_mj import laws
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
_sampled_reading = compiled(laws.sampled_reading)
_sampled_step = compiled(laws.sampled_step)

OK, BAD_READING, BAD_COMMAND, DIVERGED = c.OK, c.BAD_READING, c.BAD_COMMAND, c.DIVERGED


@intrinsic
def _call_address(typingctx, address, i, k):
    """``double f(int64 i, int64 k)`` at ``address``: an argument, not a constant of the
    machine code, so Numba still caches the kernels."""
    sig = types.float64(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.IntType(64), ir.IntType(64)])
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [args[1], args[2]])

    return sig, codegen


@numba.njit(cache=True, inline="always")
def put(dst, src):
    """dst[:] = src for 1-D arrays, element by element (a slice assignment compiles its
    shape check's error message: a quarter of the kernels' compile time)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@numba.njit(cache=True)
def kalman_rows(Ad, Bd1, C, D1, K, X, Y, U, predict, out):
    """:func:`halfcar_mj.laws.kalman_update` of each of B runs sharing one gain: row b of
    ``out`` from ``X[b]``, ``Y[b]`` and ``U[b]`` (a batch, one compiled call a tick)."""
    for b in range(X.shape[0]):
        put(out[b], _kalman_update(Ad, Bd1, C, D1, K, X[b], Y[b], U[b], predict))


@numba.njit(cache=True, inline="always")
def call(law, k):
    """Tick k's value of the Python function the law calls back (NaN: it raised)."""
    return _call_address(np.int64(law.cb_address), np.int64(law.cb_id), np.int64(k))


@numba.njit(cache=True, inline="always")
def chain_reading(y, k, chain, j, n_sub):
    """The sensor chain's reading of tick k from its true reading ``y`` (3,), in place:
    ``sensors.chain_start`` at k = 0, then ``chain_step`` over the period's samples."""
    if k == 0:
        _chain_start(y, chain.zi_unit, chain.zi, chain.line, chain.bias)
        return
    for i in range(3):
        chain.rows[n_sub - 1, i] = y[i]
    samples = chain.rows if chain.needs_steps else chain.rows[n_sub - 1:]
    _chain_step(samples, chain.sos, chain.zi, chain.line, chain.bias, chain.walk, chain.walk_eps[j], chain.walks, y)


@numba.njit(cache=True, inline="always")
def noisy(y, rd, j):
    """Tick j's reading ``y`` (3,) or (6,) with its white noise, quantised and logged, in
    place, as ``loop.run_ticks`` takes it; False if it is not finite (the loop's test)."""
    m = y.shape[0]
    for i in range(m):
        y[i] = y[i] + rd.eps[j, i]
        if rd.quantised and i < rd.lsb.shape[0] and rd.lsb[i] > 0.0:  # sensors.quantise
            y[i] = np.rint(y[i] / rd.lsb[i]) * rd.lsb[i]
        rd.log[j, i] = y[i]
    ok = np.isfinite(y[0] + y[1] + y[2])
    for i in range(3, m):
        ok = ok and np.isfinite(y[i])
    return ok


@numba.njit(cache=True, inline="always")
def estimate(f, cr, y, x, j, x_log):
    """The estimate x̂ of tick j, into ``cr.x_hat`` and the log: the Kalman update of the
    reading ``y`` fed the last applied force (``f``, ``cr``: the filter and carried state),
    or the true state ``x``."""
    if f.on:
        s = cr.steps[0]
        g = f.gains.shape[0]
        put(cr.x_hat, _kalman_update(f.Ad, f.Bd1, f.C, f.D1, f.gains[s] if s < g else f.gains[g - 1], cr.x_hat, y,
                                     cr.u_applied[0], s > 0))
        cr.steps[0] = s + 1
    else:
        put(cr.x_hat, x)
    put(x_log[j], cr.x_hat)


@numba.njit(cache=True, inline="always")
def switching(law, ring, y, x_hat, j, k, law_log):
    """Gain switching's tick: the SMA reading into the ring (oldest at index n mod N), a
    complete window's dominant frequency called back, the gain chosen
    (:func:`halfcar_mj.laws.switch_choice`), u = −K x̂; row j of the log: f, gain, t."""
    N = ring.shape[0]
    n = law.n
    ring[n % N] = y[2]
    n += 1
    law.n = n
    t = k * law.period_s
    if n >= N and (n - N) % law.hop == 0:
        f_new = call(law, k)
        if not np.isfinite(f_new):
            return np.nan
        law.dominant = f_new
    f = law.dominant
    if f == f:  # a window has been analysed
        which, t_switch = _switch_choice(law.which, f, t, law.t_switch, law.threshold_hz, law.half_hysteresis_hz,
                                         law.dwell_s)
        law.which = which
        law.t_switch = t_switch
    law_log[j, 0] = f
    law_log[j, 1] = law.which
    law_log[j, 2] = t
    return -np.dot(law.K1 if law.which == 0 else law.K2, x_hat)


@numba.njit(cache=True, inline="always")
def preview_qp(law, a, x_hat, k):
    """A preview MPC's tick: the front road velocity from the estimate (ż0f ≈ Δx̂1/Δt + x̂5),
    the QP's vectors in the controller's own arrays ``a``, its solve called back."""
    v_front = 0.0
    if law.has_x1_prev:
        v_front = (x_hat[0] - law.x1_prev) / law.dt + x_hat[4]
    law.has_x1_prev = 1
    law.x1_prev = x_hat[0]
    _qp_vectors(x_hat, v_front, a.front, a.at_j, a.at_frac, a.at_frac_right, a.at_kind, law.preview != 0, a.fx,
                a.fw, a.tx, a.tw, a.l0, a.u0, a.q, a.l, a.u)
    return call(law, k)


@numba.njit(cache=True, inline="always")
def policy(law, a, x_hat):
    """A tanh network of the estimate: each layer :func:`halfcar_mj.laws.mlp_layer` of its
    matrix and bias in ``a.params``, the output :func:`halfcar_mj.laws.clipped_action`."""
    h = x_hat / law.scale
    last = a.sizes.shape[0] - 1
    o = 0
    for i in range(last + 1):
        n_out, n_in = a.sizes[i, 0], a.sizes[i, 1]
        W = a.params[o:o + n_out * n_in].reshape((n_out, n_in))
        o += n_out * n_in
        b = a.params[o:o + n_out]
        o += n_out
        h = _mlp_layer(W, b, h, 1 if i < last else 0)
    return _clipped_action(h[0], law.action_scale)


@numba.njit(cache=True, inline="always")
def law_command(ctl, y, x, j, k, law_log):
    """Tick k's command [N] of the controller's law (row j of the block's logs), by its kind:
    of the reading ``y`` and the true state ``x``, or of the estimate :func:`reading` made."""
    law, a = ctl.law[0], ctl.arrays
    kind = law.kind
    xs = x if kind == c.PYTHON and law.of_estimate == 0 else ctl.carried.x_hat
    if kind == c.ACTION:
        return law.action
    if kind == c.GAIN:
        return -np.dot(law.K, xs)
    if kind == c.SLIDING:
        u, S = _sliding_command(law.Ka, law.KaA, law.KaB, law.eta, law.phi, xs)
        law_log[j, 0] = S
        return u
    if kind == c.SWITCHING:
        return switching(law, a.ring, y, xs, j, k, law_log)
    if kind == c.PREVIEW_QP:
        return preview_qp(law, a, xs, k)
    if kind == c.POLICY:
        return policy(law, a, xs)
    # PYTHON: the reading and the state or estimate into the record's slots, where
    # kernel_tick hands them on as fresh arrays
    m = y.shape[0]
    law.cb_m = m
    for i in range(m):
        law.cb_y[i] = y[i]
    for i in range(8):
        law.cb_x[i] = xs[i]
    return call(law, k)


@numba.njit(cache=True, inline="always")
def reading(ctl, y, x, rd, j, k, log, where):
    """Tick k's reading (row j of its block), and the estimate of it where the law takes
    one. Returns OK, or BAD_READING with the tick in ``where[0]``."""
    if not noisy(y, rd, j):
        where[0] = k
        return BAD_READING
    if ctl.active:
        law = ctl.law[0]
        if law.kind != c.PYTHON or law.of_estimate != 0:
            estimate(ctl.filter, ctl.carried, y, x, j, log.x_hat)
    return OK


@numba.njit(cache=True, inline="always")
def command(ctl, y, x, j, k, log, where):
    """Tick k's command after its :func:`reading`: logged, split between the motors and each
    clipped to ±``force_limit``. Returns OK, or BAD_COMMAND with the tick in ``where[0]``
    (and the command in ``ctl.carried.bad``)."""
    if not ctl.active:
        return OK
    u = law_command(ctl, y, x, j, k, log.law)
    log.u_cmd[j] = u
    if not np.isfinite(u):
        where[0] = k
        ctl.carried.bad[0] = u
        return BAD_COMMAND
    flim = ctl.force_limit
    ctl.carried.u_applied[0] = 2 * min(max(u / 2, -flim), flim)
    return OK


class LinearPlant(NamedTuple):
    """The linear engine's sampled plant (``linear_design.engine``): x ← Φ x + Γ u + r_k,
    y = C_y x + D_y u."""

    Phi: np.ndarray
    gam: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray
    bound: float  #: [m] the divergence bound on x1 … x4
    xu: np.ndarray  #: (9,) the state and the held force, carried from block to block


class LinearLog(NamedTuple):
    """A block's rows: commands, estimates, law values, states and held forces."""

    u_cmd: np.ndarray
    x_hat: np.ndarray
    law: np.ndarray
    X: np.ndarray
    u: np.ndarray


@numba.njit(cache=True)
def linear_block(plant, ctl, rd, log, r, k0, nb, n, where):
    """Ticks k0 … k0 + nb − 1 of a linear-engine run: ``linear_design.engine``'s sampled
    plant and the tick of :func:`halfcar_mj.loop.run_ticks`, in their order and with the
    same operations. Returns OK; DIVERGED (x1 … x4 beyond ``plant.bound``) with the tick in
    ``where[0]`` and its state in ``plant.xu[:8]``; or BAD_READING / BAD_COMMAND."""
    xu = plant.xu
    x = xu[:8].copy()
    u_held = xu[8]
    b = plant.bound
    for j in range(nb):
        k = k0 + j
        if abs(x[0]) > b or abs(x[1]) > b or abs(x[2]) > b or abs(x[3]) > b:
            put(xu, x)
            where[0] = k
            return DIVERGED
        y = _sampled_reading(plant.Cy, plant.Dy, x, u_held)
        status = reading(ctl, y, x, rd, j, k, log, where)
        if status == OK:
            status = command(ctl, y, x, j, k, log, where)
        if status:
            return status
        if ctl.active:
            u_held = ctl.carried.u_applied[0]
        put(log.X[j], x)
        log.u[j] = u_held
        if k < n - 1:
            x = _sampled_step(plant.Phi, plant.gam, x, u_held, r[j])
    put(xu, x)
    xu[8] = u_held
    return OK
