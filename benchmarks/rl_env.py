"""The environments against the physics they step, in one process.

``python benchmarks/rl_env.py --json`` prints, for random actions over 10 s episodes
(resets included):

* ``physics_share_{observation}``: a single ``HalfCarSuspension-v0``'s environment
  steps/s × its physics steps per step, over the bare ``mujoco.mj_step`` rate of the
  same model (Gymnasium's HalfCheetah-v5 reaches about 0.59 by this measure);
* ``vector_vs_rollout_B64_{observation}``: the vector environment of 64 cars (2
  rollout threads) over a raw ``mujoco.rollout`` of the same cars, one call per tick;
* ``vector_vs_single_ratio_B64_{observation}``: the vector environment over 64 single
  environments stepped round robin.

Each figure is the median of three rounds that alternate the environment and its baseline.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_gym import HalfCarSuspensionEnv, HalfCarSuspensionVectorEnv
from validation.experiment import RunConfig, mujoco_car

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

DURATION, THREADS, B, ROUNDS = 10.0, 2, 64, 3
N_SUB = 10  # physics steps per 10 ms tick (the car's 1 ms step)


def _actions(n: int, b: int) -> np.ndarray:
    return np.random.default_rng(0).uniform(-0.2, 0.2, (n, b, 1)).astype(np.float32)


def _single(observation: str, actions: np.ndarray) -> float:
    env = HalfCarSuspensionEnv(observation=observation, duration_s=DURATION)
    env.reset(seed=0)  # outside the clock: the first reset builds the car
    t0 = time.perf_counter()
    for b in range(actions.shape[1]):
        env.reset(seed=b)
        for k in range(actions.shape[0]):
            env.step(actions[k, b])
    return actions.size / (time.perf_counter() - t0)


def _singles(observation: str, actions: np.ndarray) -> float:
    envs = [HalfCarSuspensionEnv(observation=observation, duration_s=DURATION) for _ in range(actions.shape[1])]
    t0 = time.perf_counter()
    for b, env in enumerate(envs):
        env.reset(seed=b)
    for k in range(actions.shape[0]):
        for b, env in enumerate(envs):
            env.step(actions[k, b])
    return actions.size / (time.perf_counter() - t0)


def _vector(observation: str, actions: np.ndarray) -> float:
    venv = HalfCarSuspensionVectorEnv(actions.shape[1], observation=observation, duration_s=DURATION,
                                      nthread=THREADS)
    t0 = time.perf_counter()
    venv.reset(seed=0)
    for k in range(actions.shape[0]):
        venv.step(actions[k])
    rate = actions.size / (time.perf_counter() - t0)
    venv.close()
    return rate


def _bare_steps_per_s(m: mujoco.MjModel, n: int = 20_000) -> float:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return n / (time.perf_counter() - t0)


def _rollout_ticks_per_s(m: mujoco.MjModel, n_ticks: int) -> float:
    """B cars at rest, one ``rollout`` of N_SUB steps per tick: the physics of a vector step."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((B, mujoco.mj_stateSize(m, spec)))
    for b in range(B):
        mujoco.mj_getState(m, d, state[b], spec)
    control = np.tile(d.ctrl, (B, N_SUB, 1))
    datas = [mujoco.MjData(m) for _ in range(THREADS)]
    out = np.empty((B, N_SUB, state.shape[1]))
    with rollout.Rollout(nthread=THREADS) as pool:
        t0 = time.perf_counter()
        for _ in range(n_ticks):
            pool.rollout(m, datas, state, control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL), state=out)
            state[:] = out[:, -1]
        return B * n_ticks / (time.perf_counter() - t0)


def _median(pairs: list[tuple[float, float]]) -> float:
    return float(np.median([a / b for a, b in pairs]))


def measure() -> dict[str, float]:
    out: dict[str, float] = {}
    n = int(round(DURATION / 0.01))
    m = mujoco_car(RunConfig(duration_s=DURATION)).model
    for observation in ("sensors", "kalman", "true"):
        pairs = []
        for _ in range(ROUNDS):
            pairs.append((_single(observation, _actions(n, 2)) * N_SUB, _bare_steps_per_s(m)))
        out[f"env_steps_per_s_{observation}"] = round(pairs[-1][0] / N_SUB)
        out[f"bare_mj_steps_per_s_{observation}"] = round(pairs[-1][1])
        out[f"physics_share_{observation}"] = round(_median(pairs), 3)
    for observation in ("sensors", "kalman"):
        actions = _actions(n, B)
        pairs, singles = [], []
        for _ in range(ROUNDS):
            vector = _vector(observation, actions)
            pairs.append((vector, _rollout_ticks_per_s(m, n)))
            singles.append((vector, _singles(observation, actions[: n // 4])))
        out[f"vector_steps_per_s_B{B}_{observation}"] = round(pairs[-1][0])
        out[f"rollout_steps_per_s_B{B}"] = round(pairs[-1][1])
        out[f"vector_vs_rollout_B{B}_{observation}"] = round(_median(pairs), 3)
        out[f"vector_vs_single_ratio_B{B}_{observation}"] = round(_median(singles), 3)
    return out


if __name__ == "__main__":
    _cli.main(measure, __doc__.splitlines()[0])
