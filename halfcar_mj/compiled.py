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
           "DIVERGED", "LAW", "KINDS", "LawArrays", "Filter", "Carried", "Controller", "Readings", "PASSIVE", "GAIN",
           "SLIDING", "SWITCHING", "PREVIEW_QP", "POLICY", "PYTHON", "ACTION"]

#: Status codes of a kernel's block (``DIVERGED``: the linear kernel's state beyond the
#: divergence bound, :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`).
OK, WARNED, BAD_READING, BAD_COMMAND, DIVERGED = 0, 1, 2, 3, 4




# ---------------------------------------------------------------- what the kernels take
# Typed data: every law is one record of LAW (its kind names the fields it uses) and its
# LawArrays, so one machine code runs every law (a kernel specialised on each law's type
# compiled its whole block again for each). Arrays of one element are state the kernel writes.

#: The kinds of a LAW record.
PASSIVE, GAIN, SLIDING, SWITCHING, PREVIEW_QP, POLICY, PYTHON, ACTION = range(8)
KINDS = ("passive", "gain", "sliding", "switching", "preview_qp", "policy", "python", "action")

_f8, _i8 = np.float64, np.int64
#: A law as the kernel runs it (one record; :meth:`LawState.law`).
LAW = np.dtype([
    ("kind", _i8),
    ("K", _f8, 8),  # u = −K x̂ (GAIN)
    ("Ka", _f8, 8), ("KaA", _f8, 8), ("KaB", _f8), ("eta", _f8),  # the sliding-mode law (SLIDING)
    ("phi", _f8),  # [m/s] its boundary layer, 0: ψ = sign(S)
    ("K1", _f8, 8), ("K2", _f8, 8), ("threshold_hz", _f8), ("half_hysteresis_hz", _f8),  # SWITCHING
    ("dwell_s", _f8), ("hop", _i8), ("period_s", _f8),
    ("which", _i8), ("t_switch", _f8), ("n", _i8), ("dominant", _f8),  # its state: gain in use, ...
    ("dt", _f8), ("preview", _i8), ("has_x1_prev", _i8), ("x1_prev", _f8),  # PREVIEW_QP
    ("scale", _f8, 8), ("action_scale", _f8),  # POLICY
    ("of_estimate", _i8),  # PYTHON: a law of the estimate (1) or the controller's own tick (0)
    ("action", _f8),  # [N] ACTION: the command the caller sets before each tick (an environment's)
    # the Python function the law calls back (SWITCHING's analysis, PREVIEW_QP's solve,
    # PYTHON's law): KERNEL_TICK's address (data, not a constant of the cached machine
    # code), the registration's id, and the slots of the reading (m of 6) and the state
    ("cb_address", _i8), ("cb_id", _i8), ("cb_m", _i8), ("cb_y", _f8, 6), ("cb_x", _f8, 8),
])


class LawArrays(NamedTuple):
    """A law's arrays (size-one placeholders where its kind has none): SWITCHING's ring of
    SMA readings (oldest at index n mod N), PREVIEW_QP's own arrays (laws.qp_vectors'), POLICY's."""

    ring: np.ndarray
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
    sizes: np.ndarray  #: (layers, 2) int64: each layer's (n_out, n_in)
    params: np.ndarray  #: layer i's matrix then its bias, one layer after the other


def _no_arrays() -> dict[str, np.ndarray]:
    f, i, m, x = np.zeros(1), np.zeros(1, dtype=np.int64), np.zeros((1, 1)), np.zeros((1, 8))
    return dict(ring=f, front=f, at_j=i, at_frac=f, at_frac_right=f, at_kind=i, fx=x, fw=m, tx=x, tw=m, l0=f, u0=f,
                q=f, l=f, u=f, sizes=np.zeros((1, 2), dtype=np.int64), params=f)


class Filter(NamedTuple):
    """The controller's Kalman filter (``on``) or the true state."""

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


class Controller(NamedTuple):
    """A run's controller for one block: its filter, its law and what it carries."""

    active: bool
    filter: Filter
    law: np.ndarray  #: (1,) LAW
    arrays: LawArrays
    carried: Carried
    force_limit: float  #: [N] each motor's


class Readings(NamedTuple):
    """A block's white noise and the readings' log."""

    eps: np.ndarray  #: (nb, m)
    quantised: bool
    lsb: np.ndarray  #: (3,) quantisation steps (0: none)
    log: np.ndarray  #: (nb, m) the readings the controller saw


#: The Python functions the kernels call (:func:`kernel_tick`), by registration id:
#: (function, tick period [s], the law's record, how it is called, the controller's name).
_TICKS: dict[int, tuple[Callable, float, Any, str, str | None]] = {}
_TICK_IDS = itertools.count(1)
#: What a Python function raised, by its id: :meth:`LawState.failure` raises it.
_RAISED: dict[int, BaseException] = {}


def kernel_tick(i: int, k: int) -> float:
    """Tick k's value of the function registered as ``i``, as the kernels call it through
    :data:`KERNEL_TICK`: ``tick(k·T, y, x)`` (the reading and state from the law record's
    slots, as fresh arrays; its command as :func:`halfcar_mj.loop.command_value` takes
    it), the switching law's analysis, or the MPC's ``solve(k·T)``. A C callback cannot
    raise into the kernel: an exception is kept for :meth:`LawState.failure` and the value
    is NaN, which stops the kernel at this tick (``BAD_COMMAND``)."""
    try:
        fn, period, rec, how, name = _TICKS[i]
        t = k * period
        if how == "analyse":
            return fn()
        if how == "solve":
            return command_value(fn(t), k, t, name)
        return command_value(fn(t, rec["cb_y"][:int(rec["cb_m"])].copy(), rec["cb_x"].copy()), k, t, name)
    except BaseException as exc:  # noqa: BLE001 - raised again by LawState.failure, after the kernel stops
        _RAISED[i] = exc
        return math.nan


#: :func:`kernel_tick` as a C function ``double (int64 id, int64 k)`` (kept here so that it
#: lives as long as the module).
KERNEL_TICK = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int64, ctypes.c_int64)(kernel_tick)
_KERNEL_TICK_ADDRESS = ctypes.cast(KERNEL_TICK, ctypes.c_void_p).value


def plan(controller, stream, force_limit_per_motor: float | None = None) -> "tuple[bool, FeedbackLaw | None]":
    """Whether the compiled loop runs this run (Table 3.1's three readings or the
    ride-height preset's six, ``stream``), and the controller as it runs it: its own law
    (``compiled_law()``), or its ``tick`` called from the kernel (:meth:`FeedbackLaw.python`),
    as for a controller whose filter assumes another per-motor limit than the run's
    (``force_limit_per_motor``: a sweep's perturbed motor under the nominal design)."""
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
    (:meth:`controller`, fresh writable C-ordered copies: every run hands Numba the same
    array types), its state carried from block to block; ``period_s``: the tick [s]. Its
    Python functions are registered for the kernel until :meth:`release`."""

    def __init__(self, fb: FeedbackLaw | None, *, period_s: float, force_limit_per_motor: float = 0.0) -> None:
        self.fb = fb
        self.active = fb is not None
        self.period_s = float(period_s)
        self._id: int | None = None  # the law's Python function's registration (one at most)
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
        self.law = np.zeros(1, dtype=LAW)
        self.rec = self.law[0]
        self.arrays = _no_arrays()
        if self.active:
            self._describe(fb)
        self.arrays = LawArrays(**self.arrays)
        self.force_limit = float(force_limit_per_motor)

    @property
    def kind(self) -> str:
        """The law's kind (:data:`KINDS`)."""
        return KINDS[int(self.rec["kind"])]

    def _callback(self, fn: Callable, how: str) -> None:
        self._id = i = next(_TICK_IDS)
        self.rec["cb_address"], self.rec["cb_id"] = _KERNEL_TICK_ADDRESS, i
        _TICKS[i] = (fn, self.period_s, self.rec, how, self.fb.name)

    def _describe(self, fb: FeedbackLaw) -> None:
        """The kernel's law of ``fb``: the caller's action, its own tick, a policy, gain switching, an MPC, a
        law of the estimate in Python, the sliding-mode law or the gain, in that order."""
        r = self.rec
        if fb.action:
            r["kind"] = ACTION
            return None
        if fb.tick is not None:
            r["kind"], r["of_estimate"] = PYTHON, 0
            return self._callback(fb.tick, "tick")
        if fb.policy is not None and self._policy(fb.policy):
            return
        sw = fb.switching
        if sw is not None and abs(self.period_s * sw.fs_hz - 1.0) <= 1e-3:
            # (ticks at another rate than the spectrum's: the law in Python, ``command``,
            # whose own check raises the controller's error at its second tick)
            return self._switching(sw)
        if fb.preview_qp is not None:
            return self._preview(fb.preview_qp)
        if fb.command is not None:
            r["kind"], r["of_estimate"] = PYTHON, 1
            return self._callback(fb.command, "command")
        sl = fb.sliding
        if sl is not None:
            r["kind"], r["Ka"], r["KaA"], r["KaB"], r["eta"] = SLIDING, sl.Ka, sl.KaA, sl.KaB, sl.eta
            r["phi"] = sl.boundary_layer or 0.0
            return None
        r["kind"], r["K"] = GAIN, fb.K
        return None

    def _policy(self, pl: PolicyLaw) -> bool:
        """The network for the kernel; False where it is not one the kernel evaluates (8
        inputs, one output, layers that chain): the law then stays in Python."""
        n_in = 8
        if not pl.weights or pl.weights[-1].shape[0] != 1 or pl.scale.shape != (n_in,):
            return False
        for W, b in zip(pl.weights, pl.biases):
            if W.ndim != 2 or W.shape[1] != n_in or b.shape != (W.shape[0],):
                return False
            n_in = W.shape[0]
        r = self.rec
        r["kind"], r["scale"], r["action_scale"] = POLICY, pl.scale, pl.action_scale
        self.arrays["sizes"] = np.array([W.shape for W in pl.weights], dtype=np.int64)
        self.arrays["params"] = np.concatenate([np.concatenate([np.ravel(W), b]) for W, b in zip(pl.weights, pl.biases)])
        return True

    def _switching(self, sw: SwitchingLaw) -> None:
        """The law's state from the controller; its analysis of a complete window called back."""
        ring, n, dominant, which, t_switch = sw.state()
        r = self.rec
        r["kind"], r["K1"], r["K2"], r["threshold_hz"] = SWITCHING, sw.K1, sw.K2, sw.threshold_hz
        r["half_hysteresis_hz"], r["dwell_s"], r["hop"], r["period_s"] = (sw.half_hysteresis_hz, sw.dwell_s, sw.hop,
                                                                          self.period_s)
        r["which"], r["t_switch"], r["n"], r["dominant"] = which, t_switch, n, dominant
        ring = self.arrays["ring"] = _c(ring)
        self.switching = sw
        self._callback(lambda: sw.analyse(ring, int(r["n"])), "analyse")

    def _preview(self, qp: PreviewQPLaw) -> None:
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
            self.arrays[name] = v
        r = self.rec
        r["kind"], r["dt"], r["preview"] = PREVIEW_QP, qp.dt, qp.preview
        r["has_x1_prev"], r["x1_prev"] = x1 is not None, 0.0 if x1 is None else x1
        self.preview_qp = qp
        self._callback(qp.solve, "solve")

    def controller(self, nb: int) -> Controller:
        """The controller for the next ``nb`` ticks (its filter's gains through them)."""
        f = self._filter
        if self.has_filter:
            f = f._replace(gains=_c(self.fb.gains(int(self.carried.steps[0]) + nb)))
        return Controller(active=self.active, filter=f, law=self.law, arrays=self.arrays, carried=self.carried,
                          force_limit=self.force_limit)

    def release(self) -> None:
        """Forgets the registered Python functions (and anything they raised)."""
        if self._id is not None:
            _TICKS.pop(self._id, None)
            _RAISED.pop(self._id, None)
            self._id = None

    def failure(self, status: int, k: int, period_s: float) -> SimulationError:
        """The Python loop's error for a kernel's ``BAD_READING`` or ``BAD_COMMAND`` at tick k:
        what a Python function of the controller raised, if one did (:func:`kernel_tick`)."""
        raised = None if self._id is None else _RAISED.pop(self._id, None)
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
        c, r = self.carried, self.rec
        self.fb.commit(x_hat, law_rows[:, 0], int(c.steps[0]), float(c.u_applied[0]))
        if self.switching is not None:
            self.switching.commit(law_rows, self.arrays.ring, int(r["n"]), float(r["dominant"]), int(r["which"]),
                                  float(r["t_switch"]))
        if self.preview_qp is not None:
            self.preview_qp.commit(float(r["x1_prev"]) if r["has_x1_prev"] else None)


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
