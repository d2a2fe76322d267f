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
from typing import Any, Callable, NamedTuple

import numpy as np

from halfcar_mj import jit
from halfcar_mj.errors import SimulationError, oneline
from halfcar_mj.laws import FeedbackLaw, PolicyLaw, PreviewQPLaw, SwitchingLaw
from halfcar_mj.loop import bad_command, bad_reading, command_value, controller_name

__all__ = ["LawState", "plan", "available", "kernel", "KERNEL_TICK", "OK", "WARNED", "BAD_READING", "BAD_COMMAND",
           "DIVERGED", "Callback", "Filter", "Carried", "Passive", "Gain", "Sliding", "Switching", "PreviewQP",
           "Policy", "PythonLaw", "Controller", "Readings"]

#: Status codes of a kernel's block (``DIVERGED``: the linear kernel's state beyond the
#: divergence bound, :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`).
OK, WARNED, BAD_READING, BAD_COMMAND, DIVERGED = 0, 1, 2, 3, 4




# ---------------------------------------------------------------- what the kernels take
# Typed data, module-level NamedTuples (Numba caches the kernels specialised on them): the
# law's type picks its step in the kernel (halfcar_mj.tick_kernel.law_command); arrays of
# one element are the state the kernel carries and writes.

class Callback(NamedTuple):
    """A Python function the kernel calls through :data:`KERNEL_TICK` (:func:`kernel_tick`)."""

    address: int  #: KERNEL_TICK's address (data, not a constant of the cached machine code)
    id: int  #: the registration of :class:`LawState`
    y: np.ndarray  #: (6,) the tick's reading, its first ``m[0]`` entries, for a law of the reading
    m: np.ndarray  #: (1,) int64
    x: np.ndarray  #: (8,) the true state or the estimate


class Filter(NamedTuple):
    """The controller's Kalman filter (``on``; :func:`halfcar_mj.laws.kalman_update`) or the true state."""

    on: bool
    Ad: np.ndarray  #: (8, 8)
    Bd1: np.ndarray  #: (8,)
    C: np.ndarray  #: (m, 8)
    D1: np.ndarray  #: (m,)
    gains: np.ndarray  #: (g, 8, m) K_0 … K_{g−1}, the last holding from g on


class Carried(NamedTuple):
    """What a run carries from block to block."""

    x_hat: np.ndarray  #: (8,) the estimate
    steps: np.ndarray  #: (1,) int64 filter steps taken
    u_applied: np.ndarray  #: (1,) [N] the last applied force
    bad: np.ndarray  #: (1,) [N] a non-finite command, when a block stops on one


class Passive(NamedTuple):
    """No controller (no motors)."""

    none: int = 0


class Gain(NamedTuple):
    """u = −K x̂."""

    K: np.ndarray  #: (8,)


class Sliding(NamedTuple):
    """The sliding-mode law (:func:`halfcar_mj.laws.sliding_command`)."""

    Ka: np.ndarray
    KaA: np.ndarray
    KaB: float
    eta: float
    phi: float  #: [m/s] the boundary layer; 0: ψ = sign(S)


class Switching(NamedTuple):
    """Gain switching (:class:`halfcar_mj.laws.SwitchingLaw`): the ring buffer of the SMA
    readings, the window's analysis called back, the choice of K1 or K2, u = −K x̂."""

    K1: np.ndarray
    K2: np.ndarray
    threshold_hz: float
    half_hysteresis_hz: float
    dwell_s: float
    hop: int
    period_s: float
    ring: np.ndarray  #: (N,) oldest at index n mod N
    which: np.ndarray  #: (1,) int64, 0: K1, 1: K2
    t_switch: np.ndarray  #: (1,) [s]
    n: np.ndarray  #: (1,) int64 samples taken
    dominant: np.ndarray  #: (1,) [Hz], NaN before the first window
    analyse: Callback


class PreviewQP(NamedTuple):
    """A preview MPC up to its QP solve (:class:`halfcar_mj.laws.PreviewQPLaw`): the
    controller's own arrays, written by :func:`halfcar_mj.laws.qp_vectors`, and its solve
    called back."""

    dt: float
    preview: bool
    front: np.ndarray
    at_j: np.ndarray
    at_frac: np.ndarray
    at_frac_right: np.ndarray
    at_kind: np.ndarray
    fx: np.ndarray
    fw: np.ndarray
    tx: np.ndarray
    tw: np.ndarray
    l0: np.ndarray
    u0: np.ndarray
    q: np.ndarray
    l: np.ndarray  # noqa: E741 - the QP's lower bounds, as DAQP names them
    u: np.ndarray
    has_x1_prev: np.ndarray  #: (1,) bool
    x1_prev: np.ndarray  #: (1,) [m] the estimate's x1 of the last tick
    solve: Callback


class Policy(NamedTuple):
    """A tanh network of the estimate (:class:`halfcar_mj.laws.PolicyLaw`)."""

    scale: np.ndarray  #: (8,)
    action_scale: float  #: [N]
    weights: tuple  #: of (n_out, n_in) arrays
    biases: tuple  #: of (n_out,) arrays


class PythonLaw(NamedTuple):
    """A law in Python, called back every tick: the controller's own tick (of the reading
    and the true state) or, ``of_estimate``, its law of the kernel's estimate."""

    of_estimate: bool
    call: Callback


class Controller(NamedTuple):
    """A run's controller for one block: its filter, its law and what it carries."""

    active: bool
    filter: Filter
    law: Any  #: one of Passive, Gain, Sliding, Switching, PreviewQP, Policy, PythonLaw
    carried: Carried
    force_limit: float  #: [N] each motor's


class Readings(NamedTuple):
    """A block's white noise and the readings' log."""

    eps: np.ndarray  #: (nb, m)
    quantised: bool
    lsb: np.ndarray  #: (3,) quantisation steps (0: none)
    log: np.ndarray  #: (nb, m) the readings the controller saw


#: The Python functions the kernels call (:func:`kernel_tick`), by registration id:
#: (function, tick period [s], its Callback, how it is called, the controller's name).
_TICKS: dict[int, tuple[Callable, float, Callback, str, str | None]] = {}
_TICK_IDS = itertools.count(1)
#: What a Python function raised, by its id: :meth:`LawState.failure` raises it.
_RAISED: dict[int, BaseException] = {}


def kernel_tick(i: int, k: int) -> float:
    """Tick k's value of the function registered as ``i``, as the kernels call it through
    :data:`KERNEL_TICK`: a controller's tick ``tick(k·T, y, x)`` or a law of the estimate
    (its reading and state from the Callback's slots, as fresh arrays; its command taken
    as :func:`halfcar_mj.loop.command_value` takes it), gain switching's analysis of the
    ring, or an MPC's solve ``solve(k·T)``.

    A C callback cannot raise into the kernel, so an exception is kept for
    :meth:`LawState.failure` and the value is NaN, which stops the kernel at this tick
    (``BAD_COMMAND``)."""
    try:
        fn, period, cb, how, name = _TICKS[i]
        t = k * period
        if how == "analyse":
            return fn()
        if how == "solve":
            return command_value(fn(t), k, t, name)
        return command_value(fn(t, cb.y[:int(cb.m[0])].copy(), cb.x.copy()), k, t, name)
    except BaseException as exc:  # noqa: BLE001 - raised again by LawState.failure, after the kernel stops
        _RAISED[i] = exc
        return math.nan


#: :func:`kernel_tick` as a C function ``double (int64 id, int64 k)`` (kept here so that it
#: lives as long as the module).
KERNEL_TICK = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int64, ctypes.c_int64)(kernel_tick)
_KERNEL_TICK_ADDRESS = ctypes.cast(KERNEL_TICK, ctypes.c_void_p).value


def plan(controller, stream, force_limit_per_motor: float | None = None) -> "tuple[bool, FeedbackLaw | None]":
    """Whether the compiled loop runs this run, and the controller as it runs it.

    It runs a passive car and every active controller, with Table 3.1's three readings
    or the ride-height preset's six (``stream``: the run's
    :class:`halfcar_mj.loop.NoiseStream`): a controller that describes its law
    (``compiled_law()``) runs it in the kernel; any other has its ``tick`` called from
    the kernel (:meth:`FeedbackLaw.python`). So does a controller whose filter assumes
    another per-motor limit than the run's (``force_limit_per_motor``, e.g. a sweep's
    perturbed motor under the nominal design): the kernel's filter would be fed the run's
    clipped force, its own tick feeds it the force its own limit gives.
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


def _c(a, dtype=np.float64) -> np.ndarray:
    return np.array(a, dtype=dtype, order="C")


class LawState:
    """A :class:`FeedbackLaw` (or None: a passive car) as the kernels take it
    (:meth:`controller`), its state carried from block to block; ``period_s``: the tick
    period [s]. A Python function is registered for the kernel until :meth:`release`
    (call it when the run is over).

    Fresh writable C-ordered copies: Numba compiles one kernel per combination of array
    types (writability included), so every run hands it the same kinds.
    """

    def __init__(self, fb: FeedbackLaw | None, *, period_s: float, force_limit_per_motor: float = 0.0) -> None:
        self.fb = fb
        self.active = fb is not None
        self.period_s = float(period_s)
        self._ids: list[int] = []
        x_hat, k_est, u_applied = fb.state() if self.active else (np.zeros(8), 0, 0.0)
        self.carried = Carried(x_hat=_c(x_hat), steps=np.array([k_est], dtype=np.int64), u_applied=_c([u_applied]),
                               bad=np.zeros(1))
        self.has_filter = self.active and fb.filter is not None
        m = 3
        if self.has_filter:
            Ad, Bd1, C, D1 = (_c(a) for a in fb.filter)
            m = C.shape[0]
        else:
            Ad, Bd1, C, D1 = np.zeros((8, 8)), np.zeros(8), np.zeros((3, 8)), np.zeros(3)
        self._filter = Filter(on=self.has_filter, Ad=Ad, Bd1=Bd1, C=C, D1=D1, gains=np.zeros((1, 8, m)))
        self.switching = self.preview_qp = None
        self.law = self._law(fb) if self.active else Passive()
        self.force_limit = float(force_limit_per_motor)

    def _callback(self, fn: Callable, how: str) -> Callback:
        i = next(_TICK_IDS)
        cb = Callback(address=_KERNEL_TICK_ADDRESS, id=i, y=np.zeros(6), m=np.zeros(1, dtype=np.int64), x=np.zeros(8))
        _TICKS[i] = (fn, self.period_s, cb, how, self.fb.name)
        self._ids.append(i)
        return cb

    def _law(self, fb: FeedbackLaw):
        """The kernel's law of ``fb``: its own tick, a policy, gain switching, an MPC, a
        law of the estimate in Python, the sliding-mode law or the gain, in that order."""
        if fb.tick is not None:
            return PythonLaw(of_estimate=False, call=self._callback(fb.tick, "tick"))
        if fb.policy is not None:
            policy = self._policy(fb.policy)
            if policy is not None:
                return policy
        sw = fb.switching
        if sw is not None and abs(self.period_s * sw.fs_hz - 1.0) <= 1e-3:
            # (ticks at another rate than the spectrum's: the law in Python, ``command``,
            # whose own check raises the controller's error at its second tick)
            return self._switching(sw)
        if fb.preview_qp is not None:
            return self._preview(fb.preview_qp)
        if fb.command is not None:
            return PythonLaw(of_estimate=True, call=self._callback(fb.command, "command"))
        sl = fb.sliding
        if sl is not None:
            return Sliding(Ka=_c(sl.Ka), KaA=_c(sl.KaA), KaB=float(sl.KaB), eta=float(sl.eta),
                           phi=float(sl.boundary_layer or 0.0))
        return Gain(K=_c(fb.K))

    @staticmethod
    def _policy(pl: PolicyLaw) -> Policy | None:
        """The network for the kernel; None where it is not one the kernel evaluates (8
        inputs, one output, layers that chain): the law then stays in Python."""
        n_in = 8
        if not pl.weights or pl.weights[-1].shape[0] != 1 or pl.scale.shape != (n_in,):
            return None
        for W, b in zip(pl.weights, pl.biases):
            if W.ndim != 2 or W.shape[1] != n_in or b.shape != (W.shape[0],):
                return None
            n_in = W.shape[0]
        return Policy(scale=_c(pl.scale), action_scale=float(pl.action_scale),
                      weights=tuple(_c(W) for W in pl.weights), biases=tuple(_c(b) for b in pl.biases))

    def _switching(self, sw: SwitchingLaw) -> Switching:
        """The law's state from the controller; its analysis of a complete window called back."""
        ring, n, dominant, which, t_switch = sw.state()
        law = Switching(K1=_c(sw.K1), K2=_c(sw.K2), threshold_hz=float(sw.threshold_hz),
                        half_hysteresis_hz=float(sw.half_hysteresis_hz), dwell_s=float(sw.dwell_s), hop=int(sw.hop),
                        period_s=self.period_s, ring=_c(ring), which=np.array([which], dtype=np.int64),
                        t_switch=_c([t_switch]), n=np.array([n], dtype=np.int64), dominant=_c([dominant]),
                        analyse=None)
        self.switching = (sw, law)
        return law._replace(analyse=self._callback(lambda: sw.analyse(law.ring, int(law.n[0])), "analyse"))

    def _preview(self, qp: PreviewQPLaw) -> PreviewQP:
        """The controller's own arrays (the kernel writes them: kind and shape checked here,
        once); its solve called back."""
        x1 = qp.state()
        a = qp.arrays
        N, m = a["q"].shape[0], a["front"].shape[0]
        shapes = {"front": (m,), "fx": (N, 8), "fw": (N, N), "tx": (2 * N, 8), "tw": (2 * N, N),
                  "l0": (3 * N,), "u0": (3 * N,), "l": (3 * N,), "u": (3 * N,)}
        for name in ("front", "fx", "fw", "tx", "tw", "l0", "u0", "q", "l", "u", "at_frac", "at_frac_right", "at_j",
                     "at_kind"):
            want, shape = np.int64 if name in ("at_j", "at_kind") else np.float64, shapes.get(name, (N,))
            v = a[name]
            if v.dtype != want or not v.flags.c_contiguous or not v.flags.writeable or v.shape != shape:
                raise ValueError(f"preview QP array {name}: {v.dtype} {v.shape}; a writable C-contiguous "
                                 f"{np.dtype(want).name} array of shape {shape} is needed")
        law = PreviewQP(dt=float(qp.dt), preview=bool(qp.preview), **{k: a[k] for k in (
            "front", "at_j", "at_frac", "at_frac_right", "at_kind", "fx", "fw", "tx", "tw", "l0", "u0", "q", "l", "u")},
            has_x1_prev=np.array([x1 is not None]), x1_prev=_c([0.0 if x1 is None else x1]),
            solve=self._callback(qp.solve, "solve"))
        self.preview_qp = (qp, law)
        return law

    def controller(self, nb: int) -> Controller:
        """The controller for the next ``nb`` ticks (its filter's gains through them)."""
        f = self._filter
        if self.has_filter:
            f = f._replace(gains=_c(self.fb.gains(int(self.carried.steps[0]) + nb)))
        return Controller(active=self.active, filter=f, law=self.law, carried=self.carried,
                          force_limit=self.force_limit)

    def release(self) -> None:
        """Forgets the registered Python functions (and anything they raised)."""
        for i in self._ids:
            _TICKS.pop(i, None)
            _RAISED.pop(i, None)
        self._ids.clear()

    def failure(self, status: int, k: int, period_s: float) -> SimulationError:
        """The Python loop's error for a kernel's ``BAD_READING`` or ``BAD_COMMAND`` at tick k:
        what a Python function of the controller raised, if one did (:func:`kernel_tick`)."""
        for i in self._ids:
            raised = _RAISED.pop(i, None)
            if raised is not None:
                return raised
        if status == BAD_READING:
            return bad_reading(k, k * period_s)
        return bad_command(float(self.carried.bad[0]), k, k * period_s)

    def commit(self, x_hat: np.ndarray, law_rows: np.ndarray) -> None:
        """Hands a block's estimates (nb, 8) and law values (nb, 3: a sliding law's surface,
        or a switching law's dominant frequency, gain in use and tick time) to the controller."""
        if not self.active:
            return
        c = self.carried
        self.fb.commit(x_hat, law_rows[:, 0], int(c.steps[0]), float(c.u_applied[0]))
        if self.switching is not None:
            sw, law = self.switching
            sw.commit(law_rows, law.ring, int(law.n[0]), float(law.dominant[0]), int(law.which[0]),
                      float(law.t_switch[0]))
        if self.preview_qp is not None:
            qp, law = self.preview_qp
            qp.commit(float(law.x1_prev[0]) if law.has_x1_prev[0] else None)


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


def kernel():
    """The compiled tick's module (:mod:`halfcar_mj.tick_kernel`); :func:`available` first."""
    return _kernel()
