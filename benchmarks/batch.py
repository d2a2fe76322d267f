"""Batched closed loop (LQR + Kalman filters) vs raw ``mujoco.rollout``, in one process.

``python benchmarks/batch.py --json`` prints
``{"batched_steps_per_s": .., "raw_rollout_steps_per_s": .., "ratio": ..}``: 256 runs of
the committed lqr-ga design (contact tires, iso:C road of seed 0, 40 km/h, 5 s each, own
sensor-noise seed per run) through :func:`validation.experiment.simulate_many` with
``batch=True`` (one batch: :func:`halfcar_mj.batch.run_batch`, 2 threads; metrics included), against one
``mujoco.rollout`` call of the same compiled model, batch and thread count, with the
same number of physics steps and fixed controls. Target ratio >= 0.85. Physics steps
counted are the runs' own (the batched path computes 10 % more: see halfcar_mj.batch).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout

from validation.experiment import RunConfig, prepare, simulate_many

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

B, DURATION, THREADS = 256, 5.0, 2


def measure() -> dict[str, float]:
    configs = [RunConfig(road="iso:C:seed=0", duration_s=DURATION, seed=s) for s in range(B)]
    m = prepare(configs[0], "lqr-ga").car.model
    n_steps = int(round(DURATION / m.opt.timestep))

    t0 = time.perf_counter()
    simulate_many(configs, "lqr-ga", batch=True, nthread=THREADS)
    t_batch = time.perf_counter() - t0

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    st_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, st_spec))
    mujoco.mj_getState(m, d, s0, st_spec)
    state0 = np.tile(s0, (B, 1))
    control = np.zeros((B, n_steps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(THREADS)]
    with rollout.Rollout(nthread=THREADS) as pool:
        t0 = time.perf_counter()
        pool.rollout(m, datas, state0, control)
        t_raw = time.perf_counter() - t0
    steps = B * n_steps
    return {
        "batched_steps_per_s": steps / t_batch,
        "raw_rollout_steps_per_s": steps / t_raw,
        "ratio": (steps / t_batch) / (steps / t_raw),
    }


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
