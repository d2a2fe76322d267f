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
from dataclasses import dataclass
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

THESIS_CONTROLLERS = ("thesis-lqr-ga", "thesis-lqr-gd", "thesis-hinf-k1", "thesis-hinf-k2")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message}\n")


@dataclass(frozen=True)
class Controller:
    """A resolved ``--controller``: name, gain for u = −K x (None: passive), activeness."""

    name: str
    K: np.ndarray | None

    @property
    def active(self) -> bool:
        return self.K is not None


def _controller(spec: str) -> Controller:
    from linear_design import thesis

    if spec == "passive":
        return Controller(spec, None)
    if spec in THESIS_CONTROLLERS:
        return Controller(spec, thesis.gain(spec.removeprefix("thesis-")))
    allowed = ["passive", *THESIS_CONTROLLERS]
    raise InputError("controller", spec, f"one of {allowed}")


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
    P = plant(prm, speed_mps=_speed_mps(args.speed), coupling=args.coupling, active=ctrl.active)
    ev = analysis.poles(P, ctrl.K)
    out: dict[str, Any] = {
        "poles": [[float(z.real), float(z.imag)] for z in ev],
        "stable": bool(np.all(ev.real < 0)),
        "params": args.params,
        "coupling": args.coupling,
        "controller": ctrl.name,
        "speed_kmh": args.speed,
        "rear_damping": P.c_r,
    }
    key = ctrl.name.removeprefix("thesis-")
    if key in thesis.TABLE_7_3_POLES:
        ref = np.array(thesis.TABLE_7_3_POLES[key])
        matched = analysis.match_poles(ev, ref)
        out["table_7_3"] = [[z.real, z.imag] for z in ref]
        out["max_abs_deviation_from_table_7_3"] = float(np.max(np.abs(matched - ref)))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"poles of {ctrl.name} ({args.params}, coupling {args.coupling}):")
        for z in ev:
            print(f"  {z.real:+.4f} {z.imag:+.4f}i")
        print("stable" if out["stable"] else "UNSTABLE")
    return 0


# --------------------------------------------------------------------- simulate
def cmd_simulate(args: argparse.Namespace) -> int:
    from halfcar_mj.runio import summarize, write_run
    from linear_design.plant import check_coupling

    # Validate every input before any work or output.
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
    if ctrl.active:
        raise InputError(
            "controller", ctrl.name,
            "'passive' for now (the sampled controller path, with sensors and the Kalman "
            "filter, arrives with the controllers)",
        )

    length = road_mod.required_length(duration, speed, prm.wheelbase)
    x, h = road_mod.profile(args.road, length, ROAD_DX, args.seed)
    if args.engine == "linear":
        series = _run_linear(prm, x, h, speed=speed, duration=duration, coupling=args.coupling, active=ctrl.active)
        tire = "linear"  # the linear engine's tire is the bilateral spring 2·k_t by construction
    else:
        series = _run_mujoco(prm, x, h, speed=speed, duration=duration, coupling=args.coupling,
                             tire=args.tire, seed=args.seed)
        tire = args.tire
    summary: dict[str, Any] = summarize(series, prm)
    summary.update(
        engine=args.engine,
        params=args.params,
        params_values=prm.to_dict(),
        controller=ctrl.name,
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
    write_run(args.out, summary, series)
    print(f"wrote {args.out}/summary.json and timeseries.csv (rms_sma {summary['rms_sma']:.4f} m/s^2)")
    return 0


def _run_linear(prm: VehicleParams, x: np.ndarray, h: np.ndarray, *, speed: float, duration: float,
                coupling: str, active: bool) -> "RunSeries":
    from halfcar_mj.runio import RunSeries
    from linear_design.engine import simulate_open_loop
    from linear_design.plant import plant

    t = np.arange(int(round(duration / PHYSICS_DT)) + 1) * PHYSICS_DT
    z0f, z0r = road_mod.wheel_inputs(x, h, t, speed_mps=speed, wheelbase_m=prm.wheelbase)
    P = plant(prm, speed_mps=speed, coupling=coupling, active=active)
    run = simulate_open_loop(P, t, z0f, z0r)
    sl = slice(None, None, int(round(CONTROL_DT / PHYSICS_DT)))
    xs, us = run.x[sl], run.u[sl]
    c_sma, d_sma = P.output("sma")
    static_f, static_r = prm.static_axle_load()
    return RunSeries(
        t=t[sl], z0f=z0f[sl], z0r=z0r[sl], x=xs, sma=xs @ c_sma + d_sma * us, u_cmd=us, u=us,
        tire_force_front=static_f + xs @ P.output("tire_load_front")[0],
        tire_force_rear=static_r + xs @ P.output("tire_load_rear")[0],
        bilateral_tire=True,
    )


def _run_mujoco(prm: VehicleParams, x: np.ndarray, h: np.ndarray, *, speed: float, duration: float,
                coupling: str, tire: str, seed: int) -> "RunSeries":
    from halfcar_mj import model, sim

    car = model.build(prm, x, h, speed_mps=speed, active=False, options=model.ModelOptions(tire=tire))
    result = sim.run(car, sim.Passive(), duration_s=duration, coupling=coupling,
                     rng=np.random.default_rng(seed), control_dt=CONTROL_DT)
    return result.series


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="halfcar-mj", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"halfcar-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("simulate", help="one closed-loop run; writes DIR/summary.json and DIR/timeseries.csv")
    sp.add_argument("--out", required=True, help="output directory")
    sp.add_argument("--engine", default="mujoco", help="mujoco (default) | linear")
    _add_common(sp)
    sp.add_argument("--controller", default="passive", help="passive | thesis-<name> | ...")
    sp.add_argument("--road", default="iso:C", help="iso:C[:seed=N] | bump:height=H,length=L | sine:amplitude=A,wavelength=W | file:PATH.csv | flat")
    sp.add_argument("--duration", type=float, default=20.0, help="run length [s] (default 20)")
    sp.add_argument("--seed", type=int, default=0, help="seed of road and sensor noise (default 0)")
    sp.add_argument("--tire", default="contact", help="contact (default) | linear")
    sp.set_defaults(func=cmd_simulate)

    pp = sub.add_parser("poles", help="closed-loop poles of the linear plant")
    _add_common(pp)
    pp.add_argument("--controller", default="passive", help="passive | thesis-<name>")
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
