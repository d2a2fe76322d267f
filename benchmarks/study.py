"""Wall time of the validation study against its physics bound, in one process.

``python benchmarks/study.py --json [--full] [--workers N]`` runs the study (quick mode,
or full with ``--full``; with ``--workers N`` its runs on a local Dask cluster of N
processes, as ``validate --workers N``) into a temporary directory and prints::

    {"mode": .., "runs": .., "mujoco_runs": .., "physics_steps": .., "wall_s": ..,
     "raw_rollout_steps_per_s": .., "physics_bound_s": .., "efficiency": ..}

* physics_steps: the MuJoCo physics steps of every run of the study (its tables, the
  amplitude sweep, the events and the sensor sensitivity), from the runs' durations;
  the linear engines' runs count as none (they step no MuJoCo model), and a run two
  tables share (``results.json``'s ``shared_runs``) counts once, as it is run once;
* raw_rollout_steps_per_s: the fastest of six ``mujoco.rollout`` calls, three before
  the study (``raw_rollout_before_calls_steps_per_s``) and three after it
  (``raw_rollout_calls_steps_per_s``), each of the thesis car with fixed controls, 16
  runs of 10 s on as many threads as the machine has cores, in the same process. The
  fastest, because one short call is a noisy measure of the machine's physics rate (the
  first call of a process is the slowest): it is the tightest bound the machine showed;
* machine_drift: the fastest call after the study over the fastest before it; far from
  1, the machine's speed changed during the study and its efficiency is not comparable
  with another run's;
* physics_bound_s = physics_steps / raw_rollout_steps_per_s: the study's wall time if
  it did nothing but raw physics; efficiency = physics_bound_s / wall_s (target
  ≥ 0.6). Everything else (linear engines, Kalman filters, controllers, the frontier,
  H∞ LMIs, figures, the report) is the difference.
* physics_bound_own_models_s: the same bound with each run's own car on its own road:
  the study's MuJoCo runs grouped by engine, road, speed and sensor variant
  (``physics_groups`` groups), each group's steps over a raw rollout of that group's
  passive car on that road with its tires fed the road (:func:`_own_rate`), summed
  (``physics_bound_own_models_measured_s``). The raw rollout above holds the thesis car
  on a flat road (zero controls, the tires fed height 0); measured, the realistic car's
  steps cost 1.2–1.4× those and the thesis car's on classes G–H up to 1.2×. The group
  rollouts run after the study, right after the thesis car's last three, so the ratio of
  the two bounds measured then (``own_models_cost_ratio``: what the study's own physics
  costs over the thesis car's flat-road physics, a property of the models) is taken
  with the thesis car's fastest rate: physics_bound_own_models_s = physics_bound_s ·
  own_models_cost_ratio (the measured bound alone would inherit the machine's drift).
  ``efficiency_own_models`` = physics_bound_own_models_s / wall_s;
* phases_s: wall time of the study's parts, measured by wrapping them in this process
  (``mujoco_runs`` and ``mujoco_setup``: the MuJoCo runs' loops and their model builds;
  ``linear_runs``: the linear engines' runs; then the frontier, the H∞ table, the Kalman
  tables, the figures, ...); ``non_mujoco_s``: the parts that step no MuJoCo model (the
  linear runs, frontier, LMIs, tables, figures, report);
* single_thread_steps_per_s: a bare ``mj_step`` loop of the same car on one thread;
* with ``--workers N``: ``tasks``, ``worker_busy_s`` (the seconds the workers computed,
  from Dask's task stream), ``worker_utilisation`` = worker_busy_s / (wall_s · N), and
  ``efficiency_if_never_idle`` = physics_bound_s · N / worker_busy_s: the efficiency with
  the same work and no worker ever waiting (what the schedule, not the work, costs), and
  ``busy_by_task_s``: that busy time by the kind of task (Dask's key prefix);
* efficiency_bound: the most any schedule of this study on this machine's cores could
  reach with its non-MuJoCo parts at their measured cost: the physics needs at least
  physics_steps / single_thread_steps_per_s core-seconds and the rest non_mujoco_s, so
  wall >= max(physics_bound_s, (those two) / cores), and efficiency <= physics_bound_s
  over that.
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

# The study is timed computing everything: its disk cache of run-free tables is off.
os.environ["HALFCAR_MJ_CACHE"] = "off"

from halfcar_mj import params as params_mod, sim  # noqa: E402
from halfcar_mj.timing import PHYSICS_DT_S
from validation import cluster, experiment, study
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
    for _, e in _sweep_runs(res):
        add(e, res["duration_s"])
    for ev in res["events"]:
        add(ev["engine"], ev["duration_s"])
    for _ in _sensor_runs(res):
        add("mujoco-physical", res["duration_s"])
    return runs, mj, steps


def _sweep_runs(res: dict) -> list[tuple[dict, str]]:
    """(row, engine) of every sweep run the study ran, not those it took from its main
    table (``shared_runs``: counted there)."""
    shared = {tuple(j) for j in res.get("shared_runs", {}).get("sweep", [])}
    return [(row, e) for row in res["sweep"] for e in study.SWEEP_ENGINES
            if (row["controller"], e, f"iso:{row['road_class']}", row["seed"]) not in shared]


def _sensor_runs(res: dict) -> list[dict]:
    """The sensor table's rows the study ran, not those it took from its main table."""
    shared = {tuple(j) for j in res.get("shared_runs", {}).get("sensor_sensitivity", [])}
    return [row for row in res["sensor_sensitivity"] if (row["controller"], row["variant"], row["seed"]) not in shared]


def _physics_groups(res: dict) -> dict[tuple, list[float]]:
    """The study's MuJoCo runs by the physics they step: ``(engine, road, speed_kmh,
    sensor variant) -> [physics steps, duration of one run [s]]``."""
    dt = PHYSICS_DT_S
    out: dict[tuple, list[float]] = {}

    def add(engine: str, road: str, speed: float, variant, duration: float) -> None:
        if study.ENGINES[engine][0] != "mujoco":
            return
        g = out.setdefault((engine, road, float(speed), variant), [0, duration])
        g[0] += int(round(duration / dt))

    for r in res["runs"]:
        add(r["engine"], r["road"], r["speed_kmh"], None, r["duration_s"])
    for row, e in _sweep_runs(res):
        add(e, f"iso:{row['road_class']}", study.SPEED_KMH, None, res["duration_s"])
    for ev in res["events"]:
        add(ev["engine"], ev["road"], ev["speed_kmh"], None, ev["duration_s"])
    road = res["thesis_road"]["thesis_road"]["spec"]
    for row in _sensor_runs(res):
        add("mujoco-physical", road, study.SPEED_KMH, (row["filter_cutoff_hz"], row["latency_s"]), res["duration_s"])
    return out


def _own_rate(engine: str, road: str, speed_kmh: float, variant, duration: float) -> float:
    """Raw ``mujoco.rollout`` step rate of one group's car on its own road (seed 0): the
    passive car from its static state on the road, its tires fed the road as in its
    runs (:class:`halfcar_mj.sim._RoadFeed`), its motors at zero (:func:`_rollout_rate`)."""
    prm = None
    if variant is not None:
        prm = params_mod.named("thesis_code").replace(sensor_filter_cutoff=variant[0], sensor_latency=variant[1])
    T = min(duration, RAW_DURATION)
    config = study.config_of(engine, road, 0, T, prm, speed_kmh=speed_kmh)
    car = experiment.mujoco_car(config, active=True)
    m = car.model
    n = int(round(T / m.opt.timestep))
    d = mujoco.MjData(m)
    sim.initial_state(car, d)
    control = np.tile(d.ctrl, (n, 1))
    feed = sim._RoadFeed(car, n).feed(0, n)
    control[:, car.index.tire_f] = feed[:, 0]
    control[:, car.index.tire_r] = feed[:, 1]
    return _rollout_rate(m, d, control)


def _own_bound(res: dict) -> tuple[float, int]:
    """The physics bound with each run's own car and road: sum over the groups of
    :func:`_physics_groups` of steps / :func:`_own_rate`; and the number of groups."""
    groups = _physics_groups(res)
    return sum(steps / _own_rate(*key, duration) for key, (steps, duration) in groups.items()), len(groups)


def _rollout_rate(m: mujoco.MjModel, d: mujoco.MjData, control: np.ndarray) -> float:
    """Steps per second of one ``mujoco.rollout`` call: RAW_RUNS copies of ``d``'s state
    driven by ``control`` (n, nu), on as many threads as the machine has cores."""
    threads = os.cpu_count() or 1
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    with rollout.Rollout(nthread=threads) as pool:
        t0 = time.perf_counter()
        pool.rollout(m, datas, np.tile(s0, (RAW_RUNS, 1)), np.tile(control, (RAW_RUNS, 1, 1)))
        return RAW_RUNS * control.shape[0] / (time.perf_counter() - t0)


#: Raw rollout calls measured; the fastest is the bound's rate.
RAW_CALLS = 3


def _raw_rate() -> tuple[float, list[float]]:
    """The thesis car from its static keyframe, all controls zero (the tires fed height 0):
    the fastest of :data:`RAW_CALLS` calls, and every call's rate [steps/s]."""
    m = prepare(RunConfig(road="iso:B", duration_s=RAW_DURATION), "passive").car.model
    n = int(round(RAW_DURATION / m.opt.timestep))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rates = [_rollout_rate(m, d, np.zeros((n, m.nu))) for _ in range(RAW_CALLS)]
    return max(rates), [round(r, 1) for r in rates]


def _bound_rate(before: tuple[float, list[float]]) -> tuple[float, float, dict]:
    """The bound's rate from :func:`_raw_rate` measured ``before`` the study and now,
    after it: the fastest of both, the fastest after, and the entries of :func:`measure`
    that report them."""
    after, calls = _raw_rate()
    rate = max(before[0], after)
    return rate, after, {"raw_rollout_steps_per_s": rate, "raw_rollout_calls_steps_per_s": calls,
                         "raw_rollout_before_calls_steps_per_s": before[1], "machine_drift": after / before[0]}


def _single_thread_rate() -> float:
    car = prepare(RunConfig(road="iso:B", duration_s=RAW_DURATION), "passive").car
    m, d = car.model, mujoco.MjData(car.model)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    n = int(round(RAW_DURATION / m.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return n / (time.perf_counter() - t0)


class _Phases:
    """Wall time of the study's parts: its functions wrapped for the duration of a run."""

    STUDY = ("poles_table", "hinf_table", "estimator_slow_mode", "linearization_check", "kalman_tables",
             "place_on_frontier")
    NON_MUJOCO = ("linear_runs", "frontier", "figures", "report") + STUDY

    def __init__(self) -> None:
        self.t: dict[str, float] = {}
        self._undo: list = []

    def _wrap(self, owner, name: str, key: str) -> None:
        fn = getattr(owner, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.t[key] = self.t.get(key, 0.0) + time.perf_counter() - t0

        setattr(owner, name, timed)
        self._undo.append((owner, name, fn))

    def __enter__(self) -> "_Phases":
        for name in self.STUDY:
            self._wrap(study, name, name)
        self._wrap(study.frontier, "study", "frontier")
        self._wrap(study.figures, "make_all", "figures")
        self._wrap(study.figures, "frontier_figure", "figures")
        self._wrap(study.report, "render", "report")
        self._wrap(experiment.PreparedRun, "__init__", "setup")
        return self

    def __exit__(self, *exc) -> None:
        for owner, name, fn in reversed(self._undo):
            setattr(owner, name, fn)


def _own(res: dict, wall: float, bound: float, bound_after: float) -> dict:
    """The own-model bound's entries of :func:`measure`'s figures (module doc): ``bound``
    the thesis car's (physics_bound_s), ``bound_after`` the same at its rate measured
    after the study (right before the groups' rollouts)."""
    measured, groups = _own_bound(res)
    ratio = measured / bound_after
    return {"physics_bound_own_models_s": bound * ratio, "efficiency_own_models": bound * ratio / wall,
            "physics_bound_own_models_measured_s": measured, "own_models_cost_ratio": ratio,
            "physics_groups": groups}


def measure(mode: str, workers: int = 1, out: str | None = None) -> dict:
    """The figures of the module doc; ``out``: keep the study there (default: a temporary directory)."""
    if workers > 1:  # the phases are the client's; the work is timed on the workers, from Dask's task stream
        from distributed import get_task_stream

        with tempfile.TemporaryDirectory() as tmp, cluster.local(workers) as client:
            before = _raw_rate()  # the client's process, the workers idle
            with get_task_stream(client=client) as stream:
                t0 = time.perf_counter()
                res = study.run_study(out or os.path.join(tmp, "study"), mode, client=client)
                wall = time.perf_counter() - t0
        from dask.utils import key_split

        by_task: dict[str, float] = {}
        for task in stream.data:
            for ss in task["startstops"]:
                if ss["action"] == "compute":
                    name = key_split(task["key"])
                    by_task[name] = by_task.get(name, 0.0) + ss["stop"] - ss["start"]
        busy = sum(by_task.values())
        runs, mj, steps = _steps(res)
        rate, after, rates = _bound_rate(before)
        bound = steps / rate
        return {"mode": mode, "workers": workers, "runs": runs, "mujoco_runs": mj, "physics_steps": steps,
                "wall_s": wall, **rates, "physics_bound_s": bound, "efficiency": bound / wall,
                **_own(res, wall, bound, steps / after), "tasks": len(stream.data), "worker_busy_s": busy,
                "worker_utilisation": busy / (wall * workers),
                "efficiency_if_never_idle": bound * workers / busy,
                "busy_by_task_s": {k: round(v, 2) for k, v in sorted(by_task.items(), key=lambda kv: -kv[1])}}
    before = _raw_rate()
    with tempfile.TemporaryDirectory() as tmp, _Phases() as ph:
        # Runs split by engine: the linear engines' loops are not MuJoCo work.
        run0 = experiment.PreparedRun._run
        split = {"mujoco_runs": 0.0, "linear_runs": 0.0}

        def by_engine(self, sink):
            t0 = time.perf_counter()
            try:
                return run0(self, sink)
            finally:
                split["mujoco_runs" if self.config.engine == "mujoco" else "linear_runs"] += time.perf_counter() - t0

        experiment.PreparedRun._run = by_engine
        try:
            t0 = time.perf_counter()
            res = study.run_study(out or os.path.join(tmp, "study"), mode)
            wall = time.perf_counter() - t0
        finally:
            experiment.PreparedRun._run = run0
    phases = dict(ph.t)
    phases["mujoco_setup"] = phases.pop("setup", 0.0)  # both engines' setup; MuJoCo's model builds dominate
    phases.update(split)
    phases["other"] = wall - sum(phases.values())
    runs, mj, steps = _steps(res)
    rate, after, rates = _bound_rate(before)
    rate1 = _single_thread_rate()
    bound = steps / rate
    non_mujoco = sum(phases.get(k, 0.0) for k in _Phases.NON_MUJOCO)
    cores = os.cpu_count() or 1
    floor = max(bound, (steps / rate1 + non_mujoco) / cores)
    return {"mode": mode, "runs": runs, "mujoco_runs": mj, "physics_steps": steps, "wall_s": wall,
            **rates, "physics_bound_s": bound, "efficiency": bound / wall, **_own(res, wall, bound, steps / after),
            "phases_s": {k: round(v, 2) for k, v in sorted(phases.items(), key=lambda kv: -kv[1])},
            "non_mujoco_s": non_mujoco, "single_thread_steps_per_s": rate1, "cores": cores,
            "efficiency_bound": bound / floor}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--full", action="store_true", help="the full study (default: quick)")
    ap.add_argument("--workers", type=int, default=1, help="local worker processes for the runs (default 1: serial)")
    ap.add_argument("--out", default=None, help="keep the study in this directory (default: a temporary one)")
    args = ap.parse_args()
    out = measure("full" if args.full else "quick", args.workers, args.out)
    print(json.dumps(out) if args.json else "\n".join(f"{k}: {v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
