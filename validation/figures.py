"""Figures of the validation study (PNG, matplotlib Agg). Every value plotted is **Sim**
unless the legend says Paper."""

from __future__ import annotations

import io
import threading
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np

from halfcar_mj import comfort, params as params_mod, road as road_mod
from linear_design import analysis
from linear_design.controllers import resolve
from linear_design.pid import plot_root_loci
from linear_design.plant import plant
from linear_design.switching import crossover_frequency
from validation.cache import cached
from validation.tasks import Work, drawn

__all__ = ["make_all", "overlay", "sma_psd", "crossover_figure", "root_loci", "frontier_figure", "learning_curve",
           "new_figure", "save_png", "light_png"]



def new_figure(nrows=1, ncols=1, size=(10, 6), *, constrained: bool = True, sharex: bool = False):
    """A figure of ``nrows`` × ``ncols`` axes (laid out by matplotlib's constrained
    layout, or, ``constrained=False``, by the caller's ``subplots_adjust``)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, constrained_layout=constrained)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)
    return fig, axes


#: Resolution of the study's figures [dots per inch].
DPI = 90

#: The PNG encoder's options (Pillow's, through matplotlib's ``pil_kwargs``): zlib level 1.
#: The pixels are the same at any level; level 1 encodes in about half the default's
#: time for a few percent more bytes (the file is encoded again by :func:`light_png`).
#: (Copied for each call: matplotlib may add to the dict it is given.)
PNG = MappingProxyType({"compress_level": 1})
#: Colours of a saved figure's palette (:func:`light_png`).
PALETTE_COLOURS = 64


def light_png(png: bytes) -> bytes:
    """``png`` re-encoded with an adaptive palette of :data:`PALETTE_COLOURS` colours
    (median cut, no dithering, zlib at its best): a line figure in about a third of its RGB
    bytes with its lines' colours kept (32 colours merged the overlay's green and red)."""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        q = im.convert("RGB").quantize(colors=PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT,
                                       dither=Image.Dither.NONE)
    out = io.BytesIO()
    q.save(out, format="PNG", optimize=True)
    return out.getvalue()


def save_png(fig, path: Path) -> str:
    """Write ``fig`` at ``path`` as PNG at :data:`DPI` (:func:`light_png`); returns the file name.

    A layout engine would draw the figure twice (once to lay it out); here it lays the
    figure out at the saving resolution and is removed, so the figure is drawn once, with
    the pixels of ``fig.savefig(path, dpi=DPI)`` (a test compares them).
    """
    import matplotlib

    # Written into the study's staged directory, which appears whole (halfcar_mj.atomic).
    path.parent.mkdir(parents=True, exist_ok=True)
    engine = fig.get_layout_engine()
    if engine is not None:
        fig.set_dpi(DPI)
        engine.execute(fig)
        # None means "no engine" only where the rc parameters name none (a user's
        # matplotlibrc may).
        with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
            fig.set_layout_engine(None)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, pil_kwargs=dict(PNG))
    path.write_bytes(light_png(buf.getvalue()))
    return str(path.name)


#: The overlay's panels: y label and the series' column (None: the deflection panel's
#: four lines, x3 and x4 of both engines).
_OVERLAY_PANELS = (
    ("SMA [m/s²]", lambda s: s.sma),
    ("pitch rate θ̇ [rad/s]", lambda s: s.x[:, 6]),
    ("front wheel travel x1 [m]", lambda s: s.x[:, 0]),
    ("rear wheel travel x2 [m]", lambda s: s.x[:, 1]),
    ("suspension deflection x3, x4 [m]", None),
    ("actuator force u (total rear) [N]", lambda s: s.u),
)

#: This thread's overlay figure, drawn again for each overlay (:func:`overlay`).
_OVERLAY = threading.local()


def _overlay_data(lin, mj) -> list[list[tuple[np.ndarray, np.ndarray]]]:
    """Each panel's lines' (t, y), in :data:`_OVERLAY_PANELS` order."""
    out = []
    for _, fn in _OVERLAY_PANELS:
        if fn is None:
            out.append([(s.t, s.x[:, col]) for s, col in ((lin, 2), (mj, 2), (lin, 3), (mj, 3))])
        else:
            out.append([(lin.t, fn(lin)), (mj.t, fn(mj))])
    return out


def _overlay_canvas(data) -> tuple[tuple, bool]:
    """This thread's overlay figure (figure, axes, each panel's lines, title) and whether
    it was built just now, with ``data`` (:func:`_overlay_data`) plotted.

    Built once per thread, since every overlay has the same panels, labels, legends and
    margins: :func:`overlay` gives the lines another pair's data and rescales the axes, with
    the bytes of a figure built afresh (``tests/test_figures.py`` checks).
    """
    canvas = getattr(_OVERLAY, "canvas", None)
    if canvas is not None:
        return canvas, False
    fig, ax = new_figure(3, 2, (12, 9), constrained=False, sharex=True)
    lines = []
    for i, ((lab, fn), xy) in enumerate(zip(_OVERLAY_PANELS, data)):
        a = ax[i // 2][i % 2]
        if fn is None:
            lines.append([a.plot(*d, lw=0.8, color=c, ls=ls, label=label)[0] for d, (c, ls, label) in zip(xy, (
                ("C0", "-", "front, linear"), ("C1", "--", "front, MuJoCo"),
                ("C2", "-", "rear, linear"), ("C3", "--", "rear, MuJoCo")))])
            a.legend(fontsize=7, loc="upper right", ncols=2)
            # A sixth of the panel above the data, for the legend (it covered late peaks).
            a.set_ymargin(0.25)
        else:
            lines.append([a.plot(*xy[0], lw=0.8, color="C0", label="linear-physical")[0],
                          a.plot(*xy[1], lw=0.8, color="C1", ls="--", label="MuJoCo physical, contact tire")[0]])
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
    for a in ax[-1]:
        a.set_xlabel("time t [s]")
    fig.legend(*ax[0][0].get_legend_handles_labels(), loc="upper right", ncols=2, fontsize=8,
               bbox_to_anchor=(0.985, 0.985))
    title = fig.suptitle("", x=0.075, y=0.975, ha="left")
    fig.subplots_adjust(left=0.075, right=0.985, bottom=0.06, top=0.93, hspace=0.08, wspace=0.22)
    _OVERLAY.canvas = fig, ax, lines, title
    return _OVERLAY.canvas, True


def overlay(name: str, lin, mj, path: Path, road: str) -> str:
    """Linear-physical vs MuJoCo (contact tire) time series (analogues of Figures 7.6–7.23).

    Six panels on one time axis, one legend for the two engines above them (the deflection
    panel has its own) and fixed margins (a layout engine would measure every label twice,
    a "best" legend search every point), wide enough for seven-character tick labels. The
    figure is this thread's :func:`_overlay_canvas`, given this pair's data.
    """
    data = _overlay_data(lin, mj)
    (fig, ax, lines, title), fresh = _overlay_canvas(data)
    try:
        if not fresh:
            for group, xy in zip(lines, data):
                for line, d in zip(group, xy):
                    line.set_data(*d)
            # Every panel's data limits first: the shared time axis is scaled over all six.
            for a in ax.flat:
                a.relim()
            for a in ax.flat:
                a.autoscale_view()
        title.set_text(f"{name}: linear vs MuJoCo, {road}, 40 km/h, seed 0 (Sim)")
        return save_png(fig, path)
    finally:
        for group in lines:  # the figure does not hold the series past the call
            for line in group:
                line.set_data([], [])


def sma_psd(series_by_name: dict, path: Path, title: str) -> str:
    """W_k-weighted Welch PSD of SMA, one small panel per controller (its ``matched:``
    variant dashed) over the passive car's (grey), with the ISO 2631 (1985) 1 h / 4 h / 8 h
    comfort lines; one legend below the panels, axes limited to the data."""
    def psd(s):
        f, p = comfort.welch_psd(s.sma, s.fs_hz, nperseg=min(256, len(s.sma)))
        m = f > 0
        return f[m], p[m] * comfort.wk_magnitude(f[m]) ** 2

    from matplotlib.ticker import NullLocator

    curves = {name: psd(s) for name, s in series_by_name.items() if not name.startswith("oracle:")}
    names = [n for n in curves if n != "passive" and not n.startswith("matched:")]
    ncols = 5
    nrows = max(1, -(-len(names) // ncols))
    height = 2.3 * nrows + 0.9
    # Fixed margins, in inches: a layout engine measured every log tick of ~20 panels and
    # took ~70 % of the figure's time (the critical path of validate's figures phase).
    fig, ax = new_figure(nrows, ncols, (13, height), sharex=True, constrained=False)
    fig.subplots_adjust(left=0.06, right=0.99, top=1 - 0.62 / height, bottom=0.78 / height, hspace=0.42,
                        wspace=0.24)
    allp = np.concatenate([p for _, p in curves.values()])
    hi = allp.max() * 2
    # Eight decades below the peak at most: the passive car's PSD falls off a cliff above
    # ~30 Hz (no motor), which would otherwise take half of every panel.
    lo = max(np.percentile(allp[allp > 0], 2) / 2, hi * 1e-8)
    fmin, fmax = min(f[0] for f, _ in curves.values()), max(f[-1] for f, _ in curves.values())
    fb = np.geomspace(max(1.0, fmin), fmax, 100)
    for i, a in enumerate(ax.flat):
        if i >= len(names):
            a.set_axis_off()
            continue
        n = names[i]
        if "passive" in curves:
            a.loglog(*curves["passive"], color="0.65", lw=1.0, label="passive")
        a.loglog(*curves[n], color="C0", lw=1.0, label="controller")
        if f"matched:{n}" in curves:
            a.loglog(*curves[f"matched:{n}"], color="C1", lw=0.9, ls="--", label="matched: (road-matched filter)")
        for e, ls in (("1h", ":"), ("4h", "-."), ("8h", "--")):
            a.loglog(fb, comfort.comfort_psd_boundary(fb, e), color="k", ls=ls, lw=0.7, label=f"comfort {e} (ISO 2631)")
        a.set_xlim(fmin, fmax)
        a.set_ylim(lo, hi)
        a.set_title(n, fontsize=9, y=1.0)  # at a fixed height: placing it measured every tick
        a.yaxis.set_minor_locator(NullLocator())  # 8 decades: a major tick on each is enough
        a.grid(alpha=0.25, which="major")
        a.tick_params(labelsize=7, labelbottom=True)  # shared x, but a last row may be short
        if i % ncols == 0:
            a.set_ylabel("W_k PSD [(m/s²)²/Hz]", fontsize=8)
        if i >= len(names) - ncols:
            a.set_xlabel("f [Hz]", fontsize=8)
    # The legend of the panel with the most lines (one with a matched: variant, where any has).
    handles, labels = max((a.get_legend_handles_labels() for a in ax.flat), key=lambda hl: len(hl[1]))
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=len(labels), fontsize=8,
               frameon=False)
    fig.suptitle(f"W_k-weighted SMA PSD: {title}", fontsize=10, y=1 - 0.12 / height)
    return save_png(fig, path)


def crossover_figure(path: Path, road: str, *, speed_mps: float) -> tuple[str, list[float]]:
    """Figure 5.5 analogue: closed-loop SMA PSD with K1 and K2 (printed, thesis plant, and ours)."""
    prm = params_mod.named("thesis_code")
    spec = road_mod.parse_spec(road).iso_spectrum()
    fig, ax = new_figure(1, 2, (13, 5))
    crossings = {}
    f = np.geomspace(0.3, 30, 1500)
    for a, (lab, k1, k2) in zip(ax[0], (("printed (Table 5.2)", "thesis-hinf-k1", "thesis-hinf-k2"),
                                         ("ours (designs/)", "hinf-k1", "hinf-k2"))):
        s1, s2 = resolve(k1), resolve(k2)
        P = plant(prm, speed_mps=speed_mps, coupling=s1.coupling, active=True)
        for s, nm in ((s1, "K1"), (s2, "K2")):
            try:
                a.loglog(f, analysis.output_psd(P, "sma", f, spec, K=s.K), lw=1, label=f"{nm} ({s.name})")
            except Exception:  # noqa: BLE001
                pass
        try:
            cr = crossover_frequency(P, s1.K, s2.K, spec)
            fx = [c.freq_hz for c in cr]
        except Exception as exc:  # noqa: BLE001 - an unstable printed gain has no PSD
            fx = []
            a.text(0.05, 0.05, f"no crossover: {exc}"[:80], transform=a.transAxes, fontsize=7)
        for x in fx:
            a.axvline(x, color="r", lw=0.8, ls="--")
        a.axvline(3.0, color="k", lw=0.8, ls=":", label="3 Hz switching threshold (Paper)")
        crossings[lab] = fx
        a.set_xlabel("frequency f [Hz]")
        a.set_ylabel("SMA PSD [(m/s²)²/Hz]")
        a.set_title(f"{lab}, coupling {s1.coupling}, {road}\nfirst crossings (red) {', '.join(f'{x:.2f}' for x in fx[:3])} Hz",
                    fontsize=9)
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    return save_png(fig, path), crossings


def root_loci(path: Path, *, speed_mps: float) -> str:
    P = plant(params_mod.named("thesis_code"), speed_mps=speed_mps, coupling="thesis", active=True)
    return Path(plot_root_loci(P, path)).name


def run_free(fn: Callable, *, path: Path, **kwargs):
    """``fn(path=path, **kwargs)``, a figure that needs no run, its file from the disk cache
    (:func:`validation.cache.cached`) where the same code drew it before: the same bytes."""
    value, files = cached(drawn, fn, path.name, **kwargs)
    path.parent.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (path.parent / name).write_bytes(data)
    return value


def make_all(fig_dir: Path, keep: dict, mode, road: str, *, speed_mps: float, draw: Callable | None = None) -> dict:
    """All figures; returns {what: file name(s)} (and the crossover frequencies).

    ``draw(fn, path, *args, **kwargs)``: how a figure is drawn, returning something with
    ``result()`` (:meth:`validation.tasks.Work.figure`: here, or on a Dask worker); by
    default here, one after the other. All are started before the first result is asked for.
    """
    fig_dir = Path(fig_dir)
    draw = draw or Work().figure
    out: dict = {"overlay": {}}
    pending: dict = {}
    # The controllers' own overlays; their oracle: and matched: variants are in the PSD
    # figure and the tables (their overlays were two thirds of the committed figures' bytes).
    wanted = mode.overlays
    for c in sorted({c for c, _ in keep if ":" not in c and (wanted is None or c in wanted)}):
        lin, mj = keep.get((c, "linear-physical")), keep.get((c, "mujoco-physical"))
        if lin is not None and mj is not None:
            pending[("overlay", c)] = draw(overlay, fig_dir / f"overlay_{c.replace(':', '_')}.png", c, lin, mj,
                                           road=road)
    mj_series = {c: s for (c, e), s in keep.items() if e == "mujoco-physical"}
    if mj_series:
        # The longest figure: raised, so that a worker starts it first.
        pending["sma_psd"] = draw(sma_psd, fig_dir / "sma_psd_mujoco.png", mj_series, priority=2,
                                  title=f"MuJoCo physical, contact tire, {road}, 40 km/h (Sim)")
    # These two need no run: drawn once per code and inputs, then from the disk cache.
    pending["crossover"] = draw(run_free, fig_dir / "fig5_5_crossover.png", crossover_figure, road=road,
                                speed_mps=speed_mps)
    pending["root_loci"] = draw(run_free, fig_dir / "root_loci.png", root_loci, speed_mps=speed_mps)
    for key, p in pending.items():
        if isinstance(key, tuple):
            out["overlay"][key[1]] = p.result()
        elif key == "sma_psd":
            out[key] = p.result()
        else:
            try:
                if key == "crossover":
                    out["crossover"], out["crossover_hz"] = p.result()
                else:
                    out[key] = p.result()
            except Exception as exc:  # noqa: BLE001
                out[f"{key}_error"] = str(exc)
    return out


def _repel(ax, xs, ys, texts, *, fontsize: float = 7, gap_px: float = 9.0) -> None:
    """Label each point (xs[i], ys[i]) with texts[i], each label moved up or down in steps of
    ``gap_px`` until it is clear of the labels placed before it (greedy, in data order)."""
    fig = ax.figure
    fig.canvas.draw()  # the transforms know the axes' final size
    taken: list[tuple[float, float]] = []
    to_px = ax.transData.transform
    offsets = [0.0] + [sign * gap_px * j for j in range(1, 21) for sign in (1, -1)]
    for x, y, t in zip(xs, ys, texts):
        px, py = to_px((x, y))
        dy = next((off for off in offsets
                   if all(abs(py + off - qy) >= gap_px or abs(px - qx) >= 18 for qx, qy in taken)), 0.0)
        taken.append((px, py + dy))
        ax.annotate(t, (x, y), xytext=(4, dy), textcoords="offset pixels", fontsize=fontsize, va="center",
                    arrowprops=dict(arrowstyle="-", lw=0.4, color="0.5") if abs(dy) > gap_px else None)


def frontier_figure(path: Path, front: dict, placed: list[dict]) -> str:
    """The LQ frontier (heave against pitch, one curve per rear-travel bound, with and without
    preview) and every controller placed on it from its runs on both engines.

    Both axes are logarithmic and limited to the data (every frontier point in view and every
    controller); each controller is a number beside its MuJoCo point (■), its linear-engine
    point (●) joined to it, and the numbers are keyed at the side.
    """
    fig, axes = new_figure(1, 1, (11.5, 7.0))
    ax = axes[0][0]
    pts = front["points"]
    xs_all, ys_all = [], []
    for preview, style in ((False, "-"), (True, "--")):
        for travel, color in ((1.0, "tab:blue"), (2.0, "tab:orange"), (3.0, "tab:green")):
            ok = [p for p in pts if p["preview"] == preview and p["ratio"][2] <= travel]
            if not ok:
                continue
            # The lower envelope: least heave at each pitch (points sorted by pitch).
            ok.sort(key=lambda p: p["ratio"][1])
            xs, ys, best = [], [], float("inf")
            for p in ok:
                if p["ratio"][0] < best:
                    best = p["ratio"][0]
                    xs.append(p["ratio"][1])
                    ys.append(best)
            ax.step(xs, ys, style, where="post", color=color, lw=1.2,
                    label=f"frontier, travel ≤ {travel:g}× passive{' (preview)' if preview else ''}")
            xs_all += xs
            ys_all += ys
    by: dict[str, dict[str, dict]] = {}
    for c in placed:
        by.setdefault(c["controller"], {})["linear" if c["engine"].startswith("linear") else "mujoco"] = c
    order = sorted(by, key=lambda n: (by[n].get("mujoco") or by[n].get("linear"))["heave"])
    lx, ly, lt = [], [], []
    for k, name in enumerate(order, 1):
        d = by[name]
        if "linear" in d and "mujoco" in d:
            ax.plot([d["linear"]["pitch"], d["mujoco"]["pitch"]], [d["linear"]["heave"], d["mujoco"]["heave"]],
                    color="0.75", lw=0.6, zorder=1)
        for eng, marker, color in (("linear", "o", "k"), ("mujoco", "s", "tab:red")):
            if eng in d:
                ax.plot(d[eng]["pitch"], d[eng]["heave"], marker, color=color, ms=4, zorder=3)
                xs_all.append(d[eng]["pitch"])
                ys_all.append(d[eng]["heave"])
        p = d.get("mujoco") or d["linear"]
        lx.append(p["pitch"])
        ly.append(p["heave"])
        lt.append(str(k))
    ax.plot([], [], "o", color="k", ms=4, label="controller, linear engine")
    ax.plot([], [], "s", color="tab:red", ms=4, label="controller, MuJoCo (numbered)")
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda v, _: f"{v:g}")  # 0.4, not 4×10⁻¹
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(plain)
        axis.set_minor_formatter(plain)
    ax.tick_params(which="minor", labelsize=7)
    ax.set_xlim(min(xs_all) / 1.08, max(xs_all) * 1.12)
    ax.set_ylim(min(ys_all) / 1.08, max(ys_all) * 1.08)
    ax.set_xlabel("RMS pitch acceleration / passive")
    ax.set_ylabel("RMS heave acceleration / passive")
    ax.set_title(f"LQ frontier (full state, ISO {front['road_class']}, {front['speed_kmh']:g} km/h, 3σ force) and the "
                 "controllers (Sim)", fontsize=9)
    ax.grid(alpha=0.25, which="both")
    ax.legend(fontsize=7, loc="upper left")
    fig.set_layout_engine(None)
    fig.subplots_adjust(left=0.085, right=0.78, bottom=0.08, top=0.94)
    _repel(ax, lx, ly, lt)
    key = "\n".join(f"{k:>2}  {n}" for k, n in enumerate(order, 1))
    fig.text(0.795, 0.94, key, fontsize=6.5, va="top", family="monospace")
    return save_png(fig, Path(path))


def learning_curve(path: Path, curve: dict) -> str:
    """A policy's learning curve: mean episode reward against environment steps (and wall time).

    ``curve``: ``steps``, ``ep_rew_mean`` and ``wall_s``, equal-length lists (the
    ``trained.curve`` of an ``mlp-policy`` design, from stable-baselines3's log).
    """
    steps = np.asarray(curve["steps"], dtype=float)
    rew = np.asarray(curve["ep_rew_mean"], dtype=float)
    wall = np.asarray(curve["wall_s"], dtype=float)
    fig, axes = new_figure(size=(6.4, 3.8))
    ax = axes[0][0]
    ax.plot(steps / 1e6, rew, lw=1.2, label="training episodes (exploring)")
    if curve.get("eval_steps"):
        ax.plot(np.asarray(curve["eval_steps"], float) / 1e6, curve["eval_reward"], "o-", ms=3, lw=1.0,
                label="exported policy, fixed evaluation episodes")
        ax.legend(fontsize=7, loc="lower right")
    ax.set_xlabel("environment steps [million] (10 ms ticks)")
    ax.set_ylabel("mean episode reward (10 s episodes)")
    ax.set_title(curve.get("title", "PPO on HalfCarSuspension-v0"), fontsize=9)
    ax.grid(alpha=0.3)
    if steps.size > 1 and np.all(np.diff(wall) > 0):
        top = ax.secondary_xaxis("top", functions=(lambda s: np.interp(s, steps / 1e6, wall / 60.0),
                                                   lambda m: np.interp(m, wall / 60.0, steps / 1e6)))
        top.set_xlabel("wall time [min]")
    return save_png(fig, Path(path))
