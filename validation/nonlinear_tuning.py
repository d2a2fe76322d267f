"""LQR weights tuned on the nonlinear model: the GA of Controllers I with MuJoCo fitness.

Each GA generation runs the whole population (× the fitness seeds) as one batch of
closed-loop MuJoCo runs (:func:`halfcar_mj.batch.run_batch`: contact tires, motor
limits, Table 3.1 sensors, Kalman filters), and the fitness is the mean RMS of the
sprung mass acceleration over the seeds, with the Section 7.2 limits as penalties
(peak pitch rate 0.2 rad/s, peak deflection and wheel travel 0.05 m, measured in the
runs; the motors clip themselves). Weightings whose sampled LQG loop is unstable are
penalised without being simulated. Same search space (log10 q in [−3, 9]) and library
(PyGAD) as :mod:`linear_design.tuning`.
"""

from __future__ import annotations

import time

import numpy as np

from halfcar_mj import batch, model, road
from halfcar_mj.params import VehicleParams
from halfcar_mj.runio import summarize
from linear_design import kalman, tuning
from linear_design.batch_control import BatchStateFeedback
from linear_design.lqr import RHO, lqr_gains
from linear_design.plant import plant

__all__ = ["MujocoFitness", "tune_on_mujoco"]


class MujocoFitness:
    """Fitness of a population of log10(q) on MuJoCo batches (lower is better)."""

    def __init__(self, params: VehicleParams, *, road_spec: str, seeds: list[int], duration_s: float,
                 speed_mps: float = 40 / 3.6) -> None:
        self.params = params
        self.V = speed_mps
        self.duration = duration_s
        self.seeds = list(seeds)
        self.roads = [road.profile(road_spec, road.required_length(duration_s, speed_mps, params.wheelbase), 0.05, s)
                      for s in self.seeds]
        self.car = model.build(params, *self.roads[0], speed_mps=speed_mps, active=True)
        self.plant = plant(params, speed_mps=speed_mps, coupling="physical", active=True)
        self.kf = kalman.design(self.plant, dt=0.01)
        spec = road.parse_spec(road_spec).iso_spectrum()
        # Only for the sampled-loop stability screen (sensor-noise Lyapunov: inf if unstable).
        self._screen = tuning.SpectralProblem.build(self.plant, spec, road=road_spec, f_min_hz=spec.n_min * speed_mps,
                                                    f_max_hz=spec.n_max * speed_mps, kalman=self.kf)
        self.evaluations = 0

    def __call__(self, log_q: np.ndarray) -> tuple[np.ndarray, list[dict]]:
        lq = np.atleast_2d(log_q)
        K = lqr_gains(self.plant, 10.0**lq, rho=RHO)
        stable = np.isfinite(tuning._sensor_noise_var(self._screen, K)[:, 0])
        fit = np.full(lq.shape[0], 1e6)
        summaries: list[dict] = [{} for _ in range(lq.shape[0])]
        idx = np.flatnonzero(stable)
        if idx.size:
            n_s = len(self.seeds)
            Kb = np.repeat(K[idx], n_s, axis=0)
            roads = [self.roads[j] for _ in idx for j in range(n_s)]
            seeds = [self.seeds[j] for _ in idx for j in range(n_s)]
            res = batch.run_batch(self.car, roads, BatchStateFeedback(Kb, self.kf, len(roads)),
                                  duration_s=self.duration, seeds=seeds)
            self.evaluations += len(roads)
            for n, i in enumerate(idx):
                ss = [summarize(res.series[n * n_s + j], self.params) for j in range(n_s)]
                rms = float(np.mean([s["rms_sma"] for s in ss]))
                travel = max(max(s["max_susp_defl_front"], s["max_susp_defl_rear"], s["max_wheel_travel_front"],
                                 s["max_wheel_travel_rear"]) for s in ss)
                pitch = max(s["max_pitch_rate"] for s in ss)
                viol = max(travel / 0.05 - 1, 0) + max(pitch / 0.2 - 1, 0)
                fit[i] = rms if viol == 0 else 1e3 + viol
                summaries[i] = {"rms_sma": rms, "max_travel": travel, "max_pitch_rate": pitch,
                                "saturated_fraction": float(np.mean([s["saturated_fraction"] for s in ss])),
                                "liftoff": float(max(max(s["liftoff_fraction_front"], s["liftoff_fraction_rear"]) for s in ss))}
        return fit, summaries


def tune_on_mujoco(params: VehicleParams, *, road_spec: str = "iso:B", seeds: tuple[int, ...] = (0, 1),
                   duration_s: float = 10.0, population: int = 32, generations: int = 20, seed: int = 0,
                   initial_log_q: np.ndarray | None = None, progress: bool = True) -> dict:
    """Run the GA on MuJoCo fitness; returns the best individual and its figures.

    ``initial_log_q`` (e.g. the linear-tuned design's) is put into the random initial
    population, so the search starts no worse than that design.
    """
    import pygad
    from tqdm import tqdm

    fitness = MujocoFitness(params, road_spec=road_spec, seeds=list(seeds), duration_s=duration_s)
    lo, hi = tuning.LOG_Q_BOUNDS
    history: list[float] = []
    bar = tqdm(total=generations, desc="GA on MuJoCo", disable=not progress, leave=False)

    def f(ga, sol, idx):  # noqa: ARG001
        return (-fitness(np.atleast_2d(sol))[0]).tolist()

    def on_gen(ga):
        history.append(-float(np.max(ga.last_generation_fitness)))
        bar.update(1)
        bar.set_postfix(best=f"{history[-1]:.4g}")

    rng = np.random.default_rng(seed)
    init = rng.uniform(lo, hi, (population, 8))
    if initial_log_q is not None:
        init[0] = np.clip(np.asarray(initial_log_q, float), lo, hi)
    t0 = time.perf_counter()
    ga = pygad.GA(initial_population=init, num_generations=generations, num_parents_mating=population // 2,
                  gene_space={"low": lo, "high": hi},
                  fitness_func=f, fitness_batch_size=population, parent_selection_type="sss",
                  keep_elitism=max(1, int(np.ceil(0.05 * population))), crossover_type="single_point",
                  mutation_type="random", mutation_probability=0.1, random_mutation_min_val=-1.0,
                  random_mutation_max_val=1.0, on_generation=on_gen, random_seed=seed, suppress_warnings=True)
    ga.run()
    bar.close()
    sol, _, _ = ga.best_solution(pop_fitness=ga.last_generation_fitness)
    sol = np.asarray(sol, float)
    fit, summ = fitness(sol[None])
    K = lqr_gains(fitness.plant, 10.0**sol[None], rho=RHO)[0]
    return {"log_q": sol, "K": K, "fitness": float(fit[0]), "figures": summ[0], "history": history,
            "evaluations": fitness.evaluations, "wall_s": time.perf_counter() - t0,
            "settings": {"population": population, "generations": generations, "seed": seed, "seeds": list(seeds),
                         "duration_s": duration_s, "road": road_spec, "library": f"pygad {pygad.__version__}"}}
