"""Parameter sweeps: grid and Monte Carlo runs, locally or on a Dask cluster, resumable.

``halfcar-mj sweep --spec sweep.toml --out DIR [--scheduler ADDRESS]`` runs every
combination of controller × road × speed × parameter perturbation × seed (``grid``), or
``n_samples`` random perturbations per controller × road × speed × seed (``monte_carlo``,
uniform factors within the ranges, from the spec's own seed); format: ``docs/formats.md``.
Every finished run is appended and flushed as one CSV row of ``DIR/results.csv``, so a
killed sweep loses only the runs in flight and, restarted with the same spec, skips every
``run_id`` already there. ``DIR/robustness.md`` summarises per controller the RMS of SMA
and how often each constraint was violated.

Runs are independent and deterministic (a run's seed drives its road and sensor noise), so
serial, threaded and Dask executions give the same table, row order aside.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from tqdm import tqdm

from halfcar_mj import atomic, params as params_mod, road as road_mod
from halfcar_mj.errors import InputError, SimulationError, show_path
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.metrics import METRIC_KEYS
from halfcar_mj.params import allowed_fields, field_names
from halfcar_mj.userfile import read_regular
from linear_design.controllers import resolve
from validation import cluster
from validation.experiment import RUN_FAILURES, RunConfig, simulate

__all__ = ["SweepSpec", "RunSpec", "load_spec", "expand", "run_one", "run_sweep", "robustness_report", "COLUMNS"]

#: Summary metrics stored per run (with the run's inputs before them): every metric.
METRICS = METRIC_KEYS
INPUTS = ("run_id", "controller", "road", "speed_kmh", "seed", "engine", "tire", "coupling", "duration_s", "perturbation")
COLUMNS = (*INPUTS, *METRICS, "ok", "error")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep (hashable, picklable)."""

    controller: str
    road: str
    speed_kmh: float
    seed: int
    engine: str
    tire: str
    coupling: str
    duration_s: float
    perturbation: tuple[tuple[str, float], ...]

    @property
    def run_id(self) -> str:
        """Stable identity of the run: a hash of its inputs."""
        text = json.dumps([self.controller, self.road, self.speed_kmh, self.seed, self.engine, self.tire,
                           self.coupling, self.duration_s, list(self.perturbation)], sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    mode: str
    controllers: tuple[str, ...]
    roads: tuple[str, ...]
    speeds_kmh: tuple[float, ...]
    seeds: tuple[int, ...]
    engine: str
    duration_s: float
    tire: str
    coupling: str
    perturbation: dict[str, tuple[float, ...]]
    n_samples: int = 0
    sample_seed: int = 0


#: Most runs one sweep may hold (its table, its expansion and its progress are in memory).
MAX_SWEEP_RUNS = 100_000
#: Largest sweep spec file [bytes] (a spec is a few hundred bytes).
MAX_SPEC_BYTES = 1 << 20
#: What a sweep directory holds (a resumed sweep appends to its table).
SWEEP_FILES: tuple[str, ...] = ("results.csv", "robustness.md", "sweep.json")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (TOML), every run included.

    Raises a one-line InputError naming the spec key (``spec key 'sweep.seeds'``): an
    unreadable file, a wrong type, a value out of range, a duplicate, more than
    :data:`MAX_SWEEP_RUNS` runs, or a combination no run accepts; the design and road files
    it names are checked too.
    """
    p = Path(path)

    def unreadable(reason: str) -> InputError:
        if reason == "it is larger":
            return InputError("spec", show_path(str(path)), f"a sweep spec of at most {MAX_SPEC_BYTES} bytes")
        return InputError("spec", show_path(str(path)), f"a readable TOML file ({reason})")

    try:
        # The shared reader refuses a FIFO (opening one blocks) before opening it.
        text = read_regular(p, MAX_SPEC_BYTES, unreadable).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError("spec", str(path), f"a UTF-8 TOML file (undecodable byte at offset {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("spec", str(path), f"valid TOML ({' '.join(str(exc).split())})") from None
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise InputError("spec", str(path), "a [sweep] table")
    known = {"mode", "controllers", "roads", "speeds_kmh", "seeds", "engine", "duration_s", "tire", "coupling",
             "n_samples", "sample_seed"}
    for k in sw:
        if k not in known:
            raise InputError(f"spec key 'sweep.{k}'", sw[k], f"one of {sorted(known)}")
    for k in set(data) - {"sweep", "perturbation"}:
        raise InputError(f"spec table '{k}'", data[k], "[sweep] and [perturbation] only")

    def key(k: str) -> str:
        return f"spec key 'sweep.{k}'"

    def choice(k: str, default: str, allowed: tuple[str, ...]) -> str:
        v = sw.get(k, default)
        if not isinstance(v, str) or v not in allowed:
            raise InputError(key(k), v, f"one of {list(allowed)}")
        return v

    def lst(k: str, default: list, ok, what: str) -> tuple:
        v = sw.get(k, default)
        if not isinstance(v, list) or not v:
            raise InputError(key(k), v, f"a non-empty list of {what}")
        bad = [x for x in v if not ok(x)]
        if bad:
            raise InputError(key(k), bad[0], f"a list of {what}")
        dup = [x for i, x in enumerate(v) if x in v[:i]]
        if dup:
            raise InputError(key(k), dup[0], f"a list of {what} without duplicates (each run once)")
        return tuple(v)

    mode = choice("mode", "grid", ("grid", "monte_carlo"))
    controllers = lst("controllers", ["passive"], lambda c: isinstance(c, str), "controller names")
    for c in controllers:
        with _in_key(key("controllers")):
            resolve(c)  # a design file is read and checked here, not when its runs come
    roads = lst("roads", ["iso:B"], lambda r: isinstance(r, str), "road specs")
    for r in roads:
        with _in_key(key("roads")):
            road_mod.parse_spec(r)
    speeds = tuple(float(v) for v in lst("speeds_kmh", [40], _is_number, "speeds [km/h]"))
    if any(not (0 < v <= 400) for v in speeds):
        raise InputError(key("speeds_kmh"), list(speeds), "speeds in (0, 400] km/h")
    seeds = lst("seeds", [0], lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**63,
                "integer seeds in [0, 2**63)")
    engine = choice("engine", "mujoco", ("mujoco", "linear"))
    duration = sw.get("duration_s", 10.0)
    if not _is_number(duration) or not (0 < duration <= 3600):
        raise InputError(key("duration_s"), duration, "a duration in (0, 3600] s")
    tire = choice("tire", "contact", ("contact", "linear"))
    coupling = choice("coupling", "physical", ("physical", "thesis"))
    pert_raw = data.get("perturbation", {})
    if not isinstance(pert_raw, dict):
        raise InputError("spec table 'perturbation'", pert_raw, "a table of VehicleParams fields")
    pert: dict[str, tuple[float, ...]] = {}
    for k, v in pert_raw.items():
        name = f"spec key 'perturbation.{k}'"
        if k not in field_names():
            raise InputError(name, v, allowed_fields(k))
        if not isinstance(v, list) or not v or not all(_is_number(f) and 0 < f <= 100 for f in v):
            raise InputError(name, v, "a list of factors in (0, 100]")
        if mode == "grid" and len(set(v)) != len(v):
            raise InputError(name, v, "factors without duplicates (each run once)")
        if mode == "monte_carlo" and (len(v) != 2 or v[0] > v[1]):
            raise InputError(name, v, "[low, high] factors for monte_carlo")
        pert[k] = tuple(float(f) for f in v)
    n_samples = sw.get("n_samples", 0)
    if mode == "monte_carlo" and (not isinstance(n_samples, int) or isinstance(n_samples, bool) or n_samples < 1):
        raise InputError(key("n_samples"), n_samples, "an integer >= 1 for monte_carlo")
    # Each run once: with no range to draw from, every Monte Carlo sample is the same run.
    if mode == "monte_carlo" and n_samples > 1 and all(lo == hi for lo, hi in pert.values()):
        raise InputError("spec table 'perturbation'", {k: list(v) for k, v in pert.items()} or "absent",
                         f"at least one [low, high] range with low < high for monte_carlo with n_samples = "
                         f"{n_samples} (else every sample is the same run)")
    sample_seed = sw.get("sample_seed", 0)
    if not isinstance(sample_seed, int) or isinstance(sample_seed, bool) or not 0 <= sample_seed < 2**63:
        raise InputError(key("sample_seed"), sample_seed, "an integer in [0, 2**63)")
    n_pert = n_samples if mode == "monte_carlo" else math.prod(len(v) for v in pert.values())
    n_runs = len(controllers) * len(roads) * len(speeds) * len(seeds) * max(1, n_pert)
    if n_runs > MAX_SWEEP_RUNS:
        raise InputError("spec", str(path), f"a sweep of at most {MAX_SWEEP_RUNS} runs (this one has {n_runs})")
    spec = SweepSpec(mode, controllers, roads, speeds, seeds, engine, float(duration), tire, coupling, pert,
                     int(n_samples), int(sample_seed))
    # Every run's configuration is checked now, not when its turn comes.
    longest: dict[tuple[str, float], float] = {}  # (file road, its runs' grid) -> longest road a run needs
    for run in expand(spec):
        c = _config(run)
        if c.road_spec.kind == "file":
            need = road_mod.required_length(c.duration_s, c.speed_mps, c.vehicle.wheelbase)
            k = (run.road, c.timing.road_dx_m)
            longest[k] = max(longest.get(k, 0.0), need)
    # Road files are read now: a bad or short one would otherwise fail every run on it (status 3).
    for (r, dx), length in longest.items():
        with _in_key(key("roads")):
            road_mod.profile(r, length, dx, 0)
    return spec


@contextlib.contextmanager
def _in_key(spec_key: str) -> Iterator[None]:
    """Name the spec key in an InputError raised inside (its value and what is allowed kept).

    ``controller: got 'x.json'; ...`` becomes ``spec key 'sweep.controllers': got 'x.json';
    ...``; a file-content message keeps its parameter after the key (``spec key
    'sweep.roads', road file r.csv line 3: ...``).
    """
    try:
        yield
    except InputError as exc:
        generic = exc.parameter in ("controller", "road", "road file")
        parameter = spec_key if generic else f"{spec_key}, {exc.parameter}"
        raise InputError(parameter, exc.value, exc.allowed) from None


def expand(spec: SweepSpec) -> list[RunSpec]:
    """Every run of the sweep, in a deterministic order."""
    keys = sorted(spec.perturbation)
    if spec.mode == "grid":
        perts = [tuple(zip(keys, combo)) for combo in itertools.product(*(spec.perturbation[k] for k in keys))]
    else:
        rng = np.random.default_rng(spec.sample_seed)
        perts = []
        for _ in range(spec.n_samples):
            perts.append(tuple((k, float(rng.uniform(*spec.perturbation[k]))) for k in keys))
    runs = []
    for c, r, v, p, s in itertools.product(spec.controllers, spec.roads, spec.speeds_kmh, perts, spec.seeds):
        runs.append(RunSpec(c, r, v, s, spec.engine, spec.tire, spec.coupling, spec.duration_s, p))
    return runs


def _config(run: RunSpec) -> RunConfig:
    """The run's configuration: the nominal car perturbed, the controller built for the nominal one.

    Robustness here: the controller (gains, estimator model) does not know the perturbation.
    """
    base = params_mod.named("thesis_code")
    prm = base.replace(**{k: getattr(base, k) * f for k, f in run.perturbation})
    return RunConfig(params=prm, design_params=base, road=run.road, speed_kmh=run.speed_kmh, duration_s=run.duration_s,
                     seed=run.seed, engine=run.engine, tire=run.tire, coupling=run.coupling)


def run_one(run: RunSpec) -> dict[str, Any]:
    """Execute one run; returns its table row (never raises for a failed simulation)."""
    row: dict[str, Any] = {
        "run_id": run.run_id, "controller": run.controller, "road": run.road, "speed_kmh": run.speed_kmh,
        "seed": run.seed, "engine": run.engine, "tire": run.tire, "coupling": run.coupling,
        "duration_s": run.duration_s, "perturbation": json.dumps(dict(run.perturbation), sort_keys=True),
    }
    try:
        # share_car: only the metrics are kept, the car is only read
        metrics = simulate(_config(run), resolve(run.controller), share_car=True).metrics.to_dict()
        row.update({k: metrics[k] for k in METRICS}, ok=True, error="")
    except RUN_FAILURES as exc:
        row.update({k: float("nan") for k in METRICS}, ok=False, error=str(exc).replace("\n", " ")[:300])
    return row


def _done_ids(table: Path) -> set[str]:
    if not table.exists():
        return set()
    with table.open(newline="") as fh:
        return {r["run_id"] for r in csv.DictReader(fh) if r.get("run_id")}


def _append(table: Path, row: dict[str, Any]) -> None:
    new = not table.exists() or table.stat().st_size == 0
    with table.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        fh.flush()
        os.fsync(fh.fileno())  # a finished run survives a kill of the sweep


def _repair(table: Path) -> None:
    """Drop a trailing partial line (a kill during a write)."""
    if not table.exists():
        return
    data = table.read_bytes()
    if data and not data.endswith(b"\n"):
        table.write_bytes(data[: data.rfind(b"\n") + 1])


def _spec_record(spec: SweepSpec, runs: list[RunSpec]) -> dict[str, Any]:
    """What ``sweep.json`` records: the spec (canonical) and the identity of its runs."""
    ids = hashlib.sha1("\n".join(sorted(r.run_id for r in runs)).encode()).hexdigest()
    body = dataclasses.asdict(spec)
    return {"spec": json.loads(json.dumps(body, sort_keys=True)), "runs": len(runs), "run_ids_sha1": ids,
            "columns": list(COLUMNS)}


def _check_resume(out: Path, record: dict[str, Any], ids: set[str]) -> None:
    """Refuse to append to a table another spec started (one line naming the directory)."""
    table, meta = out / "results.csv", out / "sweep.json"
    allowed = "a new directory, or one this same spec started (its sweep.json and results.csv)"
    if meta.exists():
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise InputError("out", str(out), f"{allowed}; its sweep.json is unreadable") from None
        if not isinstance(old, dict) or old.get("run_ids_sha1") != record["run_ids_sha1"]:
            raise InputError("out", str(out), f"{allowed}; it holds the results of another spec")
    elif table.exists() and table.stat().st_size:
        raise InputError("out", str(out), f"{allowed}; its results.csv has no sweep.json to say which spec")
    if table.exists() and table.stat().st_size:
        with table.open(newline="", encoding="utf-8", errors="replace") as fh:
            header = next(csv.reader(fh), [])
            if header != list(COLUMNS):
                raise InputError("out", str(out), f"{allowed}; its results.csv has other columns")
            strange = next((r[0] for r in csv.reader(fh) if r and r[0] not in ids), None)
        if strange is not None:
            raise InputError("out", str(out), f"{allowed}; its results.csv holds run {strange!r} of another spec")


def run_sweep(spec_path: str | Path, out_dir: str | Path, *, scheduler: str | None = None,
              progress: bool = True, client=None) -> Path:
    """Run (or resume) a sweep; returns the results table path.

    The whole spec, the output directory (new, empty, or one this same spec started) and
    the scheduler are checked before the first run. ``scheduler``: a Dask scheduler's
    address (``tcp://host:port``) whose workers run the runs while rows are appended here;
    ``client``: an existing client instead.

    Raises
    ------
    InputError
        A bad spec, output directory or scheduler (before any run), or another process
        sweeping into the same directory (:func:`halfcar_mj.atomic.locked`).
    SimulationError
        When every run of the sweep failed (the table is written all the same).
    """
    spec = load_spec(spec_path)
    runs = expand(spec)
    out = atomic.check_output_dir(out_dir, expected=SWEEP_FILES)
    record = _spec_record(spec, runs)
    # The sweep holds its directory's lock: a second sweep into it is refused at once. The
    # table is read only under the lock: another holder may be appending a row to it.
    with atomic.locked(out):
        atomic.check_output_dir(out, expected=SWEEP_FILES)
        _check_resume(out, record, {r.run_id for r in runs})
        return _run_locked(out, runs, record, scheduler=scheduler, progress=progress, client=client)


def _run_locked(out: Path, runs: list[RunSpec], record: dict[str, Any], *, scheduler: str | None, progress: bool,
                client: Any) -> Path:
    """The sweep's work once its directory is checked and locked (:func:`run_sweep`)."""
    own_client = None
    if client is None and scheduler is not None:
        own_client = client = cluster.client(scheduler)
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic.write_text(out / "sweep.json", json.dumps(record, indent=1, sort_keys=True) + "\n")
        table = out / "results.csv"
        _repair(table)
        done = _done_ids(table)
        todo = [r for r in runs if r.run_id not in done]
        bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="sweep", disable=not progress)
        try:
            if client is None:
                for r in todo:
                    _append(table, run_one(r))
                    bar.update(1)
            else:
                from distributed import as_completed

                futures = client.map(run_one, todo, pure=False)
                for fut in as_completed(futures):
                    _append(table, fut.result())
                    bar.update(1)
        finally:
            bar.close()
    finally:
        if own_client is not None:
            own_client.close()
    atomic.write_text(out / "robustness.md", robustness_report(table))
    rows = read_table(table)
    if rows and not any(r["ok"] for r in rows):
        raise SimulationError(f"all {len(rows)} runs of the sweep failed (first: {rows[0]['error'][:160]}); "
                              f"see {table}")
    return table


def read_table(table: str | Path) -> list[dict[str, Any]]:
    """Rows of a results table, numbers parsed."""
    rows = []
    with Path(table).open(newline="") as fh:
        for r in csv.DictReader(fh):
            for k in METRICS + ("speed_kmh", "duration_s"):
                r[k] = float(r[k])
            r["seed"] = int(r["seed"])
            r["ok"] = r["ok"] == "True"
            rows.append(r)
    return rows


def robustness_report(table: str | Path) -> str:
    """Per controller: RMS SMA distribution and constraint-violation rates (Markdown)."""
    rows = read_table(table)
    lim = THESIS_LIMITS
    lines = ["# Sweep: robustness under parameter perturbations", "",
             "Per controller over all perturbations, roads, speeds and seeds of the table (**Sim**). "
             f"Violations per run: pitch rate > {lim.pitch_rate_rad_s:g} rad/s, any deflection or wheel travel "
             f"> {lim.travel_m:g} m, saturation (a command beyond a motor's limit), wheel lift-off.", "",
             f"| controller | runs (failed) | RMS SMA mean | sd | p5 | p95 | θ̇ > {lim.pitch_rate_rad_s:g} "
             f"| travel > {lim.travel_m:g} m | saturated | lift-off |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for c in sorted({r["controller"] for r in rows}):
        rs = [r for r in rows if r["controller"] == c]
        ok = [r for r in rs if r["ok"]]
        v = np.array([r["rms_sma"] for r in ok])
        if v.size == 0:
            lines.append(f"| `{c}` | {len(rs)} ({len(rs)}) | – | – | – | – | – | – | – | – |")
            continue

        def frac(pred) -> str:
            return f"{np.mean([pred(r) for r in ok]) * 100:.0f} %"

        lines.append(
            f"| `{c}` | {len(rs)} ({len(rs) - len(ok)}) | {v.mean():.4f} | {v.std():.4f} | {np.percentile(v, 5):.4f} "
            f"| {np.percentile(v, 95):.4f} | {frac(lambda r: r['max_pitch_rate'] > lim.pitch_rate_rad_s)} "
            f"| {frac(lambda r: max(r['max_susp_defl_front'], r['max_susp_defl_rear'], r['max_wheel_travel_front'], r['max_wheel_travel_rear']) > lim.travel_m)} "
            f"| {frac(lambda r: r['saturated_fraction'] > 0)} "
            f"| {frac(lambda r: max(r['liftoff_fraction_front'], r['liftoff_fraction_rear']) > 0)} |"
        )
    return "\n".join(lines) + "\n"
