"""LQR gains and the tuners: vectorised evaluation, small-budget designs, constraints."""

from __future__ import annotations

import json

import numpy as np
import pytest

from halfcar_mj import road
from linear_design import analysis, checks, lqr, tuning
from linear_design.plant import plant

V = 40 / 3.6


@pytest.fixture(scope="module")
def problem(code_params):
    P = plant(code_params, speed_mps=V, coupling="physical", active=True)
    spec = road.parse_spec("iso:B").iso_spectrum()
    return tuning.SpectralProblem.build(P, spec, road="iso:B", f_min_hz=spec.n_min * V, f_max_hz=spec.n_max * V)


def test_batched_riccati_equals_python_control(problem):
    lq = np.random.default_rng(3).uniform(*tuning.LOG_Q_BOUNDS, (30, 8))
    Kb = lqr.lqr_gains(problem.plant, 10.0**lq)
    Kc = np.array([lqr.lqr_gain(problem.plant, 10.0**x) for x in lq])
    # The Hamiltonian-eigenvector solution vs python-control's (SLICOT/SciPy) solver.
    assert np.max(np.abs(Kb - Kc) / np.abs(Kc).max(axis=1, keepdims=True)) < 1e-6


def test_vectorised_fitness_equals_exact_rms(problem):
    lq = np.random.default_rng(4).uniform(*tuning.LOG_Q_BOUNDS, (40, 8))
    ev = tuning.evaluate(problem, lq)
    g = ev.constraints(problem.limits, "1h")[:, :5].max(axis=1)
    spec = problem.spectrum
    worst_near, worst_far = 0.0, 0.0
    for i in range(lq.shape[0]):
        for out in ("sma", "force", "pitch_rate", "susp_defl_rear"):
            ex = analysis.exact_rms(problem.plant, out, spec, f_min_hz=problem.plant.speed_mps * 0.011,
                                    f_max_hz=problem.plant.speed_mps * 2.83, K=ev.K[i]).rms
            err = abs(ev.rms[out][i] / ex - 1)
            if g[i] < 0.1:
                worst_near = max(worst_near, err)
            else:
                worst_far = max(worst_far, err)
    # Points that are feasible or nearly so (the ones whose figures decide a design) are
    # refined around lightly damped poles: 1e-4. Clearly infeasible points may keep an
    # under-resolved resonance: bounded by the documented few per cent.
    assert worst_near < 1e-4
    assert worst_far < 0.03


def test_infeasible_points_rank_below_feasible(problem):
    lq = np.random.default_rng(5).uniform(*tuning.LOG_Q_BOUNDS, (100, 8))
    ev = tuning.evaluate(problem, lq)
    pen = tuning._penalised(ev, problem.limits, "1h")
    feas = ev.feasible(problem.limits, "1h")
    assert feas.any() and (~feas).any()
    assert pen[feas].max() < pen[~feas].min()


@pytest.mark.parametrize("method,opts", [("ga", {"population": 24, "generations": 12, "seed": 1}),
                                         ("trust-constr", {"max_iter": 25})])
def test_small_budget_design_satisfies_its_constraints(code_params, method, opts):
    d = tuning.design_lqr(code_params, params_name="thesis_code", method=method, speed_mps=V, coupling="physical",
                          road_spec="iso:B", command="test", progress=False, **opts)
    json.dumps(d)  # serialisable
    assert len(d["K"]) == 8 and d["constraints"]["comfort_line"] in tuning.EXPOSURES
    chk = checks.check_design(d)
    assert chk.all_hold, chk.holds
    # The optimiser's figure and the independent one agree.
    assert chk.rms["sma"] == pytest.approx(d["rms_sma"], rel=1e-3)


def test_infeasible_design_request_is_refused(code_params):
    with pytest.raises(Exception, match="constraints can be met"):
        tuning.design_lqr(code_params, params_name="thesis_code", method="ga", speed_mps=V, coupling="physical",
                          road_spec="iso:F", command="test", progress=False, population=10, generations=3)


def _failed(method: str, **settings) -> tuning.TuningResult:
    g = {n: -0.5 for n in tuning.CONSTRAINT_NAMES} | {"force_peak": 9.87}
    return tuning.TuningResult(method=method, log_q=np.zeros(8), K=np.zeros(8), rms_sma=1.0, exposure=None,
                               feasible=False, constraints=g, evaluations=30, wall_s=0.1, settings=settings)


@pytest.mark.parametrize("method,settings,parameter,value,hint", [
    ("ga", {"population": 10, "generations": 3}, "population × generations", "10 × 3", "raise --population/--generations"),
    ("ga", {"population": 200, "generations": 499}, "population × generations", "200 × 499", "(the thesis: 200 × 500)"),
    ("ga", {"population": 200, "generations": 500}, "road", "iso:F", "a ga search of 200 × 500 found no weighting"),
    ("trust-constr", {"max_iter": 25, "scipy_status": 0}, "max-iter", 25, "raise --max-iter (the thesis: 2000)"),
    ("trust-constr", {"max_iter": 25, "scipy_status": 1}, "road", "iso:F", "a trust-constr search of 25 found"),
])
def test_a_failed_search_names_its_budget_or_the_road(method, settings, parameter, value, hint):
    """The budget is blamed when the search was smaller than the thesis' or hit its limit, else the road."""
    exc = tuning._infeasible(method, _failed(method, **settings), "iso:F")
    assert exc.parameter == parameter and exc.value == value, str(exc)
    text = str(exc)
    assert hint in text and "'force_peak' by +9.87" in text and "\n" not in text and len(text) < 380, text
