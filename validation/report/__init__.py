"""report.md of the validation study, rendered from the results dictionary.

Every number carries a provenance tag: **Paper** (printed in the thesis),
**Reconstructed** (chosen by us to match the thesis, with the reason), **Sim**
(computed by this project). One module per part of the report: :mod:`.summary`,
:mod:`.tables` (Sections 1–8, 10), :mod:`.findings`, :mod:`.real_car`, :mod:`.design`
(the frontier, comfort and the learned policy), :mod:`.holds` (what holds on the real car), on
:mod:`.common`'s helpers.
"""

from __future__ import annotations

from validation.report.common import MAIN_ENGINES, REALISTIC, STOP_SOFTNESS_M, T72_ROWS, figure, first_departures, fmt
from validation.report.tables import (constraints_section, decomp_section, hinf_section, kalman_section,
                                      nonlinear_tuning_section, poles_section, road_section, sweep_section, t72_section,
                                      tuner_runs)
from validation.report.findings import findings_section
from validation.report.summary import summary_section
from validation.report.real_car import real_car_section
from validation.report.design import comfort_section, frontier_section, rl_section
from validation.report.holds import holds_section

__all__ = ["render", "MAIN_ENGINES", "REALISTIC", "T72_ROWS", "STOP_SOFTNESS_M", "fmt", "first_departures",
           "summary_section", "findings_section", "road_section", "constraints_section", "sweep_section",
           "tuner_runs", "real_car_section"]


def _render_extra(res: dict) -> str:
    return (nonlinear_tuning_section(res) + "\n" + hinf_section(res)
            + figure(res, "crossover", "Figure 5.5 analogue: closed-loop SMA PSD with K1 and K2, printed and ours")
            + "\n" + real_car_section(res) + "\n"
            + frontier_section(res) + figure(res, "frontier", "the LQ frontier and every controller placed on it")
            + "\n" + comfort_section(res)
            + figure(res, "sma_psd", "W_k-weighted SMA PSD of every controller on the MuJoCo car, over passive's")
            + "\n" + rl_section(res) + figure(res, "rl_learning_curve", "the thesis-car policy's learning curve")
            + "\n" + holds_section(res)
            + figure(res, "rl_real_learning_curve", "rl-real's learning curve (domain randomisation)"))


def _figure_index(figs: dict) -> str:
    """The figures, each a link: the inline ones again and every controller's overlay."""
    out = [f"- [{k}](figures/{figs[k]})" for k in ("sma_psd", "crossover", "root_loci", "frontier",
                                                  "rl_learning_curve", "rl_real_learning_curve") if figs.get(k)]
    overlays = figs.get("overlay") or {}
    if overlays:
        out.append("- Linear vs MuJoCo time series: " + ", ".join(f"[{c}](figures/{f})" for c, f in overlays.items()))
    if figs.get("crossover_hz"):
        out.append("- K1/K2 SMA-PSD crossover frequencies [Hz] (Sim): " +
                   "; ".join(f"{k}: {', '.join(f'{x:.2f}' for x in v) or 'none'}" for k, v in figs["crossover_hz"].items()))
    return "\n".join(out) if out else "(none)"


def _versions_line(res: dict) -> str:
    """The libraries that made the numbers below (results.json ``versions``)."""
    v = res.get("versions")
    if not v:
        return "Library versions: not recorded in these results.\n"
    return "Made with " + ", ".join(f"{k} {v[k]}" for k in v) + " (docs/versions.md).\n"


def render(res: dict) -> str:
    figs = res.get("figures") or {}
    return "\n".join([
        "# halfcar-mj validation study\n",
        f"Mode **{res['mode']}**: {res['duration_s']:g} s per run, {res['seeds']} seed(s), 40 km/h, `thesis_code` "
        f"parameters, {len(res['runs'])} runs + {len(res.get('sweep', []))} sweep points, "
        f"{res.get('runtime_s', 0):.0f} s. Tags: **Paper** = printed in the thesis, **Reconstructed** = chosen by us "
        "to match the thesis (reason given), **Sim** = computed here. Engines: linear-thesis / linear-physical = "
        "the linear model with / without Eq 2.1's V_x·θ̇ term; mujoco-physical = MuJoCo with the unilateral contact "
        "tire; mujoco-thesis = MuJoCo with a linear tire and the V_x·θ̇ term injected.\n",
        _versions_line(res),
        "Read the summary first. The figure to open first is the LQ frontier (Section 12): every controller "
        "against what the linear model allows; Section 15 says what holds on the realistic car. report.html is "
        "this report with a table of contents and tables that sort by a click on a column.\n",
        summary_section(res), road_section(res), t72_section(res),
        *(figure(res, f"overlay:{c}", f"{c} on the linear model and on MuJoCo ({res['roads'][0]}, seed 0)")
          for c in ("lqr-ga", "lqg-real")),
        poles_section(res), figure(res, "root_loci", "root loci of the PID loops (thesis plant)"),
        kalman_section(res), constraints_section(res),
        decomp_section(res), sweep_section(res), findings_section(res), _render_extra(res),
        "## Figures\n\n" + _figure_index(figs) + "\n",
    ])
