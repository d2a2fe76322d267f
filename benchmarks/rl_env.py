"""The environments against the physics they step, in one process.

``python benchmarks/rl_env.py --json`` prints, for random actions over 10 s episodes:

* ``physics_share_{observation}``: a single ``HalfCarSuspension-v0``'s environment
  steps/s (resets included) × its physics steps per step, over the bare ``mujoco.mj_step`` rate of the
  same model (Gymnasium's HalfCheetah-v5 reaches about 0.59 by this measure);
* ``vector_vs_rollout_B64_{observation}``: the vector environment of 64 cars (2
  threads) stepping an episode over a raw ``mujoco.rollout`` of the same cars (2 threads),
  one call per tick; its reset, which the rollout has no counterpart of, is
  ``vector_reset_ms_B64_{observation}``;
* ``vector_vs_single_ratio_B64_{observation}``: the vector environment over 64 single
  environments stepped round robin.

Each environment and its baseline run alternately, a chunk of steps at a time (100
environment steps against 1000 bare steps; 50 vector steps against 50 rollout ticks), so
that a machine whose speed drifts slows both alike.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_gym import HalfCarSuspensionEnv, HalfCarSuspensionVectorEnv
from validation.experiment import RunConfig, mujoco_car

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

DURATION, THREADS, B, ROUNDS = 10.0, 2, 64, 10  # ROUNDS: episodes of the single env
N_SUB = 10  # physics steps per 10 ms tick (the car's 1 ms step)


def _interleaved(env_chunk, base_chunk, rounds: int) -> tuple[float, float]:
    """Seconds spent in ``env_chunk`` and in ``base_chunk``, run alternately ``rounds``
    times: a machine whose speed drifts slows both alike."""
    t_env = t_base = 0.0
    for _ in range(rounds):
        t0 = time.perf_counter()
        env_chunk()
        t1 = time.perf_counter()
        base_chunk()
        t_env, t_base = t_env + t1 - t0, t_base + time.perf_counter() - t1
    return t_env, t_base


def _physics_share(observation: str, m: mujoco.MjModel, n: int) -> tuple[float, float]:
    """A single environment's steps/s (resets included) and its physics share."""
    env = HalfCarSuspensionEnv(observation=observation, duration_s=DURATION)
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    env.step(np.zeros(1, np.float32))  # outside the clock: the process's first step loads the kernels
    env.reset(seed=0)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    chunk = 500

    def steps() -> None:
        for a in rng.uniform(-0.2, 0.2, (chunk, 1)).astype(np.float32):
            if env.step(a)[3]:
                env.reset(seed=int(rng.integers(2**31)))

    def bare() -> None:
        for _ in range(chunk * N_SUB):
            mujoco.mj_step(m, d)

    t_env, t_bare = _interleaved(steps, bare, ROUNDS * n // chunk)
    return ROUNDS * n / t_env, t_bare / t_env


def _vector_vs_rollout(observation: str, m: mujoco.MjModel, n: int) -> tuple[float, float, float]:
    """The vector environment's steps/s over its episodes, its ratio to a raw ``rollout``
    of B cars (one call of N_SUB steps per tick, the same threads) and its reset [s]
    (timed apart: the rollout has no episodes)."""
    venv = HalfCarSuspensionVectorEnv(B, observation=observation, duration_s=DURATION, nthread=THREADS)
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (n, B, 1)).astype(np.float32)
    venv.reset(seed=0)  # the first builds the cars (and its step loads the kernels)
    venv.step(actions[0])
    t0 = time.perf_counter()
    venv.reset(seed=1)
    reset_s = time.perf_counter() - t0
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((B, mujoco.mj_stateSize(m, spec)))
    for b in range(B):
        mujoco.mj_getState(m, d, state[b], spec)
    control = np.tile(d.ctrl, (B, N_SUB, 1))
    datas = [mujoco.MjData(m) for _ in range(THREADS)]
    out = np.empty((B, N_SUB, state.shape[1]))
    chunk, k = 50, [0]

    def steps() -> None:
        for _ in range(chunk):
            venv.step(actions[k[0] % n])
            k[0] += 1

    with rollout.Rollout(nthread=THREADS) as pool:
        def raw() -> None:
            for _ in range(chunk):
                pool.rollout(m, datas, state, control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL), state=out)
                state[:] = out[:, -1]

        # whole episodes (n ticks; the step after the last resets all B, as in training)
        t_env, t_raw = _interleaved(steps, raw, (n - 1) // chunk)
    venv.close()
    rate = B * chunk * ((n - 1) // chunk) / t_env
    return rate, t_raw / t_env, reset_s


def _singles(observation: str, n: int) -> float:
    """64 single environments stepped round robin: their steps/s (resets included)."""
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (n, B, 1)).astype(np.float32)
    envs = [HalfCarSuspensionEnv(observation=observation, duration_s=DURATION) for _ in range(B)]
    t0 = time.perf_counter()
    for b, env in enumerate(envs):
        env.reset(seed=b)
    for k in range(n):
        for b, env in enumerate(envs):
            env.step(actions[k, b])
    return actions.size / (time.perf_counter() - t0)


def measure() -> dict[str, float]:
    out: dict[str, float] = {}
    n = int(round(DURATION / 0.01))
    m = mujoco_car(RunConfig(duration_s=DURATION)).model
    for observation in ("sensors", "kalman", "true"):
        rate, share = _physics_share(observation, m, n)
        out[f"env_steps_per_s_{observation}"] = round(rate)
        out[f"physics_share_{observation}"] = round(share, 3)
    for observation in ("sensors", "kalman"):
        rate, ratio, reset_s = _vector_vs_rollout(observation, m, n)
        out[f"vector_steps_per_s_B{B}_{observation}"] = round(rate)
        out[f"vector_vs_rollout_B{B}_{observation}"] = round(ratio, 3)
        out[f"vector_reset_ms_B{B}_{observation}"] = round(1e3 * reset_s, 1)
        out[f"vector_vs_single_ratio_B{B}_{observation}"] = round(rate / _singles(observation, n // 4), 3)
    return out


if __name__ == "__main__":
    _cli.main(measure, __doc__.splitlines()[0])
