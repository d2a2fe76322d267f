"""The controllers' laws as the compiled closed loop runs them, and each law's numerical step.

Both layers import this module (it imports neither MuJoCo nor Numba): the controllers of
:mod:`linear_design` describe their law with these dataclasses (``compiled_law()``), and
the kernel and the controllers' Python ticks call the same steps through
:func:`halfcar_mj.jit.compiled`. The steps live here, not beside their theory in
``linear_design``, because the compiled loop may not import ``linear_design`` and Numba
cannot cache a kernel handed its functions as arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["FeedbackLaw", "SlidingLaw", "SwitchingLaw", "PreviewQPLaw", "PolicyLaw", "kalman_update",
           "sliding_command", "switch_choice", "qp_vectors", "mlp_layer", "clipped_action", "sampled_reading",
           "sampled_step"]


@dataclass(frozen=True)
class SlidingLaw:
    """The sliding-mode reaching law u = −(K_a A x̂ + η ψ(K_a x̂)) / (K_a B) (Section 5.4).

    Attributes
    ----------
    Ka, KaA : ndarray, shape (8,)
        The surface S = K_a x and K_a A.
    KaB, eta : float
        K_a B and the reaching gain η [m/s²].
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
    :class:`linear_design.switching.GainSwitching`): u = −K1 x̂ or −K2 x̂. The kernel keeps
    the ring buffer of the SMA readings, chooses the gain every tick and calls
    :attr:`analyse` back when a window completes (every ``hop`` ticks).

    Attributes
    ----------
    K1, K2 : ndarray, shape (8,)
    threshold_hz, half_hysteresis_hz, dwell_s : float
        [Hz], half the hysteresis band [Hz], [s].
    hop : int
        The samples between windows (the window is the ring's length).
    fs_hz : float
        The spectrum's rate [Hz]; the kernel runs the law only at ticks of 1/fs.
    analyse : callable(ring (N,), n) -> float
        The dominant frequency [Hz] of the window in ``ring`` (the ring buffer after
        ``n`` samples, oldest at index n mod N).
    state : callable() -> (ring (N,), n, dominant [Hz] or NaN, which (0 or 1), t_switch [s])
    commit : callable(rows (nb, 3), ring (N,), n, dominant, which, t_switch) -> None
        A block's ticks (dominant frequency or NaN, gain in use, t) and the law's state
        after it.
    """

    K1: np.ndarray
    K2: np.ndarray
    threshold_hz: float
    half_hysteresis_hz: float
    dwell_s: float
    hop: int
    fs_hz: float
    analyse: Callable[[np.ndarray, int], float]
    state: Callable[[], tuple[np.ndarray, int, float, int, float]]
    commit: Callable[[np.ndarray, np.ndarray, int, float, int, float], None]


@dataclass(frozen=True, eq=False)
class PreviewQPLaw:
    """A preview MPC's tick (:class:`linear_design.mpc.PreviewMPC`) up to its QP solve: the
    kernel forms the QP's vectors (:func:`qp_vectors`) in the controller's own arrays and
    calls :attr:`solve` (DAQP) back.

    Attributes
    ----------
    dt : float
        The tick [s] the front road velocity is differenced over.
    arrays : dict of str to ndarray
        The controller's arrays the kernel writes, ``qp_vectors``' arguments by name.
    preview : bool
    solve : callable(t) -> float
        The command [N] from the QP the kernel has just written.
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
    """A learned policy of the estimate (:class:`linear_design.policy.PolicyController`):
    u = s · clip(π(x̂ / scale), −1, 1), π a tanh network, each layer :func:`mlp_layer`.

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
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    scale: np.ndarray
    action_scale: float


@dataclass(frozen=True, eq=False)
class FeedbackLaw:
    """A controller as the compiled loop runs it: u = −K x̂, a sliding-mode law on x̂, or its own Python tick.

    Attributes
    ----------
    K : ndarray, shape (8,)
        [N per SI state unit] (unused with another law).
    filter : tuple of ndarray or None
        (Ad (8, 8), Bd1 (8,), C (m, 8), D1 (m,)) of the Kalman filter; None: the true state.
    gains : callable(n) -> ndarray, shape (g, 8, m), or None
        The filter's gains K_0 … K_{g−1}, g >= n or the sequence final (its last gain
        holding from g on).
    state : callable() -> (x_hat (8,), k, u_applied)
        The controller's estimate, filter steps taken and last applied force [N].
    commit : callable(x_hat_rows (nb, 8), s_rows (nb,), k, u_applied) -> None
        The block's estimates (and a sliding law's surface values), back to the controller.
    sliding, switching, preview_qp, policy : the law run in the kernel, or None
        Gain switching, the MPC and the policy also give ``command``, the same law in
        Python, for where the kernel does not run theirs (another tick rate than the
        spectrum's, a network of another shape).
    tick : callable(t, y, x_true) -> float or None
        The controller's own tick instead of any law (:meth:`python`).
    command : callable(t, y, x_hat) -> float or None
        The controller's own law of the kernel's estimate (or the true state), in Python.
    force_limit_per_motor : float or None
        [N] The limit the controller's filter clips the applied force to.
    name : str or None
        How a bad command's error names the controller (as the Python loop names it).
    action : bool
        The command is the caller's, set before each tick (an environment's action); the
        kernel only estimates, with ``filter``, what the caller observes.
    """

    K: np.ndarray
    filter: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
    gains: Callable[[int], np.ndarray] | None
    state: Callable[[], tuple[np.ndarray, int, float]]
    commit: Callable[[np.ndarray, np.ndarray, int, float], None]
    sliding: SlidingLaw | None = None
    tick: Callable[[float, np.ndarray, np.ndarray], float] | None = None
    command: Callable[[float, np.ndarray, np.ndarray], float] | None = None
    force_limit_per_motor: float | None = None
    switching: SwitchingLaw | None = None
    preview_qp: PreviewQPLaw | None = None
    policy: PolicyLaw | None = None
    name: str | None = None
    action: bool = False

    @classmethod
    def python(cls, tick: Callable[[float, np.ndarray, np.ndarray], float]) -> "FeedbackLaw":
        """The law of a controller that only has its ``tick`` (skyhook, a filterpy filter,
        a user's own): the kernel calls it for each command, as the Python loop does."""
        return cls(K=np.zeros(8), filter=None, gains=None, state=lambda: (np.zeros(8), 0, 0.0),
                   commit=lambda *a: None, tick=tick)

    @classmethod
    def caller(cls, filter: "tuple[np.ndarray, ...] | None" = None,
               gains: Callable[[int], np.ndarray] | None = None) -> "FeedbackLaw":
        """The caller's command at each tick (an environment's action), the kernel estimating
        what the caller observes with ``filter`` and ``gains`` (none: the true state)."""
        return cls(K=np.zeros(8), filter=filter, gains=gains, state=lambda: (np.zeros(8), 0, 0.0),
                   commit=lambda *a: None, action=True)



# ---------------------------------------------------------------- the laws' steps
# Plain functions in Numba's subset of NumPy, each called through halfcar_mj.jit.compiled
# by the kernel and by the controllers' Python ticks.

def kalman_update(Ad, Bd1, C, D1, K, x_hat, y, u, predict):
    """One step of the Kalman filter with a precomputed gain (Section 3.2.1,
    :class:`linear_design.kalman.KalmanEstimator`): x̂(k|k) from x̂(k−1|k−1).

    Parameters
    ----------
    Ad : ndarray, shape (8, 8)
    Bd1 : ndarray, shape (8,)
    C : ndarray, shape (m, 8)
    D1 : ndarray, shape (m,)
    K : ndarray, shape (8, m)
        The gain of this step.
    x_hat : ndarray, shape (8,)
    y : ndarray, shape (m,)
        The reading [SI].
    u : float
        [N] The force applied since the last reading (its prediction input and feedthrough).
    predict : bool
        False for the first reading, which updates the prior x̂(0|0) directly.

    Returns
    -------
    ndarray, shape (8,)
    """
    # ndarray.dot (BLAS dgemv, as Numba's np.dot), not @: cheaper at this size.
    xp = Ad.dot(x_hat) + Bd1 * u if predict else x_hat
    return xp + K.dot((y - D1 * u) - C.dot(xp))


def sliding_command(Ka, KaA, KaB, eta, phi, x):
    """The sliding-mode reaching law u = −(K_a A x + η ψ(S)) / (K_a B) and S = K_a x (Section 5.4).

    ``phi`` [m/s] is the boundary layer (ψ = sat(S/φ)); 0 gives ψ = sign(S). Returns
    (u [N], S [m/s]).
    """
    S = np.dot(Ka, x)
    if phi == 0.0:
        psi = np.sign(S)
    else:
        psi = S / phi
        if psi < -1.0:
            psi = -1.0
        elif psi > 1.0:
            psi = 1.0
    return -(np.dot(KaA, x) + eta * psi) / KaB, S


def switch_choice(which, f, t, t_switch, threshold_hz, half_hysteresis_hz, dwell_s):
    """The gain in use after this tick of gain switching (Section 7.2.2): K2 (1) once the
    dominant frequency ``f`` [Hz] reaches the threshold plus half the hysteresis, K1 (0)
    once it falls below it minus half, no sooner than ``dwell_s`` after the last switch
    (at ``t_switch``). Returns (which, t_switch)."""
    if which == 0:
        want = 1 if f >= threshold_hz + half_hysteresis_hz else 0
    else:
        want = 0 if f < threshold_hz - half_hysteresis_hz else 1
    if want != which and t - t_switch >= dwell_s - 1e-9:
        return want, t
    return which, t_switch


def qp_vectors(x, v_front, front, at_j, at_frac, at_frac_right, at_kind, preview, fx, fw, tx_m, tw, l0, u0, q,
               l, u):
    """One tick's QP vectors of the preview MPC (:class:`linear_design.mpc.PreviewMPC`), in place.

    ``front`` (m,) gets ``v_front`` appended (the oldest entry dropped); the rear road
    over the horizon is ``np.interp`` of it at fixed points x_i that ``at_j``, ``at_frac``
    (x − j), ``at_frac_right`` (x − (j + 1)) and ``at_kind`` describe (kind 0: inside the
    interval from ``front[j]`` to ``front[j + 1]``; 1: ``front[j]`` itself, as
    ``np.interp`` returns at a sample point and beyond either end), or zeros without
    ``preview``; then q = fx x + fw w_r (into ``q``) and the travel rows' bounds
    l0 − (tx x + tw w_r) and u0 − (…) (into the last rows of ``l`` and ``u``).
    """
    m = front.shape[0]
    for i in range(m - 1):
        front[i] = front[i + 1]
    front[m - 1] = v_front
    n_h = at_j.shape[0]
    wr = np.zeros(n_h)
    if preview:
        for i in range(n_h):
            j = at_j[i]
            if at_kind[i] == 1:
                wr[i] = front[j]
            else:
                # numpy's interp: the slope over a unit step, then slope·(x − x_j) + y_j;
                # where that is NaN, from the right end, then y_j if the ends are equal.
                slope = (front[j + 1] - front[j]) / 1.0
                r = slope * at_frac[i] + front[j]
                if np.isnan(r):
                    r = slope * at_frac_right[i] + front[j + 1]
                    if np.isnan(r) and front[j] == front[j + 1]:
                        r = front[j]
                wr[i] = r
    qv = fx.dot(x) + fw.dot(wr)
    for i in range(qv.shape[0]):
        q[i] = qv[i]
    tx = tx_m.dot(x) + tw.dot(wr)
    n_f = l.shape[0] - tx.shape[0]
    for i in range(tx.shape[0]):
        l[n_f + i] = l0[n_f + i] - tx[i]
        u[n_f + i] = u0[n_f + i] - tx[i]


def mlp_layer(W, b, h, activation):
    """One layer of a policy's network, W h + b, then ``activation``: 0 none (the output
    layer), 1 tanh, 2 ReLU. W (n_out, n_in), b (n_out,), h (n_in,)."""
    z = W.dot(h) + b
    if activation == 1:
        return np.tanh(z)
    if activation == 2:
        return np.maximum(z, 0.0)
    return z


def clipped_action(a, action_scale):
    """The policy's force [N]: ``action_scale`` · clip(a, −1, 1), NaN kept (a bad command)."""
    if a < -1.0:
        a = -1.0
    elif a > 1.0:
        a = 1.0
    return action_scale * a


def sampled_reading(Cy, Dy, x, u):
    """The linear engine's reading y = C_y x + D_y u (Eq 2.6; ``linear_design.engine``):
    ``Cy`` (m, 8), ``Dy`` (m,), ``x`` (8,), ``u`` [N] the held force."""
    return Cy.dot(x) + Dy * u


def sampled_step(Phi, gam, x, u, r):
    """The linear engine's state one tick on, x ← Φ x + Γ u + r (Eq 2.9 over the period,
    ``r`` (8,) the road's share)."""
    return Phi.dot(x) + gam * u + r
