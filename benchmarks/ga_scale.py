"""The genetic algorithms at the thesis' size (population 200, 500 generations).

``python benchmarks/ga_scale.py --json`` prints::

    {"linear_ga_wall_s": .., "linear_ga_evaluations": .., "linear_ga_evals_per_s": ..,
     "mujoco_generation_s": .., "mujoco_generation_dask2_s": .., "mujoco_runs_per_generation": ..,
     "mujoco_steps_per_s": .., "projected_hours": {"1": .., "2": .., ...}}

* linear_ga_*: the thesis-size GA on the linear model, end to end (``design lqr-ga
  --population 200 --generations 500``: spectral fitness with the sampled loop's sensor
  noise, constraints as penalties), its wall time and fitness evaluations per second;
* mujoco_generation_s: one generation of the GA on the MuJoCo car at the thesis'
  population, with the study's fitness set (4 seeds × 20 s of iso:B): 200
  individuals around ``designs/lqr-ga.json``'s log10 Q (σ 0.5 decades, seed 0) in one
  batch (:class:`validation.nonlinear_tuning.MujocoFitness`, 2 threads);
  mujoco_generation_dask2_s: the same on a LocalCluster of 2 single-threaded workers
  (the batch split in two);
* projected_hours: 500 generations on N machines like this one, the population split
  evenly (each generation waits for its slowest share; per-machine rate as measured).
"""

from __future__ import annotations

import time

import distributed
import numpy as np

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

from halfcar_mj.params import named
from halfcar_mj.timing import PHYSICS_DT_S
from linear_design import tuning
from linear_design.controllers import DESIGNS_DIR, load_design
from validation.nonlinear_tuning import MujocoFitness

POP, GENS, SEEDS, DURATION = 200, 500, (0, 1, 2, 3), 20.0


def measure() -> dict:
    p = named("thesis_code")
    t0 = time.perf_counter()
    rec = tuning.design_lqr(p, params_name="thesis_code", method="ga", speed_mps=40 / 3.6, coupling="physical",
                            road_spec="iso:B", command="benchmarks/ga_scale.py", progress=False,
                            population=POP, generations=GENS, seed=0)
    t_lin = time.perf_counter() - t0
    n_lin = POP * (GENS + 1)
    del rec

    rng = np.random.default_rng(0)
    base = np.array(load_design(DESIGNS_DIR / "lqr-ga.json")["log10_Q"])
    pop = base + 0.5 * rng.standard_normal((POP, base.size))
    fit = MujocoFitness(p, road_spec="iso:B", seeds=list(SEEDS), duration_s=DURATION)
    t0 = time.perf_counter()
    fit(pop)
    t_gen = time.perf_counter() - t0
    runs = fit.evaluations
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cl, distributed.Client(cl) as client:
        fit2 = MujocoFitness(p, road_spec="iso:B", seeds=list(SEEDS), duration_s=DURATION, client=client)
        t0 = time.perf_counter()
        fit2(pop)
        t_gen2 = time.perf_counter() - t0
    return {
        "linear_ga_wall_s": t_lin, "linear_ga_evaluations": n_lin, "linear_ga_evals_per_s": n_lin / t_lin,
        "mujoco_generation_s": t_gen, "mujoco_generation_dask2_s": t_gen2, "mujoco_runs_per_generation": runs,
        "mujoco_steps_per_s": runs * DURATION / PHYSICS_DT_S / t_gen,
        "projected_hours": {str(n): GENS * t_gen / n / 3600 for n in (1, 2, 4, 8, 16, 32)},
    }


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
