"""Batched closed loop (LQR + Kalman filters) vs raw ``mujoco.rollout``, in one process.

``python benchmarks/batch.py --json`` prints
``{"batched_steps_per_s": .., "raw_rollout_steps_per_s": .., "ratio": ..}``: 256 runs of
the committed lqr-ga design (contact tires, iso:C, 40 km/h, 5 s each, own sensor-noise
seed per run) through :func:`halfcar_mj.batch.run_batch` with 2 threads, against one
``mujoco.rollout`` call of the same compiled model, batch and thread count, with the
same number of physics steps and fixed controls. Target ratio >= 0.85. Physics steps
counted are the runs' own (the batched path computes 10 % more: see halfcar_mj.batch).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_mj import batch, model, road
from halfcar_mj.params import named
from linear_design import kalman
from linear_design.batch_control import BatchStateFeedback
from linear_design.controllers import resolve
from linear_design.plant import plant

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

B, DURATION, THREADS = 256, 5.0, 2
V = 40 / 3.6


def measure() -> dict[str, float]:
    p = named("thesis_code")
    x, h = road.profile("iso:C", road.required_length(DURATION, V, p.wheelbase), 0.05, 0)
    car = model.build(p, x, h, speed_mps=V, active=True)
    m = car.model
    spec = resolve("lqr-ga")
    kd = kalman.design(plant(p, speed_mps=V, coupling=spec.coupling, active=True), dt=0.01)
    n_steps = int(round(DURATION / m.opt.timestep))

    ctrl = BatchStateFeedback(spec.K, kd, B)
    t0 = time.perf_counter()
    batch.run_batch(car, [(x, h)] * B, ctrl, duration_s=DURATION, seeds=list(range(B)), nthread=THREADS)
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
