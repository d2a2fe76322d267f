"""Solve time of the constrained preview MPC (``mpc-preview``) per 10 ms tick.

``python benchmarks/mpc.py --json`` prints::

    {"ticks": .., "solve_p50_ms": .., "solve_p99_ms": .., "solve_max_ms": .., "p99_over_tick": ..,
     "max_over_tick": .., "tick_share_of_run": ..}

* solve_*: the QP solve (DAQP: update, warm-started solve, fallback) of each tick of a
  20 s iso:C run on the MuJoCo car, from ``PreviewMPC.solve_s``;
* *_over_tick: that over the 10 ms controller period (the room the solver leaves);
* tick_share_of_run: all solves over the run's wall time, in the same process.
"""

from __future__ import annotations

import time

import numpy as np

from validation.experiment import RunConfig, prepare

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

DURATION = 20.0


def measure() -> dict[str, float]:
    config = RunConfig(road="iso:C", duration_s=DURATION, tire="contact")
    run = prepare(config, "mpc-preview")
    t0 = time.perf_counter()
    run.run()
    wall = time.perf_counter() - t0
    s = np.asarray(run.runtime.solve_s) * 1e3
    tick_ms = config.control_dt_s * 1e3
    return {
        "ticks": int(s.size),
        "solve_p50_ms": float(np.percentile(s, 50)),
        "solve_p99_ms": float(np.percentile(s, 99)),
        "solve_max_ms": float(s.max()),
        "p99_over_tick": float(np.percentile(s, 99) / tick_ms),
        "max_over_tick": float(s.max() / tick_ms),
        "tick_share_of_run": float(s.sum() / 1e3 / wall),
    }


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
