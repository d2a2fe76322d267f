"""``HalfCarSuspension-v0`` vectorised: B cars in one ``mujoco.rollout`` per tick.

The B cars share one compiled model and each has its own road and noise
(:class:`halfcar_mj.batch.BatchStepper`, bitwise the single car's numbers). Every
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

from halfcar_mj.batch import BatchStepper
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.params import WHEELS_PER_AXLE
from halfcar_mj.protocol import applied_force
from halfcar_mj.sensors import TABLE_3_1, SensorNoise
from halfcar_gym.env import DEFAULT_ROADS, action_array, check_options, episode_configs
from halfcar_gym.reward import ComfortReward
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
        # One compiled car for the batch (its own road is not used: each car is fed its own).
        self.car = mujoco_car(c)
        self.observers = [Observer(observation, c.vehicle, speed_mps=c.speed_mps, dt=c.control_dt_s, noise=sensors)
                          for _ in range(self.num_envs)]
        size = self.observers[0].size
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.stepper: BatchStepper | None = None
        self._autoreset = False
        self.episode_roads: list[str] = []
        self.episode_seeds: list[int] = []

    def _observe(self) -> np.ndarray:
        st = self.stepper
        return np.stack([ob(st.y_meas[b], st.x[b]) for b, ob in enumerate(self.observers)]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        check_options(options, ())
        self.close_stepper()
        c0 = self.configs[0]
        roads, self.episode_roads, self.episode_seeds = [], [], []
        for _ in range(self.num_envs):
            c = self.configs[int(self.np_random.integers(len(self.configs)))]
            s = int(self.np_random.integers(2**31))
            roads.append(road_profile(c.replace(seed=s)))
            self.episode_roads.append(c.road)
            self.episode_seeds.append(s)
        self.stepper = BatchStepper(self.car, roads, n_ticks=c0.n_ticks, seeds=self.episode_seeds,
                                    noise=c0.sensors, nthread=self.nthread)
        for ob in self.observers:
            ob.reset()
        self._autoreset = False
        return self._observe(), {"road": np.array(self.episode_roads), "seed": np.array(self.episode_seeds)}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        B = self.num_envs
        if self._autoreset:
            obs, info = self.reset()
            return obs, np.zeros(B), np.zeros(B, bool), np.zeros(B, bool), info
        if self.stepper is None:
            raise InputError("step", "before reset", "reset() first")
        a = action_array(actions, B, "actions", f"{B} finite numbers in [-1, 1], one per car (shape ({B},) or "
                         f"({B}, 1))")
        u = self.u_max * np.clip(a, -1.0, 1.0)
        st = self.stepper
        try:
            row = st.step(u)
        except SimulationError as exc:
            self._autoreset = True
            return (self._observe(), np.zeros(B), np.ones(B, bool), np.zeros(B, bool),
                    {"failure": np.array([str(exc)] * B)})
        applied = applied_force(u, self.vehicle.motor_force_max)
        for b, ob in enumerate(self.observers):
            ob.remember(applied[b])
        obs = self._observe()
        reward = -self.reward_spec.cost(row, self.static_load)
        done = st.k >= st.n_ticks
        self._autoreset = done
        return obs, reward, np.zeros(B, bool), np.full(B, done), {"t": np.full(B, st.t)}

    def close_stepper(self) -> None:
        if self.stepper is not None:
            self.stepper.close()
            self.stepper = None

    def close_extras(self, **kwargs: Any) -> None:
        self.close_stepper()
