"""A scorecard's page (card.md, its figure card.png) and the leaderboard's (leaderboard.md),
from the card dictionaries of :mod:`validation.scorecard`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from validation.figures import new_figure, save_png
from validation.report.common import fmt, table

__all__ = ["card_markdown", "card_figure", "leaderboard_markdown"]

_CAR = {"mujoco-physical": "thesis car", "mujoco-realistic": "realistic car"}
_HEAD = {"heave": "heave", "pitch": "pitch", "seat_wk": "seat W_k", "vdv": "seat VDV", "tire_load": "tire load",
         "travel": "peak travel"}


def _measures(card: dict) -> list[str]:
    """The measures a card compares (the keys of its ratios, in the card's order)."""
    return list(card["summary"]["iso"])


def _engines(card: dict) -> list[str]:
    """The card's cars (engines), in the order of its scenarios."""
    return list(dict.fromkeys(x["engine"] for x in card["scenarios"] if x["group"] == "iso"))


def _limits(s: dict) -> str:
    """'met', or the limits missed (in bold where the passive car keeps them)."""
    if s["failed"]:
        return f"**{s['failed']} run(s) failed**"
    if not s["missed"]:
        return "met"
    return "missed: " + ", ".join(f"**{x}**" if x not in s["passive_missed"] else f"{x} (as passive)"
                                  for x in s["missed"])


def _ranked(card: dict, rank: dict) -> list[tuple[str, int, float | None]]:
    """The built-in controllers' (name, misses, score) with the card's own, in rank order."""
    s = card["summary"]
    rows = [tuple(r) for r in rank["board"]] + [(card["controller"], s["misses"], s["score"])]
    return sorted(rows, key=lambda r: (r[1], r[2] if r[2] is not None else float("inf")))


def _rank_line(card: dict, rank: dict | None) -> str:
    if rank is None:
        return ("Rank: not ranked (the committed leaderboard has no entries for this card, or they were made for "
                "another definition of it).")
    near = [f"below `{rank['above']}`" if rank["above"] else "first", f"above `{rank['below']}`" if rank["below"] else ""]
    return f"Rank: **{rank['rank']} of {rank['of']}** among the built-in controllers ({', '.join(x for x in near if x)})."


def card_markdown(card: dict, rank: dict | None, *, figure: str | None = "card.png") -> str:
    """card.md: the summary first, the figure, then every scenario."""
    s, crit, MEASURES = card["summary"], card["criteria"], _measures(card)
    lines = [f"# Scorecard: `{card['controller']}`\n",
             f"Card **{card['card']}** (fingerprint `{card['fingerprint']}`), {card['runs']} runs of the controller "
             f"and as many of the passive car on the same roads and seeds. Controller source: {card['source']}. "
             f"Ratios are the controller's over the passive car's (< 1 is better); limits: travel {crit['travel_m']:g} m, "
             f"pitch rate {crit['pitch_rate_rad_s']:g} rad/s, the motors' force.\n",
             "## Summary\n",
             f"- {_rank_line(card, rank)} Rank key: scenarios worse than passive first, then the score.",
             f"- Score (geometric mean of RMS heave / passive over the {sum(x['group'] == 'iso' for x in card['scenarios'])} "
             f"ISO scenarios): **{fmt(s['score'], 3)}**; thesis car {fmt(s['iso_by_car'].get('mujoco-physical'), 3)}, "
             f"realistic car {fmt(s['iso_by_car'].get('mujoco-realistic'), 3)}; worst {fmt(s['iso_worst_heave'], 3)}.",
             f"- Worse than passive in **{s['misses']} of {s['scenarios']}** scenarios (a limit passive keeps, a failed "
             f"run, or an event's peak SMA above {crit['peak_ratio']:g} × passive's or stop time above passive's + "
             f"{crit['stop_margin_s']:g} s).",
             f"- ISO roads with every limit met: {s['iso_limits_met']} (passive: {s['iso_passive_limits_met']}); "
             f"events passed: {s['events_passed']} of {s['events']} (worst peak {fmt(s['event_worst_peak'], 3)} × "
             f"passive's); robustness: worst heave {fmt(s['robust_worst_heave'], 3)}, mean "
             f"{fmt(s['robust_mean_heave'], 3)} × passive; failed runs: {s['failed_runs']}; mean actuator power "
             f"{fmt(s['mean_power_w'], 1)} W.\n",
             table(["ISO roads, geometric mean", *(_HEAD[m] + " / passive" for m in MEASURES)],
                   [["all", *(fmt(s["iso"][m], 3) for m in MEASURES)]]) + "\n"]
    if figure:
        lines.append(f"![{card['controller']}: ratios to passive on every scenario]({figure})\n")
    iso = [x for x in card["scenarios"] if x["group"] == "iso"]
    lines += ["## ISO roads\n", table(
        ["car", "road", "km/h", *(_HEAD[m] for m in MEASURES), "power [W]", "limits"],
        [[_CAR[x["engine"]], x["road"], f"{x['speed_kmh']:g}", *(fmt(x["ratio"][m], 3) for m in MEASURES),
          fmt(x["power_w"], 1), _limits(x)] for x in iso]) + "\n"]
    ev = [x for x in card["scenarios"] if x["group"] == "event"]
    lines += ["## Events\n", table(
        ["car", "event", "km/h", "peak SMA / passive", "stop time − passive's [s]", "heave", "travel", "limits",
         "worse than passive"],
        [[_CAR[x["engine"]], x["road"].split(":")[0], f"{x['speed_kmh']:g}", fmt(x.get("peak_ratio"), 3),
          fmt(x.get("stop_excess_s"), 3), fmt(x["ratio"]["heave"], 3), fmt(x["ratio"]["travel"], 3), _limits(x),
          "**yes**" if x["worse_than_passive"] else "no"] for x in ev]) + "\n"]
    rob = [x for x in card["scenarios"] if x["group"] == "robust"]
    lines += ["## Robustness (realistic car, built for the nominal car)\n", table(
        ["case", "km/h", *(_HEAD[m] for m in MEASURES), "limits"],
        [[x["case"], f"{x['speed_kmh']:g}", *(fmt(x["ratio"][m], 3) for m in MEASURES), _limits(x)] for x in rob])
        + "\n"]
    errors = sorted({e for x in card["scenarios"] for e in x["errors"]})
    if errors:
        lines += ["## Failed runs\n", *(f"- {e}" for e in errors), ""]
    if rank is not None:
        lines += ["## Ranking\n", table(["rank", "controller", "scenarios worse than passive", "score"],
                                        [[str(i + 1), f"**`{c}`**" if c == card["controller"] else f"`{c}`", str(m),
                                          fmt(sc, 3)] for i, (c, m, sc) in enumerate(_ranked(card, rank))]) + "\n"]
    v = card.get("versions") or {}
    lines.append("Made with " + ", ".join(f"{k} {v[k]}" for k in v) + ".\n")
    return "\n".join(lines)


def card_figure(card: dict, rank: dict | None, path: Path) -> str:
    """card.png: heave per ISO scenario (a panel per car), the events' peak ratio, the
    robustness cases, and the ranking; every ratio against the passive car's line at 1."""
    fig, axes = new_figure(2, 2, size=(11, 7.5))
    (a_iso, a_ev), (a_rob, a_rank) = axes
    sc = card["scenarios"]
    iso = [x for x in sc if x["group"] == "iso"]
    classes = sorted({x["road"] for x in iso})
    speeds = sorted({x["speed_kmh"] for x in iso})
    engines = _engines(card)
    series = [(e, v) for e in engines for v in speeds]
    w = 0.8 / max(len(series), 1)
    colors = {"mujoco-physical": ("#9ecae1", "#3182bd"), "mujoco-realistic": ("#fdae6b", "#e6550d")}
    for j, (e, v) in enumerate(series):
        ys = [next((x["ratio"]["heave"] for x in iso if x["engine"] == e and x["road"] == c and x["speed_kmh"] == v),
                   None) for c in classes]
        xs = np.arange(len(classes)) + (j - (len(series) - 1) / 2) * w
        a_iso.bar(xs, [np.nan if y is None else y for y in ys], w, label=f"{_CAR[e]}, {v:g} km/h",
                  color=colors[e][speeds.index(v) % 2])
    a_iso.set_xticks(np.arange(len(classes)), [c.removeprefix("iso:") for c in classes])
    a_iso.set_xlabel("ISO 8608 class")
    a_iso.set_ylabel("RMS heave acc. / passive")
    a_iso.set_title("ISO roads")
    a_iso.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)

    ev = [x for x in sc if x["group"] == "event"]
    labels = sorted({(x["road"].split(":")[0], x["speed_kmh"]) for x in ev})
    for j, e in enumerate(engines):
        ys = [next((x.get("peak_ratio") for x in ev if x["engine"] == e and x["road"].split(":")[0] == n
                    and x["speed_kmh"] == v), None) for n, v in labels]
        xs = np.arange(len(labels)) + (j - 0.5) * 0.4
        a_ev.bar(xs, [np.nan if y is None else y for y in ys], 0.4, color=colors[e][1], label=_CAR[e])
    peak = card["criteria"]["peak_ratio"]
    a_ev.axhline(peak, color="0.3", ls=":", lw=1, label=f"criterion {peak:g}")
    # Slanted: nine groups of "pothole 60 km/h" overlap side by side.
    a_ev.set_xticks(np.arange(len(labels)), [f"{n} {v:g} km/h" for n, v in labels], fontsize=7, rotation=40,
                    ha="right", rotation_mode="anchor")
    a_ev.set_ylabel("peak SMA / passive")
    a_ev.set_title("events")
    a_ev.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)

    rob = [x for x in sc if x["group"] == "robust"]
    ys = [x["ratio"]["heave"] for x in rob]
    a_rob.barh(np.arange(len(rob)), [np.nan if y is None else y for y in ys], color="#756bb1")
    a_rob.set_yticks(np.arange(len(rob)), [x["case"] for x in rob], fontsize=7)
    a_rob.invert_yaxis()
    a_rob.set_xlabel("RMS heave acc. / passive")
    a_rob.set_title("robustness (realistic car, iso:B)")

    for ax in (a_iso, a_ev):
        ax.axhline(1.0, color="k", lw=0.8)
    a_rob.axvline(1.0, color="k", lw=0.8)
    if rank is not None:
        rows = _ranked(card, rank)
        names = [r[0] for r in rows]
        vals = [np.nan if r[2] is None else r[2] for r in rows]
        cols = ["#e6550d" if c == card["controller"] else "#bdbdbd" for c in names]
        a_rank.barh(np.arange(len(rows)), vals, color=cols)
        a_rank.set_yticks(np.arange(len(rows)), [f"{c} ({m})" for c, m, _ in rows], fontsize=7)
        a_rank.invert_yaxis()
        a_rank.axvline(1.0, color="k", lw=0.8)
        a_rank.set_xlabel("score (geo. mean heave / passive)")
        a_rank.set_title("rank: (scenarios worse than passive), then score")
    else:
        a_rank.set_axis_off()
        a_rank.text(0.5, 0.5, "not ranked:\nno leaderboard for this card", ha="center", va="center")
    fig.suptitle(f"{card['controller']} on the {card['card']} card (Sim)")
    return save_png(fig, path)


def leaderboard_markdown(board: dict) -> str:
    """leaderboard.md: every built-in controller on each card, ranked."""
    lines = ["# Leaderboard\n",
             "Every built-in controller on the standard scorecard (`halfcar-mj score`), ranked by the scenarios in "
             "which it is worse than the passive car (a limit passive keeps, a failed run, an event criterion), then "
             "by its score, the geometric mean of RMS heave / passive over the ISO scenarios. Made by "
             "`halfcar-mj leaderboard`; docs/formats.md describes the card.\n"]
    for name, c in board["cards"].items():
        MEASURES = list(c["entries"][0]["summary"]["iso"])
        lines += [f"## Card `{name}` (fingerprint `{c['fingerprint']}`)\n", table(
            ["rank", "controller", "worse than passive", "score", "thesis car", "realistic car", "worst ISO heave",
             *(f"ISO {m}" for m in MEASURES if m != "heave"), "events passed", "robust worst", "failed runs"],
            [[str(i + 1), f"`{e['controller']}`", f"{e['summary']['misses']} / {e['summary']['scenarios']}",
              fmt(e["summary"]["score"], 3), fmt(e["summary"]["iso_by_car"].get("mujoco-physical"), 3),
              fmt(e["summary"]["iso_by_car"].get("mujoco-realistic"), 3), fmt(e["summary"]["iso_worst_heave"], 3),
              *(fmt(e["summary"]["iso"][m], 3) for m in MEASURES if m != "heave"),
              f"{e['summary']['events_passed']} / {e['summary']['events']}",
              fmt(e["summary"]["robust_worst_heave"], 3), str(e["summary"]["failed_runs"])]
             for i, e in enumerate(c["entries"])]) + "\n"]
    v = board.get("versions") or {}
    lines.append("Made with " + ", ".join(f"{k} {v[k]}" for k in v) + ".\n")
    return "\n".join(lines)
