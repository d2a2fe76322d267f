"""The ``halfcar-mj`` command line (contract in ``DESIGN.md``).

The only module that wires the packages together. Every user mistake surfaces as one
line ``halfcar-mj: error: <parameter>: got <value>; allowed: <...>`` on stderr and exit
status 2, and no output is left behind. A run whose physics fails (a MuJoCo warning or
a non-finite state) stops with one line naming the step and time and exit status 3.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, NoReturn, Sequence

import numpy as np

from halfcar_mj import __version__
from halfcar_mj import params as params_mod
from halfcar_mj import road as road_mod
from halfcar_mj.errors import InputError, check_range
from halfcar_mj.params import VehicleParams

__all__ = ["main"]

#: Physics step of both engines [s] and controller / sensor period [s] (Table 3.1).
PHYSICS_DT = 0.001
CONTROL_DT = 0.01
#: Road profile grid [m]; the MuJoCo heightfield uses the same grid (<= 5 cm).
ROAD_DX = 0.05



class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message}\n")


def _controller(spec: str):
    from linear_design.controllers import resolve

    return resolve(spec)


def _params(spec: str) -> VehicleParams:
    return params_mod.load(spec)


def _speed_mps(kmh: float) -> float:
    return check_range("speed", kmh, 0.0, 400.0, low_inclusive=False, unit="km/h") / 3.6


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", default="thesis_code", help="thesis_code | thesis_table | FILE.toml")
    p.add_argument("--coupling", default="physical", help="physical (default) | thesis (keep Eq 2.1's V_x·θ̇ term)")
    p.add_argument("--speed", type=float, default=40.0, help="forward speed [km/h] (default 40)")


def _versions() -> dict[str, str]:
    out = {"halfcar_mj": __version__, "numpy": np.__version__}
    try:
        import mujoco

        out["mujoco"] = mujoco.__version__
    except ImportError:  # pragma: no cover - mujoco is a hard dependency
        out["mujoco"] = "not installed"
    return out


# ------------------------------------------------------------------------ poles
def cmd_poles(args: argparse.Namespace) -> int:
    from linear_design import analysis, thesis
    from linear_design.plant import check_coupling, plant

    prm = _params(args.params)
    check_coupling(args.coupling)
    ctrl = _controller(args.controller)
    if ctrl.oracle:
        raise InputError("controller", args.controller, "a controller without 'oracle:' (poles are of u = -K x)")
    P = plant(prm, speed_mps=_speed_mps(args.speed), coupling=args.coupling, active=ctrl.active)
    if ctrl.kind != "state-feedback" and ctrl.kind != "passive":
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
def _run_options(args: argparse.Namespace):
    """Validate the options every run takes (simulate, kalman): all before any work."""
    from linear_design.plant import check_coupling

    prm = _params(args.params)
    check_coupling(args.coupling)
    if args.engine not in ("linear", "mujoco"):
        raise InputError("engine", args.engine, "one of ['linear', 'mujoco']")
    if args.tire not in ("contact", "linear"):
        raise InputError("tire", args.tire, "one of ['contact', 'linear']")
    speed = _speed_mps(args.speed)
    duration = check_range("duration", args.duration, 0.0, 3600.0, low_inclusive=False, unit="s")
    if args.seed < 0:
        raise InputError("seed", args.seed, "an integer >= 0")
    ctrl = _controller(args.controller)
    road = road_mod.parse_spec(args.road)
    return prm, speed, duration, ctrl, road


def cmd_simulate(args: argparse.Namespace) -> int:
    from halfcar_mj.runio import summarize, write_run

    # Validate every input before any work or output.
    prm, speed, duration, ctrl, road = _run_options(args)

    length = road_mod.required_length(duration, speed, prm.wheelbase)
    x, h = road_mod.profile(args.road, length, ROAD_DX, args.seed)
    runtime = ctrl.build(prm, speed_mps=speed, dt=CONTROL_DT)
    rng = np.random.default_rng(args.seed)
    model_xml = None
    if args.engine == "linear":
        series, y_meas, events = _run_linear(prm, x, h, speed=speed, duration=duration, coupling=args.coupling,
                                             controller=runtime, rng=rng)
        tire = "linear"  # the linear engine's tire is the bilateral spring 2·k_t by construction
    else:
        series, y_meas, events, model_xml = _run_mujoco(prm, x, h, speed=speed, duration=duration,
                                                        coupling=args.coupling, tire=args.tire,
                                                        controller=runtime, rng=rng, with_xml=True)
        tire = args.tire
    summary: dict[str, Any] = summarize(series, prm)
    summary.update(
        engine=args.engine,
        params=args.params,
        params_values=prm.to_dict(),
        controller=ctrl.name,
        controller_source=ctrl.source,
        controller_design_coupling=ctrl.coupling,
        oracle=ctrl.oracle,
        events=events,
        road=road.canonical(),
        speed_kmh=args.speed,
        duration_s=duration,
        seed=args.seed,
        tire=tire,
        coupling=args.coupling,
        physics_dt_s=PHYSICS_DT,
        control_dt_s=CONTROL_DT,
        road_dx_m=ROAD_DX,
        versions=_versions(),
    )
    from halfcar_mj.telemetry import encode_mcap

    inputs = {k: summary[k] for k in ("engine", "params", "controller", "controller_source", "road", "speed_kmh",
                                      "duration_s", "seed", "tire", "coupling", "oracle")}
    inputs["versions"] = summary["versions"]
    inputs["params_values"] = summary["params_values"]
    x_hat = getattr(runtime, "x_hat_log", None) or None
    gains = getattr(runtime, "gain_log", None) or None
    mcap_bytes = encode_mcap(series=series, y_meas=y_meas, x_hat=x_hat, events=events, inputs=inputs,
                             model_xml=model_xml, motor_force_max=prm.motor_force_max, active_gain=gains)
    write_run(args.out, summary, series, extra_files={"run.mcap": mcap_bytes})
    print(f"wrote {args.out}/summary.json, timeseries.csv and run.mcap (rms_sma {summary['rms_sma']:.4f} m/s^2)")
    return 0


def _run_linear(prm: VehicleParams, x: np.ndarray, h: np.ndarray, *, speed: float, duration: float,
                coupling: str, controller, rng: np.random.Generator):
    from halfcar_mj.sensors import TABLE_3_1
    from linear_design.engine import run_sampled
    from linear_design.plant import plant

    t = np.arange(int(round(duration / PHYSICS_DT)) + 1) * PHYSICS_DT
    z0f, z0r = road_mod.wheel_inputs(x, h, t, speed_mps=speed, wheelbase_m=prm.wheelbase)
    P = plant(prm, speed_mps=speed, coupling=coupling, active=controller.active)
    series, y_meas = run_sampled(
        P, t, z0f, z0r, controller, rng=rng, noise=TABLE_3_1, control_dt=CONTROL_DT,
        force_limit_per_motor=prm.motor_force_max, tire_static=prm.static_axle_load(),
    )
    return series, y_meas, list(getattr(controller, "events", []))


def _run_mujoco(prm: VehicleParams, x: np.ndarray, h: np.ndarray, *, speed: float, duration: float,
                coupling: str, tire: str, controller, rng: np.random.Generator, with_xml: bool = False):
    from halfcar_mj import model, sim

    car = model.build(prm, x, h, speed_mps=speed, active=controller.active, options=model.ModelOptions(tire=tire))
    result = sim.run(car, controller, duration_s=duration, coupling=coupling, rng=rng, control_dt=CONTROL_DT)
    if with_xml:
        return result.series, result.y_meas, result.events, car.xml
    return result.series, result.y_meas, result.events


# --------------------------------------------------------------------- validate
def cmd_validate(args: argparse.Namespace) -> int:
    from validation.study import cli_validate

    return cli_validate(args.out, quick=args.quick)


# ------------------------------------------------------------------------ sweep
def cmd_sweep(args: argparse.Namespace) -> int:
    from validation.sweep import run_sweep

    table = run_sweep(args.spec, args.out, scheduler=args.scheduler, progress=not args.quiet)
    print(f"wrote {table} and {table.parent / 'robustness.md'}")
    return 0


# ---------------------------------------------------------------- inspect, render
def cmd_inspect(args: argparse.Namespace) -> int:
    from halfcar_mj.telemetry import cli_inspect

    return cli_inspect(args.path)


def cmd_render(args: argparse.Namespace) -> int:
    from halfcar_mj import render

    _params(args.params)
    _speed_mps(args.speed)
    check_range("duration", args.duration, 0.0, 3600.0, low_inclusive=False, unit="s")
    if args.seed < 0:
        raise InputError("seed", args.seed, "an integer >= 0")
    if args.out is None and args.frames is None:
        raise InputError("out", None, "an .mp4 path (--out) and/or a frames directory (--frames)")
    if args.out is not None and not args.out.endswith(".mp4"):
        raise InputError("out", args.out, "a path ending in .mp4")
    if not (1 <= args.fps <= 240):
        raise InputError("fps", args.fps, "an integer in [1, 240]")
    for name in [args.controller] + ([args.compare] if args.compare else []):
        _controller(name)  # fail early on a bad name
    road_mod.parse_spec(args.road)

    def build(name: str, prm: VehicleParams, v: float):
        return _controller(name).build(prm, speed_mps=v, dt=CONTROL_DT)

    try:
        return render.cli_render(
            out=args.out, build_controller=build, params=args.params, controller=args.controller, road=args.road,
            speed_kmh=args.speed, duration_s=args.duration, seed=args.seed, tire=args.tire, coupling=args.coupling,
            compare=args.compare, fps=args.fps, frames=args.frames, width=args.width, height=args.height,
            control_dt=CONTROL_DT, road_dx_m=ROAD_DX,
        )
    except render.RenderError as exc:
        print(f"halfcar-mj: render failed: {exc}", file=sys.stderr)
        return 3


# ----------------------------------------------------------------------- kalman
def cmd_kalman(args: argparse.Namespace) -> int:
    """Kalman filter RMSE in the format of Table 7.1 for one run."""
    from halfcar_mj.sensors import TABLE_3_1
    from linear_design import kalman
    from linear_design.controllers import StateFeedback
    from linear_design.plant import plant

    prm, speed, duration, ctrl, _ = _run_options(args)
    if ctrl.oracle:
        raise InputError("controller", args.controller, "a controller without 'oracle:' (the filter is what is measured)")
    x, h = road_mod.profile(args.road, road_mod.required_length(duration, speed, prm.wheelbase), ROAD_DX, args.seed)
    runtime = ctrl.build(prm, speed_mps=speed, dt=CONTROL_DT)
    rng = np.random.default_rng(args.seed)
    run = _run_linear if args.engine == "linear" else _run_mujoco
    extra = {} if args.engine == "linear" else {"tire": args.tire}
    series, y_meas, _ = run(prm, x, h, speed=speed, duration=duration, coupling=args.coupling,
                            controller=runtime, rng=rng, **extra)
    if isinstance(runtime, StateFeedback):
        x_hat = np.array(runtime.x_hat_log)
        model_note = f"in the loop of {ctrl.name} (filter model: coupling {ctrl.coupling})"
    else:
        # Passive: run the filter on the recorded readings with the passive plant as its model.
        est = kalman.KalmanEstimator(kalman.design(plant(prm, speed_mps=speed, coupling=args.coupling, active=False),
                                                   dt=CONTROL_DT, noise=TABLE_3_1))
        x_hat = np.array([est.step(y, 0.0) for y in y_meas])
        model_note = f"offline on the passive run (filter model: passive plant, coupling {args.coupling})"
    rows = kalman.rmse_table(series.x, x_hat)
    print(f"Kalman filter RMSE, {args.engine} engine, road {road_mod.parse_spec(args.road).canonical()}, "
          f"{args.speed:g} km/h, {duration:g} s, seed {args.seed}; {model_note}")
    print(kalman.format_table_7_1(rows))
    return 0


# ----------------------------------------------------------------------- design
DESIGN_METHODS = {"lqr-ga": "ga", "lqr-gd": "trust-constr"}
HINF_KINDS = ("hinf-k1", "hinf-k2")


def cmd_design(args: argparse.Namespace) -> int:
    import shlex

    from linear_design.plant import check_coupling
    from linear_design.tuning import design_lqr

    if args.kind == "lqr-ga-mujoco":
        return _design_lqr_mujoco(args)
    if args.kind not in (*DESIGN_METHODS, *HINF_KINDS, "smc"):
        raise InputError("design", args.kind, f"one of {[*DESIGN_METHODS, *HINF_KINDS, 'smc', 'lqr-ga-mujoco']}")
    prm = _params(args.params)
    check_coupling(args.coupling)
    speed = _speed_mps(args.speed)
    if not args.out.endswith(".json"):
        raise InputError("out", args.out, "a path ending in .json")
    options: dict[str, Any] = {}
    if args.kind in (*HINF_KINDS, "smc"):
        pass
    elif args.kind == "lqr-ga":
        for name in ("population", "generations"):
            v = getattr(args, name)
            if v < 2:
                raise InputError(name, v, "an integer >= 2")
            options[name] = v
        if args.seed < 0:
            raise InputError("seed", args.seed, "an integer >= 0")
        options["seed"] = args.seed
    else:
        if args.max_iter < 1:
            raise InputError("max-iter", args.max_iter, "an integer >= 1")
        options["max_iter"] = args.max_iter
    road_mod.parse_spec(args.road)
    if args.kind in (*HINF_KINDS, "smc"):
        argv = ["halfcar-mj", "design", args.kind, "--out", args.out, "--params", args.params, "--coupling",
                args.coupling, "--speed", f"{args.speed:g}", "--road", args.road]
        if args.kind == "smc":
            from linear_design.smc import design_record as smc_record

            record = smc_record(prm, params_name=args.params, speed_mps=speed, coupling=args.coupling,
                                road_spec=args.road, command=shlex.join(argv))
            _write_json_atomic(args.out, record)
            print(f"wrote {args.out}: eta {record['eta']:.4g} m/s^2, boundary layer {record['boundary_layer']:.4g} m/s")
            return 0
        from linear_design.hinf import design_record

        record = design_record(prm, params_name=args.params, kind=args.kind, speed_mps=speed, coupling=args.coupling,
                               road_spec=args.road, command=shlex.join(argv))
        _write_json_atomic(args.out, record)
        v = record["verification"]
        print(f"wrote {args.out}: gamma {record['gamma']:.4g} (solver status {record['solver']['status']}), "
              f"sweep peak {v['sweep_peak']:.4g}, KYP-certified norm of the gain {v['kyp_norm']:.4g}")
        return 0
    argv = ["halfcar-mj", "design", args.kind, "--out", args.out, "--params", args.params, "--coupling",
            args.coupling, "--speed", f"{args.speed:g}", "--road", args.road]
    if args.kind == "lqr-ga":
        argv += ["--population", str(args.population), "--generations", str(args.generations), "--seed", str(args.seed)]
    else:
        argv += ["--max-iter", str(args.max_iter)]
    record = design_lqr(prm, params_name=args.params, method=DESIGN_METHODS[args.kind], speed_mps=speed,
                        coupling=args.coupling, road_spec=args.road, command=shlex.join(argv),
                        progress=not args.quiet, **options)
    _write_json_atomic(args.out, record)
    print(f"wrote {args.out}: rms_sma {record['rms_sma']:.4f} m/s^2, comfort line {record['constraints']['comfort_line']}")
    return 0


def _design_lqr_mujoco(args: argparse.Namespace) -> int:
    """``design lqr-ga-mujoco``: the GA with fitness from MuJoCo batches (issue: scale and speed)."""
    import shlex

    from halfcar_mj import __version__
    from linear_design.controllers import load_design, DESIGNS_DIR
    from validation.nonlinear_tuning import tune_on_mujoco

    prm = _params(args.params)
    if args.coupling != "physical":
        raise InputError("coupling", args.coupling, "'physical' (the MuJoCo car has no V_x term)")
    if not args.out.endswith(".json"):
        raise InputError("out", args.out, "a path ending in .json")
    for name in ("population", "generations"):
        if getattr(args, name) < 2:
            raise InputError(name, getattr(args, name), "an integer >= 2")
    road_mod.parse_spec(args.road)
    start = load_design(DESIGNS_DIR / "lqr-ga.json")
    r = tune_on_mujoco(prm, road_spec=args.road, population=args.population, generations=args.generations,
                       seed=args.seed, initial_log_q=np.asarray(start["log10_Q"]), progress=not args.quiet)
    if r["fitness"] >= 1e3:
        raise InputError("design", "lqr-ga-mujoco", "a weighting whose MuJoCo runs meet the limits (none found)")
    argv = ["halfcar-mj", "design", "lqr-ga-mujoco", "--out", args.out, "--params", args.params, "--road", args.road,
            "--population", str(args.population), "--generations", str(args.generations), "--seed", str(args.seed)]
    record = {
        "controller": "lqr-ga-mujoco",
        "K": [float(k) for k in r["K"]],
        "K_convention": "u = -K x, x = thesis states x1..x8 (SI), u = total rear force [N]",
        "Q": [float(v) for v in 10.0 ** r["log_q"]],
        "log10_Q": [float(v) for v in r["log_q"]],
        "R": 1e-7,
        "params": args.params,
        "params_values": prm.to_dict(),
        "coupling": "physical",
        "speed_kmh": 40.0,
        "road": road_mod.parse_spec(args.road).canonical(),
        "objective": "mean RMS of SMA over the fitness seeds' MuJoCo runs (contact tires, motor limits, Kalman filter)",
        "rms_sma_mujoco": r["figures"]["rms_sma"],
        "figures_mujoco": r["figures"],
        "constraints": {"limits": {"susp_defl_and_wheel_travel_peak": 0.05, "pitch_rate_peak": 0.2,
                                   "force_per_motor": prm.motor_force_max},
                        "how": "peaks measured in the MuJoCo runs (not 3 sigma); motors clip themselves"},
        "solver": {"method": "ga on MuJoCo batches", "evaluations_runs": r["evaluations"], **r["settings"],
                   "initial_population": "random, plus designs/lqr-ga.json's log10_Q"},
        "command": shlex.join(argv),
        "halfcar_mj": __version__,
    }
    _write_json_atomic(args.out, record)
    print(f"wrote {args.out}: MuJoCo RMS SMA {r['figures']['rms_sma']:.4f} m/s^2 ({r['wall_s']:.0f} s)")
    return 0


def _write_json_atomic(path: str, data: dict) -> None:
    import os
    import tempfile
    from pathlib import Path

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(data, indent=2) + "\n")
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a design file is for everyone to read
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="halfcar-mj", description="Active suspension designs on a linear half car, validated on MuJoCo (see README.md).")
    parser.add_argument("--version", action="version", version=f"halfcar-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("simulate", help="one closed-loop run; writes DIR/summary.json, DIR/timeseries.csv and DIR/run.mcap")
    sp.add_argument("--out", required=True, help="output directory")
    sp.add_argument("--engine", default="mujoco", help="mujoco (default) | linear")
    _add_common(sp)
    sp.add_argument("--controller", default="passive",
                    help="passive | thesis-lqr-ga|thesis-lqr-gd|thesis-hinf-k1|thesis-hinf-k2|thesis-hinf-switch (printed gains) | "
                         "lqr-ga|lqr-gd|lqr-ga-mujoco|hinf-k1|hinf-k2|hinf-switch|smc (designs/) | FILE.json; "
                         "prefix oracle: for true states")
    sp.add_argument("--road", default="iso:C", help="iso:C[:seed=N] | bump:height=H,length=L | sine:amplitude=A,wavelength=W | file:PATH.csv | flat")
    sp.add_argument("--duration", type=float, default=20.0, help="run length [s] (default 20)")
    sp.add_argument("--seed", type=int, default=0, help="seed of road and sensor noise (default 0)")
    sp.add_argument("--tire", default="contact", help="contact (default) | linear")
    sp.set_defaults(func=cmd_simulate)

    vp = sub.add_parser("validate", help="the validation study: every controller on four engines, report.md")
    vp.add_argument("--out", required=True, help="output directory (results.json, report.md, figures/)")
    vp.add_argument("--quick", action="store_true", help="fewer seeds, shorter runs (< 3 min on 2 cores)")
    vp.set_defaults(func=cmd_validate)

    swp = sub.add_parser("sweep", help="grid / Monte Carlo runs, resumable, locally or on Dask")
    swp.add_argument("--spec", required=True, help="sweep.toml (see validation/sweep.py)")
    swp.add_argument("--out", required=True, help="output directory (results.csv, robustness.md)")
    swp.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port); local if omitted")
    swp.add_argument("--quiet", action="store_true")
    swp.set_defaults(func=cmd_sweep)

    ip = sub.add_parser("inspect", help="channels, counts, duration and inputs of a run.mcap")
    ip.add_argument("path", help="an MCAP file written by simulate")
    ip.set_defaults(func=cmd_inspect)

    rp = sub.add_parser("render", help="offscreen video of a run (MUJOCO_GL=egl)")
    rp.add_argument("--out", default=None, help="clip (.mp4)")
    _add_common(rp)
    rp.add_argument("--controller", default="passive")
    rp.add_argument("--road", default="iso:C")
    rp.add_argument("--duration", type=float, default=20.0)
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--tire", default="contact")
    rp.add_argument("--compare", default=None, help="a second controller shown beside (e.g. passive)")
    rp.add_argument("--fps", type=int, default=30)
    rp.add_argument("--frames", default=None, help="also write PNG frames into this directory")
    rp.add_argument("--width", type=int, default=640)
    rp.add_argument("--height", type=int, default=480)
    rp.set_defaults(func=cmd_render)

    kp = sub.add_parser("kalman", help="Kalman filter RMSE of one run beside Table 7.1")
    kp.add_argument("--engine", default="linear", help="linear (default) | mujoco")
    _add_common(kp)
    kp.add_argument("--controller", default="passive", help="passive (filter run offline) | a state-feedback controller")
    kp.add_argument("--road", default="iso:C", help="road spec (default iso:C)")
    kp.add_argument("--duration", type=float, default=20.0)
    kp.add_argument("--seed", type=int, default=0)
    kp.add_argument("--tire", default="contact")
    kp.set_defaults(func=cmd_kalman)

    dp = sub.add_parser("design", help="synthesise a controller (on the linear model; lqr-ga-mujoco on MuJoCo); writes a design JSON")
    dp.add_argument("kind", help="lqr-ga | lqr-gd | hinf-k1 | hinf-k2 | smc | lqr-ga-mujoco")
    dp.add_argument("--out", required=True, help="design file (.json)")
    _add_common(dp)
    dp.add_argument("--road", default="iso:B", help="design road, an iso:<class> spec (default iso:B)")
    dp.add_argument("--population", type=int, default=200, help="GA population (thesis: 200)")
    dp.add_argument("--generations", type=int, default=500, help="GA generations (thesis: 500)")
    dp.add_argument("--seed", type=int, default=0, help="GA seed")
    dp.add_argument("--max-iter", type=int, default=2000, help="trust-constr iterations (thesis: 2000)")
    dp.add_argument("--quiet", action="store_true", help="no progress bar")
    dp.set_defaults(func=cmd_design)

    pp = sub.add_parser("poles", help="closed-loop poles of the linear plant")
    _add_common(pp)
    pp.add_argument("--controller", default="passive", help="passive | thesis-<name> | <design> | FILE.json")
    pp.add_argument("--json", action="store_true", help="print JSON")
    pp.set_defaults(func=cmd_poles)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from halfcar_mj.sim import SimulationError

    try:
        return int(args.func(args))
    except InputError as exc:
        print(f"halfcar-mj: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        # Not the user's input but the physics: a distinct status, same one-line form.
        print(f"halfcar-mj: simulation stopped: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
