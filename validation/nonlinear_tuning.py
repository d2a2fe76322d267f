"""LQR weights tuned on the nonlinear model: the GA of Controllers I with MuJoCo fitness.

Each GA generation runs the whole population (× the fitness seeds) as one batch of
closed-loop MuJoCo runs (:func:`validation.experiment.simulate_many` with ``batch=True``),
and the fitness is the mean RMS of the sprung mass acceleration over the seeds, with
the Section 7.2 limits on the runs' peaks as penalties (the motors clip themselves).
Weightings whose sampled LQG loop is unstable are penalised without being simulated.
Same search space (log10 q in [−3, 9]) and library (PyGAD) as
:mod:`linear_design.tuning`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from tqdm import tqdm

from halfcar_mj.provenance import library_versions
from halfcar_mj import __version__, road
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import VehicleParams
from linear_design import kalman, tuning
from linear_design.controllers import DESIGNS_DIR, ControllerSpec, load_design
from linear_design.lqr import RHO, lqr_gains
from linear_design.plant import plant
from validation.experiment import RunConfig, simulate_many

__all__ = ["MujocoFitness", "tune_on_mujoco", "design_record"]

SPEED_KMH = 40.0


class MujocoFitness:
    """Fitness of a population of log10(q) on MuJoCo batches (lower is better)."""

    def __init__(self, params: VehicleParams, *, road_spec: str, seeds: list[int], duration_s: float,
                 speed_kmh: float = SPEED_KMH, client: Any = None, travel_margin: float = 0.0) -> None:
        self.params = params
        #: The fitness runs' peak travel must stay within (1 − margin) × the limit: a peak
        #: over a few random roads understates the peak over others.
        self.travel_limit = THESIS_LIMITS.travel_m * (1.0 - travel_margin)
        #: A Dask client: the population's batch is split over its workers (one chunk each).
        self.client = client
        self.seeds = list(seeds)
        self.configs = [RunConfig(params=params, road=road_spec, speed_kmh=speed_kmh, duration_s=duration_s, seed=s)
                        for s in self.seeds]
        c0 = self.configs[0]
        self.plant = plant(params, speed_mps=c0.speed_mps, coupling="physical", active=True)
        self.kf = kalman.design(self.plant, dt=c0.control_dt_s)
        spec = road.parse_spec(road_spec).iso_spectrum()
        # Only for the sampled-loop stability screen (sensor-noise Lyapunov: inf if unstable).
        self._screen = tuning.SpectralProblem.build(self.plant, spec, road=road_spec, f_min_hz=spec.n_min * c0.speed_mps,
                                                    f_max_hz=spec.n_max * c0.speed_mps, kalman=self.kf)
        self.evaluations = 0

    def __call__(self, log_q: np.ndarray) -> tuple[np.ndarray, list[dict]]:
        lq = np.atleast_2d(log_q)
        K = lqr_gains(self.plant, 10.0**lq, rho=RHO)
        stable = np.isfinite(tuning.sensor_noise_var(self._screen, K)[:, 0])
        fit = np.full(lq.shape[0], 1e6)
        summaries: list[dict] = [{} for _ in range(lq.shape[0])]
        idx = np.flatnonzero(stable)
        if idx.size:
            n_s = len(self.seeds)
            configs = [c for _ in idx for c in self.configs]
            specs = [ControllerSpec(f"ga-{i}", K[i], "physical", False, "GA individual") for i in idx for _ in range(n_s)]
            metrics = self._metrics(configs, specs)
            self.evaluations += len(configs)
            lim = THESIS_LIMITS
            for n, i in enumerate(idx):
                ms = metrics[n * n_s: (n + 1) * n_s]
                rms = float(np.mean([m.rms_sma for m in ms]))
                travel = max(m.max_travel for m in ms)
                pitch = max(m.max_pitch_rate for m in ms)
                viol = max(travel / self.travel_limit - 1, 0) + max(pitch / lim.pitch_rate_rad_s - 1, 0)
                fit[i] = rms if viol == 0 else 1e3 + viol
                summaries[i] = {"rms_sma": rms, "max_travel": travel, "max_pitch_rate": pitch,
                                "saturated_fraction": float(np.mean([m.saturated_fraction for m in ms])),
                                "liftoff": float(max(max(m.liftoff_fraction_front, m.liftoff_fraction_rear)
                                                     for m in ms))}
        return fit, summaries

    def _metrics(self, configs: list[RunConfig], specs: list[ControllerSpec]) -> list:
        """The runs' metrics: one batch here, or one chunk per Dask worker (the same to
        1e-12: a batch's size changes only the rounding of its batched products)."""
        if self.client is None:
            return batch_metrics(configs, specs)
        n = max(1, len(self.client.scheduler_info()["workers"]))
        step = -(-len(configs) // n)
        futs = [self.client.submit(batch_metrics, configs[k:k + step], specs[k:k + step], pure=False)
                for k in range(0, len(configs), step)]
        return [m for f in futs for m in f.result()]


def batch_metrics(configs: list[RunConfig], specs: list[ControllerSpec]) -> list:
    """The metrics of a batch of runs (:func:`simulate_many`), without their series."""
    # Batched, as the committed lqr-ga-mujoco design was tuned (to rounding the single
    # path's numbers on these well-behaved runs; simulate_many's docstring says how close).
    return [r.metrics for r in simulate_many(configs, specs, batch=True)]


def tune_on_mujoco(params: VehicleParams, *, road_spec: str = "iso:B", seeds: tuple[int, ...] = (0, 1),
                   duration_s: float = 10.0, population: int = 32, generations: int = 20, seed: int = 0,
                   initial_log_q: np.ndarray | None = None, progress: bool = True, travel_margin: float = 0.0) -> dict:
    """Run the GA on MuJoCo fitness; returns the best individual and its figures.

    ``initial_log_q`` (e.g. the linear-tuned design's) is put into the random initial
    population, so the search starts no worse than that design.
    """
    import pygad

    fitness = MujocoFitness(params, road_spec=road_spec, seeds=list(seeds), duration_s=duration_s,
                            travel_margin=travel_margin)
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
                         "duration_s": duration_s, "travel_margin": travel_margin, "road": road_spec,
                         "library": f"pygad {pygad.__version__}"}}


def design_record(params: VehicleParams, *, params_name: str, road_spec: str, population: int, generations: int,
                  seed: int, command: str, seeds: tuple[int, ...] = (0, 1), duration_s: float = 10.0,
                  travel_margin: float = 0.0, progress: bool = True) -> dict:
    """``halfcar-mj design lqr-ga-mujoco``: tune on MuJoCo from ``lqr-ga``'s weights; the design record.

    Raises
    ------
    InputError
        When no weighting of the search meets the limits in its MuJoCo runs.
    """
    start = load_design(DESIGNS_DIR / "lqr-ga.json")
    r = tune_on_mujoco(params, road_spec=road_spec, population=population, generations=generations, seed=seed,
                       seeds=tuple(seeds), duration_s=duration_s, initial_log_q=np.asarray(start["log10_Q"]),
                       progress=progress, travel_margin=travel_margin)
    if r["fitness"] >= 1e3:
        raise InputError("design", "lqr-ga-mujoco", "a weighting whose MuJoCo runs meet the limits (none found)")
    lim = THESIS_LIMITS
    return {
        "controller": "lqr-ga-mujoco",
        "K": [float(k) for k in r["K"]],
        "K_convention": "u = -K x, x = thesis states x1..x8 (SI), u = total rear force [N]",
        "Q": [float(v) for v in 10.0 ** r["log_q"]],
        "log10_Q": [float(v) for v in r["log_q"]],
        "R": RHO,
        "params": params_name,
        "params_values": params.to_dict(),
        "coupling": "physical",
        "speed_kmh": SPEED_KMH,
        "road": road.parse_spec(road_spec).canonical(),
        "objective": "mean RMS of SMA over the fitness seeds' MuJoCo runs (contact tires, motor limits, Kalman filter)",
        "rms_sma_mujoco": r["figures"]["rms_sma"],
        "figures_mujoco": r["figures"],
        "constraints": {"limits": {"susp_defl_and_wheel_travel_peak": lim.travel_m,
                                   "pitch_rate_peak": lim.pitch_rate_rad_s,
                                   "force_per_motor": params.motor_force_max},
                        "how": "peaks measured in the MuJoCo runs (not 3 sigma); motors clip themselves"},
        "solver": {"method": "ga on MuJoCo batches", "evaluations_runs": r["evaluations"], **r["settings"],
                   "initial_population": "random, plus designs/lqr-ga.json's log10_Q"},
        "command": command,
        "halfcar_mj": __version__,
        "versions": library_versions(),  # the libraries that made these numbers
        "wall_s": r["wall_s"],
    }
