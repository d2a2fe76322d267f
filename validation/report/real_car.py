"""The report's section on the realistic car: what a real car changes."""

from __future__ import annotations

from halfcar_mj.metrics import max_travel_of
from halfcar_mj.states import STATE_NAMES
from validation.report.common import REALISTIC, agg, fmt, mean, mean_sd, on_stop, table


def _paired(res, ca: str, ea: str, cb: str, eb: str, key: str = "rms_sma", road: str | None = None):
    """Mean of ``key`` on (ca, ea) and on (cb, eb), paired over the seeds both ran: (a, b, n, n_all) or None."""
    rd = road or res["roads"][0]

    def runs(c, e):
        return [x for x in res["runs"] if x["controller"] == c and x["engine"] == e and x["road"] == rd]

    ra = {x["seed"]: x[key] for x in runs(ca, ea) if x.get("ok")}
    rb = {x["seed"]: x[key] for x in runs(cb, eb) if x.get("ok")}
    n_all = max(len(runs(ca, ea)), len(runs(cb, eb)))
    common = sorted(set(ra) & set(rb))
    if not common:
        return None if not n_all else (None, None, 0, n_all)
    return (sum(ra[k] for k in common) / len(common), sum(rb[k] for k in common) / len(common), len(common), n_all)


def _delta_cell(pair) -> str:
    if pair is None:
        return "–"
    a, b, n, n_all = pair
    if a is None:
        return "diverged"
    note = f" [{n}/{n_all} seeds]" if n < n_all else ""
    return f"{b - a:+.4f} ({(b / a - 1) * 100:+.1f} %){note}"


def real_car_section(res) -> str:
    """What a real car changes: conclusions first, then the evidence."""
    real = res.get("realistic")
    if not real or not any(k.split("|")[1] == REALISTIC for k in res["aggregates"]):
        return ""
    rd = res["roads"][0]
    el_engines = real["element_engines"]
    ctrls = [c for c in real["element_controllers"] if agg(res, c, "mujoco-physical")]
    # Element effects: each element alone on the thesis car (stops: removing them).
    effects = []
    rows = []
    stop_zero = True  # whether every paired stops cell is exactly 0
    for c in ctrls:
        r = [f"`{c}`"]
        for element, eng in el_engines.items():
            pair = (_paired(res, c, eng, c, "mujoco-physical") if element == "stops"
                    else _paired(res, c, "mujoco-physical", c, eng))
            r.append(_delta_cell(pair))
            if pair and pair[0] is not None:
                effects.append(((pair[1] / pair[0] - 1) * 100, element, c, pair))
                stop_zero &= element != "stops" or pair[1] == pair[0]
        all_pair = _paired(res, c, "mujoco-physical", c, REALISTIC)
        r.append(_delta_cell(all_pair))
        rows.append(r)
    decomposition = table(["controller"] + [f"{e} (Sim)" for e in el_engines] + ["all: realistic car (Sim)"], rows)
    # Every controller: thesis car vs realistic car.
    t_rows, ratio = [], {}
    pas_t, pas_r = mean(res, "passive", "mujoco-physical"), mean(res, "passive", REALISTIC)
    for c in sorted({k.split("|")[0] for k in res["aggregates"] if k.split("|")[1] == REALISTIC
                     and not k.startswith("oracle:")}):
        mt, mr = mean(res, c, "mujoco-physical"), mean(res, c, REALISTIC)
        a = agg(res, c, REALISTIC)
        worst = None
        runs = [x for x in res["runs"] if x["controller"] == c and x["engine"] == REALISTIC and x["road"] == rd
                and x.get("ok")]
        if runs:
            worst = max(max_travel_of(x) for x in runs)
        if mr is not None and mt:
            ratio[c] = mr / mt
        t_rows.append([f"`{c}`", mean_sd(agg(res, c, "mujoco-physical")), mean_sd(a),
                       fmt(mr / mt, 3) if mr is not None and mt else "–",
                       fmt(mr / pas_r, 3) if mr is not None and pas_r else "–",
                       fmt(worst, 4), fmt(a["saturated_fraction"]["mean"], 3) if a and a["n_ok"] else "–"])
    per_ctrl = table(["controller", "thesis car: RMS SMA (Sim)", "realistic car: RMS SMA (Sim)", "realistic / thesis car",
                       "realistic / its passive", "worst run's max travel [m]", "saturated fraction"], t_rows)
    # Designs on the right plant.
    d = real.get("designs") or {}
    d_rows = []
    for name in ("lqr-realistic-lin", "lqr-realistic-eq29"):
        a = agg(res, name, REALISTIC)
        if a:
            d_rows.append([f"`{name}`", d.get("source", {}).get(name, ""), mean_sd(a),
                           fmt(a["max_susp_defl_rear"]["max"], 4) if a["n_ok"] else "–"])
    design_pair = _paired(res, "lqr-realistic-eq29", REALISTIC, "lqr-realistic-lin", REALISTIC)
    # Conclusions first.
    lines = ["## 11. What a real car changes\n"]
    if effects:
        top = sorted(effects, key=lambda e: -abs(e[0]))[:5]
        lines.append("**Conclusions (Sim).**\n")
        lines.append("- The five largest effects of a single element on RMS SMA (each element alone on the thesis "
                     "car; the stops: the thesis car with and without them): "
                     + "; ".join(f"{el} on `{c}` {v:+.1f} % ({p[0]:.4f} → {p[1]:.4f} m/s²)" for v, el, c, p in top) + ".")
    if ratio:
        worst_c = max(ratio, key=ratio.get)
        best_c = min(ratio, key=ratio.get)
        lines.append(f"- On the realistic car RMS SMA changes by a factor {ratio[best_c]:.2f} (`{best_c}`) to "
                     f"{ratio[worst_c]:.2f} (`{worst_c}`) against the thesis car; its passive car "
                     f"{'improves' if pas_r and pas_t and pas_r < pas_t else 'worsens'} "
                     f"({fmt(pas_t)} → {fmt(pas_r)} m/s²).")
        beaten = [c for c in ratio if c != "passive" and pas_r and mean(res, c, REALISTIC) is not None
                  and mean(res, c, REALISTIC) > pas_r]
        if beaten:
            lines.append(f"- Designs that are **worse than the passive car** on the realistic car: "
                         f"{', '.join(f'`{c}`' for c in sorted(beaten))}.")
    if design_pair and design_pair[0] is not None:
        a, b, _, _ = design_pair
        lines.append(f"- The realistic car's own MuJoCo linearisation differs from Eq 2.9 at rest by at most "
                     f"{fmt(d.get('max_abs_dA'))} in A (entry {d.get('dA_at')}: {_dA_entry(res)}) and "
                     f"{fmt(d.get('max_abs_dB'))} in B: stops and the motor envelope are not engaged at rest, the "
                     "kinked dampers linearise to their mean slope. An LQR with `lqr-ga`'s weights designed on it gives "
                     f"{fmt(b)} m/s² on the realistic car, the one designed on Eq 2.9 {fmt(a)} ({(b / a - 1) * 100:+.1f} %)"
                     + _right_plant_verdict(res, a, b) + ".")
    ev = [e for e in (res.get("events") or []) if e.get("ok")]
    if ev:
        worst = max(ev, key=lambda e: e["max_sma"])
        stops = [e for e in ev if e["engine"] != "linear-physical" and e["stop_time_s"] > 0]
        lines.append(f"- Events: the largest peak SMA is {worst['max_sma']:.2f} m/s² (`{worst['controller']}`, "
                     f"{worst['event']} at {worst['speed_kmh']:g} km/h, {worst['engine']}); {len(stops)} of "
                     f"{sum(1 for e in ev if e['engine'] != 'linear-physical')} MuJoCo event runs reach a stop.")
    lines.append("")
    lines.append(f"### Every controller on the realistic car\n\nRoad {rd}, {res['duration_s']:g} s, {res['seeds']} "
                 "seeds, mean ± sd (**Sim**). The realistic car: the thesis car's masses, geometry, springs and damping "
                 "levels with every element of `realistic` (docs/car.md); the controllers are the same designs, "
                 "their Kalman filter the thesis' model.\n\n" + per_ctrl + "\n")
    lines.append("### The gap decomposed on the realistic car\n\nChange in mean RMS of SMA [m/s²] (relative) when one "
                 "element of the realistic car is added to the thesis car (mujoco-physical), paired over seeds; "
                 "stops: the thesis car with its stops against the same car with them out of reach ("
                 + _stops_reached(res, ctrls, stop_zero) + "). Last column: all elements at once (**Sim**).\n\n"
                 + decomposition + "\n")
    if d_rows:
        lines.append("### Designs on the right plant\n\n" + table(["design", "plant", "realistic car: RMS SMA (Sim)",
                                                                    "worst run's max rear deflection [m] (Sim)"], d_rows) + "\n")
    lines.append(_sensor_table(res))
    lines.append(_events_table(res))
    return "\n".join(lines) + "\n"


def _dA_entry(res) -> str:
    """What the largest |ΔA| entry between the realistic car's linearisation and Eq 2.9 is.

    Named by its states; "tire damping" only for an unsprung velocity's own term of the size
    of the realistic tire's damping over the unsprung mass (the term Eq 2.9 lacks).
    """
    real = res.get("realistic") or {}
    d, prm = real.get("designs") or {}, real.get("params") or {}
    at = d.get("dA_at")
    if not at:
        return "–"
    i, j = at  # 1-based, as the report prints it
    label = f"∂ẋ{i}/∂x{j}, {STATE_NAMES[i - 1]} on {STATE_NAMES[j - 1]}"
    tire = prm.get("tire_damping", 0.0) / prm["unsprung_mass"] if prm.get("unsprung_mass") else 0.0
    if i == j and STATE_NAMES[i - 1].startswith("unsprung_vel") and tire and \
            abs(d.get("max_abs_dA", 0.0) - tire) <= 1e-3 * tire:
        return "tire damping"
    return label


def _right_plant_verdict(res, a: float, b: float) -> str:
    """How much of the realistic car's cost to ``lqr-ga`` designing on its own plant recovers.

    ``a``, ``b``: RMS SMA on the realistic car of the LQR designed on Eq 2.9 and on its own
    linearisation; the cost is ``a`` less ``lqr-ga`` on the thesis car.
    """
    t = mean(res, "lqr-ga", "mujoco-physical")
    if t is None or a - t <= 0:
        return ""
    share = (a - b) / (a - t)
    tail = (f", recovering {share * 100:.0f} % of the {a - t:.4f} m/s² the realistic car adds to `lqr-ga`'s "
            f"{fmt(t)} on the thesis car: ")
    if share < 0.1:
        return tail + ("what the thesis plant gives away is not in the plant linearised at rest but in the loop "
                       "(sensor filter, latency, motor lag, bias) that no plant linearisation holds")
    if share < 0.5:
        return tail + ("what the thesis plant gives away is mostly not in the plant linearised at rest but in the "
                       "loop (sensor filter, latency, motor lag, bias) that no plant linearisation holds")
    return tail + "most of what the thesis plant gives away is in the plant linearised at rest"


def _stops_reached(res, ctrls: list[str], zero: bool) -> str:
    """Whether the decomposition's controllers reach the stops on the thesis car, from the runs."""
    rd = res["roads"][0]
    runs = [x for x in res["runs"] if x["controller"] in ctrls and x["engine"] == "mujoco-physical" and x["road"] == rd]
    hit = [x for x in runs if on_stop(x)]
    if not hit:
        return "on this road they are never reached" + (": exactly 0" if zero else "")
    return f"on this road {len(hit)} of these {len(runs)} runs reach them"


def _sensor_table(res) -> str:
    rows_in = res.get("sensor_sensitivity") or []
    if not rows_in:
        return ""
    variants = list(dict.fromkeys(r["variant"] for r in rows_in))
    rows = []
    for c in dict.fromkeys(r["controller"] for r in rows_in):
        r = [f"`{c}`"]
        for v in variants:
            vals = [x["rms_sma"] for x in rows_in if x["controller"] == c and x["variant"] == v and x["ok"]]
            n = sum(1 for x in rows_in if x["controller"] == c and x["variant"] == v)
            r.append(f"{sum(vals) / len(vals):.4f}" + (f" ({len(vals)}/{n} ok)" if len(vals) < n else "")
                     if vals else "diverged")
        rows.append(r)
    return ("### How much sensor filtering and delay the designs tolerate\n\nMean RMS SMA [m/s²] on the thesis car "
            f"(mujoco-physical, road {res['roads'][0]}) with only an anti-aliasing filter (second-order Butterworth "
            "at the physics rate) and/or a latency added to Table 3.1's sensors (**Sim**). The realistic set has "
            "40 Hz + 1 ms.\n\n" + table(["controller"] + variants, rows) + "\n")


def _events_table(res) -> str:
    ev = res.get("events") or []
    if not ev:
        return ""
    engines = [e for e in ("linear-physical", "mujoco-physical", REALISTIC) if any(x["engine"] == e for x in ev)]
    parts = ["### Events: speed hump, pothole, cleat\n",
             "Seed 0; each road's obstacle 5 m ahead of the rear wheel, the run long enough for both wheels to pass it "
             "and the body to settle (**Sim**). Cells: peak |SMA| [m/s²] / peak total force [N] / time on the stops [s] "
             "/ time a wheel is off the road [s] (the linear engine has no stops and a bilateral tire: its stop time is "
             "the time it spends beyond the stops' clearances, its lift-off time the time its tire pulls).\n"]
    for name in dict.fromkeys(x["event"] for x in ev):
        rows = []
        keys = sorted({(x["speed_kmh"], x["controller"]) for x in ev if x["event"] == name})
        for v, c in keys:
            r = [f"{v:g}", f"`{c}`"]
            for e in engines:
                hit = [x for x in ev if x["event"] == name and x["speed_kmh"] == v and x["controller"] == c
                       and x["engine"] == e]
                if not hit:
                    r.append("–")
                elif not hit[0]["ok"]:
                    r.append("failed")
                else:
                    h = hit[0]
                    off = h["tension_time_s"] if e == "linear-physical" else h["liftoff_time_s"]
                    r.append(f"{h['max_sma']:.2f} / {h['max_force']:.0f} / {h['stop_time_s']:.2f} / {off:.2f}")
            rows.append(r)
        road = next(x["road"] for x in ev if x["event"] == name)
        parts.append(f"**{name}** (`{road}`)\n\n" + table(["km/h", "controller"] + engines, rows) + "\n")
    return "\n".join(parts)
