"""The compiled closed loop of the MuJoCo car (imported on first use: it loads Numba).

A block of ticks of :func:`halfcar_mj.loop.run_ticks`: MuJoCo's C functions, from the
shared library the bindings are linked to, on the bindings' own ``mjModel``/``mjData``,
and the tick of :mod:`halfcar_mj.tick_kernel`.
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import NamedTuple

import mujoco
import numba
import numpy as np
from llvmlite import binding
from numba import types
from numba.experimental import structref

from halfcar_mj.compiled import OK, WARNED
from halfcar_mj.jit import compiled
from halfcar_mj.model import StateMap, state_rows
from halfcar_mj.tick_kernel import chain_reading, command, put, reading

_state_rows = compiled(state_rows)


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


@numba.njit(cache=True, inline="always")
def integrate(code, mp, dp):
    """The step after an up-to-date forward pass (``compiled.integrator_code``)."""
    if code == 0:
        euler(mp, dp)
    elif code == 1:
        implicit(mp, dp)
    else:
        step(mp, dp)


class Car(NamedTuple):
    """The MuJoCo car of a run as the kernel drives it: the bindings' ``mjModel``/``mjData``
    (their addresses) and their arrays, where the car's elements are, and its coupling."""

    mp: int
    dp: int
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc: np.ndarray
    sens: np.ndarray
    warn: np.ndarray  #: mjData's warning counters
    state_map: StateMap
    tire_f: int
    tire_r: int
    act_l: int
    act_r: int
    envelope_cmd: np.ndarray  #: the motor envelope's actuators that take the pair's command
    thesis: bool  #: the thesis coupling's heave force M_s·V_x·θ̇
    heave_force: float  #: [N per rad/s] M_s·V_x
    integrator: int  #: ``sim.integrator_code``
    n_sub: int  #: physics steps per tick
    n: int  #: the run's ticks
    steps: np.ndarray  #: (1,) int64 physics steps taken


class Chain(NamedTuple):
    """The imperfect sensor chain (:func:`halfcar_mj.sensors.chain_step`; ``on`` False: none)."""

    on: bool
    needs_steps: bool
    walks: bool
    sos: np.ndarray
    zi_unit: np.ndarray
    zi: np.ndarray
    line: np.ndarray
    bias: np.ndarray
    walk: np.ndarray
    walk_eps: np.ndarray  #: (nb, 3) the block's walk steps
    rows: np.ndarray  #: (n_sub, 3) the true readings of the period's steps


class Log(NamedTuple):
    """A block's rows: commands, estimates, law values and MuJoCo's state at the ticks."""

    u_cmd: np.ndarray
    x_hat: np.ndarray
    law: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    sens: np.ndarray


@numba.njit(cache=True, inline="always")
def road_and_coupling(car, feed, i):
    """Before a physics step: the tires' road feed of step i and, with the thesis coupling,
    the heave force M_s·V_x·θ̇ (``sim._Plant``)."""
    car.ctrl[car.tire_f] = feed[i, 0]
    car.ctrl[car.tire_r] = feed[i, 1]
    if car.thesis:
        car.qfrc[car.state_map.heave] = car.heave_force * car.qvel[car.state_map.pitch]


@numba.njit(cache=True, inline="always")
def sample(car, chain, ctl, rd, log, feed, z0, k0, j, xs, ys, where):
    """Tick k0 + j up to its command (``sim._Plant.sample``, the sensors, the reading and
    its estimate): the tick's true state into ``xs`` (1, 8), its reading into ``ys``
    (1, m). Returns OK, WARNED (``where[0]``: the step, from t = where[0]·dt) or BAD_READING."""
    k, warn = k0 + j, car.warn
    w0 = warn.sum()
    road_and_coupling(car, feed, car.steps[0] - k0 * car.n_sub)
    forward(car.mp, car.dp)
    if warn.sum() != w0:
        where[0] = car.steps[0]
        return WARNED
    _state_rows(car.state_map, car.qpos.reshape((1, car.qpos.shape[0])), car.qvel.reshape((1, car.qvel.shape[0])),
                car.sens.reshape((1, car.sens.shape[0])), z0[j:j + 1], xs, ys)
    if chain.on:
        chain_reading(ys[0], k, chain, j, car.n_sub)
    return reading(ctl, ys[0], xs[0], rd, j, k, log, where)


@numba.njit(cache=True, inline="always")
def act(car, chain, ctl, log, feed, z0, k0, j, xs, ys, where):
    """Tick k0 + j from its command on (``sim._Plant.act/advance``): the motors, the tick's
    log and the period's physics steps. Returns OK, WARNED or BAD_COMMAND."""
    k, warn, mp, dp, n_sub = k0 + j, car.warn, car.mp, car.dp, car.n_sub
    w0 = warn.sum()
    status = command(ctl, ys[0], xs[0], j, k, log, where)
    if status:
        return status
    if ctl.active:
        # the motors hold the new force from t_k on; the tick's log with it
        f_half = 0.5 * ctl.carried.u_applied[0]
        ctrl = car.ctrl
        if f_half != ctrl[car.act_l] or f_half != ctrl[car.act_r]:
            ctrl[car.act_l] = f_half
            ctrl[car.act_r] = f_half
            for e in car.envelope_cmd:
                ctrl[e] = 2.0 * f_half
            forward_skip(mp, dp, SKIP_VEL, 0)
    put(log.qpos[j], car.qpos)
    put(log.qvel[j], car.qvel)
    put(log.sens[j], car.sens)
    if k < car.n - 1:
        # integrate the step sampled, then the period's other steps
        steps = car.steps[0]
        integrate(car.integrator, mp, dp)
        steps += 1
        car.steps[0] = steps
        if warn.sum() != w0:
            where[0] = steps - 1  # the step the warning arose in (it began there)
            return WARNED
        q1, v1 = car.qpos.reshape((1, car.qpos.shape[0])), car.qvel.reshape((1, car.qvel.shape[0]))
        s1 = car.sens.reshape((1, car.sens.shape[0]))
        for r in range(n_sub - 1):
            road_and_coupling(car, feed, steps - k0 * n_sub)
            step(mp, dp)
            steps += 1
            car.steps[0] = steps
            if warn.sum() != w0:
                where[0] = steps - 1
                return WARNED
            if chain.on:  # the sensors see the steps between ticks (their true readings)
                _state_rows(car.state_map, q1, v1, s1, z0[j:j + 1], xs, ys)
                for i in range(3):
                    chain.rows[r, i] = ys[0, i]
    return OK


@numba.njit(cache=True)
def block(car, chain, ctl, rd, log, feed, z0, k0, nb, where):
    """Ticks k0 … k0 + nb − 1 of a run: ``sim._Plant.sample/act/advance``, the sensors
    and the controller's tick (:func:`sample`, :func:`act`) of
    :func:`halfcar_mj.loop.run_ticks`, in their order.

    Returns OK (``car.steps``: the step count after the block), WARNED (``where[0]``: the
    step the warning arose in, from t = where[0]·dt: the forward pass of the current
    state, or the step just taken), BAD_READING or BAD_COMMAND (``where[0]``: the tick).
    ``ctl.carried``, ``car.steps`` and the chain's arrays carry the run's state from
    block to block; ``log`` and ``rd.log`` receive the block's rows.
    """
    xs, ys = np.empty((1, 8)), np.empty((1, rd.eps.shape[1]))  # a tick's state and its true readings
    for j in range(nb):
        status = sample(car, chain, ctl, rd, log, feed, z0, k0, j, xs, ys, where)
        if status == OK:
            status = act(car, chain, ctl, log, feed, z0, k0, j, xs, ys, where)
        if status:
            return status
    return OK


# ---------------------------------------------------------------- a tick at a time
# A Stepper's arrays as one struct: a call then unboxes one reference, not the ~60
# arrays of the block's arguments (whose unboxing costs more than the tick's own work).

@structref.register
class _TicksType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Ticks(structref.StructRefProxy):
    """The arguments of :func:`block` for one block, held for :func:`sample_at` and
    :func:`act_at` (made by :func:`ticks`)."""


structref.define_proxy(Ticks, _TicksType, ["car", "chain", "ctl", "rd", "log", "feed", "z0", "k0", "xs", "ys",
                                           "where"])


@numba.njit(cache=True)
def ticks(car, chain, ctl, rd, log, feed, z0, k0, xs, ys, where):
    """The :class:`Ticks` of a block from tick k0 (``xs``, ``ys``: (1, 8), (1, m), the
    current tick's true state and reading)."""
    return Ticks(car, chain, ctl, rd, log, feed, z0, k0, xs, ys, where)


@numba.njit(cache=True)
def sample_at(t, j):
    """:func:`sample` of row j of the block."""
    return sample(t.car, t.chain, t.ctl, t.rd, t.log, t.feed, t.z0, t.k0, j, t.xs, t.ys, t.where)


@numba.njit(cache=True)
def act_at(t, j, u, then_sample):
    """:func:`act` of row j of the block with the command ``u`` [N] (an ACTION law's),
    then, with ``then_sample``, :func:`sample` of row j + 1."""
    t.ctl.law[0].action = u
    status = act(t.car, t.chain, t.ctl, t.log, t.feed, t.z0, t.k0, j, t.xs, t.ys, t.where)
    if status == OK and then_sample:
        status = sample_at(t, j + 1)
    return status


@numba.njit(cache=True, parallel=True, nogil=True)
def act_all(ts, j, u, then_sample, status):
    """:func:`act_at` of row j of each run of ``ts`` (a typed list of :class:`Ticks`) with its
    command ``u[b]``, the runs in parallel (each its own ``mjData``); ``status[b]`` its status."""
    for b in numba.prange(len(ts)):
        i = np.int64(b)  # (prange counts in uint64; the list takes int64)
        status[i] = act_at(ts[i], j, u[i], then_sample)


@numba.njit(cache=True)
def rows(ts, j, x, y, x_hat, sens):
    """Each run's current true state, reading and estimate into row b of ``x``, ``y`` and
    ``x_hat``, and its log's sensor data of row j into ``sens``."""
    for b in range(len(ts)):
        t = ts[b]
        put(x[b], t.xs[0])
        put(y[b], t.ys[0])
        put(x_hat[b], t.ctl.carried.x_hat)
        put(sens[b], t.log.sens[j])


def set_threads(n: int) -> None:
    """Run :func:`act_all` in ``n`` threads (at most Numba's, at least one)."""
    n = max(1, min(int(n), numba.config.NUMBA_NUM_THREADS))
    if numba.get_num_threads() != n:
        numba.set_num_threads(n)
