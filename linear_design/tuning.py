"""Tuning the LQR weights Q = diag(q1..q8): a genetic algorithm and a trust region.

The thesis (Section 5.2.1.1, Chapter 6, Appendix F) minimises the RMS of the sprung mass
acceleration over Q, with R = ρ = 1e-7, subject to: closed loop stable, the W_k-weighted
SMA PSD under the 8 h comfort line of Table 4.3 (falling back to 4 h, then 1 h), and the
force, deflection, travel and pitch-rate limits of Section 7.2.

Fitness is exact, from the closed-loop frequency response under the design road's spectrum,
not one noisy run: RMS = √(Σ |H(f_i)|² S(f_i) w_i) over fixed Gauss–Legendre nodes
(:class:`SpectralProblem`), vectorised over a population. Peaks are bounded as
``peak_factor`` (3) standard deviations (the study checks peaks in time runs). The thesis'
own cost (a 20 s ``lsim`` run on Appendix F's road) is ``cost="thesis_time"``.

Optimisers: PyGAD (thesis size: population 200, 500 generations) and SciPy's
``trust-constr`` (the thesis' "GD", MATLAB fmincon), both over log10(q) in [−3, 9], since
the weights span many decades; the trust region starts at q = 1.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.optimize
from tqdm import tqdm

from halfcar_mj.provenance import library_versions
from halfcar_mj import __version__, comfort, road
from halfcar_mj.errors import InputError, show
from halfcar_mj.limits import THESIS_LIMITS
from linear_design import analysis, kalman
from linear_design.analysis import RoadSpectrum
from linear_design.lqr import RHO, lqr_gains
from linear_design.plant import Plant, plant

__all__ = [
    "Limits",
    "SpectralProblem",
    "Evaluation",
    "TuningResult",
    "EXPOSURES",
    "LOG_Q_BOUNDS",
    "run_ga",
    "run_trust_region",
    "tune",
    "sensor_noise_var",
    "design_lqr",
]

#: Comfort lines tried in order (Section 5.2.1.1).
EXPOSURES: tuple[str, ...] = ("8h", "4h", "1h")
#: Search box of log10(q_i).
LOG_Q_BOUNDS: tuple[float, float] = (-3.0, 9.0)

_OUTPUTS = ("sma", "force", "susp_defl_front", "susp_defl_rear", "wheel_travel_front", "wheel_travel_rear", "pitch_rate")


@dataclass(frozen=True, kw_only=True)
class Limits:
    """Design limits (Section 7.2, :data:`halfcar_mj.limits.THESIS_LIMITS`); peaks are
    ``peak_factor`` × RMS. ``force_total`` [N], both motors' limit, comes from the design
    plant (``VehicleParams.total_force_max``, :meth:`SpectralProblem.build`).
    """

    force_total: float
    susp_defl: float = THESIS_LIMITS.travel_m  # m
    wheel_travel: float = THESIS_LIMITS.travel_m  # m
    pitch_rate: float = THESIS_LIMITS.pitch_rate_rad_s  # rad/s
    peak_factor: float = 3.0
    # The comfort check compares PSDs at the quadrature nodes only; a peak between
    # nodes was seen 1.3e-4 above them, so the tuner keeps 1% below the line.
    comfort_margin: float = 0.01


@dataclass(frozen=True, eq=False)
class SpectralProblem:
    """Everything a fitness evaluation needs, precomputed once.

    Attributes
    ----------
    plant, spectrum, road : Plant, RoadSpectrum, str
        Design plant (active), design road, and its spec for the record.
    f_hz, weights : ndarray, shape (nf,)
        Quadrature nodes and weights [Hz].
    road_psd : ndarray, shape (nf,)
        One-sided temporal PSD of the road height at the nodes [m²/Hz].
    g_delay : ndarray, shape (nf, 8)
        Disturbance column G[:,0] + G[:,1] e^{−jωτ} times jω (per unit front road height).
    wk2 : ndarray, shape (nf,)
        |W_k|² at the nodes.
    boundary : dict[str, ndarray]
        Comfort PSD boundaries (Table 4.3) at the nodes (nan outside 1–80 Hz).
    limits, rho : Limits, float
    """

    plant: Plant
    spectrum: RoadSpectrum
    road: str
    f_hz: np.ndarray
    weights: np.ndarray
    road_psd: np.ndarray
    g_delay: np.ndarray
    wk2: np.ndarray
    boundary: dict[str, np.ndarray]
    limits: Limits
    rho: float
    edges: np.ndarray | None = None
    order: int = 6
    zeta_resolved: float = 0.0
    kalman: object | None = None

    @classmethod
    def build(
        cls,
        plant: Plant,
        spectrum: RoadSpectrum,
        *,
        road: str,
        f_min_hz: float,
        f_max_hz: float,
        n_segments: int = 120,
        order: int = 6,
        limits: Limits | None = None,
        rho: float = RHO,
        kalman: object | None = None,
    ) -> "SpectralProblem":
        """Quadrature over [f_min, f_max] with ``n_segments`` log-spaced segments.

        The default (120 segments × 6 Gauss nodes over 0.12–31 Hz) integrates the tuners'
        closed loops' RMS to ~1e-11 (tested to 1e-4 against :func:`linear_design.analysis.exact_rms`).
        """
        if not (0 < f_min_hz < f_max_hz):
            raise InputError("band", (f_min_hz, f_max_hz), "0 < f_min_hz < f_max_hz")
        edges = np.geomspace(f_min_hz, f_max_hz, n_segments + 1)
        xg, wg = np.polynomial.legendre.leggauss(order)
        lo, hi = edges[:-1, None], edges[1:, None]
        f = (0.5 * (hi - lo) * xg + 0.5 * (hi + lo)).ravel()
        w = (0.5 * (hi - lo) * wg).ravel()
        om = 2 * np.pi * f
        g = plant.G[:, 0][None, :] + plant.G[:, 1][None, :] * np.exp(-1j * om * plant.delay_s)[:, None]
        g = g * (1j * om)[:, None]
        boundary = {e: comfort.comfort_psd_boundary(f, e) for e in EXPOSURES}
        # A resonance of damping ζ has relative half-power width ≈ 2ζ; loops with a less damped
        # pole than the segments resolve are re-evaluated on a refined grid (:meth:`refined`).
        r = (f_max_hz / f_min_hz) ** (1.0 / n_segments) - 1.0
        return cls(
            plant=plant, spectrum=spectrum, road=road, f_hz=f, weights=w,
            road_psd=spectrum.temporal_psd(f, plant.speed_mps), g_delay=g,
            wk2=np.abs(comfort.wk_magnitude(f)) ** 2, boundary=boundary,
            limits=limits or Limits(force_total=plant.params.total_force_max), rho=rho, edges=edges, order=order, zeta_resolved=r, kalman=kalman,
        )

    def refined(self, poles: np.ndarray) -> "SpectralProblem":
        """The same problem on a grid refined around lightly damped ``poles`` [1/s].

        Every segment within ±30 half-widths of such a resonance is split so that a
        sub-segment is a quarter of the half-power width; elsewhere the grid is kept.
        """
        edges = [self.edges]
        for lam in np.atleast_1d(poles):
            f_p = abs(lam.imag) / (2 * np.pi)
            zeta = -lam.real / abs(lam)
            if not (zeta < self.zeta_resolved and self.edges[0] < f_p < self.edges[-1]):
                continue
            width = max(zeta, 1e-6) * f_p  # half-power half-width [Hz]
            lo, hi = max(f_p - 30 * width, self.edges[0]), min(f_p + 30 * width, self.edges[-1])
            edges.append(np.linspace(lo, hi, int(np.ceil((hi - lo) / (0.25 * width))) + 1))
        e = np.unique(np.concatenate(edges))
        xg, wg = np.polynomial.legendre.leggauss(self.order)
        lo, hi = e[:-1, None], e[1:, None]
        f = (0.5 * (hi - lo) * xg + 0.5 * (hi + lo)).ravel()
        w = (0.5 * (hi - lo) * wg).ravel()
        om = 2 * np.pi * f
        P = self.plant
        g = P.G[:, 0][None, :] + P.G[:, 1][None, :] * np.exp(-1j * om * P.delay_s)[:, None]
        return dataclasses.replace(
            self, f_hz=f, weights=w, road_psd=self.spectrum.temporal_psd(f, P.speed_mps),
            g_delay=g * (1j * om)[:, None], wk2=np.abs(comfort.wk_magnitude(f)) ** 2,
            boundary={x: comfort.comfort_psd_boundary(f, x) for x in EXPOSURES}, edges=e, zeta_resolved=0.0,
        )


@dataclass(frozen=True)
class Evaluation:
    """Fitness and constraints of a batch of weightings.

    Attributes
    ----------
    log_q, K : ndarray, shape (n, 8)
        log10 q, and gains for u = −K x.
    rms : dict[str, ndarray]
        RMS of each output of the problem, shape (n,) each (SI).
    stable : ndarray of bool, shape (n,)
    comfort_ratio : dict[str, ndarray]
        max over 1–80 Hz of (W_k-weighted SMA PSD) / boundary, per exposure; <= 1 meets it.
    """

    log_q: np.ndarray
    K: np.ndarray
    rms: dict[str, np.ndarray]
    stable: np.ndarray
    comfort_ratio: dict[str, np.ndarray]

    def constraints(self, limits: Limits, exposure: str) -> np.ndarray:
        """Constraint values g <= 0 (feasible), shape (n, 6), each normalised by its limit."""
        pf = limits.peak_factor
        r = self.rms
        g = np.column_stack([
            pf * r["force"] / limits.force_total - 1.0,
            pf * np.maximum(r["susp_defl_front"], r["susp_defl_rear"]) / limits.susp_defl - 1.0,
            pf * np.maximum(r["wheel_travel_front"], r["wheel_travel_rear"]) / limits.wheel_travel - 1.0,
            pf * r["pitch_rate"] / limits.pitch_rate - 1.0,
            self.comfort_ratio[exposure] / (1.0 - limits.comfort_margin) - 1.0,
            np.where(self.stable, -1.0, 1.0),
        ])
        return np.where(np.isfinite(g), g, 1e6)

    def feasible(self, limits: Limits, exposure: str) -> np.ndarray:
        return np.all(self.constraints(limits, exposure) <= 0.0, axis=1)


CONSTRAINT_NAMES = ("force_peak", "susp_defl_peak", "wheel_travel_peak", "pitch_rate_peak", "comfort_line", "stability")


def evaluate(problem: SpectralProblem, log_q: np.ndarray, *, _K: np.ndarray | None = None,
             _noise_var: np.ndarray | None = None) -> Evaluation:
    """Evaluate a batch of log10(q) vectors exactly from the closed-loop responses.

    Parameters
    ----------
    log_q : ndarray, shape (n, 8) or (8,)
    _K, _noise_var : internal
        Gains and sensor-noise variances already computed for these ``log_q`` (the
        re-evaluation of under-resolved individuals on a refined grid reuses them).
    """
    lq = np.atleast_2d(np.asarray(log_q, dtype=float))
    P = problem.plant
    K = lqr_gains(P, 10.0**lq, rho=problem.rho) if _K is None else _K
    Acl = P.A[None] - P.B[None] @ K[:, None, :]  # (n, 8, 8)
    # Modal form: (jωI − Acl)⁻¹ = V diag(1/(jω − λ)) V⁻¹, so every frequency costs
    # O(8) instead of an 8×8 solve. Ill-conditioned eigenbases fall back to solves.
    lam, V = np.linalg.eig(Acl)
    stable = np.all(lam.real < 0.0, axis=1)
    osc = np.abs(lam.imag) > 1e-6
    zeta = np.where(osc, -lam.real / np.maximum(np.abs(lam), 1e-300), np.inf).min(axis=1)
    coarse = zeta < problem.zeta_resolved
    om = 2 * np.pi * problem.f_hz
    jw = 1j * om
    with np.errstate(all="ignore"):
        Vinv = np.linalg.inv(V)
        # ∞-norm condition number: cheap, and an upper bound on the modal form's error growth.
        cond = np.abs(V).sum(axis=2).max(axis=1) * np.abs(Vinv).sum(axis=2).max(axis=1)
    b0 = Vinv @ P.G[:, 0]
    b1 = Vinv @ P.G[:, 1]
    e = np.exp(-jw * P.delay_s)
    Y = (b0[:, None, :] + b1[:, None, :] * e[None, :, None]) * jw[None, :, None] / (jw[None, :, None] - lam[:, None, :])
    direct = ~np.isfinite(cond) | (cond > 1e8)
    rows = []
    for name in _OUTPUTS:
        c, d = P.output(name)
        rows.append(c[None, :] - d * K)  # closed-loop output rows (n, 8)
    R = np.stack(rows, axis=2)  # (n, 8, n_out)
    H = Y @ (np.transpose(V, (0, 2, 1)) @ R)  # (n, nf, n_out), one batched matmul
    for i in np.flatnonzero(direct):
        M = jw[:, None, None] * np.eye(8)[None] - Acl[i][None]
        X = np.linalg.solve(M, problem.g_delay[..., None])[..., 0]
        H[i] = X @ R[i]
    psd = (H.real**2 + H.imag**2) * problem.road_psd[None, :, None]
    rms_all = np.sqrt(np.einsum("nfo,f->no", psd, problem.weights))
    noise_var = None
    if problem.kalman is not None:
        noise_var = sensor_noise_var(problem, K) if _noise_var is None else _noise_var
        rms_all = np.sqrt(rms_all**2 + noise_var)
    rms = {name: rms_all[:, j] for j, name in enumerate(_OUTPUTS)}
    psd_sma = psd[:, :, 0]
    assert psd_sma is not None
    weighted = psd_sma * problem.wk2[None, :]
    ratio = {}
    for e, b in problem.boundary.items():
        inside = np.isfinite(b)
        ratio[e] = np.max(weighted[:, inside] / b[None, inside], axis=1) if inside.any() else np.zeros(lq.shape[0])
    if coarse.any():
        # Under-resolved resonances are off by a few per cent at most (< 1.5%): refine only
        # points feasible, or within 10% of it, on the loosest comfort line.
        g = Evaluation(log_q=lq, K=K, rms=rms, stable=stable, comfort_ratio=ratio).constraints(problem.limits, EXPOSURES[-1])
        coarse &= np.max(g[:, :5], axis=1) < 0.1
    # Each on its own refined grid: a shared grid (the union of all windows) is slower.
    for i in np.flatnonzero(coarse):
        sub = evaluate(problem.refined(lam[i]), lq[i : i + 1], _K=K[i : i + 1],
                       _noise_var=None if noise_var is None else noise_var[i : i + 1])
        for name in rms:
            rms[name][i] = sub.rms[name][0]
        for name in ratio:
            ratio[name][i] = sub.comfort_ratio[name][0]
    return Evaluation(log_q=lq, K=K, rms=rms, stable=stable, comfort_ratio=ratio)


def sensor_noise_var(problem: SpectralProblem, K: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Variance of each output driven by sensor noise in the sampled LQG loop, shape (n, n_out).

    The model of :func:`linear_design.analysis.sensor_noise_rms`, solved for the whole
    population by the doubling (Smith) iteration Z ← Z + F Z Fᵀ, F ← F² (30 doublings sum
    2³⁰ terms). Loops unstable when sampled get inf (failing the stability constraint).
    """
    kf = problem.kalman
    P = problem.plant
    n = P.n_states
    N = K.shape[0]
    F = np.zeros((N, 2 * n, 2 * n))
    F[:, :n, :n] = kf.Ad[None] - kf.Bd[None] @ K[:, None, :]
    F[:, :n, n:] = kf.Bd[None] @ K[:, None, :]
    F[:, n:, n:] = (np.eye(n) - kf.L @ kf.C) @ kf.Ad
    Z = np.zeros((N, 2 * n, 2 * n))
    Z[:, n:, n:] = kf.L @ kf.R @ kf.L.T
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            Z = Z + F @ Z @ np.transpose(F, (0, 2, 1))
            F = F @ F
    # F is now F^(2^iterations): it has vanished for a stable loop, blown up otherwise.
    unstable = ~(np.abs(F).max(axis=(1, 2)) < 1e-3)
    rows = []
    for name in _OUTPUTS:
        c, d = P.output(name)
        rows.append(np.concatenate([c[None, :] - d * K, d * K], axis=1))
    Rw = np.stack(rows, axis=1)  # (N, n_out, 2n)
    var = np.einsum("noi,nij,noj->no", Rw, Z, Rw)
    var[unstable | ~np.isfinite(var).all(axis=1)] = np.inf
    return var


@dataclass(frozen=True)
class TuningResult:
    """Outcome of one optimiser run.

    Attributes
    ----------
    method : str
        ``"ga"`` or ``"trust-constr"``.
    log_q, K : ndarray, shape (8,)
    rms_sma : float
        Objective at the optimum [m/s²].
    exposure : str or None
        The comfort line that held ("8h", "4h", "1h"), None if none did.
    feasible : bool
    constraints : dict[str, float]
        Constraint values g (<= 0 feasible) by name.
    evaluations, wall_s, settings : int, float [s], dict
    history : list of float
        Best feasible objective per generation / iteration.
    """

    method: str
    log_q: np.ndarray
    K: np.ndarray
    rms_sma: float
    exposure: str | None
    feasible: bool
    constraints: dict[str, float]
    evaluations: int
    wall_s: float
    history: list[float] = field(default_factory=list)
    settings: dict = field(default_factory=dict)


def _penalised(ev: Evaluation, limits: Limits, exposure: str) -> np.ndarray:
    """Objective with a feasibility-first penalty: any infeasible point is worse than
    every feasible one (constant 1e3 plus the total violation)."""
    g = ev.constraints(limits, exposure)
    viol = np.sum(np.maximum(g, 0.0), axis=1)
    return np.where(viol > 0, 1e3 + viol, ev.rms["sma"])


def run_ga(
    problem: SpectralProblem,
    *,
    exposure: str,
    population: int = 200,
    generations: int = 500,
    elite_fraction: float = 0.05,
    seed: int = 0,
    progress: bool = True,
) -> TuningResult:
    """PyGAD genetic algorithm over log10(q), fitness evaluated for the whole population at once."""
    import pygad

    lo, hi = LOG_Q_BOUNDS
    keep = max(1, int(math.ceil(elite_fraction * population)))  # Appendix F: ceil(0.05*PopulationSize)
    counter = {"n": 0}
    history: list[float] = []
    bar = tqdm(total=generations, desc=f"GA ({exposure})", disable=not progress, leave=False)

    def fitness(ga, solutions, idx):  # noqa: ARG001 - PyGAD's signature
        sol = np.atleast_2d(solutions)
        counter["n"] += sol.shape[0]
        return (-_penalised(evaluate(problem, sol), problem.limits, exposure)).tolist()

    def on_generation(ga):
        best = -float(np.max(ga.last_generation_fitness))
        history.append(best)
        bar.update(1)
        bar.set_postfix(best=f"{best:.4g}")

    t0 = time.perf_counter()
    ga = pygad.GA(
        num_generations=generations,
        num_parents_mating=population // 2,  # X_rate = 0.5 (Section 6.2.1)
        sol_per_pop=population,
        num_genes=8,
        gene_space={"low": lo, "high": hi},
        init_range_low=lo,
        init_range_high=hi,
        fitness_func=fitness,
        fitness_batch_size=population,
        parent_selection_type="sss",
        keep_elitism=keep,
        crossover_type="single_point",  # Appendix F
        mutation_type="random",
        mutation_probability=0.1,
        random_mutation_min_val=-1.0,
        random_mutation_max_val=1.0,
        on_generation=on_generation,
        random_seed=seed,
        suppress_warnings=True,
    )
    ga.run()
    bar.close()
    sol, _, _ = ga.best_solution(pop_fitness=ga.last_generation_fitness)
    return _result("ga", problem, np.asarray(sol, float), exposure, counter["n"], time.perf_counter() - t0, history,
                   {"population": population, "generations": generations, "elite": keep, "seed": seed,
                    "crossover": "single_point", "mutation": "random uniform ±1 decade, p=0.1",
                    "parent_selection": "steady-state", "library": f"pygad {pygad.__version__}"})


def run_trust_region(
    problem: SpectralProblem,
    *,
    exposure: str,
    x0: np.ndarray | None = None,
    max_iter: int = 2000,
    progress: bool = True,
) -> TuningResult:
    """SciPy ``trust-constr`` from log10(q) = 0, constraints as a NonlinearConstraint."""

    lo, hi = LOG_Q_BOUNDS
    x0 = np.zeros(8) if x0 is None else np.asarray(x0, float)
    counter = {"n": 0}
    history: list[float] = []
    cache: dict[bytes, Evaluation] = {}

    def ev(x: np.ndarray) -> Evaluation:
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            counter["n"] += 1
            cache.clear()
            cache[key] = evaluate(problem, x)
        return cache[key]

    def objective(x):
        return float(ev(x).rms["sma"][0])

    def cons(x):
        return ev(x).constraints(problem.limits, exposure)[0, :5]  # stability is implied by LQR

    bar = tqdm(total=max_iter, desc=f"trust-constr ({exposure})", disable=not progress, leave=False)

    def callback(xk, state):
        history.append(float(state.fun))
        bar.update(1)
        bar.set_postfix(f=f"{state.fun:.4g}", cv=f"{state.constr_violation:.2g}")
        return False

    t0 = time.perf_counter()
    res = scipy.optimize.minimize(
        objective, x0, method="trust-constr",
        constraints=[scipy.optimize.NonlinearConstraint(cons, -np.inf, 0.0)],
        bounds=scipy.optimize.Bounds(np.full(8, lo), np.full(8, hi)),
        options={"maxiter": max_iter, "gtol": 1e-8, "xtol": 1e-10},
        callback=callback,
    )
    bar.close()
    return _result("trust-constr", problem, np.asarray(res.x, float), exposure, counter["n"], time.perf_counter() - t0,
                   history, {"x0_log10q": x0.tolist(), "max_iter": max_iter, "scipy_status": int(res.status),
                             "scipy_message": str(res.message), "iterations": int(res.nit)})


def _result(method, problem, log_q, exposure, n_eval, wall, history, settings) -> TuningResult:
    e = evaluate(problem, log_q)
    g = e.constraints(problem.limits, exposure)[0]
    feasible = bool(np.all(g <= 0))
    return TuningResult(
        method=method, log_q=log_q, K=e.K[0], rms_sma=float(e.rms["sma"][0]),
        exposure=exposure if feasible else None, feasible=feasible,
        constraints={n: float(v) for n, v in zip(CONSTRAINT_NAMES, g)},
        evaluations=n_eval, wall_s=wall, history=history, settings=settings,
    )


def tune(
    problem: SpectralProblem,
    method: str,
    *,
    run: Callable[..., TuningResult] | None = None,
    **options,
) -> TuningResult:
    """Run an optimiser with the comfort-line fallback 8 h → 4 h → 1 h.

    The first feasible result, else the 1 h attempt marked infeasible (for the caller to refuse).
    """
    runner = run or {"ga": run_ga, "trust-constr": run_trust_region}.get(method)
    if runner is None:
        raise InputError("method", method, "one of ['ga', 'trust-constr']")
    result = None
    for exposure in EXPOSURES:
        result = runner(problem, exposure=exposure, **options)
        if result.feasible:
            return result
    assert result is not None
    return result


#: The thesis' search budgets (Section 6.2.1, Appendix F): a failed search smaller than
#: these is blamed on its budget first, a failed one this large on the road.
THESIS_GA_BUDGET = {"population": 200, "generations": 500}
THESIS_TRUST_ITERATIONS = 2000


def _infeasible(method: str, res: TuningResult, road_text: str) -> InputError:
    """Why a design found no weighting that meets the constraints, as the user can act on it.

    A GA smaller than the thesis' 200 × 500, or a trust region stopped at its iteration
    limit, most likely ran out of budget: name the budget and its options; else the road.
    """
    worst = max(res.constraints, key=res.constraints.get)
    best = f"the best violates '{worst}' by {res.constraints[worst]:+.3g} even with the 1 h comfort line"
    st = res.settings
    if method == "ga":
        pop, gen = int(st["population"]), int(st["generations"])
        small = pop * gen < THESIS_GA_BUDGET["population"] * THESIS_GA_BUDGET["generations"]
        budget = ("population × generations", f"{pop} × {gen}", "--population/--generations",
                  f"{THESIS_GA_BUDGET['population']} × {THESIS_GA_BUDGET['generations']}")
    else:
        small = int(st.get("scipy_status", -1)) == 0  # 0: stopped at max_iter
        budget = ("max-iter", int(st["max_iter"]), "--max-iter", str(THESIS_TRUST_ITERATIONS))
    road_shown = show(road_text)
    if small:
        return InputError(
            budget[0], budget[1],
            f"a search large enough that the constraints can be met on {road_shown} (none of this one's "
            f"weightings did: {best}); raise {budget[2]} (the thesis: {budget[3]}), and try a smoother --road "
            "only if that fails too",
        )
    return InputError(
        "road", road_shown,
        f"a road on which the constraints can be met (a {method} search of {budget[1]} found no weighting: {best})",
    )


def design_lqr(
    params,
    *,
    params_name: str,
    method: str,
    speed_mps: float,
    coupling: str,
    road_spec: str,
    command: str,
    progress: bool = True,
    sensor_noise: bool = True,
    **options,
) -> dict:
    """Tune an LQR on the design road and return the design record (``docs/formats.md``).

    With ``sensor_noise`` (default) every RMS includes what Table 3.1's sensor noise drives
    through the sampled loop's Kalman filter: else the tuner may pick huge gains that turn
    the noise into a saturated force. InputError if no comfort line holds with every other
    constraint (no infeasible design is written), naming the search budget when it was
    smaller than the thesis' or hit its limit, else the road.
    """
    import control


    spec_obj = road.parse_spec(road_spec)
    spectrum = spec_obj.iso_spectrum()
    if spectrum is None:
        raise InputError("road", road_spec, "an iso:<class> road (the design needs its spectrum)")
    P = plant(params, speed_mps=speed_mps, coupling=coupling, active=True)
    f_lo, f_hi = spectrum.n_min * speed_mps, spectrum.n_max * speed_mps
    kf = kalman.design(P) if sensor_noise else None  # at the sensor period of Table 3.1
    problem = SpectralProblem.build(P, spectrum, road=spec_obj.canonical(), f_min_hz=f_lo, f_max_hz=f_hi, kalman=kf)
    res = tune(problem, method, progress=progress, **options)
    if not res.feasible:
        raise _infeasible(method, res, road_spec)
    q = 10.0 ** res.log_q
    exact = analysis.exact_rms(P, "sma", spectrum, f_min_hz=f_lo, f_max_hz=f_hi, K=res.K)
    ev = analysis.poles(P, res.K)
    lim = problem.limits
    return {
        "controller": "lqr-ga" if method == "ga" else "lqr-gd",
        "K": [float(k) for k in res.K],
        "K_convention": "u = -K x, x = thesis states x1..x8 (SI), u = total rear force [N]",
        "Q": [float(v) for v in q],
        "log10_Q": [float(v) for v in res.log_q],
        "R": problem.rho,
        "params": params_name,
        "params_values": params.to_dict(),
        "coupling": coupling,
        "speed_kmh": speed_mps * 3.6,
        "road": spec_obj.canonical(),
        "band_hz": [f_lo, f_hi],
        "objective": "RMS of sprung mass acceleration (unweighted), exact from the closed-loop "
                     "frequency response under the design road spectrum"
                     + (", plus the sensor-noise part of the sampled loop with the Kalman filter "
                        "(Table 3.1 noise, 10 ms; discrete Lyapunov)" if sensor_noise else ""),
        "sensor_noise_included": sensor_noise,
        "rms_sma": res.rms_sma,
        "rms_sma_exact": exact.rms,
        "constraints": {
            "comfort_line": res.exposure,
            "comfort_lines_tried": list(EXPOSURES[: EXPOSURES.index(res.exposure) + 1]),
            "peak_factor": lim.peak_factor,
            "peak_rule": "peak = peak_factor x RMS from the spectrum (Gaussian: exceeded 0.27% of the time)",
            "comfort_margin": lim.comfort_margin,
            "limits": {"force_total": lim.force_total, "susp_defl": lim.susp_defl,
                       "wheel_travel": lim.wheel_travel, "pitch_rate": lim.pitch_rate},
            "values": res.constraints,
        },
        "poles": [[float(z.real), float(z.imag)] for z in ev],
        "solver": {"method": res.method, "evaluations": res.evaluations, "log10_q_bounds": list(LOG_Q_BOUNDS),
                   **res.settings, "control": control.__version__},
        "history_best": res.history[-1] if res.history else None,
        "command": command,
        "halfcar_mj": __version__,
        "versions": library_versions(),  # the libraries that made these numbers
    }
