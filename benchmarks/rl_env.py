"""The vector environment (B cars in one rollout per tick) against B single environments.

``python benchmarks/rl_env.py --json`` steps ``HalfCarSuspension-v0`` with random
actions for one 10 s episode per car: B single environments (round robin, one process)
against one :class:`halfcar_gym.HalfCarSuspensionVectorEnv` of B cars (2 rollout
threads), for B = 16 and 64 and both the ``sensors`` and ``kalman`` observations, in
one process, and prints the environment steps per second of each and their ratio
(``vector_vs_single_ratio_B{B}_{observation}``). Resets are included.
"""

from __future__ import annotations

import time

import numpy as np

from halfcar_gym import HalfCarSuspensionEnv, HalfCarSuspensionVectorEnv

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

DURATION, THREADS = 10.0, 2


def _singles(B: int, observation: str, actions: np.ndarray) -> float:
    envs = [HalfCarSuspensionEnv(observation=observation, duration_s=DURATION) for _ in range(B)]
    t0 = time.perf_counter()
    for b, env in enumerate(envs):
        env.reset(seed=b)
    for k in range(actions.shape[0]):
        for b, env in enumerate(envs):
            env.step(actions[k, b])
    return B * actions.shape[0] / (time.perf_counter() - t0)


def _vector(B: int, observation: str, actions: np.ndarray) -> float:
    venv = HalfCarSuspensionVectorEnv(B, observation=observation, duration_s=DURATION, nthread=THREADS)
    t0 = time.perf_counter()
    venv.reset(seed=0)
    for k in range(actions.shape[0]):
        venv.step(actions[k])
    rate = B * actions.shape[0] / (time.perf_counter() - t0)
    venv.close()
    return rate


def measure() -> dict[str, float]:
    out: dict[str, float] = {}
    n = int(round(DURATION / 0.01))
    for B in (16, 64):
        actions = np.random.default_rng(0).uniform(-0.2, 0.2, (n, B, 1)).astype(np.float32)
        for observation in ("sensors", "kalman"):
            single, vector = _singles(B, observation, actions), _vector(B, observation, actions)
            out[f"single_steps_per_s_B{B}_{observation}"] = round(single)
            out[f"vector_steps_per_s_B{B}_{observation}"] = round(vector)
            out[f"vector_vs_single_ratio_B{B}_{observation}"] = round(vector / single, 3)
    return out


if __name__ == "__main__":
    _cli.main(measure, __doc__.splitlines()[0])
