"""``HalfCarSuspension-v0``: the validated MuJoCo half car as a Gymnasium environment.

One step is one 10 ms controller tick of the car of :func:`validation.experiment.simulate`
(the same model, road feed, sensors and noise: :class:`halfcar_mj.sim.Stepper`), so a
policy trained here runs unchanged as the study's controller ``rl`` and its numbers
stand beside LQR, H∞ and MPC.

* **Observation** (``observation=``): ``"sensors"`` (default), the noisy readings of
  the run's sensors (Table 3.1's three, the realistic car's imperfect ones, or the
  ride-height preset's six); ``"kalman"``, the Kalman estimate of the eight states
  (the filter of the estimating controllers); ``"true"``, the true states. Each is
  scaled to order one (:mod:`linear_design.policy`), float32.
* **Action**: the total rear force command as a fraction of the two motors' limit,
  a ∈ [−1, 1] → u = 2 · 2150 · a N (``motor_force_max`` of the parameter set).
* **Reward**: minus the comfort cost of :class:`halfcar_gym.reward.ComfortReward`.
* **Episode**: a road drawn from ``roads`` and a seed drawn from the environment's
  generator at every reset (``options={"road": ..., "seed": ...}`` picks them), for
  ``duration_s`` at ``speed_kmh``; truncated after its ticks. Terminated on a physics
  failure (a MuJoCo warning, a non-finite state: ``info["failure"]`` holds the
  one-line message) and, with ``terminate_on_limits=True``, when a strut passes the
  travel limit or a wheel leaves the road.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

from halfcar_mj import model, seeding
from halfcar_mj.errors import InputError, SimulationError, show
from halfcar_mj.limits import THESIS_LIMITS, DesignLimits
from halfcar_mj.params import WHEELS_PER_AXLE
from halfcar_mj.protocol import applied_force
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_mj.sim import Stepper
from halfcar_gym.randomization import DomainRandomization
from halfcar_gym.reward import TERMS, ComfortReward
from linear_design.policy import OBSERVATIONS, Observer
from validation.experiment import RunConfig, mujoco_car, road_profile

__all__ = ["HalfCarSuspensionEnv", "episode_configs", "action_array", "check_options"]

_COST_KEYS = tuple(f"cost_{k}" for k in TERMS)  # the info's terms

#: The training roads of the committed policy: ISO 8608 classes B and C.
DEFAULT_ROADS: tuple[str, ...] = ("iso:B", "iso:C")


def action_array(action: Any, count: int, parameter: str, allowed: str) -> np.ndarray:
    """``action`` as ``count`` finite floats, or the one-line InputError naming ``parameter``.

    Only real numbers are actions: ``np.asarray(..., dtype=float)`` used to read the
    string "0.5" as 0.5 and to answer "abc", a ragged list or a wrong size with NumPy's
    ValueError. A bool (a truth value is not a force fraction) is refused too.
    """
    if type(action) is np.ndarray and action.shape in ((count,), (count, 1)) and action.dtype.kind == "f" \
            and (math.isfinite(action.flat[0]) if count == 1 else np.isfinite(action).all()):
        return action.reshape(count).astype(float)  # a policy's own array: the common case, checked cheaply
    try:
        a = np.asarray(action)
    except (ValueError, TypeError):  # a ragged list
        a = None
    if a is None or a.dtype.kind not in "iuf" or a.size != count or not np.all(np.isfinite(a)):
        raise InputError(parameter, show(action) if a is None or a.size <= 8 else f"an array of shape {a.shape}",
                         allowed)
    return a.astype(float).reshape(count)


def check_options(options: Any, allowed_keys: tuple[str, ...]) -> dict:
    """``reset``'s ``options`` as a dict: None, or a mapping with only ``allowed_keys``."""
    allowed = (f"None or a dict with {' and '.join(repr(k) for k in allowed_keys)}" if allowed_keys
               else "None or {} (no options on the vector environment)")
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise InputError("options", show(options), allowed)
    unknown = sorted(str(k) for k in options if k not in allowed_keys)
    if unknown:
        raise InputError("options", unknown, allowed)
    return dict(options)


def episode_configs(roads: Sequence[str], *, params: Any, speed_kmh: float, duration_s: float, tire: str,
                    sensors: SensorNoise) -> list[RunConfig]:
    """One validated run configuration per road (seed 0): every option checked before any work."""
    if isinstance(roads, str) or not isinstance(roads, Sequence) or not roads:
        raise InputError("roads", roads, "a non-empty sequence of road specs such as ('iso:B', 'iso:C')")
    return [RunConfig(params=params, road=r, speed_kmh=speed_kmh, duration_s=duration_s, tire=tire,
                      sensors=sensors, engine="mujoco") for r in roads]


class HalfCarSuspensionEnv(gym.Env):
    """The MuJoCo half car, one controller tick per step (see the module docstring).

    Parameters
    ----------
    params : str or VehicleParams, keyword-only
        The car (``thesis_code``, ``realistic``, a TOML path, ...).
    roads : sequence of str, keyword-only
        Road specs an episode's road is drawn from, uniformly.
    speed_kmh : float, keyword-only
    duration_s : float, keyword-only
        Episode length [s], a whole number of sensor periods.
    tire : {"contact", "linear"}, keyword-only
    sensors : SensorNoise, keyword-only
    observation : {"sensors", "kalman", "true"}, keyword-only
    reward : ComfortReward, keyword-only
    terminate_on_limits : bool, keyword-only
    limits : DesignLimits, keyword-only
        The travel limit of ``terminate_on_limits``.
    randomize : DomainRandomization or None, keyword-only
        Each episode's masses, speed and road drawn from it (:mod:`halfcar_gym.randomization`;
        ``roads`` and ``speed_kmh`` then only set the nominal car's observation filter).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, *, params: Any = "thesis_code", roads: Sequence[str] = DEFAULT_ROADS, speed_kmh: float = 40.0,
                 duration_s: float = 10.0, tire: str = "contact", sensors: SensorNoise = TABLE_3_1,
                 observation: str = "sensors", reward: ComfortReward | None = None,
                 terminate_on_limits: bool = False, limits: DesignLimits = THESIS_LIMITS,
                 randomize: DomainRandomization | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None:
            raise InputError("render_mode", render_mode, "None (render a run with `halfcar-mj render`)")
        self.configs = episode_configs(roads, params=params, speed_kmh=speed_kmh, duration_s=duration_s, tire=tire,
                                       sensors=sensors)
        if observation not in OBSERVATIONS:
            raise InputError("observation", observation, f"one of {list(OBSERVATIONS)}")
        if reward is not None and not isinstance(reward, ComfortReward):
            raise InputError("reward", reward, "a halfcar_gym.ComfortReward")
        if not isinstance(limits, DesignLimits):
            raise InputError("limits", limits, "a halfcar_mj.limits.DesignLimits")
        if randomize is not None and not isinstance(randomize, DomainRandomization):
            raise InputError("randomize", randomize, "None or a halfcar_gym.DomainRandomization")
        self.randomize = randomize
        self._cars: dict = {}  # randomised episodes' cars, by (car, speed)
        self._reward_scale = 1.0
        self.roads = tuple(roads)
        self.reward_spec = reward or ComfortReward()
        self.terminate_on_limits = bool(terminate_on_limits)
        self.limits = limits
        c = self.configs[0]
        self.vehicle = c.vehicle
        self.n_ticks = c.n_ticks
        self.u_max = WHEELS_PER_AXLE * c.vehicle.motor_force_max
        self.static_load = c.vehicle.static_axle_load()
        self.observer = Observer(observation, c.vehicle, speed_mps=c.speed_mps, dt=c.control_dt_s, noise=sensors)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.observer.size,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.stepper: Stepper | None = None
        self.config: RunConfig | None = None
        self._car = None
        self._obs = np.zeros(self.observer.size, dtype=np.float32)
        self._signals, self._terms = np.zeros((1, 6)), np.zeros((1, 5))

    # ------------------------------------------------------------------ episode
    def _pick(self, options: dict | None) -> RunConfig:
        options = check_options(options, ("road", "seed"))
        i = int(self.np_random.integers(len(self.configs)))
        seed = int(self.np_random.integers(2**31))
        config = self.configs[i]
        if self.randomize is not None:
            car, speed, road = self.randomize.draw(self.np_random, self.vehicle)
            config = config.replace(params=car, speed_kmh=speed, road=road)
        if "road" in options:
            config = config.replace(road=options["road"])
        return config.replace(seed=options.get("seed", seed))

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.config = c = self._pick(options)
        # The episode's road written into the environment's own car where its grid allows
        # (the compiled model's heightfield), else a car of its own.
        if self.randomize is not None:  # one car per (masses, speed) level, the road written into it
            key = (c.vehicle, c.speed_kmh, c.road.split(":", 1)[0])  # a pothole's grid is finer
            self._car = self._cars.get(key)
            self.static_load = c.vehicle.static_axle_load()
            self._reward_scale = self.randomize.reward_scale(c.road, c.speed_kmh)
        car = None if self._car is None else model.with_road(self._car, *road_profile(c), in_place=True)
        self._car = car = mujoco_car(c) if car is None else car
        if self.randomize is not None:
            self._cars[key] = car
        # The seed's noise and sensor-chain streams, as simulate draws them (halfcar_mj.seeding).
        last = self.stepper if self.stepper is not None and self.stepper.car.model is car.model else None
        self.stepper = Stepper(car, n_ticks=c.n_ticks, data=None if last is None else last.d, rng=seeding.stream(c.seed, seeding.SENSOR_NOISE),
                               chain_rng=seeding.stream(c.seed, seeding.SENSOR_CHAIN),
                               coupling=c.coupling, noise=c.sensors, estimator=self.observer.estimator)
        self.observer.reset()
        if self.stepper.compiled:
            # the compiled loop's array the policy observes, written in place at each tick (the
            # readings, or the estimate: the observer's filter or the true state)
            self._src = self.stepper.y_meas if self.observer.observation == "sensors" else self.stepper.x_hat
        self._obs = self._observe()
        return self._obs.copy(), {"road": c.road, "seed": c.seed, "t": 0.0}

    def _observe(self) -> np.ndarray:
        st = self.stepper
        if not st.compiled:
            return self.observer(st.y_meas, st.x).astype(np.float32)
        return (self._src / self.observer.scale).astype(np.float32)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        st = self.stepper
        if st is None:
            raise InputError("step", "before reset", "reset() first")
        a = action_array(action, 1, "action", "one finite number in [-1, 1] (the fraction of the motors' force)")
        u = self.u_max * min(max(float(a[0]), -1.0), 1.0)
        x3, x4 = float(st.x[2]), float(st.x[3])
        try:
            st.advance(u)
        except SimulationError as exc:
            self.stepper = None
            return self._obs.copy(), 0.0, True, False, {"failure": str(exc), "t": st.t}
        if not st.compiled:  # (the compiled loop's filter has it)
            self.observer.remember(applied_force(u, self.vehicle.motor_force_max))
        self.reward_spec.tick_terms(st.car, x3, x4, st.sens, self.static_load, self._signals, self._terms)
        costs = self._terms[0].tolist()
        tires = self._signals[0, 4:6]
        self._obs = obs = self._observe()
        info: dict[str, Any] = {"t": st.t, "u": u}
        info.update(zip(_COST_KEYS, costs))
        terminated = False
        if self.terminate_on_limits:
            travel = max(abs(x3), abs(x4))
            off = bool(tires[0] <= 0.0 or tires[1] <= 0.0)
            if travel > self.limits.travel_m or off:
                terminated = True
                info["limit"] = "travel" if travel > self.limits.travel_m else "liftoff"
        truncated = st.k >= st.n_ticks and not terminated
        return obs.copy(), -sum(costs) * self._reward_scale, terminated, truncated, info
