"""The controller as the compiled closed loop runs it, and the loop's entry points.

A controller describes its law (``compiled_law()``, :mod:`halfcar_mj.laws`): state
feedback, sliding mode, gain switching, a preview MPC, a learned policy of the estimate,
or any other law through its own Python ``tick``. :func:`plan` chooses the law and
:class:`LawState` lays it out for the kernels (:mod:`halfcar_mj.tick_kernel`, shared by
the linear engine and MuJoCo's :mod:`halfcar_mj.car_kernel`) and carries its state from
block to block. A Python law is called back through one C callback (:func:`kernel_tick`):
a controller's own tick, a law of the kernel's estimate, gain switching's spectrum of a
complete window, an MPC's QP solve. The kernel stops at the first MuJoCo warning,
non-finite reading or command and reports where, so the caller raises the Python loop's
one-line error. Without Numba :func:`available` is False and runs take the Python loop
(same numbers, slower), said once in a ``RuntimeWarning``. Nothing here imports MuJoCo.
"""

from __future__ import annotations

import ctypes
import dataclasses
import itertools
import math
from typing import Callable

import numpy as np

from halfcar_mj import jit
from halfcar_mj.errors import SimulationError, oneline
from halfcar_mj.laws import FeedbackLaw, PolicyLaw, PreviewQPLaw, SwitchingLaw
from halfcar_mj.loop import bad_command, bad_reading, command_value, controller_name

__all__ = ["LawState", "plan", "available", "run_linear_block", "KERNEL_TICK", "OK", "WARNED", "BAD_READING",
           "BAD_COMMAND", "DIVERGED"]

#: Status codes of :func:`run_block` and :func:`run_linear_block` (``DIVERGED``: the
#: linear kernel's state beyond the divergence bound, :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`).
OK, WARNED, BAD_READING, BAD_COMMAND, DIVERGED = 0, 1, 2, 3, 4


#: The Python ticks the kernel calls (:func:`kernel_tick`), by the id a LawState gave
#: them: (tick, period [s], the law's array, whether the tick takes the reading and state
#: from the law's slots, the controller's name for a bad command's error or None).
_TICKS: dict[int, tuple[Callable, float, np.ndarray, bool, str | None]] = {}
_TICK_IDS = itertools.count(1)
#: What a Python tick raised, by its id: :meth:`LawState.failure` raises it.
_RAISED: dict[int, BaseException] = {}
#: Where a kind-2 or kind-3 law array (:class:`LawState`) holds, for :func:`kernel_tick`,
#: the number of readings m, the tick's reading (m of up to six slots) and the state or
#: estimate (8), written by the kernel.
LAW_M, LAW_Y, LAW_X = 4, 5, 11
LAW_SIZE = LAW_X + 8
#: A switching law's array (kind 4, :class:`SwitchingLaw`) after LAW_SIZE: the window
#: N, the hop, the threshold, half the hysteresis, the dwell, the gain in use, the time
#: of the last switch, the samples taken, the dominant frequency (NaN before the first
#: window), then the ring buffer (N).
SW_N, SW_HOP, SW_THR, SW_HALF_H, SW_DWELL, SW_WHICH, SW_TSW, SW_COUNT, SW_DOM = range(LAW_SIZE, LAW_SIZE + 9)
SW_RING = LAW_SIZE + 9
#: A preview QP law's array (kind 5, :class:`PreviewQPLaw`) after LAW_SIZE: the tick, a
#: previous x1 (1) or none yet (0), that x1, preview on (1) or off, the horizon N, the
#: history's length m, then the addresses of the law's arrays in :data:`QP_ARRAYS`' order
#: (shapes: front (m,), fx (N, 8), fw (N, N), tx (2N, 8), tw (2N, N), l0, u0, l, u (3N,),
#: q and the four interpolation arrays (N,)).
QP_ARRAYS = ("front", "fx", "fw", "tx", "tw", "l0", "u0", "q", "l", "u", "at_frac", "at_frac_right", "at_j", "at_kind")
QP_DT, QP_HAS_PREV, QP_X1_PREV, QP_PREVIEW, QP_N, QP_M = range(LAW_SIZE, LAW_SIZE + 6)
QP_ADDR = LAW_SIZE + 6
(QP_FRONT, QP_FX, QP_FW, QP_TX, QP_TW, QP_L0, QP_U0, QP_Q, QP_L, QP_U, QP_AT_FRAC, QP_AT_FRAC_RIGHT, QP_AT_J,
 QP_AT_KIND) = range(QP_ADDR, QP_ADDR + len(QP_ARRAYS))  # each array's address
QP_SIZE = QP_ADDR + len(QP_ARRAYS)
#: A policy law's array (kind 6, :class:`PolicyLaw`) after LAW_SIZE: the layers L, the
#: action scale, the address of the scale (8,), then per layer n_out, n_in and the
#: addresses of its matrix and bias.
PL_LAYERS, PL_ACTION, PL_SCALE = range(LAW_SIZE, LAW_SIZE + 3)
PL_LAYER0 = LAW_SIZE + 3


def kernel_tick(i: int, k: int) -> float:
    """Tick k's command of the controller registered as ``i``, as the kernels call it
    through the C callback :data:`KERNEL_TICK`: ``tick(k·T, y, x)`` as
    :func:`halfcar_mj.loop.run_ticks` calls a tick and takes its command
    (:func:`halfcar_mj.loop.command_value`: a real number, or the loop's one-line error),
    with the reading and the state (a :attr:`FeedbackLaw.command`: the kernel's
    estimate x̂) from the law's slots as fresh arrays; kinds 4 and 5 (their state is the
    law's array) ``tick(k·T)``.

    A C callback cannot raise into the kernel, so an exception is kept for
    :meth:`LawState.failure` and the command is NaN, which stops the kernel at this tick
    (``BAD_COMMAND``). The kernels used to call the tick in Numba's object mode: in a
    20 s run of the thesis car a law that returns 0 cost ~17 µs a tick that way, ~7 µs
    through this callback (``benchmarks/sim_throughput.py``'s ``python_law_call_us``
    measures a law of the estimate)."""
    try:
        tick, period, law, slots, name = _TICKS[i]
        t = k * period
        if not slots:
            return command_value(tick(t), k, t, name)
        return command_value(tick(t, law[LAW_Y:LAW_Y + int(law[LAW_M])].copy(), law[LAW_X:LAW_SIZE].copy()), k, t,
                             name)
    except BaseException as exc:  # noqa: BLE001 - raised again by LawState.failure, after the kernel stops
        _RAISED[i] = exc
        return math.nan


#: :func:`kernel_tick` as a C function ``double (int64 id, int64 k)``; the kernels get its
#: address in the law array (kept here so that it lives as long as the module).
KERNEL_TICK = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int64, ctypes.c_int64)(kernel_tick)
_KERNEL_TICK_ADDRESS = ctypes.cast(KERNEL_TICK, ctypes.c_void_p).value


def plan(controller, stream, force_limit_per_motor: float | None = None) -> "tuple[bool, FeedbackLaw | None]":
    """Whether the compiled loop runs this run, and the controller as it runs it.

    It runs a passive car and every active controller, with Table 3.1's three readings
    or the ride-height preset's six (``stream``: the run's
    :class:`halfcar_mj.loop.NoiseStream`): a controller that describes its law
    (``compiled_law()``: state feedback, sliding mode) runs in the kernel, one whose
    law of the estimate is Python (gain switching, MPC, a policy of the estimate) has
    its filter run in the kernel and its ``command`` called from it, any other has its
    ``tick`` called from the kernel (:meth:`FeedbackLaw.python`). So does a controller
    whose filter assumes another per-motor limit than the run's
    (``force_limit_per_motor``, e.g. a sweep's perturbed motor under the nominal
    design): the kernel's filter would be fed the run's clipped force, its own tick
    feeds it the force its own limit gives.
    """
    if stream.std.size not in (3, 6):
        return False, None
    fb = None
    if controller.active:
        get = getattr(controller, "compiled_law", None)
        fb = None if get is None else get()
        if fb is None or (fb.tick is None and None not in (fb.force_limit_per_motor, force_limit_per_motor)
                          and fb.force_limit_per_motor != force_limit_per_motor):
            fb = FeedbackLaw.python(controller.tick)
        # a bad command's error names the controller as the Python loop does
        fb = dataclasses.replace(fb, name=controller_name(controller))
    return available(), fb


class LawState:
    """A :class:`FeedbackLaw` (or None: a passive car) as the kernels' arrays, its state
    carried from block to block; ``period_s``: the tick period [s]. A Python tick is
    registered for the kernel until :meth:`release` (call it when the run is over).

    Fresh writable C-ordered copies: Numba compiles one kernel per combination of array
    types (writability included), so every run hands it the same kinds.
    """

    _NO_GAINS = np.zeros((1, 8, 3))

    def __init__(self, fb: FeedbackLaw | None, *, period_s: float) -> None:
        self.fb = fb
        self.active = fb is not None
        sl = fb.sliding if self.active else None
        sw = fb.switching if self.active else None
        if sw is not None and abs(float(period_s) * sw.fs_hz - 1.0) > 1e-3:
            # Ticks at another rate than the spectrum's: the law in Python (``command``),
            # whose own check raises the controller's error at its second tick.
            sw = None
        self.switching = sw
        self.K = np.zeros(8) if not self.active else np.array(
            sw.K1 if sw is not None else fb.K if sl is None else sl.KaA, dtype=float, order="C")
        self.law = np.zeros(4) if sl is None else np.array([1.0, sl.KaB, sl.eta, sl.boundary_layer or 0.0])
        self._tick_id = None
        qp = fb.preview_qp if self.active else None
        self.preview_qp = qp
        policy = self._policy(fb.policy) if self.active and fb.tick is None and fb.policy is not None else None
        if policy is not None:
            self.law = policy  # kind 6: nothing called back
        own = None if not self.active or policy is not None else (2.0, fb.tick) if fb.tick is not None else (
            (4.0, None) if sw else (5.0, None) if qp is not None else (3.0, fb.command) if fb.command is not None
            else None)
        if own is not None:
            # Kind 2 of the kernel's law: the controller's own tick; kind 3: its own law of
            # the kernel's estimate; kind 4: gain switching, its analysis called back;
            # kind 5: a preview MPC, its solve called back. [kind, id, period, address of
            # KERNEL_TICK, m, reading slots, state slots, then kind 4's or 5's own];
            # registered for kernel_tick with the period its time is counted in. The
            # address travels as a float: exact below 2^53 (user-space addresses are below
            # 2^48 on 64-bit systems).
            self._tick_id = next(_TICK_IDS)
            self.law = np.zeros(SW_RING + sw.window_len if sw is not None else QP_SIZE if qp is not None else LAW_SIZE)
            self.law[:4] = own[0], float(self._tick_id), float(period_s), float(_KERNEL_TICK_ADDRESS)
            if int(self.law[3]) != _KERNEL_TICK_ADDRESS:
                raise RuntimeError(f"the callback's address {_KERNEL_TICK_ADDRESS:#x} does not fit a float exactly")
            kind = own[0]
            tick = self._switching(sw) if kind == 4.0 else self._preview(qp) if kind == 5.0 else own[1]
            _TICKS[self._tick_id] = (tick, float(period_s), self.law, kind in (2.0, 3.0), fb.name)
        self.Ka = np.zeros(8) if not self.active else np.array(
            sw.K2 if sw is not None else np.zeros(8) if sl is None else sl.Ka, dtype=float, order="C")
        self.has_filter = self.active and fb.filter is not None
        self.Ad, self.Bd1, self.C, self.D1 = (
            (np.array(a, dtype=float, order="C") for a in fb.filter) if self.has_filter else
            (np.zeros(s) for s in ((8, 8), (8,), (3, 8), (3,))))
        x_hat, k_est, u_applied = fb.state() if self.active else (np.zeros(8), 0, 0.0)
        self.est = np.empty(9)  # x̂ and the filter's steps taken
        self.est[:8], self.est[8] = x_hat, k_est
        self.u_out = np.array([u_applied, 0.0])  # the last applied force; a bad command

    @staticmethod
    def _policy(pl: PolicyLaw) -> np.ndarray | None:
        """Kind 6's law array (:data:`PL_LAYERS` …), the policy's arrays by address; None
        where the network is not one the kernel evaluates (8 inputs, one output,
        C-contiguous float64 layers): the law then stays in Python."""
        n_in = 8
        if not pl.weights or pl.weights[-1].shape[0] != 1 or pl.scale.shape != (n_in,):
            return None
        law = np.zeros(PL_LAYER0 + 4 * len(pl.weights))
        law[0] = 6.0
        law[PL_LAYERS], law[PL_ACTION] = len(pl.weights), pl.action_scale
        addresses = {PL_SCALE: pl.scale.ctypes.data}
        arrays = [pl.scale]
        for i, (W, b) in enumerate(zip(pl.weights, pl.biases)):
            if W.ndim != 2 or W.shape[1] != n_in or b.shape != (W.shape[0],):
                return None
            at = PL_LAYER0 + 4 * i
            law[at:at + 2] = W.shape
            addresses.update({at + 2: W.ctypes.data, at + 3: b.ctypes.data})
            arrays += [W, b]
            n_in = W.shape[0]
        if any(a.dtype != np.float64 or not a.flags.c_contiguous for a in arrays):
            return None
        for slot, address in addresses.items():
            law[slot] = address
        if any(int(law[slot]) != address for slot, address in addresses.items()):
            return None  # an address travels as a float: exact below 2^53 only
        return law

    def _switching(self, sw: SwitchingLaw) -> Callable[[float], float]:
        """Kind 4's state into the law's array (:data:`SW_STATE`, the ring); the call-back
        of a complete window."""
        ring, n, dominant, which, t_switch = sw.state()
        law, analyse = self.law, sw.analyse
        law[SW_N:SW_RING] = (sw.window_len, sw.hop, sw.threshold_hz, sw.half_hysteresis_hz, sw.dwell_s, which,
                             t_switch, n, dominant)
        law[SW_RING:] = ring

        def tick(t: float) -> float:
            return analyse(law[SW_RING:], int(law[SW_COUNT]))

        return tick

    def _preview(self, qp: PreviewQPLaw) -> Callable[[float], float]:
        """Kind 5's state and its arrays' addresses into the law's array (the kernel reads
        and writes them by address: their kind and shape are checked here, once); the
        call-back of a written QP."""
        x1 = qp.state()
        N, m = qp.arrays["q"].shape[0], qp.arrays["front"].shape[0]
        self.law[QP_DT:QP_ADDR] = qp.dt, x1 is not None, 0.0 if x1 is None else x1, qp.preview, N, m
        shapes = {"front": (m,), "fx": (N, 8), "fw": (N, N), "tx": (2 * N, 8), "tw": (2 * N, N),
                  "l0": (3 * N,), "u0": (3 * N,), "l": (3 * N,), "u": (3 * N,)}
        for i, name in enumerate(QP_ARRAYS):
            a = qp.arrays[name]
            want, shape = np.int64 if name in ("at_j", "at_kind") else np.float64, shapes.get(name, (N,))
            if a.dtype != want or not a.flags.c_contiguous or not a.flags.writeable or a.shape != shape:
                raise ValueError(f"preview QP array {name}: {a.dtype} {a.shape}; a writable C-contiguous "
                                 f"{np.dtype(want).name} array of shape {shape} is needed")
            self.law[QP_ADDR + i] = float(a.ctypes.data)
            if int(self.law[QP_ADDR + i]) != a.ctypes.data:
                raise RuntimeError(f"the address of {name} does not fit a float exactly")
        return qp.solve

    def release(self) -> None:
        """Forgets the registered Python tick (and anything it raised)."""
        if self._tick_id is not None:
            _TICKS.pop(self._tick_id, None)
            _RAISED.pop(self._tick_id, None)
            self._tick_id = None

    def gains(self, nb: int) -> np.ndarray:
        """The filter's gains through the next ``nb`` ticks (a placeholder without a filter)."""
        if not self.has_filter:
            return self._NO_GAINS
        return np.array(self.fb.gains(int(self.est[8]) + nb), dtype=float, order="C")

    def rows(self, nb: int) -> tuple[np.ndarray, np.ndarray]:
        """Fresh buffers for a block's estimates (nb, 8) and per-tick law values (nb, 3):
        a sliding law's surface (column 0), or a switching law's dominant frequency,
        gain in use and tick time."""
        return np.empty((nb, 8)), np.empty((nb, 3))

    def failure(self, status: int, k: int, period_s: float) -> SimulationError:
        """The Python loop's error for a kernel's ``BAD_READING`` or ``BAD_COMMAND`` at tick k:
        what the controller's Python tick raised, if it did (:func:`kernel_tick`)."""
        raised = _RAISED.pop(self._tick_id, None) if self._tick_id is not None else None
        if raised is not None:
            return raised
        if status == BAD_READING:
            return bad_reading(k, k * period_s)
        return bad_command(float(self.u_out[1]), k, k * period_s)

    def commit(self, xh: np.ndarray, surf: np.ndarray) -> None:
        """Hands a block's estimates and law values (:meth:`rows`) to the controller."""
        if self.active:
            self.fb.commit(xh, surf[:, 0], int(self.est[8]), float(self.u_out[0]))
            if self.switching is not None:
                self.switching.commit(surf, self.law[SW_N:])
            if self.preview_qp is not None:
                self.preview_qp.commit(float(self.law[QP_X1_PREV]) if self.law[QP_HAS_PREV] else None)


_KERNEL: list = []  # [halfcar_mj.tick_kernel or None], built on first use


def _build():
    """The compiled tick (:mod:`halfcar_mj.tick_kernel`), or None (with one warning) without
    Numba or with its JIT disabled."""
    if not jit.available():
        return None
    try:
        import halfcar_mj.tick_kernel as tick_kernel
    except Exception as exc:  # noqa: BLE001 - e.g. no writable cache location for Numba
        jit.unavailable(oneline(str(exc)))
        return None
    return tick_kernel


def available() -> bool:
    """True when Numba compiles the closed loop's tick."""
    if not _KERNEL:
        _KERNEL.append(_build())
    return _KERNEL[0] is not None


def _kernel():
    if not available():
        raise RuntimeError("the compiled loop is not available (no Numba)")
    return _KERNEL[0]


def run_linear_block(*args):
    """Run one block of a linear-engine run in the compiled kernel (see ``linear_design.engine``)."""
    with jit.announce_compiling("the linear engine's closed loop"):
        return _kernel().linear_block(*args)
