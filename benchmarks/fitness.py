"""LQR fitness throughput: vectorised spectral evaluation vs 20 s time simulations.

``python benchmarks/fitness.py --json`` prints::

    {"fitness_evals_per_s": .., "forced_response_evals_per_s": .., "speedup": ..}

Both sides compute the same kind of cost for the same random weightings: the LQR gain
for Q = diag(10**log_q), R = 1e-7, then the RMS of the sprung mass acceleration on the
design road (iso:B, 40 km/h). ``fitness`` is :func:`linear_design.tuning.evaluate`
on a population of 200 (all constraint outputs included); the baseline loops
``control.lqr`` + ``control.forced_response`` over a 20 s, 10 ms road input, one
weighting at a time, as the thesis' Appendix F cost does. Measured in one process.
"""

from __future__ import annotations

import time

import control
import numpy as np

from halfcar_mj import road
from halfcar_mj.params import named
from linear_design import lqr, tuning
from linear_design.plant import plant

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

V = 40 / 3.6


def measure(n_pop: int = 200, n_baseline: int = 20) -> dict[str, float]:
    p = named("thesis_code")
    P = plant(p, speed_mps=V, coupling="physical", active=True)
    spec = road.parse_spec("iso:B").iso_spectrum()
    prob = tuning.SpectralProblem.build(P, spec, road="iso:B", f_min_hz=spec.n_min * V, f_max_hz=spec.n_max * V)
    rng = np.random.default_rng(0)
    pop = rng.uniform(-3, 9, (n_pop, 8))
    tuning.evaluate(prob, pop[:4])  # warm-up
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        tuning.evaluate(prob, pop)
        best = min(best, time.perf_counter() - t0)
    fitness_rate = n_pop / best

    t = np.arange(2001) * 0.01
    x, h = road.profile("iso:B", road.required_length(20.0, V, p.wheelbase), 0.05, 0)
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=p.wheelbase)
    w = np.vstack([np.gradient(z0f, t), np.gradient(z0r, t)])
    c, d = P.output("sma")
    t0 = time.perf_counter()
    for lq in pop[:n_baseline]:
        K, _, _ = control.lqr(P.A, P.B, np.diag(10.0**lq), np.array([[lqr.RHO]]))
        sys = control.ss(P.A - P.B @ K, P.G, (c - d * K).reshape(1, 8), np.zeros((1, 2)))
        y = control.forced_response(sys, T=t, U=w).outputs
        float(np.sqrt(np.mean(np.square(y))))
    baseline_rate = n_baseline / (time.perf_counter() - t0)
    return {
        "fitness_evals_per_s": fitness_rate,
        "forced_response_evals_per_s": baseline_rate,
        "speedup": fitness_rate / baseline_rate,
    }


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
