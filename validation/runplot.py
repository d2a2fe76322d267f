"""One figure of one run (``halfcar-mj plot RUN_DIR``), as PNG and as an HTML page.

Read from the run's ``run.mcap`` (every channel, verified by :func:`halfcar_mj.telemetry.
read_mcap`) and ``summary.json``: the road under each wheel, heave acceleration and pitch
rate, the strut deflections against the 0.05 m design limit and the stops' clearances,
the force against the motors' limit, the tire loads against lift-off, and the filter's
estimate against the true states (where the controller estimates).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from halfcar_mj import atomic
from halfcar_mj.errors import InputError
from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import VehicleParams
from halfcar_mj.protocol import MOTORS
from halfcar_mj.telemetry import read_mcap
from halfcar_mj.userfile import read_regular
from validation.figures import new_figure, save_png

__all__ = ["PLOT_FILES", "plot_run"]

#: What ``halfcar-mj plot`` writes into its ``--out`` directory.
PLOT_FILES = ("plot.png", "plot.html")
_SUMMARY_MAX_BYTES = 16 * 2**20


def _summary(run_dir: Path) -> dict:
    def fail(reason: str) -> InputError:
        return InputError("run_dir", str(run_dir), f"a run directory written by simulate, with summary.json ({reason})")

    try:
        return json.loads(read_regular(run_dir / "summary.json", _SUMMARY_MAX_BYTES, fail))
    except (ValueError, UnicodeDecodeError) as exc:
        raise fail(f"summary.json is not JSON: {exc}") from None


def _figure(log, summary: dict, path: Path) -> str:
    st, ctl, est = log.channels["/state"], log.channels["/control"], log.channels.get("/estimate", {})
    t = st["t"]
    prm = VehicleParams(**summary["params_values"])
    fig, axes = new_figure(4, 2, size=(12, 11), sharex=True)
    ax = axes.ravel()
    ax[0].plot(t, st["z0f"], lw=0.8, label="front wheel")
    ax[0].plot(t, st["z0r"], lw=0.8, label="rear wheel")
    ax[0].set_ylabel("road height [m]")
    ax[1].plot(t, st["sma"], lw=0.7, color="C3")
    ax[1].set_ylabel("heave acc. z̈_s [m/s²]")
    ax[2].plot(t, st["x7"], lw=0.8, color="C4")
    ax[2].set_ylabel("pitch rate θ̇ [rad/s]")
    for name, col in (("x3", "front"), ("x4", "rear")):
        ax[3].plot(t, st[name], lw=0.8, label=f"{col} strut {name}")
    lim = THESIS_LIMITS.travel_m
    ax[3].axhline(lim, color="k", ls="--", lw=0.8, label=f"±{lim:g} m design limit")
    ax[3].axhline(-lim, color="k", ls="--", lw=0.8)
    ax[3].axhline(prm.bump_stop_clearance, color="C3", ls=":", lw=1, label="bump stop")
    ax[3].axhline(-prm.rebound_stop_clearance, color="C2", ls=":", lw=1, label="rebound stop")
    ax[3].set_ylabel("deflection [m] (+: compression)")
    fmax = MOTORS * prm.motor_force_max
    ax[4].plot(ctl["t"], ctl["u_cmd"], lw=0.6, color="0.6", label="command")
    ax[4].plot(ctl["t"], ctl["u"], lw=0.8, color="C0", label="applied")
    ax[4].axhline(fmax, color="k", ls="--", lw=0.8, label=f"±{fmax:g} N motor limit")
    ax[4].axhline(-fmax, color="k", ls="--", lw=0.8)
    ax[4].set_ylabel("rear force u [N]")
    front, rear = prm.static_axle_load()
    ax[5].plot(t, st["tire_force_front"], lw=0.8, label="front axle")
    ax[5].plot(t, st["tire_force_rear"], lw=0.8, label="rear axle")
    ax[5].axhline(0.0, color="k", lw=0.8, label="lift-off")
    ax[5].axhline(front, color="C0", ls=":", lw=0.8)
    ax[5].axhline(rear, color="C1", ls=":", lw=0.8, label="static loads")
    ax[5].set_ylabel("tire load [N]")
    has_est = bool(len(est.get("t", ())))
    for a, (name, label) in zip(ax[6:], (("x4", "rear deflection x4 [m]"), ("x8", "heave velocity x8 [m/s]"))):
        a.plot(t, st[name], lw=0.9, color="k", label="true")
        if has_est:
            a.plot(est["t"], est[name], lw=0.8, color="C1", ls="--", label="estimate")
        a.set_ylabel(label)
        if not has_est:
            a.text(0.5, 0.9, "no estimate logged (the controller does not estimate)", transform=a.transAxes,
                   ha="center", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="upper right", ncols=2)
    for a in axes[-1]:
        a.set_xlabel("time t [s]")
        a.set_xlim(t[0], t[-1])
    fig.suptitle(f"{summary['controller']} on {summary['road']}, {summary['speed_kmh']:g} km/h, "
                 f"{summary['params']} car, seed {summary['seed']} ({summary['engine']})")
    return save_png(fig, path)


#: The summary's numbers the page shows beside the figure.
_SHOWN = ("rms_sma", "rms_sma_wk", "rms_pitch_acc", "rms_acc_driver_seat_wk", "vdv_driver_seat", "max_sma",
          "max_susp_defl_front", "max_susp_defl_rear", "max_force", "saturated_fraction", "stop_fraction_front",
          "stop_fraction_rear", "liftoff_fraction_front", "liftoff_fraction_rear", "mean_actuator_power")


def _page(summary: dict, png: bytes) -> str:
    rows = "".join(f"<tr><td>{k}</td><td>{summary[k]:.6g}</td></tr>" for k in _SHOWN if k in summary)
    inputs = "".join(f"<tr><td>{k}</td><td>{html.escape(str(summary[k]))}</td></tr>"
                     for k in ("controller", "controller_source", "engine", "params", "road", "speed_kmh",
                               "duration_s", "seed", "tire", "coupling", "sensors") if k in summary)
    notes = "".join(f"<li>{html.escape(v)}</li>" for v in summary.get("validity") or [])
    title = html.escape(f"{summary['controller']} on {summary['road']}")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>" + title + "</title>\n"
            "<style>body{font-family:system-ui,sans-serif;margin:1rem 2rem}table{border-collapse:collapse;"
            "font-size:.85rem;margin-right:2rem}td{border:1px solid #ccc;padding:.2rem .5rem}"
            ".t{display:flex;flex-wrap:wrap;align-items:flex-start}img{max-width:100%}</style></head>\n<body>\n"
            f"<h1>{title}</h1>\n<div class=\"t\"><table><tbody>{inputs}</tbody></table>"
            f"<table><tbody>{rows}</tbody></table></div>\n"
            + (f"<p>Validity notes:</p><ul>{notes}</ul>\n" if notes else "")
            + f"<img alt=\"the run\" src=\"data:image/png;base64,{base64.b64encode(png).decode()}\">\n</body>\n</html>\n")


def plot_run(run_dir: str | Path, out_dir: str | Path) -> Path:
    """Write ``out_dir``/plot.png and plot.html (whole or not at all) of the run in ``run_dir``.

    Raises
    ------
    InputError
        ``run_dir`` not a run directory (no readable summary.json or run.mcap, or a log that
        fails its checks), or ``out_dir`` not a new or earlier plot directory.
    """
    run_dir = Path(run_dir)
    summary = _summary(run_dir)
    log = read_mcap(run_dir / "run.mcap")
    if "/state" not in log.channels or not len(log.channels["/state"].get("t", ())):
        raise InputError("run_dir", str(run_dir), "a run directory whose run.mcap has /state messages")
    atomic.check_output_dir(out_dir, expected=PLOT_FILES)
    with atomic.staged_dir(out_dir, expected=PLOT_FILES) as tmp:
        _figure(log, summary, tmp / "plot.png")
        (tmp / "plot.html").write_text(_page(summary, (tmp / "plot.png").read_bytes()))
    return Path(out_dir)
