"""The validation study: every controller on four engines, the gap decomposed, an amplitude sweep.

Entry point :func:`run_study` (``halfcar-mj validate --out DIR [--quick]``). Writes
``DIR/results.json`` (every run's summary and the aggregates), ``DIR/report.md`` and
``DIR/figures/*.png``. Road, sensor noise and sensor chain of seed ``s`` come from that
seed's streams (:mod:`halfcar_mj.seeding`), so a mode always gives the same numbers.
Engines: :mod:`validation.engines`; groups of runs: :data:`RUNS`.
"""

from __future__ import annotations

import functools
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Collection

import numpy as np
from tqdm import tqdm

from halfcar_mj.provenance import library_versions
from halfcar_mj import atomic, comfort, params as params_mod, road as road_mod
from halfcar_mj.errors import SimulationError
from halfcar_mj.linearize import linearize
from halfcar_mj.metrics import METRIC_KEYS, max_travel_of
from halfcar_mj.sensors import TABLE_3_1
from linear_design import analysis, frontier, hinf, kalman, loop_lqg, thesis
from linear_design.controllers import DESIGNS_DIR, ControllerSpec, load_design, resolve
from linear_design.plant import plant
from linear_design.switching import crossover_frequency
from validation import figures, realcar, report, thesis_road
from validation.engines import ENGINE_SENSORS, ENGINES, MAIN_ENGINES, RIDE_HEIGHT_ENGINE, SWEEP_ENGINES
from validation.cache import cached
from validation.tasks import Work
from validation.report.html import page as report_page
from validation.experiment import RUN_FAILURES, RunConfig, as_controller, batch_key, simulate, simulate_many

__all__ = ["ENGINES", "CONTROLLERS", "Mode", "MODES", "run_one", "run_study", "STUDY_FILES", "json_safe", "progress_bar"]

#: The study's speed (Section 7.2) [km/h].
SPEED_KMH = 40.0
SPEED_MPS = SPEED_KMH / 3.6
#: What a study directory holds (a rerun replaces it whole).
STUDY_FILES: tuple[str, ...] = ("results.json", "report.md", "report.html", "figures")
#: A run's RMS sprung-mass acceleration beyond this [m/s²] (100 g) is a diverged run,
#: recorded as such, not averaged (:func:`_record`); a deflection beyond
#: :data:`halfcar_mj.limits.DIVERGENCE_BOUND_M` already stops the run with a SimulationError.
DIVERGED_RMS_SMA = 1e3

OURS = ("passive", "lqr-ga", "lqr-gd", "hinf-k1", "hinf-k2", "hinf-switch", "smc", "lqr-ga-mujoco",
        "skyhook", "groundhook", "lqg", "mpc-preview", "rl", "lqg-real", "rl-real")
#: Designs whose own filter is already the road-matched one (their design file says so).
MATCHED_BY_DESIGN = ("lqg", "mpc-preview")
PRINTED = ("thesis-lqr-ga", "thesis-lqr-gd", "thesis-hinf-k1", "thesis-hinf-k2", "thesis-hinf-switch")
CONTROLLERS = OURS + PRINTED

SUMMARY_KEYS = METRIC_KEYS


@dataclass(frozen=True)
class Mode:
    """Size of one study run."""

    name: str
    duration_s: float
    seeds: int
    controllers: tuple[str, ...]
    engines: tuple[str, ...]
    extra_roads: bool  # also the alternative road candidate
    decomp_controllers: tuple[str, ...]
    sweep_classes: tuple[str, ...]
    sweep_controllers: tuple[str, ...]
    sweep_seeds: int
    code_road_seeds: int = 20
    kalman: bool = True
    figures: bool = True
    #: Controllers of the realistic car's element decomposition and of the events table.
    element_controllers: tuple[str, ...] = ("passive", "lqr-ga")
    event_controllers: tuple[str, ...] = ("passive", "lqr-ga")
    event_speeds_kmh: tuple[float, ...] = realcar.EVENT_SPEEDS_KMH
    #: Controllers and seeds of the robustness table (:data:`validation.realcar.ROBUSTNESS`).
    robust_controllers: tuple[str, ...] = ("passive", "lqg-real")
    robust_seeds: int = 1
    #: Controllers whose linear-vs-MuJoCo overlay is drawn (None: every controller's own).
    overlays: tuple[str, ...] | None = None


#: Padé orders of the wheelbase delay at which the study reads the loop's frontier on the
#: road the car drives (the value moves by ~1 % from one to the next: both are reported).
WHEELBASE_PADE_ORDERS = (32, 48)

MODES = {
    "full": Mode("full", 20.0, 5, CONTROLLERS, MAIN_ENGINES, True, tuple(c for c in CONTROLLERS if c != "passive"),
                 tuple("ABCDEFGH"), CONTROLLERS, 2, element_controllers=OURS, event_controllers=CONTROLLERS,
                 robust_controllers=("passive", "lqg-real", "rl-real", "lqg", "mpc-preview", "rl"), robust_seeds=2),
    # One seed: the README's main job, under a minute on 2 cores (--workers 2).
    "quick": Mode("quick", 10.0, 1, CONTROLLERS, MAIN_ENGINES, False, ("lqr-ga", "hinf-switch", "thesis-lqr-ga"),
                  tuple("ACEG"), ("passive", "lqr-ga", "hinf-switch"), 1,
                  element_controllers=("passive", "lqr-ga", "hinf-switch", "smc"),
                  event_controllers=("passive", "lqr-ga", "lqr-gd", "hinf-switch", "smc"),
                  # The two the report shows inline (each overlay costs ~1.5 s to draw).
                  overlays=("lqr-ga", "lqg-real")),
    "tiny": Mode("tiny", 3.0, 1, ("passive", "lqr-ga"), ("linear-physical", "mujoco-physical", realcar.REALISTIC),
                 False, ("lqr-ga",), ("A", "E"), ("lqr-ga",), 1, code_road_seeds=3,
                 element_controllers=("lqr-ga",), event_controllers=("lqr-ga",), event_speeds_kmh=(40.0,),
                 robust_controllers=("passive", "lqr-ga")),
}


@dataclass(frozen=True)
class Runs:
    """One group of the study's runs (a row of :data:`RUNS`).

    Each controller of the mode's field ``controllers`` with each ``(prefix, engine)`` of
    ``variants`` (a string: ``("", e)`` per engine of that mode field) admitted by
    ``when(controller, prefix, engine, mode)``, on every seed of the study's road, controller
    by controller, then variant by variant (``by_seed``: seed by seed). ``every_road``: per road.
    """

    controllers: str
    variants: str | tuple[tuple[str, str], ...]
    when: Callable[[str, str, str, Mode], bool] = lambda c, prefix, e, mode: True
    by_seed: bool = False
    every_road: bool = False

    def jobs(self, mode: Mode, roads: list[str], seeds: range) -> list[tuple]:
        """The group's (controller, engine, road, seed) jobs."""
        variants = (tuple(("", e) for e in getattr(mode, self.variants)) if isinstance(self.variants, str)
                    else self.variants)
        out = []
        for rd in roads if self.every_road else roads[:1]:
            for c in getattr(mode, self.controllers):
                ok = [v for v in variants if self.when(c, *v, mode)]
                pairs = [(v, s) for s in seeds for v in ok] if self.by_seed else [(v, s) for v in ok for s in seeds]
                out += [(prefix + c, e, rd, s) for (prefix, e), s in pairs]
        return out


def _outside_main(c: str, prefix: str, e: str, mode: Mode) -> bool:
    """Whether the main table lacks this run (its controller or engine is not in it)."""
    return c not in mode.controllers or e not in mode.engines


def _in_decomposition(c: str, prefix: str, e: str, mode: Mode) -> bool:
    if prefix == "oracle:":  # a learned policy or a loop design has no true-state variant: each sees what it was made for
        return not c.startswith("passive") and resolve(c).kind not in ("mlp-policy", "loop-lqg")
    if e == "linear-physical-continuous":
        return c in ("lqr-ga", "lqr-gd", "hinf-k1", "hinf-k2") or c in PRINTED[:4]
    return e not in ("linear-thesis", "linear-physical", "mujoco-physical") or _outside_main(c, prefix, e, mode)


#: The study's groups of runs besides the realistic car's designs, the sweep, the events
#: and the sensor table, in the order of results.json's ``runs``.
RUNS = (
    Runs("controllers", "engines", every_road=True),  # the main table
    # The gap decomposition: linear tire, no motor limit, true states (also without the
    # limit, to tell an estimator's divergence), continuous-time control, missing engines.
    Runs("decomp_controllers", (("", "mujoco-physical-lintire"), ("", "mujoco-physical-nosat"),
                                ("", "linear-physical-nosat"), ("oracle:", "mujoco-physical"),
                                ("oracle:", "linear-physical"), ("oracle:", "mujoco-physical-nosat"),
                                ("", "linear-physical-continuous"), ("", "linear-thesis"), ("", "linear-physical"),
                                ("", "mujoco-physical")), when=_in_decomposition, by_seed=True),
    # The realistic car's elements, each alone, and the whole car.
    Runs("element_controllers", tuple(("", e) for e in realcar.ELEMENT_ENGINES.values())),
    Runs("element_controllers", (("", realcar.REALISTIC),), when=_outside_main),
    # Every estimating controller with the road-matched Kalman filter.
    Runs("controllers", (("matched:", "linear-physical"), ("matched:", "mujoco-physical")),
         when=lambda c, prefix, e, mode: c != "passive" and c not in MATCHED_BY_DESIGN and e in mode.engines),
    # Every estimating controller with the ride-height sensors.
    Runs("controllers", (("", RIDE_HEIGHT_ENGINE),),
         when=lambda c, prefix, e, mode: (c != "passive" and not c.startswith("oracle:")
                                          and "mujoco-physical" in mode.engines)),
)


# ----------------------------------------------------------------------------- runs
@dataclass
class StudyRun:
    summary: dict[str, Any]
    series: Any = None
    x_hat: np.ndarray | None = None


def json_safe(v: Any) -> Any:
    """``v`` with NumPy scalars as Python numbers and non-finite floats as None (for JSON)."""
    if isinstance(v, float):
        return v if np.isfinite(v) else None
    if isinstance(v, (np.floating, np.integer)):
        return json_safe(v.item())
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    return v


def comfort_line(sma: np.ndarray, fs_hz: float) -> str | None:
    """Strictest ISO 2631 (1985) PSD comfort line ("8h", "4h", "1h") the W_k-weighted
    Welch PSD of SMA meets on 1–50 Hz, or None (Table 4.3)."""
    f, p = comfort.welch_psd(sma, fs_hz, nperseg=min(256, len(sma)))
    band = (f >= 1.0) & (f <= 50.0)
    pw = p[band] * comfort.wk_magnitude(f[band]) ** 2
    return comfort.best_boundary_met(f[band], pw)


def _car_for(engine: str, prm: "params_mod.VehicleParams") -> "params_mod.VehicleParams":
    """The car a named engine runs, from ``prm``: its own car and motor limit."""
    fmax = ENGINES[engine][3]
    prm = realcar.car_of(engine, prm)
    return prm if fmax is None else prm.replace(motor_force_max=fmax)


@functools.lru_cache(maxsize=None)
def _engine_car(engine: str) -> "params_mod.VehicleParams":
    """:func:`_car_for` of the ``thesis_code`` car, kept per engine (parameters are frozen)."""
    return _car_for(engine, params_mod.named("thesis_code"))


def config_of(engine: str, road: str, seed: int, duration: float, prm=None, *,
              speed_kmh: float = SPEED_KMH) -> RunConfig:
    """The run API configuration of one study run on a named engine (:data:`ENGINES`); ``prm``
    (default ``thesis_code``) is the thesis car, from which realistic-car engines build theirs."""
    prm = _engine_car(engine) if prm is None else _car_for(engine, prm)
    kind, coupling, tire, fmax = ENGINES[engine]
    return RunConfig(params=prm, road=road, speed_kmh=speed_kmh, duration_s=duration, seed=seed, engine=kind,
                     tire=tire, coupling=coupling, sensors=ENGINE_SENSORS.get(engine, TABLE_3_1))


def _job(controller: str | ControllerSpec, engine: str, road: str, seed: int, duration: float, *,
         prm=None, speed_kmh: float = SPEED_KMH, spec: ControllerSpec | None = None
         ) -> tuple[RunConfig, ControllerSpec, dict]:
    """A study run's configuration, controller and record header (``spec``: the
    controller already resolved)."""
    kind, coupling, tire, fmax = ENGINES[engine]
    config = config_of(engine, road, seed, duration, prm, speed_kmh=speed_kmh)
    if spec is None:
        spec = as_controller(controller)
    base = {"controller": controller if isinstance(controller, str) else spec.name, "engine": engine,
            "road": road, "seed": seed, "duration_s": duration, "speed_kmh": speed_kmh,
            "coupling": coupling, "tire": tire, "motor_force_max": config.vehicle.motor_force_max}
    return config, spec, base


def run_one(controller: str | ControllerSpec, engine: str, road: str, seed: int, duration: float, *,
            keep_series: bool = False, prm=None, speed_kmh: float = SPEED_KMH) -> StudyRun:
    """One closed-loop run; failures (divergence, unstable design) are recorded, not raised."""
    return _run_prepared(_job(controller, engine, road, seed, duration, prm=prm, speed_kmh=speed_kmh), keep_series)


def _run_prepared(prepared: tuple[RunConfig, ControllerSpec, dict], keep_series: bool) -> StudyRun:
    config, spec, base = prepared
    try:
        result = simulate(config, spec, share_car=True)  # a study run only reads its car
    except RUN_FAILURES as exc:  # recorded: a diverging thesis gain is a finding, not a crash
        return StudyRun({**base, "ok": False, "error": f"{type(exc).__name__}: {exc}"})
    return _record(base, spec, result, keep_series=keep_series)


def run_many(jobs: list[tuple], duration: float, *, keep: Callable[[tuple], bool] = lambda job: False,
             progress: Callable[[int], None] = lambda n: None, batch: bool = True,
             client: Any = None) -> list[StudyRun]:
    """The runs of ``jobs`` ((controller, engine, road, seed)), in order, as :func:`run_one` gives them.

    Batchable runs (:func:`validation.experiment.batch_key`) go through :func:`simulate_many`
    a group at a time (bitwise passive, to 1e-12 with a Kalman filter); a failing group is
    rerun one run at a time, so the failure is that run's alone. ``keep(job)``: keep its
    series (figures); ``progress(n)``: called as runs finish; ``client``: a Dask
    ``distributed.Client`` for the groups and single runs (same records).
    """
    return PendingRuns(jobs, duration, keep=keep, batch=batch, client=client).results(progress)


#: Runs alone per task on a Dask client (:class:`PendingRuns`) and rows per task of the
#: event and sensor tables: a task's overhead is paid once for several short runs.
RUNS_PER_TASK = 5


class PendingRuns:
    """:func:`run_many`'s runs, submitted: on a client they start at construction (the
    caller can submit more work before it waits for them); without one they run when
    :meth:`results` is called."""

    def __init__(self, jobs: list[tuple], duration: float, *, keep: Callable[[tuple], bool] = lambda job: False,
                 batch: bool = True, client: Any = None) -> None:
        # One resolved spec per controller name, shared by its jobs (a run does not change it).
        specs: dict[str, ControllerSpec] = {}

        def spec_of(c):
            if not isinstance(c, str):
                return c
            if c not in specs:
                specs[c] = as_controller(c)
            return specs[c]

        prepared = [_job(*job, duration, spec=spec_of(job[0])) for job in jobs]
        groups: dict[tuple, list[int]] = {}
        for i, (config, spec, _) in enumerate(prepared):
            key = batch_key(config, spec) if batch else None
            groups.setdefault(("single", i) if key is None else key, []).append(i)
        self.n = len(jobs)
        self.parts = [(idx, [prepared[i] for i in idx], [bool(keep(jobs[i])) for i in idx], key[0] == "single")
                      for key, idx in groups.items()]
        self.futures = None
        if client is not None:
            # Runs alone go RUNS_PER_TASK to a task (in the jobs' order), paying its cost once.
            singles = [p for p in self.parts if p[3]]
            self.parts = [p for p in self.parts if not p[3]]
            for j in range(0, len(singles), RUNS_PER_TASK):
                chunk = singles[j: j + RUNS_PER_TASK]
                self.parts.append(([i for p in chunk for i in p[0]], [x for p in chunk for x in p[1]],
                                   [k for p in chunk for k in p[2]], True))
            # Larger groups first, so the long tasks do not finish last.
            self.parts.sort(key=lambda p: -len(p[0]))
            self.futures = {client.submit(run_group, ps, ks, alone=alone, pure=False): idx
                            for idx, ps, ks, alone in self.parts}

    def results(self, progress: Callable[[int], None] = lambda n: None) -> list[StudyRun]:
        """The records, in the jobs' order; ``progress(n)`` as runs finish."""
        out: list[StudyRun | None] = [None] * self.n
        if self.futures is None:
            for idx, ps, ks, alone in self.parts:
                for i, r in zip(idx, run_group(ps, ks, alone=alone)):
                    out[i] = r
                progress(len(idx))
            return out  # type: ignore[return-value]
        from distributed import as_completed

        for fut in as_completed(self.futures):
            idx = self.futures[fut]
            for i, r in zip(idx, fut.result()):
                out[i] = r
            progress(len(idx))
        return out  # type: ignore[return-value]


def run_group(prepared: list[tuple[RunConfig, ControllerSpec, dict]], keeps: list[bool], *,
              alone: bool = False) -> list[StudyRun]:
    """The runs of one :func:`run_many` group (each its configuration, controller and record
    header) as records: one batch, or (``alone``) each run by itself."""
    if not alone:
        try:
            results = simulate_many([p[0] for p in prepared], [p[1] for p in prepared], batch=True)
        except Exception:  # one run's failure: record each run's own outcome below
            results = None
        if results is not None:
            return [_record(p[2], p[1], r, keep_series=k) for p, r, k in zip(prepared, results, keeps)]
    return [_run_prepared(p, k) for p, k in zip(prepared, keeps)]


def _record(base: dict, spec: ControllerSpec, result, *, keep_series: bool) -> StudyRun:
    """A run's record from its result: its metrics, or why it counts as diverged.

    The engines stop a run beyond the divergence bound; left to test is the finished run's
    acceleration, raised as a ``SimulationError`` like every diverged run.
    """
    try:
        series = result.series
        x_hat = result.x_hat if not spec.oracle else None
        s = result.metrics.to_dict()
        if not np.all(np.isfinite(series.x)) or s["rms_sma"] > DIVERGED_RMS_SMA:
            raise SimulationError(f"diverged: rms_sma {s['rms_sma']:.3g} m/s² beyond {DIVERGED_RMS_SMA:g} m/s²")
        s["comfort_line"] = comfort_line(series.sma, series.fs_hz)
        s["ok"] = True
        return StudyRun({**base, **s}, series if keep_series else None, x_hat if keep_series else None)
    except RUN_FAILURES as exc:  # recorded: a diverging thesis gain is a finding, not a crash
        return StudyRun({**base, "ok": False, "error": f"{type(exc).__name__}: {exc}"})


def aggregate(runs: list[dict]) -> dict[str, dict]:
    """mean ± sd of every summary metric per (controller, engine, road)."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["controller"], r["engine"], r["road"]), []).append(r)
    out = {}
    for (c, e, rd), rs in groups.items():
        ok = [r for r in rs if r.get("ok")]
        a: dict[str, Any] = {"controller": c, "engine": e, "road": rd, "n": len(rs), "n_ok": len(ok),
                             "errors": sorted({r["error"] for r in rs if not r.get("ok")})}
        for k in SUMMARY_KEYS:
            v = np.array([r[k] for r in ok], float)
            a[k] = {"mean": float(v.mean()) if v.size else None,
                    "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0 if v.size else None,
                    # The worst run: limits are judged on it, not the average.
                    "max": float(v.max()) if v.size else None}
        lines = [r["comfort_line"] for r in ok]
        order = {"8h": 3, "4h": 2, "1h": 1, None: 0}
        a["comfort_line_worst"] = min(lines, key=lambda z: order[z]) if lines else None
        out[f"{c}|{e}|{rd}"] = a
    return out


def nrmse(a: np.ndarray, ref: np.ndarray) -> float:
    """sqrt(mean((a − ref)²)) / rms(ref) (dimensionless)."""
    return float(np.sqrt(np.mean((a - ref) ** 2)) / max(np.sqrt(np.mean(ref**2)), 1e-300))


# ----------------------------------------------------------------------- analyses
def poles_table(prm=None) -> list[dict]:
    """Table 7.3: printed gains on the thesis plant, max |computed − printed| pole deviation."""
    prm = prm or params_mod.named("thesis_code")
    rows = []

    def dev(K, active, coupling, cr=None, variant="code"):
        p = prm if cr is None else prm.replace(c_r_active=cr)
        P = plant(p, speed_mps=SPEED_MPS, coupling=coupling, active=active, variant=variant)
        ev = analysis.poles(P, K)
        ref = np.array(thesis.TABLE_7_3_POLES[key])
        m = analysis.match_poles(ev, ref)
        return float(np.max(np.abs(m - ref))), bool(np.all(ev.real < 0)), float(np.max(ev.real))

    for key in ("passive", *thesis.PRINTED_GAINS):
        if key == "passive":
            d, st, mx = dev(None, False, "thesis")
            dphys, _, _ = dev(None, False, "physical")
            dprinted, stp, mxp = dev(None, False, "thesis", variant="printed")
            rows.append({"name": key, "max_dev": d, "stable": st, "reproduces": d < 5e-3,
                         "max_dev_physical": dphys, "printed_eq_2_9_stable": stp, "printed_eq_2_9_max_re": mxp,
                         "variants": {}})
            continue
        K = thesis.gain(key)
        d, st, _ = dev(K, True, "thesis")
        variants = {}
        for sgn in (+1, -1):
            for cr in (50.0, 1000.0):
                for cp in ("thesis", "physical"):
                    variants[f"u={'-' if sgn * thesis.PRINTED_SIGN[key] > 0 else '+'}K_printed x, c_r={cr:g}, {cp}"] = \
                        dev(sgn * K, True, cp, cr=cr)[0]
        best = min(variants, key=variants.get)
        rows.append({"name": key, "max_dev": d, "stable": st, "reproduces": d < 5e-3, "variants": variants,
                     "best_variant": best, "best_variant_dev": variants[best]})
    return rows


def hinf_table(prm=None, road: str = "iso:B") -> dict:
    """Section 5.3 checks: certified norms, poles and the Figure 5.5 crossover of K1/K2.

    For the printed gains (Table 5.2) and ours, on both plants: the entire-frequency norm
    and 4–8 Hz peak of T_z1w, by dense sweep (lower bound) and KYP lemma (upper bound); the
    slowest pole, the least damping, and where K2's SMA PSD first drops below K1's.
    """
    prm = prm or params_mod.named("thesis_code")
    spec = road_mod.parse_spec(road).iso_spectrum()
    gains = {"thesis-hinf-k1": thesis.gain("hinf-k1"), "thesis-hinf-k2": thesis.gain("hinf-k2"),
             "hinf-k1": resolve("hinf-k1").K, "hinf-k2": resolve("hinf-k2").K}
    designs = {}
    for name in ("hinf-k1", "hinf-k2"):
        d = load_design(DESIGNS_DIR / f"{name}.json")
        designs[name] = {"gamma": d["gamma"], "gamma_minimised": d.get("gamma_minimised"), "band_hz": d["band_hz"],
                         "coupling": d["coupling"], "status": d["solver"]["status"],
                         "phase1_status": d["solver"].get("phase1_status"), "rho": d["constraints"]["rho"],
                         "certified_energy_m2_per_s": d["constraints"]["certified_energy_m2_per_s"]}
    rows = []
    for coupling in ("thesis", "physical"):
        P = plant(prm, speed_mps=SPEED_MPS, coupling=coupling, active=True)
        pb = hinf.problem_from_plant(P, w_max=1.0)  # w_max plays no part in a norm
        for name, K in gains.items():
            ev = analysis.poles(P, K)
            row = {"gain": name, "coupling": coupling, "stable": bool(np.all(ev.real < 0)),
                   "max_re": float(np.max(ev.real)),
                   "min_damping": float(np.min(-ev.real / np.maximum(np.abs(ev), 1e-300)))}
            for key, band in (("entire", None), ("band", (4.0, 8.0))):
                f = np.geomspace(1e-3, 1e3, 40001) if band is None else np.linspace(*band, 20001)
                row[f"{key}_sweep"], row[f"{key}_sweep_hz"] = hinf.hinf_norm(pb, K, f) if row["stable"] else (None, None)
                row[f"{key}_kyp"] = row[f"{key}_kyp_status"] = None
                if row["stable"]:
                    try:
                        c = hinf.certified_norm(pb, K, band_hz=band)
                        row[f"{key}_kyp"], row[f"{key}_kyp_status"] = c.gamma, c.status
                    except hinf.HinfError as exc:
                        row[f"{key}_kyp_status"] = f"failed: {exc}"
            rows.append(row)
    crossings = {}
    for lab, k1, k2, coupling in (("printed, thesis plant", "thesis-hinf-k1", "thesis-hinf-k2", "thesis"),
                                  ("ours, physical plant", "hinf-k1", "hinf-k2", "physical")):
        P = plant(prm, speed_mps=SPEED_MPS, coupling=coupling, active=True)
        cr = crossover_frequency(P, gains[k1], gains[k2], spec)
        up = [c.freq_hz for c in cr if c.k2_better_above]
        crossings[lab] = {"k2_better_from_hz": up[0] if up else None, "all_hz": [c.freq_hz for c in cr]}
    return {"rows": rows, "designs": designs, "crossover": crossings, "road": road}


def estimator_slow_mode(prm=None) -> dict:
    """The slowest pole of the Kalman filter the runtime controllers use, and its mode.

    Of (I − LC)A_d at 10 ms on each coupling's plant: the largest-modulus pole, its time
    constant and eigenvector (largest entry 1), with the states carrying it (|entry| > 0.5).
    """
    prm = prm or params_mod.named("thesis_code")
    out = {}
    for coupling in ("thesis", "physical"):
        d = kalman.design(plant(prm, speed_mps=SPEED_MPS, coupling=coupling, active=True), dt=TABLE_3_1.period_s)
        ev, V = np.linalg.eig((np.eye(8) - d.L @ d.C) @ d.Ad)
        i = int(np.argmax(np.abs(ev)))
        v = np.real(V[:, i] / V[np.argmax(np.abs(V[:, i])), i])
        out[coupling] = {"pole": float(np.abs(ev[i])), "tau_s": float(-TABLE_3_1.period_s / np.log(np.abs(ev[i]))),
                         "mode": v.tolist(), "states": [f"x{k + 1}" for k in np.flatnonzero(np.abs(v) > 0.5)]}
    return out


def linearization_check(prm=None) -> dict:
    """What the MuJoCo linearisation says about Eq 2.1's V_x·θ̇ heave term (A[8,7])."""
    prm = prm or params_mod.named("thesis_code")
    out = {}
    for cp in ("physical", "thesis"):
        lin = linearize(prm, speed_mps=SPEED_MPS, coupling=cp, active=True)
        P = plant(prm, speed_mps=SPEED_MPS, coupling=cp, active=True)
        out[cp] = {"max_abs_A_diff": float(np.max(np.abs(lin.A - P.A))),
                   "A87_mujoco": float(lin.A[7, 6]), "A87_plant": float(P.A[7, 6]),
                   "max_re_pole_plant": float(np.max(np.linalg.eigvals(P.A).real)),
                   "max_re_pole_mujoco": float(np.max(np.linalg.eigvals(lin.A).real))}
    return out


def kalman_tables(mode: Mode, road: str) -> list[dict]:
    """Table 7.1 analogue: Kalman RMSE with a controller in the loop, linear and MuJoCo truth."""
    cases = [("lqr-ga", "linear-physical"), ("lqr-ga", "mujoco-physical"), ("lqr-ga", realcar.REALISTIC)]
    if mode.name != "tiny":
        cases += [("thesis-lqr-ga", "linear-thesis"), ("thesis-lqr-ga", "mujoco-thesis")]
    out = []
    for c, e in cases:
        r = run_one(c, e, road, 0, mode.duration_s, keep_series=True)
        if not r.summary.get("ok") or r.x_hat is None:
            out.append({"controller": c, "engine": e, "ok": False, "error": r.summary.get("error", "no estimate")})
            continue
        n = min(len(r.x_hat), len(r.series.x))
        rows = kalman.rmse_table(r.series.x[:n], r.x_hat[:n])
        out.append({"controller": c, "engine": e, "ok": True, "rows": [row.__dict__ for row in rows]})
    return out


# --------------------------------------------------------------------------- study
#: The aggregates' keys of the frontier's outputs (linear_design.frontier.OUTPUTS order).
FRONTIER_KEYS = ("rms_sma", "rms_pitch_acc", "rms_susp_defl_rear", "rms_tire_load_ratio_rear")


def _design_weights(name: str) -> tuple[tuple[float, float], ...]:
    """A committed output-weighted design's (w_pitch, w_travel), as a start for the frontier's search."""
    d = load_design(DESIGNS_DIR / f"{name}.json")
    w = d.get("weights") or {}
    return ((float(w["pitch"]), float(w["travel_rear"])),) if w else ()


def place_on_frontier(agg: dict, road: str) -> list[dict]:
    """Every controller's (heave, pitch, rear travel, rear tire load) over the passive car's, per engine.

    From the runs (mean over seeds), over the passive runs on the same engine and road, for
    the linear engine and MuJoCo: the frontier's ratios. :func:`run_study` adds
    ``frontier_heave``: the frontier's heave at no more pitch and rear travel (no preview).
    """
    out = []
    for engine in ("linear-physical", "mujoco-physical"):
        base = agg.get(f"passive|{engine}|{road}")
        if not base or not base["n_ok"]:
            continue
        for key, a in sorted(agg.items()):
            c, e, rd = key.split("|")
            if e != engine or rd != road or c == "passive" or not a["n_ok"] or c.startswith("oracle:"):
                continue
            r = [a[k]["mean"] / base[k]["mean"] for k in FRONTIER_KEYS]
            out.append({"controller": c, "engine": engine, "heave": r[0], "pitch": r[1], "travel": r[2],
                        "tire": r[3]})
    return out


def progress_bar(total: int, desc: str, *, on: bool = True):
    """The progress bar of the study's (and the scorecard's) runs on stderr; ``on=False``: one
    that shows nothing (tqdm's ``disable``)."""
    return tqdm(total=total, desc=desc, file=sys.stderr, leave=True, mininterval=0.5, disable=not on)


class _Phases:
    """The study's phases after its runs, each announced on stderr as it starts (they took a
    minute with nothing shown) and timed: :attr:`seconds` by phase name."""

    def __init__(self, mode: str, t0: float) -> None:
        self.mode, self.seconds, self._name, self._t = mode, {}, "runs", t0

    def start(self, name: str) -> None:
        now = time.time()
        self.seconds[self._name] = now - self._t
        print(f"validate ({self.mode}): {name} ...", file=sys.stderr, flush=True)
        self._name, self._t = name, now

    def done(self) -> dict[str, float]:
        self.seconds[self._name] = time.time() - self._t
        return self.seconds


def event_row(controller: str, engine: str, name: str, speed_kmh: float, wheelbase: float) -> dict:
    """One row of the events table: a run over one short obstacle at one speed."""
    c, e, v = controller, engine, speed_kmh
    spec_road = realcar.EVENT_ROADS[name]
    T = realcar.event_duration(spec_road, v, wheelbase)
    r = run_one(c, e, spec_road, 0, T, speed_kmh=v).summary
    row = {"event": name, "road": spec_road, "speed_kmh": v, "controller": c, "engine": e, "duration_s": T,
           "ok": r["ok"]}
    if r["ok"]:
        row.update(max_sma=r["max_sma"], max_force=r["max_force"], max_travel=max_travel_of(r),
                   stop_time_s=T * max(r["stop_fraction_front"], r["stop_fraction_rear"]),
                   liftoff_time_s=T * max(r["liftoff_fraction_front"], r["liftoff_fraction_rear"]),
                   tension_time_s=T * max(r["tension_fraction_front"], r["tension_fraction_rear"]))
    else:
        row["error"] = r["error"]
    return row


def sensitivity_row(controller: str, label: str, cutoff_hz: float, latency_s: float, seed: int, road: str,
                    duration: float) -> dict:
    """One run of the sensor-sensitivity table: the thesis car with one filter / latency variant."""
    car = params_mod.named("thesis_code").replace(sensor_filter_cutoff=cutoff_hz, sensor_latency=latency_s)
    r = run_one(controller, "mujoco-physical", road, seed, duration, prm=car).summary
    return _sensitivity_record(controller, label, cutoff_hz, latency_s, seed, r)


def _sensitivity_record(controller: str, label: str, cutoff_hz: float, latency_s: float, seed: int,
                        summary: dict) -> dict:
    """A sensor-sensitivity row from its run's record."""
    return {"controller": controller, "variant": label, "filter_cutoff_hz": cutoff_hz, "latency_s": latency_s,
            "seed": seed, "ok": summary["ok"], "rms_sma": summary.get("rms_sma"), "error": summary.get("error")}


def _is_thesis_sensing(cutoff_hz: float, latency_s: float) -> bool:
    """Whether a sensor variant is the thesis car's own sensing: its runs are then the
    main table's ``mujoco-physical`` runs (the same configuration)."""
    thesis = params_mod.named("thesis_code")
    return thesis.replace(sensor_filter_cutoff=cutoff_hz, sensor_latency=latency_s) == thesis


def robustness_rows(args: list[tuple]) -> list[dict]:
    """The robustness table's rows ((controller, case index, seed, road, duration) each;
    :func:`validation.realcar.perturbed_run`), several in one task."""
    return [realcar.perturbed_run(c, realcar.ROBUSTNESS[i], rd, s, T) for c, i, s, rd, T in args]


def event_rows(args: list[tuple]) -> list[dict]:
    """:func:`event_row` of each argument tuple: several rows in one task (:data:`RUNS_PER_TASK`)."""
    return [event_row(*a) for a in args]


def sensitivity_rows(args: list[tuple]) -> list[dict]:
    """:func:`sensitivity_row` of each argument tuple: several rows in one task (:data:`RUNS_PER_TASK`)."""
    return [sensitivity_row(*a) for a in args]


def sweep_block(controller: str, road_class: str, n_seeds: int, duration: float, *, batch: bool = True) -> list[dict]:
    """Amplitude-sweep rows of one controller on one ISO class: each seed on every
    :data:`SWEEP_ENGINES` engine against the linear reference (the block's series are
    held only while its rows are computed)."""
    return sweep_block_runs(controller, road_class, n_seeds, duration, batch=batch)[0]


def sweep_block_runs(controller: str, road_class: str, n_seeds: int, duration: float, *, batch: bool = True,
                     records: Collection[tuple] = (), keep: Collection[tuple] = ()) -> tuple[list[dict], dict]:
    """:func:`sweep_block`'s rows, and the records (with series for ``keep``) of the block's
    runs named in ``records``: the main table takes these instead of running them twice."""
    c, k = controller, road_class
    block = [(c, e, f"iso:{k}", s) for s in range(n_seeds) for e in SWEEP_ENGINES]
    done = dict(zip(block, run_many(block, duration, keep=lambda job: True, batch=batch)))
    rows = []
    for s in range(n_seeds):
        res = {e: done[(c, e, f"iso:{k}", s)] for e in SWEEP_ENGINES}
        row = {"road_class": k, "controller": c, "seed": s}
        ref = res["linear-physical"]
        for e in SWEEP_ENGINES[1:]:
            r = res[e]
            if r.series is not None:
                # The run itself, whether or not the linear model could follow it.
                row[f"rms_sma_{e}"] = r.summary["rms_sma"]
                row[f"liftoff_{e}"] = max(r.summary["liftoff_fraction_front"], r.summary["liftoff_fraction_rear"])
                row[f"stops_{e}"] = max(r.summary["stop_fraction_front"], r.summary["stop_fraction_rear"])
                row[f"max_travel_{e}"] = max_travel_of(r.summary)
            if ref.series is not None and r.series is not None:
                row[f"nrmse_{e}"] = nrmse(r.series.sma, ref.series.sma)
                row[f"rms_ratio_{e}"] = r.summary["rms_sma"] / ref.summary["rms_sma"]
            else:
                row[f"nrmse_{e}"] = None
                row[f"error_{e}"] = r.summary.get("error") or ref.summary.get("error")
        rows.append(row)
    keep = set(keep)
    out = {job: done[job] if job in keep else StudyRun(done[job].summary) for job in records}
    return rows, out


def _study_roads(recon: dict) -> list[str]:
    """The thesis road and the alternative candidate (the literal code cost's, or the text's)."""
    road = recon["thesis_road"]["spec"]
    alt = recon["literal_code_cost_road"]["spec"]
    if alt == road:
        alt = recon["text_road"]["spec"]
    return [road] if alt == road else [road, alt]


def _in_tasks(work: Work, rows: Callable, args: list[tuple]) -> list:
    """``rows`` of ``args`` submitted :data:`RUNS_PER_TASK` argument tuples to a task."""
    return [work.submit(rows, args[j: j + RUNS_PER_TASK]) for j in range(0, len(args), RUNS_PER_TASK)]


def _realistic_record(mode: Mode, designs: dict) -> dict:
    """results.json's ``realistic``: the realistic car, its elements and its designs."""
    specs = designs["specs"]
    return {"params": params_mod.named("realistic").to_dict(), "elements": dict(params_mod.ELEMENTS),
            "element_engines": realcar.ELEMENT_ENGINES, "element_controllers": list(mode.element_controllers),
            "designs": {"max_abs_dA": designs["max_abs_dA"], "dA_at": designs["dA_at"],
                        "max_abs_dB": designs["max_abs_dB"], "K": {k: v.K.tolist() for k, v in specs.items()},
                        "source": {k: v.source for k, v in specs.items()}}}


def _figures(fig_dir: Path, keep: dict, mode: Mode, road: str, front: dict, work: Work) -> dict:
    """The study's figures (``results["figures"]``), the frontier's and the learning curve's included.

    The frontier's and the learning curves' are started before :func:`figures.make_all`
    asks for its first result, so that on workers they are drawn beside the others.
    """
    pending = {"frontier": work.figure(figures.frontier_figure, fig_dir / "lq_frontier.png", front=front,
                                       placed=front["placed"])}
    for key, name, png in (("rl_learning_curve", "rl", "rl_learning_curve.png"),
                           ("rl_real_learning_curve", "rl-real", "rl_real_learning_curve.png")):
        curve = (resolve(name).design.get("trained") or {}).get("curve") if name in mode.controllers else None
        if curve:
            pending[key] = work.figure(figures.learning_curve, fig_dir / png, curve=curve)
    out = figures.make_all(fig_dir, keep, mode, road, speed_mps=SPEED_MPS, draw=work.figure)
    out.update((key, p.result()) for key, p in pending.items())
    return out


def run_study(out_dir: str | Path, mode: Mode | str = "quick", *, batch: bool = False, client: Any = None) -> dict:
    """Run the whole study and write results.json, report.md, report.html and figures/ into ``out_dir``.

    Parameters
    ----------
    batch : bool
        Run the tables' runs through the batched engine where it applies (:func:`run_many`).
        Off by default: the study's groups are too small for the batch to pay, and its
        Kalman products' last-bit differences grow in limit-cycling or diverging runs.
    client : distributed.Client, optional
        Spreads runs, run-free tables, frontier and figures over a Dask cluster
        (:mod:`validation.tasks`); the results are the same.
    """
    mode = MODES[mode] if isinstance(mode, str) else mode
    t_start = time.time()
    with atomic.staged_dir(out_dir, expected=STUDY_FILES) as tmp:  # checked, then locked until it is in place
        prm0 = params_mod.named("thesis_code")
        work = Work(client)
        # Work that needs neither road nor run goes first: a client's workers start on it
        # while this process prepares the runs; without one each runs when first asked for.
        event_jobs = [(c, e, name, v, prm0.wheelbase) for name in realcar.EVENT_ROADS for v in mode.event_speeds_kmh
                      for c in mode.event_controllers for e in realcar.EVENT_ENGINES]
        event_parts = _in_tasks(work, event_rows, event_jobs)
        # The run-free pieces come from the disk cache where an earlier study with the same
        # code computed them (validation.cache: keyed by inputs, code and versions).
        tables = {"poles": work.submit(cached, poles_table), "linearization": work.submit(cached, linearization_check),
                  "estimator_slow_mode": work.submit(cached, estimator_slow_mode)}
        recon = cached(thesis_road.reconstruct, code_seeds=mode.code_road_seeds)
        road = recon["thesis_road"]["spec"]
        roads = _study_roads(recon) if mode.extra_roads else [road]
        seeds = range(mode.seeds)
        sweep_jobs = [(c, e, f"iso:{k}", s) for k in mode.sweep_classes for c in mode.sweep_controllers
                      for e in SWEEP_ENGINES for s in range(mode.sweep_seeds)]
        sensor_jobs = [(c, label, fc, lat, s) for c in mode.element_controllers if c != "passive"
                       for label, fc, lat in realcar.SENSOR_VARIANTS for s in seeds]
        designs = realcar.realistic_designs(SPEED_MPS)
        main_jobs = [job for group in RUNS for job in group.jobs(mode, roads, seeds)]
        main_jobs += [(spec, realcar.REALISTIC, road, s) for spec in designs["specs"].values() for s in seeds]
        runs, keep = [], {}
        # Runs two tables have run once: the sweep's on a main-table road and the sensor table's
        # thesis-sensing variant are the main table's (a design given as an object never is).
        main_set = {j for j in main_jobs if isinstance(j[0], str)}
        shared = [j for j in sweep_jobs if j in main_set]
        shared_set = set(shared)

        def is_shared(job: tuple) -> bool:
            return isinstance(job[0], str) and job in shared_set

        sensor_shared = [j for j in sensor_jobs
                         if _is_thesis_sensing(j[2], j[3]) and (j[0], "mujoco-physical", road, j[4]) in main_set]
        sensor_set = set(sensor_shared)
        n_robust = len(mode.robust_controllers) * len(realcar.ROBUSTNESS) * mode.robust_seeds
        bar = progress_bar(len(main_jobs) - len(shared) + len(sweep_jobs) + len(event_jobs)
                        + len(sensor_jobs) - len(sensor_shared) + n_robust, f"validate ({mode.name})")

        def want(job: tuple) -> bool:
            c, e, rd, s = job
            return mode.figures and s == 0 and rd == road and e in ("linear-physical", "mujoco-physical")

        # Everything else that needs no run is submitted now (on a client it runs while the
        # frontier and figures wait for the tables' runs).
        pending = PendingRuns([j for j in main_jobs if not is_shared(j)], mode.duration_s, keep=want,
                              batch=batch, client=client)
        blocks = [(c, k) for k in mode.sweep_classes for c in mode.sweep_controllers]
        per_block = mode.sweep_seeds * len(SWEEP_ENGINES)
        sweep_parts, sharing = [], []
        for c, k in blocks:
            mine = [j for j in shared if j[0] == c and j[2] == f"iso:{k}"]
            # A block the main table waits for goes ahead of the runs queued with it.
            sweep_parts.append(work.submit(sweep_block_runs, c, k, mode.sweep_seeds, mode.duration_s, batch=batch,
                                           records=mine, keep=[j for j in mine if want(j)], priority=int(bool(mine))))
            if mine:
                sharing.append(sweep_parts[-1])
        sensor_args = [(c, label, fc, lat, s, road, mode.duration_s) for c, label, fc, lat, s in sensor_jobs
                       if (c, label, fc, lat, s) not in sensor_set]
        sensor_parts = _in_tasks(work, sensitivity_rows, sensor_args)
        robust_jobs = [(c, i, s, road, mode.duration_s) for c in mode.robust_controllers
                       for i in range(len(realcar.ROBUSTNESS)) for s in range(mode.robust_seeds)]
        robust_parts = _in_tasks(work, robustness_rows, robust_jobs)
        # The loop's frontier on the road the car drives (the rear wheel's road the front's a
        # wheelbase later), at two Padé orders of the delay: how far lqg-real is from what
        # its loop allows there (its design file holds the frontier on its filter's road).
        # It needs no run: on workers it is computed beside the runs, not after them.
        road_fronts = ([work.submit(cached, loop_lqg.road_frontier, params_mod.named("realistic"), speed_mps=SPEED_MPS,
                                    road_spec=road, road_model="wheelbase", pade_order=k, priority=2)
                        for k in WHEELBASE_PADE_ORDERS] if "lqg-real" in mode.controllers else [])
        tables.update(hinf=work.submit(cached, hinf_table, road=road),
                      kalman=work.submit(cached, kalman_tables, mode, road) if mode.kalman else None)
        own = iter(pending.results(bar.update))
        from_sweep: dict[tuple, StudyRun] = {}
        for part in sharing:
            from_sweep.update(part.result()[1])
        for job in main_jobs:
            r = from_sweep.pop(job) if is_shared(job) else next(own)
            runs.append(r.summary)
            if want(job) and r.series is not None:
                keep[(job[0], job[1])] = r.series
        del pending, own
        agg = aggregate(runs)
        # Frontier grid and refinement per mode: full 0.5 decades, 60; quick 1, 40; tiny 1.5, none.
        step, refine = {"full": (0.5, 60), "quick": (1.0, 40)}.get(mode.name, (1.5, 0))
        placed = place_on_frontier(agg, road)
        front = work.submit(cached, frontier.study, prm0, speed_mps=SPEED_MPS,
                            road_class=road_mod.parse_spec(road).option("road_class"), fine=mode.name == "full",
                            step=step, refine=refine, candidates=_design_weights("lqg"),
                            queries=tuple((c["pitch"], c["travel"]) for c in placed), priority=2)
        sweep = []
        for part in sweep_parts:  # in order: the table is the serial one
            sweep += part.result()[0]
            bar.update(per_block)
        events, own_sensitivity, robustness = [], [], []
        for parts, into in ((event_parts, events), (sensor_parts, own_sensitivity), (robust_parts, robustness)):
            for part in parts:
                rows = part.result()
                into.extend(rows)
                bar.update(len(rows))
        bar.close()
        phases = _Phases(mode.name, t_start)
        phases.start("the run-free tables (poles, linearisation, H-infinity LMIs, Kalman)")
        by_job = {j: r for j, r in zip(main_jobs, runs) if isinstance(j[0], str)}
        own_rows = iter(own_sensitivity)
        sensitivity = [_sensitivity_record(*j, by_job[(j[0], "mujoco-physical", road, j[4])]) if j in sensor_set
                       else next(own_rows) for j in sensor_jobs]
        results = {
            "mode": mode.name, "duration_s": mode.duration_s, "seeds": mode.seeds, "speed_kmh": 40.0,
            # The libraries that made these numbers (docs/versions.md).
            "versions": library_versions(),
            "params": "thesis_code", "roads": roads, "thesis_road": recon, "engines": {k: ENGINES[k] for k in ENGINES},
            "runs": runs, "aggregates": agg, "sweep": sweep, "events": events, "sensor_sensitivity": sensitivity,
            "robustness": robustness,
            # The sweep's and sensor table's runs that are the main table's own, run once.
            "shared_runs": {"sweep": [list(j) for j in shared],
                            "sensor_sensitivity": [[j[0], j[1], j[4]] for j in sensor_shared]},
            "realistic": _realistic_record(mode, designs),
            # in results.json's order of keys (the tables were submitted in another)
            **{k: ([] if tables[k] is None else tables[k].result())
               for k in ("poles", "linearization", "hinf", "estimator_slow_mode", "kalman")},
        }
        phases.start("the LQ frontier")
        results["frontier"] = front.result()
        for c, q in zip(placed, results["frontier"].pop("queries")):
            c["frontier_heave"] = q["heave_ratio"]
        results["frontier"]["placed"] = placed
        if "lqr-ga-mujoco" in mode.controllers:
            # How the MuJoCo-tuned design was tuned (its fitness runs are not the study's).
            results["nonlinear_tuning"] = {"solver": resolve("lqr-ga-mujoco").design.get("solver")}
        if "rl" in mode.controllers:
            # The learned policy's provenance (its learning curve is plotted, not tabled).
            rl = resolve("rl").design
            results["rl"] = {"observation": rl["observation"],
                             "trained": {k: v for k, v in (rl.get("trained") or {}).items() if k != "curve"}}
        if "lqg-real" in mode.controllers:
            # The loop-aware design's frontier and schedule (the report sets the runs beside them).
            d = resolve("lqg-real").design
            results["loop"] = {"design": "lqg-real", "frontier_heave": d["ratio_to_passive"]["heave"],
                               "rl_real": ({k: v for k, v in (resolve("rl-real").design.get("trained") or {}).items()
                                            if k != "curve"} if "rl-real" in mode.controllers else None),
                               "frontier_pitch": d["ratio_to_passive"]["pitch"], "rough_class": d["rough_class"],
                               "roughness": {k: v for k, v in d["roughness"].items() if k != "meaning"},
                               "roughness_estimate": d.get("roughness_estimate", "nis"),
                               "loop": d["loop"], "frontier_wheelbase": [f.result() for f in road_fronts]}
        if mode.figures:
            phases.start("the figures")
            results["figures"] = _figures(tmp / "figures", keep, mode, road, results["frontier"], work)
        phases.start("report.md and report.html")
        # runtime_s is set before the report that states it; rendering it is the last phase.
        results["runtime_s"] = time.time() - t_start
        text = report.render(results)
        page = report_page(text, title="halfcar-mj validation study")
        results["runtime_phases_s"] = phases.done()  # where the time went, by phase
        (tmp / "results.json").write_text(json.dumps(json_safe(results), indent=1, sort_keys=True) + "\n")
        (tmp / "report.md").write_text(text)
        (tmp / "report.html").write_text(page)
    return results
