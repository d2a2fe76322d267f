"""LMI solve times of the H∞ designs (one solve each, Clarabel), in one process.

``python benchmarks/hinf.py --json`` prints
``{"entire_solve_s": .., "finite_solve_s": .., "entire_total_s": .., "finite_total_s": ..,
"finite_over_entire_total": ..}``: the certifying solve of each design (the one that ended
'optimal') and the whole design call (the entire-frequency ρ search, the minimising and
the certifying solves, the verification sweeps and KYP analyses included), and the
ratio of the two totals. Targets: entire < 1 s, finite < 10 s.
"""

from __future__ import annotations

import time
import warnings

from halfcar_mj.params import named
from linear_design import hinf
from linear_design.plant import plant

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path


def measure() -> dict[str, float]:
    warnings.simplefilter("ignore")
    P = plant(named("thesis_code"), speed_mps=40 / 3.6, coupling="physical", active=True)
    pb = hinf.problem_from_plant(P, w_max=0.35)
    t0 = time.perf_counter()
    e = hinf.design_entire(pb)
    t1 = time.perf_counter()
    f = hinf.design_finite(pb, rho=e.rho)
    t2 = time.perf_counter()
    return {"entire_solve_s": e.solve_s, "finite_solve_s": f.solve_s, "entire_total_s": t1 - t0,
            "finite_total_s": t2 - t1, "finite_over_entire_total": (t2 - t1) / (t1 - t0)}


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
