"""The ``halfcar-mj`` command line (also ``python -m validation``).

A thin layer over the run API (:mod:`validation.experiment`) and the study, sweep and design
modules. Every input, the output path included, is checked before any work. A user mistake
is one line ``halfcar-mj: error: <parameter>: got <value>; allowed: <...>`` on stderr, exit
status 2, no output left behind. A run whose physics fails (a MuJoCo warning, a non-finite
state, reading or command) stops with one line naming step and time, exit status 3.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import json
import shlex
import signal
import sys
import textwrap
import warnings
from typing import Any, Callable, Iterator, NoReturn, Sequence

import numpy as np

from halfcar_mj import __version__, atomic, render
from halfcar_mj import params as params_mod
from halfcar_mj import road as road_mod
from halfcar_mj.errors import InputError, SimulationError, check_range
from halfcar_mj.params import VehicleParams
from halfcar_mj.runio import finite_json
from halfcar_mj.sensors import SENSOR_SETS
from halfcar_mj.telemetry import cli_inspect
from linear_design import analysis, baselines, hinf, kalman, loop_lqg, smc, thesis
from linear_design.baselines import BASELINES
from linear_design.controllers import THESIS_NAMES, controller_names, resolve
from linear_design.loop_plant import ROADS
from linear_design.plant import check_coupling, plant
from linear_design.tuning import design_lqr
from validation import cluster, experiment, nonlinear_tuning, pins, runplot, scorecard, study, sweep
from validation.experiment import RunConfig, as_controller

__all__ = ["main", "build_parser"]

DESIGN_METHODS = {"lqr-ga": "ga", "lqr-gd": "trust-constr"}
HINF_KINDS = ("hinf-k1", "hinf-k2")
#: Limits on the numbers that scale a design's time (the thesis' GA, 200 × 500, fits).
MAX_GA_EVALUATIONS = {"lqr-ga": 10_000_000, "lqr-ga-mujoco": 100_000}
MAX_TRUST_ITERATIONS = 100_000
#: Longest video: frames (about 55 minutes at 30 fps).
MAX_FRAMES = 100_000
#: The engines each run command takes, default first. ``continuous`` has no sensors: no run
#: directory (``simulate``), no readings to filter (``kalman``); ``render`` draws the MuJoCo car.
SIMULATE_ENGINES: tuple[str, ...] = ("mujoco", "linear")
KALMAN_ENGINES: tuple[str, ...] = ("linear", "mujoco")
RENDER_ENGINES: tuple[str, ...] = ("mujoco",)
_ENGINE_WHY = {
    "simulate": "continuous, the run API's analysis engine, has no sensors to write a run directory of",
    "kalman": "continuous, the run API's analysis engine, has no sensor readings to filter",
    "render": "the video draws the MuJoCo car, which linear and continuous have not",
}


class _HelpFormatter(argparse.HelpFormatter):
    """argparse's help layout, with lines broken at spaces only.

    The default also breaks after a hyphen, splitting ``thesis-hinf-switch`` into a name that
    does not exist.
    """

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", default="thesis_code", help="thesis_code | thesis_table | realistic | FILE.toml (docs/car.md)")
    p.add_argument("--coupling", default="physical", help="physical (default) | thesis (keep Eq 2.1's V_x·θ̇ term)")
    p.add_argument("--speed", type=float, default=40.0, help="forward speed [km/h] (default 40)")


def controller_help() -> str:
    """The ``--controller`` help: every name :func:`linear_design.controllers.resolve` takes.

    Built from ``controller_names``, so a committed design is listed once it is in the package.
    """
    names = controller_names()
    printed = [n for n in names if n in THESIS_NAMES]
    designs = [n for n in names if n not in printed and n != "passive"]
    return (f"passive | {' | '.join(printed)} (printed gains) | {' | '.join(designs)} "
            "(committed designs) | FILE.json (a design file); prefix oracle: for true states, matched: for the "
            "road-matched Kalman filter (default passive)")


def _add_engine(p: argparse.ArgumentParser, command: str, engines: tuple[str, ...]) -> None:
    """``--engine`` of a run command: the engines it takes, the first the default."""
    others = f" | {' | '.join(engines[1:])}" if len(engines) > 1 else ""
    p.add_argument("--engine", default=engines[0], help=f"{engines[0]} (default){others}; {_ENGINE_WHY[command]}")
    p.set_defaults(engines=engines, engine_command=command)


def _add_run(p: argparse.ArgumentParser, *, controller_note: str = "") -> None:
    """The options that describe one run, as ``simulate``, ``render`` and ``kalman`` take them."""
    p.add_argument("--controller", default="passive", help=controller_help() + controller_note)
    p.add_argument("--road", default="iso:C", help="iso:C[:seed=N] | bump:height=H,length=L | sine:amplitude=A,wavelength=W | "
                   "pothole:depth=D,length=L | cleat:height=H,length=L | file:PATH.csv | flat (default iso:C)")
    p.add_argument("--duration", type=float, default=20.0, help="run length [s] (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of road and sensor noise (default 0)")
    p.add_argument("--tire", default="contact", help="contact (default: unilateral, a wheel can leave the road) | "
                   "linear (the linear model's bilateral spring); the linear engine always has the linear tire")
    p.add_argument("--sensors", default="table_3_1", help="table_3_1 (default: z̈_r, θ̇, z̈_s) | ride_height (+ front hub "
                   "accelerometer and both suspension deflections; every estimator uses them)")


def _run_config(args: argparse.Namespace) -> RunConfig:
    """The run every run-like command describes, validated (before any work)."""
    if args.engine not in args.engines:
        # Checked here, not by RunConfig, whose list is the API's (continuous included).
        engines = f"one of {list(args.engines)}" if len(args.engines) > 1 else repr(args.engines[0])
        raise InputError("engine", args.engine, f"{engines} ({_ENGINE_WHY[args.engine_command]})")
    name = getattr(args, "sensors", "table_3_1")
    if name not in SENSOR_SETS:
        raise InputError("sensors", name, f"one of {sorted(SENSOR_SETS)}")
    return RunConfig(params=args.params, road=args.road, speed_kmh=args.speed, duration_s=args.duration,
                     seed=args.seed, engine=args.engine, tire=args.tire, coupling=args.coupling,
                     sensors=SENSOR_SETS[name])


# ------------------------------------------------------------------------ poles
def cmd_poles(args: argparse.Namespace) -> int:
    prm = params_mod.load(args.params)
    check_coupling(args.coupling)
    ctrl = resolve(args.controller)
    if ctrl.oracle:
        raise InputError("controller", args.controller, "a controller without 'oracle:' (poles are of u = -K x)")
    P = plant(prm, speed_mps=experiment.kmh_to_mps(args.speed), coupling=args.coupling, active=ctrl.active)
    if ctrl.kind not in ("state-feedback", "passive"):
        raise InputError("controller", args.controller, "passive or a state-feedback gain (u = -K x) for poles")
    ev = analysis.poles(P, ctrl.K)
    out: dict[str, Any] = {
        "poles": [[float(z.real), float(z.imag)] for z in ev],
        "stable": bool(np.all(ev.real < 0)),
        "params": args.params,
        "coupling": args.coupling,
        "controller": ctrl.name,
        "speed_kmh": args.speed,
        "rear_damping": P.c_r,
        "controller_source": ctrl.source,
        "controller_design_coupling": ctrl.coupling,
    }
    key = ctrl.name.removeprefix("thesis-")
    if ctrl.design is not None:
        key = str(ctrl.design.get("controller", key))
    if key in thesis.TABLE_7_3_POLES:
        ref = np.array(thesis.TABLE_7_3_POLES[key])
        ref = ref[np.lexsort((ref.imag, ref.real))]
        matched = analysis.match_poles(ev, ref)
        out["table_7_3"] = [[z.real, z.imag] for z in ref]
        out["max_abs_deviation_from_table_7_3"] = float(np.max(np.abs(matched - ref)))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"closed-loop poles of {ctrl.name} ({args.params}, coupling {args.coupling}, c_r {P.c_r:g} N s/m)"
              + ("   beside Table 7.3 (" + key + ")" if "table_7_3" in out else ""))
        ref = [complex(*r) for r in out.get("table_7_3", [])]
        for i, z in enumerate(ev):
            right = f"   {ref[i].real:+10.4f} {ref[i].imag:+10.4f}i" if i < len(ref) else ""
            print(f"  {z.real:+10.4f} {z.imag:+10.4f}i{right}")
        print("stable" if out["stable"] else "UNSTABLE")
    return 0


# --------------------------------------------------------------------- simulate
def cmd_simulate(args: argparse.Namespace) -> int:
    config = _run_config(args)
    controller = as_controller(args.controller)  # a name, a design file or a user's module:Class / file.py:Class
    # simulate_to checks --out before any work, with the rules every writer shares.
    metrics, summary = experiment.simulate_to(config, controller, args.out)  # streamed: memory independent of length
    print(f"wrote {args.out}/summary.json, timeseries.csv and run.mcap (rms_sma {metrics.rms_sma:.4f} m/s^2)")
    _note_validity(summary["validity"])
    return 0


def _note_validity(notes: list[str]) -> None:
    """One line on stderr when a run left the model's range (the notes are in the summary)."""
    if notes:
        more = f" (+{len(notes) - 1} more in summary.json 'validity')" if len(notes) > 1 else ""
        print(f"halfcar-mj: note: {notes[0]}{more}", file=sys.stderr)


# --------------------------------------------------------------------- validate
def cmd_validate(args: argparse.Namespace) -> int:
    atomic.check_output_dir(args.out, expected=study.STUDY_FILES)
    mode = "quick" if args.quick else "full"
    _local_workers(args)  # refused before the lock is taken
    # Locked before a cluster starts: a second study into --out is refused at once.
    with atomic.locked(args.out):
        # After every check, before the work: the reader knows what is compared with what.
        note = pins.engine_note()
        if note is not None:
            print(f"halfcar-mj: {note}", file=sys.stderr)
        res = _run_with_client(args, lambda client: study.run_study(args.out, mode, client=client))
    print(f"wrote {args.out}/report.md, report.html, results.json and figures/ ({mode}, {res['runtime_s']:.0f} s)")
    return 0


# ------------------------------------------------------------------ score, leaderboard
def _local_workers(args: argparse.Namespace) -> int:
    """``--workers`` as a count (1 without it); InputError for a bad count or one given with ``--scheduler``."""
    workers = _workers(args.workers) if args.workers is not None else 1
    if args.workers is not None and args.scheduler is not None:
        raise InputError("workers", args.workers, "omitted with --scheduler (the scheduler's workers run it)")
    return workers


def _run_with_client(args: argparse.Namespace, fn: Callable[[Any], Any]) -> Any:
    """``fn(client)`` on ``--workers`` local workers, ``--scheduler``'s, or this process (None)."""
    workers = _local_workers(args)
    if workers > 1:
        with cluster.local(workers) as client:
            return fn(client)
    client = cluster.client(args.scheduler) if args.scheduler is not None else None
    try:
        return fn(client)
    finally:
        if client is not None:
            client.close()


def cmd_score(args: argparse.Namespace) -> int:
    card = scorecard.CARDS["quick" if args.quick else "full"]
    as_controller(args.controller)  # refused (exit 2) before a cluster starts
    atomic.check_output_dir(args.out, expected=scorecard.CARD_FILES)
    c = _run_with_client(args, lambda client: scorecard.score_to(args.out, args.controller, card=card, client=client,
                                                                  progress=not args.quiet))
    s, r = c["summary"], c["rank"]
    where = f"rank {r['rank']} of {r['of']}" if r else "not ranked"
    print(f"wrote {args.out}/card.html, card.md, card.json: score {s['score']:.3f} (geometric mean heave / passive), "
          f"worse than passive in {s['misses']} of {s['scenarios']} scenarios, {where}")
    return 0


def cmd_leaderboard(args: argparse.Namespace) -> int:
    names = list(controller_names())
    cards = [scorecard.CARDS[k] for k in (("quick",) if args.quick else ("full", "quick"))]
    atomic.check_output_dir(args.out, expected=scorecard.LEADERBOARD_FILES)
    _run_with_client(args, lambda client: scorecard.leaderboard_to(args.out, names, cards=cards, client=client,
                                                                    progress=not args.quiet))
    print(f"wrote {args.out}/leaderboard.md and {scorecard.LEADERBOARD} ({len(names)} controllers)")
    return 0


# ------------------------------------------------------------------------ sweep
def cmd_sweep(args: argparse.Namespace) -> int:
    table = sweep.run_sweep(args.spec, args.out, scheduler=args.scheduler, progress=not args.quiet)
    print(f"wrote {table} and {table.parent / 'robustness.md'}")
    return 0


# ---------------------------------------------------------------- inspect, render
def cmd_plot(args: argparse.Namespace) -> int:
    out = runplot.plot_run(args.run_dir, args.out)
    print(f"wrote {out}/plot.png and plot.html")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    return cli_inspect(args.path)


def cmd_render(args: argparse.Namespace) -> int:
    config = _run_config(args)
    render.check_fps(args.fps)
    if len(render.frame_times(config.duration_s, args.fps)) > MAX_FRAMES:
        raise InputError("duration × fps", f"{config.duration_s:g} s at {args.fps} fps", f"at most {MAX_FRAMES} frames")
    if args.out is None and args.frames is None:
        raise InputError("out", None, "an .mp4 path (--out) and/or a frames directory (--frames)")
    if args.out is not None:
        atomic.check_output_file(args.out, suffix=".mp4")
    if args.frames is not None:  # a previous run's frames are replaced whole
        atomic.check_output_dir(args.frames, expected=render.is_frame_file, parameter="frames")
    specs = [resolve(args.controller)] + ([resolve(args.compare)] if args.compare is not None else [])
    runs = [experiment.prepare(config, spec) for spec in specs]
    render.check_size(runs[0].car, args.width, args.height)
    try:
        path = render.render_series(
            [(r.car, r.run().series) for r in runs], out_path=args.out, fps=args.fps, width=args.width,
            height=args.height, labels=(args.controller, args.compare or ""), frames_dir=args.frames,
        )
    except render.RenderError as exc:
        print(f"halfcar-mj: render failed: {exc}", file=sys.stderr)
        return 3
    where = " and ".join(str(p) for p in (path, args.frames) if p is not None)
    n = len(render.frame_times(config.duration_s, args.fps))
    print(f"wrote {where}: {n} frames, {args.width}x{args.height}, {args.fps} fps, road {config.road_spec.canonical()}, "
          f"{args.speed:g} km/h, {args.controller}" + (f" vs {args.compare}" if args.compare else ""))
    return 0


# ----------------------------------------------------------------------- kalman
def cmd_kalman(args: argparse.Namespace) -> int:
    """Kalman filter RMSE in the format of Table 7.1 for one run."""
    config = _run_config(args)
    ctrl = resolve(args.controller)
    if ctrl.oracle:
        raise InputError("controller", args.controller, "a controller without 'oracle:' (the filter is what is measured)")
    prep = experiment.prepare(config, ctrl)
    if prep.active and getattr(prep.runtime, "oracle", False):
        raise InputError("controller", args.controller, "a controller with a Kalman filter (this one sees the true "
                                                        "states)")
    result = prep.run()
    if result.x_hat is not None:
        # Every estimating controller logs the estimate its own filter made in the loop.
        x_hat = result.x_hat
        model_note = f"in the loop of {ctrl.name} (filter model: coupling {ctrl.coupling})"
    else:
        # Passive, or no filter: run one on the recorded readings (run plant, delivered force).
        est = kalman.KalmanEstimator(kalman.design(
            plant(config.vehicle, speed_mps=config.speed_mps, coupling=args.coupling, active=prep.active),
            dt=config.control_dt_s, noise=config.sensors))
        u_prev = np.concatenate([[0.0], result.series.u[:-1]])
        x_hat = np.array([est.step(y, u) for y, u in zip(result.y_meas, u_prev)])
        what = "the passive run (filter model: passive plant" if not prep.active else \
            f"the run of {ctrl.name}, fed its applied force (filter model: active plant"
        model_note = f"offline on {what}, coupling {args.coupling})"
    rows = kalman.rmse_table(result.series.x, x_hat)
    print(f"Kalman filter RMSE, {args.engine} engine, road {config.road_spec.canonical()}, "
          f"{args.speed:g} km/h, {config.duration_s:g} s, seed {args.seed}; {model_note}")
    print(kalman.format_table_7_1(rows))
    return 0


# ----------------------------------------------------------------------- design
def _check_count(name: str, value: int, low: int, high: int | None = None) -> int:
    if value < low or (high is not None and value > high):
        raise InputError(name, value, f"an integer >= {low}" + (f" and <= {high}" if high is not None else ""))
    return value


def _check_ga(kind: str, population: int, generations: int) -> None:
    _check_count("population", population, 2, 100_000)
    _check_count("generations", generations, 2, 1_000_000)
    if population * generations > MAX_GA_EVALUATIONS[kind]:
        raise InputError("population × generations", f"{population} × {generations}",
                         f"at most {MAX_GA_EVALUATIONS[kind]:,} evaluations for {kind}")


#: The most MuJoCo runs one lqr-ga-mujoco design may take (population × generations × seeds).
MAX_GA_RUNS = 400_000


def _workers(text: str) -> int:
    """``validate --workers``: an integer from 1 to cluster.MAX_LOCAL_WORKERS."""
    allowed = f"an integer from 1 to {cluster.MAX_LOCAL_WORKERS} (local worker processes)"
    try:
        n = int(str(text))
    except ValueError:
        raise InputError("workers", text, allowed) from None
    if not 1 <= n <= cluster.MAX_LOCAL_WORKERS:
        raise InputError("workers", text, allowed)
    return n


def _fitness_seeds(text: str) -> tuple[int, ...]:
    """``--fitness-seeds``: distinct integers in [0, 2**32), 1 to 64 of them."""
    allowed = "1 to 64 distinct integers in [0, 2**32), comma-separated, e.g. 100,101,102,103"
    try:
        seeds = tuple(int(v) for v in str(text).split(","))
    except ValueError:
        raise InputError("fitness-seeds", text, allowed) from None
    if not 1 <= len(seeds) <= 64 or len(set(seeds)) != len(seeds) or not all(0 <= v < 2**32 for v in seeds):
        raise InputError("fitness-seeds", text, allowed)
    return seeds


def cmd_design(args: argparse.Namespace) -> int:
    kinds = [*DESIGN_METHODS, *HINF_KINDS, "smc", *BASELINES, "lqg-real", "lqr-ga-mujoco"]
    if args.kind not in kinds:
        raise InputError("design", args.kind, f"one of {kinds}")
    prm = params_mod.load(args.params)
    check_coupling(args.coupling)
    speed = experiment.kmh_to_mps(args.speed)
    road_mod.parse_spec(args.road)
    _check_count("seed", args.seed, 0, 2**32 - 1)
    argv = ["halfcar-mj", "design", args.kind, "--out", args.out, "--params", args.params]
    if args.kind == "lqr-ga-mujoco":
        if args.coupling != "physical":
            raise InputError("coupling", args.coupling, "'physical' (the MuJoCo car has no V_x term)")
        _check_ga("lqr-ga-mujoco", args.population, args.generations)
        seeds = _fitness_seeds(args.fitness_seeds)
        # A fitness run is a run configuration: its duration is checked as one.
        experiment.RunConfig(params=prm, road=args.road, duration_s=args.fitness_duration)
        check_range("travel-margin", args.travel_margin, 0.0, 0.9)
        if args.population * args.generations * len(seeds) > MAX_GA_RUNS:
            raise InputError("population × generations × fitness seeds",
                             f"{args.population} × {args.generations} × {len(seeds)}",
                             f"at most {MAX_GA_RUNS:,} MuJoCo runs")
        atomic.check_output_file(args.out, suffix=".json")
        argv += ["--road", args.road, "--population", str(args.population), "--generations", str(args.generations),
                 "--seed", str(args.seed), "--fitness-seeds", ",".join(map(str, seeds)),
                 "--fitness-duration", f"{args.fitness_duration:g}", "--travel-margin", f"{args.travel_margin:g}"]
        record = nonlinear_tuning.design_record(prm, params_name=args.params, road_spec=args.road,
                                                population=args.population, generations=args.generations,
                                                seed=args.seed, seeds=seeds, duration_s=args.fitness_duration,
                                                travel_margin=args.travel_margin,
                                                command=shlex.join(argv), progress=not args.quiet)
        _write_design(args, record)
        print(f"wrote {args.out}: MuJoCo RMS SMA {record['rms_sma_mujoco']:.4f} m/s^2 ({record['wall_s']:.0f} s)")
        return 0
    options: dict[str, Any] = {}
    if args.kind == "lqr-ga":
        _check_ga("lqr-ga", args.population, args.generations)
        options = {"population": args.population, "generations": args.generations, "seed": args.seed}
    elif args.kind == "lqr-gd":
        options["max_iter"] = _check_count("max-iter", args.max_iter, 1, MAX_TRUST_ITERATIONS)
    atomic.check_output_file(args.out, suffix=".json")
    argv += ["--coupling", args.coupling, "--speed", f"{args.speed:g}", "--road", args.road]
    if args.kind == "smc":
        record = smc.design_record(prm, params_name=args.params, speed_mps=speed, coupling=args.coupling,
                                   road_spec=args.road, command=shlex.join(argv))
        _write_design(args, record)
        print(f"wrote {args.out}: eta {record['eta']:.4g} m/s^2, boundary layer {record['boundary_layer']:.4g} m/s")
        return 0
    if args.kind == "lqg-real":
        if args.road_model != "independent":
            argv += ["--road-model", args.road_model]
        if args.roughness != "covariance":
            argv += ["--roughness", args.roughness]
        record = loop_lqg.design_record(prm, params_name=args.params, speed_mps=speed, road_spec=args.road,
                                        command=shlex.join(argv), road_model=args.road_model,
                                        roughness_estimate=args.roughness)
        _write_design(args, record)
        r = record["ratio_to_passive"]
        print(f"wrote {args.out}: heave {r['heave']:.3f}, pitch {r['pitch']:.3f}, rear travel {r['travel_rear']:.3f} "
              f"x passive (exact, the loop's frontier)")
        return 0
    if args.kind in BASELINES:
        record = baselines.design_record(prm, args.kind, params_name=args.params, speed_mps=speed,
                                         road_spec=args.road, command=shlex.join(argv))
        _write_design(args, record)
        r = record["ratio_to_passive"]
        print(f"wrote {args.out}: heave {r['heave']:.3f}, pitch {r['pitch']:.3f}, rear travel {r['travel_rear']:.3f} "
              f"x passive (exact, LQ frontier road)")
        return 0
    if args.kind in HINF_KINDS:
        record = hinf.design_record(prm, params_name=args.params, kind=args.kind, speed_mps=speed,
                                    coupling=args.coupling, road_spec=args.road, command=shlex.join(argv))
        _write_design(args, record)
        v = record["verification"]
        print(f"wrote {args.out}: gamma {record['gamma']:.4g} (solver status {record['solver']['status']}), "
              f"sweep peak {v['sweep_peak']:.4g}, KYP-certified norm of the gain {v['kyp_norm']:.4g}")
        return 0
    if args.kind == "lqr-ga":
        argv += ["--population", str(args.population), "--generations", str(args.generations), "--seed", str(args.seed)]
    else:
        argv += ["--max-iter", str(args.max_iter)]
    record = design_lqr(prm, params_name=args.params, method=DESIGN_METHODS[args.kind], speed_mps=speed,
                        coupling=args.coupling, road_spec=args.road, command=shlex.join(argv),
                        progress=not args.quiet, **options)
    _write_design(args, record)
    print(f"wrote {args.out}: rms_sma {record['rms_sma']:.4f} m/s^2, comfort line {record['constraints']['comfort_line']}")
    return 0


def _write_design(args: argparse.Namespace, record: dict[str, Any]) -> None:
    """Write a design file (indent 2, insertion order, final newline) as strict JSON.

    A design with a non-finite result (a car whose numbers overflow its algebra, the one
    input that can) is refused whole: one :class:`InputError` naming car and key, nothing written.
    """
    def fail(key: str, value: float) -> InputError:
        return InputError("params", args.params, f"a car on which the {args.kind} design is finite (its '{key}' is "
                                                 f"{value!r}); nothing written")

    atomic.write_text(args.out, finite_json(record, fail=fail, indent=2) + "\n")


# ----------------------------------------------------------------------- parser
def _add_card_options(p: argparse.ArgumentParser, quick_help: str) -> None:
    """``score``'s and ``leaderboard``'s options besides ``--out``."""
    p.add_argument("--quick", action="store_true", help=quick_help)
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port); local if omitted")
    p.add_argument("--workers", default=None, help="run on N local worker processes (the same card)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command."""
    parser = _Parser(prog="halfcar-mj", description="Active suspension designs on a linear half car, validated on MuJoCo (see README.md).")
    parser.add_argument("--version", action="version", version=f"halfcar-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("simulate", help="one closed-loop run; writes DIR/summary.json, DIR/timeseries.csv and DIR/run.mcap")
    sp.add_argument("--out", required=True, help="output directory")
    _add_engine(sp, "simulate", SIMULATE_ENGINES)
    _add_common(sp)
    _add_run(sp)
    sp.set_defaults(func=cmd_simulate)

    vp = sub.add_parser("validate", help="the validation study: every controller on four engines, report.md")
    vp.add_argument("--out", required=True, help="output directory (results.json, report.md, figures/)")
    vp.add_argument("--quick", action="store_true", help="fewer seeds, shorter runs (< 3 min on 2 cores)")
    vp.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port): the runs go to its "
                    "workers (docs/cluster.md); local if omitted")
    vp.add_argument("--workers", default=None, help="run the runs on N local worker processes "
                    "(a Dask cluster on this machine; same tables; default: one process)")
    vp.set_defaults(func=cmd_validate)

    scp = sub.add_parser("score", help="score a controller on the standard card (ISO A-F at 40/80 km/h, the events, "
                         "the robustness set; both MuJoCo cars) against passive and the built-in controllers")
    scp.add_argument("controller", help="a controller name, a design .json, or a Python class: module:Class or "
                     "path/to/file.py:Class (the tick protocol; built with the params, speed_mps, dt it takes)")
    scp.add_argument("--out", required=True, help="output directory (card.json, card.md, card.html, card.png)")
    _add_card_options(scp, "the small card (< 1 min on 2 cores)")
    scp.set_defaults(func=cmd_score)

    lbp = sub.add_parser("leaderboard", help="every built-in controller on the full and quick cards, ranked "
                         "(leaderboard.md, leaderboard.json)")
    lbp.add_argument("--out", required=True, help="output directory")
    _add_card_options(lbp, "the quick card only")
    lbp.set_defaults(func=cmd_leaderboard)

    swp = sub.add_parser("sweep", help="grid / Monte Carlo runs, resumable, locally or on Dask")
    swp.add_argument("--spec", required=True, help="sweep.toml (see docs/formats.md)")
    swp.add_argument("--out", required=True, help="output directory (results.csv, robustness.md)")
    swp.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port); local if omitted")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=cmd_sweep)

    ip = sub.add_parser("inspect", help="channels, counts, duration and inputs of a run.mcap")
    ip.add_argument("path", help="an MCAP file written by simulate")
    ip.set_defaults(func=cmd_inspect)

    plp = sub.add_parser("plot", help="one figure of a run directory (road, heave and pitch, travel against the "
                         "limits and stops, force, tire loads, estimate against truth): plot.png and plot.html")
    plp.add_argument("run_dir", help="a run directory written by simulate")
    plp.add_argument("--out", required=True, help="output directory (plot.png, plot.html)")
    plp.set_defaults(func=cmd_plot)

    rp = sub.add_parser("render", help="offscreen video of a run (EGL when there is no display); takes every "
                        "simulate option, on the MuJoCo car")
    rp.add_argument("--out", default=None, help="clip (.mp4); --out and/or --frames")
    _add_engine(rp, "render", RENDER_ENGINES)
    _add_common(rp)
    _add_run(rp)
    rp.add_argument("--compare", default=None, help="a second controller shown beside (e.g. passive), on the same road")
    rp.add_argument("--fps", type=int, default=30, help="frames per second of the clip (default 30)")
    rp.add_argument("--frames", default=None, help="also write PNG frames into this directory")
    rp.add_argument("--width", type=int, default=640, help="frame width [pixels] (default 640)")
    rp.add_argument("--height", type=int, default=480, help="frame height [pixels] (default 480)")
    rp.set_defaults(func=cmd_render)

    kp = sub.add_parser("kalman", help="Kalman filter RMSE of one run beside Table 7.1")
    _add_engine(kp, "kalman", KALMAN_ENGINES)
    _add_common(kp)
    _add_run(kp, controller_note="; not oracle: (the filter is what is measured); passive's filter runs offline on "
                                 "the run's readings")
    kp.set_defaults(func=cmd_kalman)

    dp = sub.add_parser("design", help="synthesise a controller (on the linear model; lqr-ga-mujoco on MuJoCo); writes a design JSON")
    dp.add_argument("kind", help="lqr-ga | lqr-gd | hinf-k1 | hinf-k2 | smc | skyhook | groundhook | lqg | mpc-preview | lqg-real | "
                    "lqr-ga-mujoco")
    dp.add_argument("--out", required=True, help="design file (.json)")
    _add_common(dp)
    dp.add_argument("--road", default="iso:B", help="design road, an iso:<class> spec (default iso:B)")
    dp.add_argument("--population", type=int, default=200, help="GA population (thesis: 200)")
    dp.add_argument("--generations", type=int, default=500, help="GA generations (thesis: 500)")
    dp.add_argument("--seed", type=int, default=0, help="GA seed")
    dp.add_argument("--max-iter", type=int, default=2000, help="trust-constr iterations (thesis: 2000)")
    dp.add_argument("--fitness-seeds", default="0,1",
                    help="lqr-ga-mujoco: road and noise seeds of the fitness runs, comma-separated (default 0,1)")
    dp.add_argument("--fitness-duration", type=float, default=10.0,
                    help="lqr-ga-mujoco: length of each fitness run [s] (default 10)")
    dp.add_argument("--travel-margin", type=float, default=0.0,
                    help="lqr-ga-mujoco: the fitness runs' peak travel within (1 - margin) x 0.05 m (default 0)")
    dp.add_argument("--road-model", default="independent", choices=ROADS,
                    help="lqg-real: the road its filter and gain assume: independent (each wheel's road velocity "
                         "white, default) or wheelbase (the rear's the front's a wheelbase later)")
    dp.add_argument("--roughness", default="covariance", choices=tuple(loop_lqg.ROUGHNESS_MEANING),
                    help="lqg-real: how the supervisor reads the road's roughness: covariance (covariance matching "
                         "of the filter's innovations, the sensors' noise apart; default) or nis (their mean NIS)")
    dp.add_argument("--quiet", action="store_true", help="no progress bar")
    dp.set_defaults(func=cmd_design)

    pp = sub.add_parser("poles", help="closed-loop poles of the linear plant")
    _add_common(pp)
    pp.add_argument("--controller", default="passive", help="passive | thesis-<name> | <design> | FILE.json")
    pp.add_argument("--json", action="store_true", help="print JSON")
    pp.set_defaults(func=cmd_poles)
    return parser


def _return_freed_memory() -> None:
    """Let glibc give large freed blocks back to the operating system at once.

    glibc raises its mmap threshold each time a large block is freed, so later few-MB
    temporaries come from the heap and stay counted after they are freed: a long run's peak
    grows with its length. Fixing the mmap and trim thresholds at 128 KiB keeps them in
    their own mappings. Other C libraries are left alone.
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # <malloc.h>
        libc.mallopt(m_mmap_threshold, 128 * 1024)
        libc.mallopt(m_trim_threshold, 128 * 1024)
    except (OSError, AttributeError):  # no glibc: nothing to tune
        pass


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, as Ctrl-C raises KeyboardInterrupt.

    A KeyboardInterrupt, so every Ctrl-C clean-up (staged outputs removed, locks released, a
    compiled loop's callbacks, a sweep's finished rows kept) runs for a termination too.
    """


def _on_sigterm(signum: int, frame: Any) -> None:
    # Once: a second SIGTERM would cut the clean-up short (leaving a staging entry).
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated()


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` for the block; the previous handler after.

    Only the main thread can set handlers (from another thread ``main`` runs without it).
    """
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status.

    0 done, 2 bad input (one line), 3 the run failed (one line), 130 Ctrl-C and 143 SIGTERM
    (one line; staged outputs removed, a sweep keeps its finished rows).
    """
    with _sigterm_as_interrupt():
        try:
            return _main(argv)
        except Terminated:  # arrived after the command's own handling (the notes at the end)
            print("halfcar-mj: terminated (SIGTERM); outputs are as they were", file=sys.stderr)
            return 143


def _main(argv: Sequence[str] | None) -> int:
    _return_freed_memory()
    # One BLAS thread, as the study's workers and the tests have: OpenBLAS's results depend
    # on its thread count in the last bits (lqg-real's 21-state filter design moved a run's
    # RMS by 3e-15 between one and two threads), so every process makes the same bytes.
    cluster.one_blas_thread()
    parser = build_parser()
    args = parser.parse_args(argv)
    # Third-party warnings never reach stderr raw: gathered, summed up in one line at the end.
    refused = False  # an error or a failed run: its one line is all stderr gets
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = int(args.func(args))
        except InputError as exc:
            print(f"halfcar-mj: error: {_one_line(exc)}", file=sys.stderr)
            status, refused = 2, True
        except SimulationError as exc:
            # Not the user's input but the physics: a distinct status, same one-line form.
            print(f"halfcar-mj: simulation stopped: {_one_line(exc)}", file=sys.stderr)
            status, refused = 3, True
        except KeyboardInterrupt as exc:
            # Staged outputs are removed on the way out (halfcar_mj.atomic): nothing half-written.
            why, status = ("terminated (SIGTERM)", 143) if isinstance(exc, Terminated) else ("interrupted", 130)
            print(f"halfcar-mj: {why}; outputs are as they were (a sweep keeps its finished rows)", file=sys.stderr)
            refused = True
    # Library warnings qualify a completed command's numbers; after a refusal or failure
    # (warnings being its symptoms) the one line says what happened, nothing follows.
    if caught and not refused:
        first = caught[0]
        print(f"halfcar-mj: note: {len(caught)} warning(s) from the libraries, first: "
              f"{first.category.__name__}: {_one_line(first.message)}", file=sys.stderr)
    return status


def _one_line(message: object) -> str:
    return " ".join(str(message).split())[:400]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
