"""The closed loop of a state-feedback or sliding-mode controller (or none), compiled to machine code.

A MuJoCo step of the half car takes ~3.3 µs; calling it from Python adds ~0.3 µs, and
the Python around a tick (the road feed, reading the sensors, a Kalman step through
NumPy, the gain, the checks, the log) adds ~25 µs to the tick's ~33 µs of physics:
such a run steps at ~0.6 × a bare Python ``mj_step`` loop, and no loop driven from
Python reaches 0.85 (``benchmarks/sim_throughput.py`` measures that bound). So for the
controllers that are a fixed law of the estimate, u = −K x̂ or the sliding-mode reaching
law, with x̂ from a Kalman filter with a precomputed gain sequence (or the true state),
and for the passive car, the whole tick
runs here, compiled by Numba, calling MuJoCo's C functions (``mj_forward``,
``mj_forwardSkip``, the integrator, ``mj_step``) on the very ``mjModel``/``mjData``
the Python bindings hold (their addresses, resolved in MuJoCo's shared library through
``ctypes``). The sensors run here too: Table 3.1's white noise (drawn in Python, by
block) and the realistic car's imperfect chain (turn-on bias and its walk, the
anti-aliasing filter, the latency, quantisation), from the constants of
:func:`halfcar_mj.sensors.chain_design`. MuJoCo offers no element for a discrete-time
estimator with a time-varying gain or for a sampled sensor, and no well-kept library
compiles a MuJoCo closed loop, hence this module. Gain switching, MPC and a learned
policy of the estimate (or the true state) have their Kalman filter run here too (the
same filter as state feedback's; their Python filter step was ~20 µs of a tick). A
tanh policy is evaluated here as well, with the BLAS routines NumPy's ``@`` calls and
NumPy's own tanh loop (:class:`PolicyLaw`: checked bit for bit against the
controller's NumPy code first, else called in Python every tick as
``FeedbackLaw.command``); gain switching has its ring buffer, gain choice and −K x̂
here as well and only each complete window's spectrum (every ``hop`` ticks) called
in Python (:class:`SwitchingLaw`); MPC has its QP's vectors formed here and only
the QP's solve (DAQP) called in Python (:class:`PreviewQPLaw`). Any other
controller (skyhook, groundhook, a policy of the readings, a filterpy filter, a user's
own) keeps its own Python ``tick``, which the kernel calls for each command while the
car, the road feed and the sensors stay compiled: the Python loop spent ~100 µs a tick
on those. Both kinds of Python law are called through a C callback
(:func:`kernel_tick`), a few µs a call.

Numbers: the physics is the same C functions called in the same order on the same
data; the filter is written with the same ``dot`` calls in the same order as
:class:`linear_design.kalman.KalmanEstimator` (Numba's ``np.dot`` calls BLAS, as
NumPy's does), the sensor filter in the operation order of SciPy's ``sosfilt``, and
the random numbers are drawn from the same generators in the same order. So a compiled
run equals the Python loop's bit for bit where both use the same BLAS kernels (they do
on the machines we measured; a test holds every column to 1e-12 of its scale). A run
that fails part-way (a warning, a bad reading or command, an exception in a Python
law) raises the Python loop's error; the controller is then left with its Python-side
logs of the failed block but not the kernel's estimates of it (the run API discards a
failed run's controller).

The kernel runs one block of ticks per call (:data:`halfcar_mj.loop.BLOCK_TICKS`) and
returns to Python between blocks, where the noise is drawn, the log is handed on and
the gain sequence extended. It stops at the first MuJoCo warning (its counters are
read after every call), non-finite reading or non-finite command, and reports where,
so the caller raises the same one-line error as the Python loop.

Without Numba (or with ``NUMBA_DISABLE_JIT``), or without MuJoCo's shared library beside
its bindings, :func:`available` is False and runs take the Python loop (same numbers,
slower); a kernel that cannot be loaded says why, once, in a ``RuntimeWarning``.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import itertools
import math
import os
import warnings
import dataclasses
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from halfcar_mj.errors import SimulationError, oneline
from halfcar_mj.loop import bad_command, bad_reading, command_value, controller_name

__all__ = ["FeedbackLaw", "SlidingLaw", "SwitchingLaw", "PreviewQPLaw", "PolicyLaw", "LawState", "plan", "available",
           "run_block", "run_linear_block", "OK", "WARNED", "BAD_READING", "BAD_COMMAND", "DIVERGED"]

#: Status codes of :func:`run_block` and :func:`run_linear_block` (``DIVERGED``: the
#: linear kernel's state beyond the divergence bound, :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M`).
OK, WARNED, BAD_READING, BAD_COMMAND, DIVERGED = 0, 1, 2, 3, 4
#: Integrator codes: the step after an up-to-date forward pass (see ``sim.integrator_of``).
EULER, IMPLICIT, FULL_STEP = 0, 1, 2


@dataclass(frozen=True)
class SlidingLaw:
    """The sliding-mode reaching law u = −(K_a A x̂ + η ψ(K_a x̂)) / (K_a B) (Section 5.4).

    Attributes
    ----------
    Ka, KaA : ndarray, shape (8,)
        The surface S = K_a x and K_a A.
    KaB : float
        K_a B.
    eta : float
        Reaching gain η [m/s²].
    boundary_layer : float or None
        φ [m/s]: ψ = sat(S/φ); None: ψ = sign(S).
    """

    Ka: np.ndarray
    KaA: np.ndarray
    KaB: float
    eta: float
    boundary_layer: float | None


@dataclass(frozen=True, eq=False)
class SwitchingLaw:
    """Gain switching by the dominant frequency of a sliding spectrum (Section 7.2.2,
    :class:`linear_design.switching.GainSwitching`): u = −K1 x̂ or −K2 x̂.

    The kernel keeps the spectrum's ring buffer of the readings' channel 2 (the SMA),
    decides the gain every tick and calls :attr:`analyse` back only when a window
    completes (every ``hop`` ticks): the transform and its peak stay the controller's
    own NumPy code.

    Attributes
    ----------
    K1, K2 : ndarray, shape (8,)
    threshold_hz : float
    half_hysteresis_hz : float
        Half the hysteresis band [Hz], as the controller computes it.
    dwell_s : float
    window_len, hop : int
        The spectrum's window [samples] and the samples between windows.
    fs_hz : float
        The spectrum's rate [Hz]; the kernel runs the law only at ticks of 1/fs.
    analyse : callable(ring (N,), n) -> float
        The dominant frequency [Hz] of the window in ``ring`` (the ring buffer after
        ``n`` samples, oldest at index n mod N).
    state : callable() -> (ring (N,), n, dominant [Hz] or NaN, which (0 or 1), t_switch [s])
    commit : callable(rows (nb, 3), state (9 + N,)) -> None
        A block's ticks (dominant frequency or NaN, gain in use, t) and the law's state
        after it, laid out as :data:`SW_STATE` says.
    """

    K1: np.ndarray
    K2: np.ndarray
    threshold_hz: float
    half_hysteresis_hz: float
    dwell_s: float
    window_len: int
    hop: int
    fs_hz: float
    analyse: Callable[[np.ndarray, int], float]
    state: Callable[[], tuple[np.ndarray, int, float, int, float]]
    commit: Callable[[np.ndarray, np.ndarray], None]


@dataclass(frozen=True, eq=False)
class PreviewQPLaw:
    """A preview MPC's tick (:class:`linear_design.mpc.PreviewMPC`) up to its QP solve.

    The kernel estimates the front road velocity from the estimate (ż0f ≈ Δx̂1/Δt + x̂5),
    shifts it into the history and forms the QP's linear term and travel bounds
    (:func:`halfcar_mj.preview_qp.qp_vectors`) in the controller's own arrays, then
    calls :attr:`solve` back in Python: the QP solver's update and solve (DAQP) stay the
    controller's.

    Attributes
    ----------
    dt : float
        The tick [s] the velocity is differenced over.
    arrays : dict of str to ndarray
        The controller's arrays the kernel reads and writes, C-contiguous, kept alive by
        the controller: ``front`` (m,), ``fx``, ``fw``, ``tx``, ``tw``, ``l0``, ``u0``,
        ``q``, ``l``, ``u``, ``at_j``, ``at_frac``, ``at_frac_right``, ``at_kind``
        (``qp_vectors``'s arguments).
    preview : bool
    solve : callable(t) -> float
        The command [N] from the QP the kernel has just written (no force remembered:
        the kernel keeps the applied force).
    state : callable() -> float or None
        The estimate's x1 of the last tick (None before the first).
    commit : callable(float or None) -> None
        That x1 after a block.
    """

    dt: float
    arrays: dict[str, np.ndarray]
    preview: bool
    solve: Callable[[float], float]
    state: Callable[[], float | None]
    commit: Callable[[float | None], None]


@dataclass(frozen=True, eq=False)
class PolicyLaw:
    """A learned policy of the estimate (:class:`linear_design.policy.PolicyController`)
    evaluated in the kernel: u = s · clip(π(x̂ / scale), −1, 1), π a multilayer perceptron
    with tanh between its affine layers.

    The kernel computes what the controller's NumPy code computes, with the same
    routines: each layer's product by BLAS (``dgemv``; ``ddot`` for a one-output layer),
    as NumPy's ``h @ W.T`` calls it, and the tanh by NumPy's own loop for float64 arrays
    (its SIMD code, whose results differ from the C library's ``tanh`` in about a quarter
    of inputs), reached through NumPy's ``_get_strided_loop`` (NEP 43, there for compiled
    callers such as Numba). :class:`LawState` checks the two bit for bit on a set of
    states before it uses the kernel's; on any difference (another BLAS build, say) the
    law stays in Python (``FeedbackLaw.command``).

    Attributes
    ----------
    weights : tuple of ndarray
        Layer i's matrix, shape (n_{i+1}, n_i), C-contiguous float64.
    biases : tuple of ndarray
        Shape (n_{i+1},) each; the last layer has one output.
    scale : ndarray, shape (8,)
        The observation's scale (the policy sees x̂ / scale).
    action_scale : float
        [N] The total force of action 1 (both motors' limit).
    reference : callable(x_hat (8,)) -> float
        The controller's own command of an estimate, without side effects (the check's
        reference).
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    scale: np.ndarray
    action_scale: float
    reference: Callable[[np.ndarray], float]


@dataclass(frozen=True, eq=False)
class FeedbackLaw:
    """A controller as the compiled loop runs it: u = −K x̂, a sliding-mode law on x̂, or its own Python tick.

    Attributes
    ----------
    K : ndarray, shape (8,)
        [N per SI state unit] (unused with ``sliding``).
    filter : tuple of ndarray or None
        (Ad (8, 8), Bd1 (8,), C (m, 8), D1 (m,)) of the Kalman filter, C-contiguous;
        None: the controller uses the true state (oracle).
    gains : callable(n) -> ndarray, shape (g, 8, m)
        The filter's gains K_0 … K_{g−1}, with g >= n or the sequence final (then its
        last gain holds from g on). None with ``filter`` None.
    state : callable() -> (x_hat (8,), k, u_applied)
        The controller's estimate, filter steps taken and last applied force [N].
    commit : callable(x_hat_rows (nb, 8), s_rows (nb,), k, u_applied) -> None
        Hands the block's estimates (and, for a sliding law, its surface values) back:
        they become the controller's logs and state.
    sliding : SlidingLaw or None
        The sliding-mode law instead of −K x̂.
    tick : callable(t, y, x_true) -> float or None
        The controller's own tick instead of either (:meth:`python`).
    command : callable(t, y, x_hat) -> float or None
        The controller's own law of the estimate instead of −K x̂ or ``sliding``: the
        kernel runs the filter (``filter``, or takes the true state) and calls it, in
        Python, with the tick's reading and estimate (gain switching, MPC, a policy of
        the estimate or the true state).
    force_limit_per_motor : float or None
        [N] The limit the controller's filter clips the applied force to.
    switching : SwitchingLaw or None
        Gain switching run in the kernel, with ``command`` the same law in Python for
        runs ticked at another rate than the spectrum's (there the controller's own
        check raises its error).
    preview_qp : PreviewQPLaw or None
        A preview MPC's QP vectors formed in the kernel and its solve called back,
        instead of ``command``.
    policy : PolicyLaw or None
        A learned policy evaluated in the kernel, instead of ``command`` where the
        kernel's evaluation matches the controller's (``command`` the same law in Python).
    name : str or None
        How a bad command's error names the controller (:func:`plan` sets it to the
        Python loop's :func:`halfcar_mj.loop.controller_name`, so both loops say the same).
    """

    K: np.ndarray
    filter: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
    gains: Callable[[int], np.ndarray] | None
    state: Callable[[], tuple[np.ndarray, int, float]]
    commit: Callable[[np.ndarray, np.ndarray, int, float], None]
    sliding: SlidingLaw | None = None
    #: A law the kernel does not know, called every tick (``K``, ``filter``, ``sliding`` unused).
    tick: Callable[[float, np.ndarray, np.ndarray], float] | None = None
    #: A law of the kernel's estimate, called every tick after the filter (``K``, ``sliding`` unused).
    command: Callable[[float, np.ndarray, np.ndarray], float] | None = None
    #: The per-motor limit [N] the controller's filter assumes the force was clipped to
    #: (None: the run's); :func:`plan` leaves a law with another limit than the run's to
    #: the controller's own tick, whose filter uses its own.
    force_limit_per_motor: float | None = None
    switching: SwitchingLaw | None = None
    preview_qp: PreviewQPLaw | None = None
    policy: PolicyLaw | None = None
    name: str | None = None

    @classmethod
    def python(cls, tick: Callable[[float, np.ndarray, np.ndarray], float]) -> "FeedbackLaw":
        """The law of a controller that only has its ``tick`` (skyhook, groundhook, a
        policy of the readings, a filterpy filter, a user's own): the kernel runs the car
        and the sensors and calls it, in Python, for each command, with the same
        arguments as the Python loop (fresh arrays)."""
        return cls(K=np.zeros(8), filter=None, gains=None, state=lambda: (np.zeros(8), 0, 0.0),
                   commit=lambda *a: None, tick=tick)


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
SW_STATE = ("N", "hop", "threshold", "half_hysteresis", "dwell", "which", "t_switch", "n", "dominant")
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
#: action scale, the address of the scale (8,), NumPy's float64 tanh loop (its function,
#: context and auxiliary data, :func:`numpy_tanh_loop`), then per layer n_out, n_in and
#: the addresses of its matrix and bias.
PL_LAYERS, PL_ACTION, PL_SCALE, PL_TANH_FN, PL_TANH_CTX, PL_TANH_AUX = range(LAW_SIZE, LAW_SIZE + 6)
PL_LAYER0 = LAW_SIZE + 6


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


_TANH: list = []  # [(function, context, auxdata addresses, the capsule owning them) or None]


def numpy_tanh_loop() -> tuple[int, int, int] | None:
    """NumPy's strided loop of ``np.tanh`` for float64 arrays: the addresses of its
    function, context and auxiliary data (a ``PyArrayMethod_StridedLoop``: int
    (context, char **data, npy_intp *dimensions, npy_intp *strides, auxdata)), kept
    alive for the process; None where NumPy lacks ``_get_strided_loop`` (it has it from
    1.24 on) or its layout differs."""
    if not _TANH:
        loop = None
        try:
            _, info = np.tanh._resolve_dtypes_and_context((np.dtype(np.float64), np.dtype(np.float64)))
            np.tanh._get_strided_loop(info)
            get = ctypes.pythonapi.PyCapsule_GetPointer
            get.restype, get.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
            # struct {strided_loop, context, auxdata, requires_pyapi, no_floatingpoint_errors}
            fn, ctx, aux = (ctypes.c_void_p * 3).from_address(get(info, b"numpy_1.24_ufunc_call_info"))
            loop = (int(fn), int(ctx or 0), int(aux or 0), info)
        except (AttributeError, TypeError, ValueError):
            loop = None
        _TANH.append(loop)
    return None if _TANH[0] is None else _TANH[0][:3]


#: The policies whose kernel evaluation was checked against their own, by digest of their
#: numbers: True where every checked state gave the same bits.
_POLICY_CHECKED: dict[bytes, bool] = {}


def _policy_matches(pl: PolicyLaw, law: np.ndarray) -> bool:
    """Whether the kernel's evaluation of ``law`` equals ``pl.reference`` bit for bit on
    65 states: zero and 64 drawn at 1.5 times the observation's scale (standard
    deviation: the clip's both sides and the tanh's curved range). Kept by the network's
    numbers (what the kernel evaluates), once a process."""
    h = hashlib.blake2b(digest_size=16)
    for a in (*pl.weights, *pl.biases, pl.scale, np.array([pl.action_scale])):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    key = h.digest()
    if key not in _POLICY_CHECKED:
        xs = np.vstack([np.zeros(8), np.random.default_rng(0).normal(scale=1.5, size=(64, 8)) * pl.scale])
        got = _kernel().policy_forces(law, xs)
        want = np.array([pl.reference(x.copy()) for x in xs])
        _POLICY_CHECKED[key] = bool(np.array_equal(got.view(np.int64), want.view(np.int64)))
    return _POLICY_CHECKED[key]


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
        where NumPy's tanh loop is not reachable, the network is not one the kernel
        evaluates (8 inputs, one output, C-contiguous float64 layers), or the kernel's
        evaluation differs from the controller's (:func:`_policy_matches`): the law then
        stays in Python."""
        tanh = numpy_tanh_loop()
        n_in = 8
        if tanh is None or not pl.weights or pl.weights[-1].shape[0] != 1 or pl.scale.shape != (n_in,):
            return None
        law = np.zeros(PL_LAYER0 + 4 * len(pl.weights))
        law[0] = 6.0
        law[PL_LAYERS], law[PL_ACTION] = len(pl.weights), pl.action_scale
        addresses = {PL_SCALE: pl.scale.ctypes.data, PL_TANH_FN: tanh[0], PL_TANH_CTX: tanh[1], PL_TANH_AUX: tanh[2]}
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
        return law if _policy_matches(pl, law) else None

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


def _unavailable(why: str) -> None:
    """Say once, as one RuntimeWarning line, why runs take the Python loop: a missing or
    broken Numba must not slow every run silently (the CLI prints it as one note)."""
    warnings.warn(f"halfcar_mj.compiled: the compiled loop is unavailable ({why}); "
                  "runs take the Python loop (same numbers, slower)", RuntimeWarning, stacklevel=3)


def _build():
    """The compiled kernel (:mod:`halfcar_mj.compiled_kernel`), or None (with one warning)
    without Numba, with its JIT disabled, or without MuJoCo's shared library."""
    try:
        import numba
    except Exception as exc:  # noqa: BLE001 - ImportError, or a broken install raising anything
        _unavailable(f"Numba cannot be imported: {oneline(str(exc)) or type(exc).__name__}")
        return None
    if numba.config.DISABLE_JIT:  # the kernel only exists compiled
        _unavailable("NUMBA_DISABLE_JIT is set")
        return None
    if shared_library() is None:
        _unavailable("MuJoCo's shared library was not found beside its Python bindings")
        return None
    try:
        import halfcar_mj.compiled_kernel as compiled_kernel
    except Exception as exc:  # noqa: BLE001 - e.g. no writable cache location for Numba
        _unavailable(oneline(str(exc)))
        return None
    return compiled_kernel


_KERNEL: list = []  # [kernel or None], built on first use


def available() -> bool:
    """True when Numba and MuJoCo's shared library are there (the compiled loop can run)."""
    if not _KERNEL:
        _KERNEL.append(_build())
    return _KERNEL[0] is not None


def _kernel():
    if not available():
        raise RuntimeError("the compiled loop is not available (no Numba or no MuJoCo shared library)")
    return _KERNEL[0]


def run_block(*args):
    """Run one block of ticks in the compiled kernel (arguments: see ``sim._run_compiled``)."""
    return _kernel().block(*args)


def run_linear_block(*args):
    """Run one block of a linear-engine run in the compiled kernel (see ``linear_design.engine``)."""
    return _kernel().linear_block(*args)


def integrator_code(m: mujoco.MjModel) -> int:
    """The code of the step after a forward pass: Euler, implicit (also implicitfast), or the
    whole ``mj_step`` for RK4, which evaluates its own stages (``sim.integrator_of`` maps it)."""
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER:
        return EULER
    if m.opt.integrator in (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        return IMPLICIT
    return FULL_STEP
