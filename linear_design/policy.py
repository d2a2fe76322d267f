"""A learned policy as a runtime controller: a small multilayer perceptron run with numpy.

A policy trained by :mod:`halfcar_gym.train` is exported to a design JSON of kind
``"mlp-policy"`` (docs/formats.md, Section 3) and run here without torch. It sees what
:mod:`halfcar_gym` showed it in training, built by the same :class:`Observer`
(:data:`OBSERVATIONS`: the scaled readings, Kalman estimate or true states), and
commands u = clip(a, −1, 1) · 2 · ``motor_force_max`` (docs/rl.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from halfcar_mj import jit
from halfcar_mj.laws import FeedbackLaw, PolicyLaw, clipped_action, mlp_layer
from halfcar_mj.errors import InputError
from halfcar_mj.params import WHEELS_PER_AXLE, VehicleParams
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from linear_design import kalman, thesis
from linear_design.estimating import EstimatingController, kernel_filter
from linear_design.plant import plant

__all__ = ["OBSERVATIONS", "SENSOR_SCALE", "STATE_SCALE", "ACTIVATIONS", "Observer", "MLP", "PolicyController",
           "check_policy_design"]

#: What a policy can be shown: the readings over :data:`SENSOR_SCALE`, the Kalman
#: estimate or the true states over :data:`STATE_SCALE`.
OBSERVATIONS: tuple[str, ...] = ("sensors", "kalman", "true")
#: Scale of the readings [m/s², rad/s, m/s²] (and, with the ride-height preset, the
#: front hub [m/s²] and the two deflections [m]): roughly their peak on an ISO class C
#: road at 40 km/h, so the policy's inputs are of order one.
SENSOR_SCALE = np.array([10.0, 0.2, 2.0, 10.0, 0.05, 0.05])
#: Scale of the thesis states x1..x8 [m, m, m, m, m/s, m/s, rad/s, m/s]: tire and strut
#: deflections, hub velocities, pitch rate, heave velocity, likewise.
STATE_SCALE = np.array([0.01, 0.01, 0.05, 0.05, 0.5, 0.5, 0.2, 0.3])
ACTIVATIONS: tuple[str, ...] = ("tanh", "relu")


class Observer:
    """The policy's input vector from a tick's readings (and true state), in training and in use.

    Parameters
    ----------
    observation : {"sensors", "kalman", "true"}
    params : VehicleParams
        The car the Kalman filter is designed for (``"kalman"``) and whose motor limit
        the applied force is clipped to.
    speed_mps, dt, q : float
        [m/s], sensor period [s], the filter's road process noise [m²/s] (Table 5.3's 0.076).
    noise : SensorNoise
        The run's sensors (the filter is designed for their channels and variances).
    """

    def __init__(self, observation: str, params: VehicleParams, *, speed_mps: float, dt: float = TABLE_3_1.period_s,
                 noise: SensorNoise = TABLE_3_1, q: float = thesis.ROAD_PROCESS_NOISE_Q) -> None:
        if observation not in OBSERVATIONS:
            raise InputError("observation", observation, f"one of {list(OBSERVATIONS)}")
        self.observation = observation
        self.estimator = None
        if observation == "kalman":
            design_plant = plant(params, speed_mps=speed_mps, coupling="physical", active=True)
            self.estimator = kalman.KalmanEstimator(kalman.design(design_plant, dt=dt, q=q, noise=noise))
        m = len(noise.variances)
        self.size = m if observation == "sensors" else 8
        self.scale = SENSOR_SCALE[:m] if observation == "sensors" else STATE_SCALE
        self.u_applied = 0.0

    def reset(self) -> None:
        """Forget the estimate and the remembered force (a new run)."""
        self.u_applied = 0.0
        if self.estimator is not None:
            self.estimator.reset()

    def raw(self, y: np.ndarray, x_true: np.ndarray) -> np.ndarray:
        """The unscaled quantity the policy sees this tick: y, x̂ (filter fed the last applied force) or x."""
        if self.observation == "sensors":
            return np.array(y, dtype=float)
        if self.observation == "true":
            return np.array(x_true, dtype=float)
        return np.array(self.estimator.step(y, self.u_applied), dtype=float)

    def __call__(self, y: np.ndarray, x_true: np.ndarray) -> np.ndarray:
        """The policy's input this tick, shape (size,): :meth:`raw` over the scale."""
        return self.raw(y, x_true) / self.scale

    def remember(self, u_applied: float) -> None:
        """The total force the motors delivered from this tick on [N] (the filter's next input)."""
        self.u_applied = float(u_applied)


@dataclass(frozen=True)
class MLP:
    """A multilayer perceptron: affine layers with an activation between them, the last linear.

    Attributes
    ----------
    weights, biases : tuple of ndarray
        Layer i maps n_i inputs to n_{i+1} outputs: shapes (n_{i+1}, n_i), (n_{i+1},).
    activation : {"tanh", "relu"}
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    activation: str = "tanh"

    @property
    def n_in(self) -> int:
        return int(self.weights[0].shape[1])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Outputs for inputs ``x`` of shape (n_in,) or (B, n_in): each layer
        :func:`halfcar_mj.laws.mlp_layer`, the compiled loop's own."""
        h = np.ascontiguousarray(x, dtype=float)
        if h.ndim == 2:
            return np.array([self(row) for row in h]).reshape(h.shape[0], -1)
        layer = jit.compiled(mlp_layer)
        act, last = (1 if self.activation == "tanh" else 2), len(self.weights) - 1
        for i, (W, b) in enumerate(zip(self.weights, self.biases)):
            h = layer(W, b, h, 0 if i == last else act)
        return h

    @classmethod
    def from_design(cls, design: dict) -> "MLP":
        return cls(weights=tuple(np.asarray(layer["W"], dtype=float) for layer in design["layers"]),
                   biases=tuple(np.asarray(layer["b"], dtype=float) for layer in design["layers"]),
                   activation=design.get("activation", "tanh"))


@dataclass
class PolicyController(EstimatingController):
    """u = clip(π(o), −1, 1) · 2 F_max, o from :class:`Observer` (see the module docstring).

    Parameters
    ----------
    mlp : MLP
    observer : Observer
    force_limit_per_motor : float
        [N]
    name : str
    """

    mlp: MLP
    observer: Observer
    force_limit_per_motor: float
    name: str = "rl"
    active: bool = True
    events: list[dict[str, Any]] = field(default_factory=list)
    #: The Kalman (or true) states the policy saw, one per tick; None for a policy that
    #: sees the readings: it has no estimate, and a run records none.
    x_hat_log: list[np.ndarray] | None = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if self.mlp.n_in != self.observer.size:
            raise InputError("layers", f"{self.mlp.n_in} inputs",
                             f"{self.observer.size} inputs (observation '{self.observer.observation}')")
        self.estimator = self.observer.estimator
        if self.observer.observation == "sensors":
            self.x_hat_log = None

    @property
    def oracle(self) -> bool:
        return self.observer.observation == "true"

    def reset(self) -> None:
        self.observer.reset()
        self.events.clear()
        if self.x_hat_log is not None:
            self.x_hat_log.clear()

    def tick(self, t: float, y: np.ndarray, x_true: np.ndarray) -> float:
        """Total force command [N]."""
        raw = self.observer.raw(y, x_true)
        if self.x_hat_log is not None:
            self.x_hat_log.append(raw)
        return self._command(raw)

    def _force(self, raw: np.ndarray) -> float:
        """The total force command [N] of what the policy sees unscaled (no side effect)."""
        a = float(self.mlp(raw / self.observer.scale)[0])
        return float(clipped_action(a, WHEELS_PER_AXLE * self.force_limit_per_motor))

    def _command(self, raw: np.ndarray) -> float:
        u = self._force(raw)
        self.observer.remember(self.applied(u))
        return u

    def compiled_law(self) -> FeedbackLaw | None:
        """For :mod:`halfcar_mj.compiled`, a policy that sees the Kalman estimate or the
        true state: the filter (or the state) in the kernel, and a tanh network there too
        (:class:`halfcar_mj.laws.PolicyLaw`: the same layer function as :class:`MLP`'s), else
        called here. None for one that sees the readings (the kernel
        calls its tick), a filterpy filter or a subclass with its own tick, observation
        or applied force."""
        obs = self.observer
        est = obs.estimator
        cls = type(self)
        if (cls.tick is not PolicyController.tick or cls.applied is not EstimatingController.applied
                or type(obs).raw is not Observer.raw or type(obs).remember is not Observer.remember):
            return None  # a subclass that observes or remembers otherwise
        if obs.observation == "sensors" or not kernel_filter(est):
            return None

        def commit(rows: np.ndarray, _surface: np.ndarray, k: int, u_applied: float) -> None:
            self.x_hat_log.extend(rows)
            obs.u_applied = u_applied
            if est is not None:
                est.set_state(rows[-1], k)

        return FeedbackLaw(
            K=np.zeros(8), filter=None if est is None else est.matrices,
            gains=None if est is None else est.gains_through,
            state=lambda: (np.zeros(8) if est is None else est.x_hat, 0 if est is None else est.k, obs.u_applied),
            commit=commit, command=lambda t, y, x_hat: self._command(x_hat),
            force_limit_per_motor=float(self.force_limit_per_motor), policy=self._kernel_policy())

    def _kernel_policy(self) -> PolicyLaw | None:
        """The network for the kernel (None: a ReLU network, a subclass that commands or
        forces otherwise, or a network of another kind of MLP: the law stays here)."""
        cls, mlp = type(self), self.mlp
        if (cls._command is not PolicyController._command or cls._force is not PolicyController._force
                or type(mlp) is not MLP or mlp.activation != "tanh"):
            return None
        return PolicyLaw(weights=tuple(np.ascontiguousarray(W, dtype=np.float64) for W in mlp.weights),
                         biases=tuple(np.ascontiguousarray(b, dtype=np.float64) for b in mlp.biases),
                         scale=np.ascontiguousarray(self.observer.scale, dtype=np.float64),
                         action_scale=float(WHEELS_PER_AXLE * self.force_limit_per_motor))


def check_policy_design(data: dict, fail, real) -> None:
    """Validate an ``"mlp-policy"`` design's fields.

    ``fail(key, value, allowed)`` makes the error, ``real(v)`` tells a finite number (not
    a boolean, not an integer beyond the float range).
    """
    obs = data.get("observation")
    if obs not in OBSERVATIONS:
        raise fail("observation", obs, f"one of {list(OBSERVATIONS)}")
    act = data.get("activation", "tanh")
    if act not in ACTIVATIONS:
        raise fail("activation", act, f"one of {list(ACTIVATIONS)}")
    layers = data.get("layers")
    allowed = ("a non-empty list of {\"W\": [[numbers]], \"b\": [numbers]} whose shapes chain from the "
               "observation's size to one output, at most 4096 units a layer")
    if not isinstance(layers, list) or not layers or len(layers) > 16:
        raise fail("layers", "missing" if layers is None else layers, allowed)
    n_prev = None
    for i, layer in enumerate(layers):
        if not isinstance(layer, dict) or set(layer) != {"W", "b"}:
            raise fail("layers", f"layer {i}: {layer!r}"[:60], allowed)
        W, b = layer["W"], layer["b"]
        ok = (isinstance(W, list) and W and len(W) <= 4096 and all(isinstance(r, list) for r in W)
              and isinstance(b, list) and len(b) == len(W))
        if ok:
            width = len(W[0])
            ok = (0 < width <= 4096 and all(len(r) == width for r in W) and (n_prev is None or width == n_prev)
                  and all(real(v) for r in W for v in r) and all(real(v) for v in b))
        if not ok:
            raise fail("layers", f"layer {i}", allowed)
        n_prev = len(W)
    if n_prev != 1:
        raise fail("layers", f"{n_prev} outputs", allowed)

