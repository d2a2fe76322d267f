"""``HalfCarSuspension-v0`` vectorised: B cars' ticks in one compiled call, in threads.

Each car is a single environment's car (its own compiled model with its road, its noise
and its observation's filter: :class:`halfcar_mj.batch.BatchStepper`, B
:class:`halfcar_mj.sim.Stepper` s, so bitwise the single environment's numbers). Every
episode of a batch has the same length, so the B episodes end together; the vector
environment then resets all of them at the next step (Gymnasium's ``NEXT_STEP``
autoreset: that step's actions are ignored, its rewards are 0). A physics failure
ends every episode of the batch (``info["failure"]``). ``terminate_on_limits`` is a
single-environment option: a batch runs its cars to the end.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from halfcar_mj import model
from halfcar_mj.batch import BatchStepper
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.params import WHEELS_PER_AXLE
from halfcar_mj.protocol import applied_force
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_gym.env import DEFAULT_ROADS, action_array, check_options, episode_configs
from halfcar_gym.reward import ComfortReward
from linear_design.batch_control import BatchKalman
from linear_design.policy import OBSERVATIONS, Observer
from validation.experiment import mujoco_car, road_profile

__all__ = ["HalfCarSuspensionVectorEnv"]


class HalfCarSuspensionVectorEnv(VectorEnv):
    """B half cars stepped together (see the module docstring; options as the single env's).

    Parameters
    ----------
    num_envs : int
        B, in [1, 4096].
    nthread : int, keyword-only
        rollout threads (default 2: this project's CI machine).
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 8, *, params: Any = "thesis_code", roads: Sequence[str] = DEFAULT_ROADS,
                 speed_kmh: float = 40.0, duration_s: float = 10.0, tire: str = "contact",
                 sensors: SensorNoise = TABLE_3_1, observation: str = "sensors", reward: ComfortReward | None = None,
                 nthread: int = 2, render_mode: str | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= 4096:
            raise InputError("num_envs", num_envs, "an integer in [1, 4096]")
        if render_mode is not None:
            raise InputError("render_mode", render_mode, "None")
        if observation not in OBSERVATIONS:
            raise InputError("observation", observation, f"one of {list(OBSERVATIONS)}")
        self.configs = episode_configs(roads, params=params, speed_kmh=speed_kmh, duration_s=duration_s, tire=tire,
                                       sensors=sensors)
        if sensors.extended:
            raise InputError("sensors", "ride_height", "Table 3.1's sensors on the vector environment")
        self.num_envs = int(num_envs)
        self.nthread = int(nthread)
        self.reward_spec = reward or ComfortReward()
        c = self.configs[0]
        self.vehicle = c.vehicle
        self.u_max = WHEELS_PER_AXLE * c.vehicle.motor_force_max
        self.static_load = c.vehicle.static_axle_load()
        # The B cars, each on its episode's road (written into its own compiled model).
        self.cars: list = [None] * self.num_envs
        # One observer's scale and filter design for all B cars: their filters in the
        # compiled loop, or in one batch (linear_design.batch_control.BatchKalman) without it.
        self.observer = Observer(observation, c.vehicle, speed_mps=c.speed_mps, dt=c.control_dt_s, noise=sensors)
        est = self.observer.estimator
        self.filters = None if est is None else BatchKalman(est.design, self.num_envs)
        self._u_applied = np.zeros(self.num_envs)
        self._signals, self._terms = np.empty((self.num_envs, 6)), np.empty((self.num_envs, 5))
        size = self.observer.size
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.stepper: BatchStepper | None = None
        self._autoreset = False
        self.episode_roads: list[str] = []
        self.episode_seeds: list[int] = []

    def _observe(self) -> np.ndarray:
        """The B observations, as B single environments' observers make them."""
        st, kind = self.stepper, self.observer.observation
        if kind == "kalman":
            raw = st.x_hat if st.compiled else self.filters.update(st.y_meas, self._u_applied)
        else:
            raw = st.y_meas if kind == "sensors" else st.x
        return (raw / self.observer.scale).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        check_options(options, ())
        # each car's mjData of the last episode, reset and reused where its model is the same
        old = {} if self.stepper is None else {id(st.car.model): st.d for st in self.stepper.steppers}
        self.close_stepper()
        c0 = self.configs[0]
        self.episode_roads, self.episode_seeds = [], []
        for b in range(self.num_envs):
            c = self.configs[int(self.np_random.integers(len(self.configs)))]
            c = c.replace(seed=int(self.np_random.integers(2**31)))
            car = self.cars[b]
            car = None if car is None else model.with_road(car, *road_profile(c), in_place=True)
            self.cars[b] = mujoco_car(c) if car is None else car
            self.episode_roads.append(c.road)
            self.episode_seeds.append(c.seed)
        datas = [old.get(id(car.model)) for car in self.cars]
        self.stepper = BatchStepper(self.cars, n_ticks=c0.n_ticks, seeds=self.episode_seeds, noise=c0.sensors,
                                    nthread=self.nthread, estimator=self.observer.estimator, datas=datas)
        if self.filters is not None:
            self.filters.reset()
        self._u_applied = np.zeros(self.num_envs)
        self._autoreset = False
        self._obs = self._observe()
        return self._obs.copy(), {"road": np.array(self.episode_roads), "seed": np.array(self.episode_seeds)}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        B = self.num_envs
        if self._autoreset:
            obs, info = self.reset()
            return obs, np.zeros(B), np.zeros(B, bool), np.zeros(B, bool), info
        if self.stepper is None:
            raise InputError("step", "before reset", "reset() first")
        a = action_array(actions, B, "actions", f"{B} finite numbers in [-1, 1], one per car (shape ({B},) or "
                         f"({B}, 1))")
        u = self.u_max * np.minimum(np.maximum(a, -1.0), 1.0)  # (np.clip's wrapper costs more than the two)
        st = self.stepper
        x3, x4 = st.x[:, 2].copy(), st.x[:, 3].copy()  # (the stepper's rows are written in place)
        try:
            st.advance(u)
        except SimulationError as exc:
            self._autoreset = True
            return (self._obs.copy(), np.zeros(B), np.ones(B, bool), np.zeros(B, bool),
                    {"failure": np.array([str(exc)] * B)})
        if not st.compiled:  # (the compiled loop's filters have it)
            self._u_applied = applied_force(u, self.vehicle.motor_force_max)
        self._obs = obs = self._observe()
        # the reward of the tick the actions were applied at, as the single env reckons it
        self.reward_spec.tick_terms(self.cars[0], x3, x4, st.sens, self.static_load, self._signals, self._terms)
        reward = -sum(self._terms.T)
        done = st.k >= st.n_ticks
        self._autoreset = done
        return obs, reward, np.zeros(B, bool), np.full(B, done), {"t": np.full(B, st.t)}

    def close_stepper(self) -> None:
        if self.stepper is not None:
            self.stepper.close()
            self.stepper = None

    def close_extras(self, **kwargs: Any) -> None:
        self.close_stepper()
