"""Wall time of the validation study against its physics bound, in one process.

``python benchmarks/study.py --json [--full]`` runs the study (quick mode, or full with
``--full``) into a temporary directory and prints::

    {"mode": .., "runs": .., "mujoco_runs": .., "physics_steps": .., "wall_s": ..,
     "raw_rollout_steps_per_s": .., "physics_bound_s": .., "efficiency": ..}

* physics_steps: the MuJoCo physics steps of every run of the study (its tables, the
  amplitude sweep, the events and the sensor sensitivity), from the runs' durations;
  the linear engines' runs count as none (they step no MuJoCo model);
* raw_rollout_steps_per_s: one ``mujoco.rollout`` call of the thesis car with fixed
  controls, 16 runs of 10 s on as many threads as the machine has cores, measured after
  the study in the same process;
* physics_bound_s = physics_steps / raw_rollout_steps_per_s: the study's wall time if
  it did nothing but raw physics; efficiency = physics_bound_s / wall_s (issue target
  ≥ 0.6). Everything else (linear engines, Kalman filters, controllers, the frontier,
  H∞ LMIs, figures, the report) is the difference.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import mujoco
import numpy as np
from mujoco import rollout

from halfcar_mj.timing import PHYSICS_DT_S
from validation import study
from validation.experiment import RunConfig, prepare

RAW_RUNS, RAW_DURATION = 16, 10.0


def _steps(res: dict) -> tuple[int, int, int]:
    """Runs, MuJoCo runs and MuJoCo physics steps of a study's results."""
    dt = PHYSICS_DT_S  # the study's runs use the default physics step
    runs = mj = steps = 0

    def add(engine: str, duration: float) -> None:
        nonlocal runs, mj, steps
        runs += 1
        if study.ENGINES[engine][0] == "mujoco":
            mj += 1
            steps += int(round(duration / dt))

    for r in res["runs"]:
        add(r["engine"], r["duration_s"])
    for _ in res["sweep"]:
        for e in study.SWEEP_ENGINES:
            add(e, res["duration_s"])
    for ev in res["events"]:
        add(ev["engine"], ev["duration_s"])
    for _ in res["sensor_sensitivity"]:
        add("mujoco-physical", res["duration_s"])
    return runs, mj, steps


def _raw_rate() -> float:
    m = prepare(RunConfig(road="iso:B", duration_s=RAW_DURATION), "passive").car.model
    n = int(round(RAW_DURATION / m.opt.timestep))
    threads = os.cpu_count() or 1
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    with rollout.Rollout(nthread=threads) as pool:
        t0 = time.perf_counter()
        pool.rollout(m, datas, np.tile(s0, (RAW_RUNS, 1)), np.zeros((RAW_RUNS, n, m.nu)))
        return RAW_RUNS * n / (time.perf_counter() - t0)


def measure(mode: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = study.run_study(os.path.join(tmp, "study"), mode)
        wall = time.perf_counter() - t0
    runs, mj, steps = _steps(res)
    rate = _raw_rate()
    bound = steps / rate
    return {"mode": mode, "runs": runs, "mujoco_runs": mj, "physics_steps": steps, "wall_s": wall,
            "raw_rollout_steps_per_s": rate, "physics_bound_s": bound, "efficiency": bound / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--full", action="store_true", help="the full study (default: quick)")
    args = ap.parse_args()
    out = measure("full" if args.full else "quick")
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
