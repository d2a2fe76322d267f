"""The report's section on what holds on the real car: the deployable design against the
passive car on the realistic car, every road class, every event, and the loop's frontier."""

from __future__ import annotations

from halfcar_mj.limits import THESIS_LIMITS
from validation.report.common import REALISTIC, fmt, limits_met_every_run, table, words

#: Designs that use only the car's sensors and no oracle of the road (the filter's road
#: noise a number, no true state): the section's subject.
DEPLOYABLE = ("lqg-real", "rl-real")
#: The designs the section sets them beside (the best of the earlier ones on the realistic car).
EARLIER = ("lqg", "mpc-preview", "rl")
#: The targets the section is judged against (the issue that asked for it).
HEAVE_TARGET, FRONTIER_DISTANCE, PEAK_TARGET, STOP_MARGIN_S = 0.40, 1.15, 1.05, 0.01


def _runs(res, c, e, rd):
    return [x for x in res["runs"] if x["controller"] == c and x["engine"] == e and x["road"] == rd and x.get("ok")]


def _ratio(res, c, e, rd, key):
    a, p = _runs(res, c, e, rd), _runs(res, "passive", e, rd)
    if not a or not p:
        return None
    return (sum(x[key] for x in a) / len(a)) / (sum(x[key] for x in p) / len(p))


def _main_rows(res, rd):
    rows, out = [], {}
    for c in (*DEPLOYABLE, *EARLIER):
        if not _runs(res, c, REALISTIC, rd):
            continue
        met, worst = limits_met_every_run(res, c, REALISTIC, rd)
        r = {k: _ratio(res, c, REALISTIC, rd, k) for k in ("rms_sma", "rms_sma_lt4hz", "rms_pitch_acc",
                                                             "rms_acc_driver_seat_wk", "vdv_driver_seat")}
        out[c] = dict(r, met=met, worst=worst)
        rows.append([f"`{c}`" + (" (deployable)" if c in DEPLOYABLE else ""), *(fmt(r[k], 3) for k in r),
                     fmt(None if worst is None else worst / THESIS_LIMITS.travel_m, 3), "yes" if met else "**no**"])
    head = ["controller", "RMS heave / passive", "below 4 Hz / passive", "RMS pitch acc. / passive",
            "seat W_k / passive", "seat VDV / passive", "worst travel / 0.05 m", "every limit in every run"]
    return table(head, rows), out


def _class_rows(res, c):
    """Per class of the amplitude sweep, on each MuJoCo car: c's mean RMS SMA and worst travel
    over passive's, and whether its worst travel is within passive's and within the limit."""
    sweep = res.get("sweep") or []
    engines = [e for e in ("mujoco-physical", REALISTIC) if any(f"rms_sma_{e}" in x for x in sweep)]
    rows, cells = [], {}
    for cls in sorted({x["road_class"] for x in sweep}):
        row = [cls]
        for e in engines:
            mine = [x for x in sweep if x["controller"] == c and x["road_class"] == cls and x.get(f"rms_sma_{e}")]
            pas = [x for x in sweep if x["controller"] == "passive" and x["road_class"] == cls and x.get(f"rms_sma_{e}")]
            if not mine or not pas:
                row += ["–", "–"]
                continue
            h = (sum(x[f"rms_sma_{e}"] for x in mine) / len(mine)) / (sum(x[f"rms_sma_{e}"] for x in pas) / len(pas))
            tr, tp = max(x[f"max_travel_{e}"] for x in mine), max(x[f"max_travel_{e}"] for x in pas)
            cells[(cls, e)] = (h, tr, tp)
            row += [fmt(h, 3), f"{fmt(tr, 3)} / {fmt(tp, 3)}"]
        rows.append(row)
    head = ["class"] + [h for e in engines for h in (f"{e}: RMS SMA / passive", f"{e}: worst travel [m], own / passive")]
    return table(head, rows), cells, engines


def _frontier_line(loop: dict, measured: float, frontier: float) -> str:
    """The loop's frontier on the filter's road and on the road the car drives, and the
    design's distance to it."""
    text = (f"- **The loop's frontier** (the best LQG design of the loop's own plant, the filter in the loop, "
            f"at pitch ≤ 0.95 × passive and 3σ rear travel ≤ 0.045 m). On the design's filter's road (each "
            f"wheel's road velocity white, the wheelbase correlation left out): {fmt(frontier, 3)} × passive, "
            f"which the car beats ({fmt(measured / frontier, 3)} ×), since its road is not that one.")
    wb = loop.get("frontier_wheelbase") or []
    if not wb:
        return text
    last = wb[-1]
    orders = words([f"{fmt(x['heave'], 3)} at Padé order {x['pade_order']}" for x in wb])
    d = measured / last["heave"]
    return (text + f" On the road the car drives (the rear wheel's road the front's a wheelbase later, the delay "
            f"as Padé sections whose states the filter estimates from the readings, so the gain feeds the road "
            f"ahead of the rear wheel forward): {orders} × passive on that road. The car measures {fmt(d, 3)} × "
            f"the last (target ≤ {FRONTIER_DISTANCE:g} ×: {'met' if d <= FRONTIER_DISTANCE else '**not met**'}). "
            f"The heave target of {HEAVE_TARGET:g} × lies "
            + ("above this frontier: no bound puts it out of reach of the linearised loop; `lqg-real`, designed on "
               "the filter's road, does not reach it." if last["heave"] < HEAVE_TARGET else
               "below this frontier: out of reach of the best LQG design of the linearised loop.")
            + " (An achievable value: the optimum over every controller of the linear loop is at most this.)")


def _sweep_seeds(res) -> int:
    return len({x["seed"] for x in res.get("sweep") or []})


def _event_rows(res, c):
    ev = [x for x in (res.get("events") or []) if x.get("ok") and x["engine"] == REALISTIC]
    rows, cells = [], {}
    for (name, v) in sorted({(x["event"], x["speed_kmh"]) for x in ev}, key=lambda k: (k[0], k[1])):
        mine = [x for x in ev if x["controller"] == c and x["event"] == name and x["speed_kmh"] == v]
        pas = [x for x in ev if x["controller"] == "passive" and x["event"] == name and x["speed_kmh"] == v]
        if not mine or not pas:
            continue
        m, p = mine[0], pas[0]
        peak = m["max_sma"] / p["max_sma"]
        cells[(name, v)] = (peak, m["stop_time_s"], p["stop_time_s"])
        rows.append([name, f"{v:g}", fmt(peak, 3), fmt(m["stop_time_s"], 3), fmt(p["stop_time_s"], 3),
                     "yes" if peak <= PEAK_TARGET and m["stop_time_s"] <= p["stop_time_s"] + STOP_MARGIN_S else "**no**"])
    head = ["event", "km/h", "peak SMA / passive", "time on a stop [s]", "passive's [s]",
            f"peak ≤ {PEAK_TARGET:g} × passive and stop time ≤ passive's + {STOP_MARGIN_S:g} s"]
    return table(head, rows), cells


ROBUST_TARGET = 0.6
#: How the design reads the road's roughness (its design file's ``roughness_estimate``).
_ROUGHNESS_WORDS = {
    "nis": "The roughness is the mean NIS of the filter's innovations, which cannot tell a rough road from noisy "
           "sensors: twice the sensor noise reads as a rougher road and hands the car to the stiff design.",
    "covariance": "The roughness is the road's intensity over the design road's, estimated by covariance matching "
                  "(Mehra 1970) of the innovations of the gyro and the body accelerometer at lags 0 and 1, with the "
                  "sensors' noise as a second unknown: under the design model a rougher road correlates successive "
                  "innovations and noisier sensors anti-correlate them, so the two are estimated apart (the "
                  "robustness row of twice the sensor noise below).",
}


def _robust(res):
    """Per controller of the robustness table: per case its mean RMS SMA over the perturbed
    passive car's, and the runs that failed."""
    rows = res.get("robustness") or []
    cases = list(dict.fromkeys(x["case"] for x in rows))
    out = {}
    for c in dict.fromkeys(x["controller"] for x in rows if x["controller"] != "passive"):
        per, failed = {}, 0
        for case in cases:
            mine = [x for x in rows if x["controller"] == c and x["case"] == case]
            pas = [x for x in rows if x["controller"] == "passive" and x["case"] == case and x["ok"]]
            failed += sum(1 for x in mine if not x["ok"])
            ok = [x for x in mine if x["ok"]]
            if ok and pas and len(ok) == len(mine):
                per[case] = tuple((sum(x[k] for x in ok) / len(ok)) / (sum(x[k] for x in pas) / len(pas))
                                  for k in ("rms_sma", "rms_pitch_acc")) + (max(x["max_travel"] for x in ok),)
        out[c] = (per, failed, len([x for x in rows if x["controller"] == c]))
    return cases, out


def _robust_table(res) -> tuple[str, dict]:
    cases, by = _robust(res)
    if not by:
        return "", {}
    head = ["case"] + [f"`{c}`{' (deployable)' if c in DEPLOYABLE else ''}: RMS SMA / passive, pitch / passive"
                       for c in by]
    rows = [[case] + [(f"{fmt(by[c][0][case][0], 3)}, {fmt(by[c][0][case][1], 3)}" if case in by[c][0] else "failed")
                      for c in by] for case in cases]
    summary = {}
    worst_row, mean_row = ["**worst case**"], ["**mean**"]
    for c, (per, failed, n) in by.items():
        h = [v[0] for v in per.values()]
        summary[c] = (max(h) if h else None, sum(h) / len(h) if h else None, failed, n,
                      max(per, key=lambda k: per[k][0]) if per else None)
        worst_row.append(f"{fmt(summary[c][0], 3)} ({summary[c][4]})" + (f"; {failed} of {n} runs failed" if failed else ""))
        mean_row.append(fmt(summary[c][1], 3))
    return table(head, rows + [worst_row, mean_row]), summary


def holds_summary(res) -> str | None:
    """The summary's line of this section (None without the loop-aware design's runs)."""
    loop = res.get("loop")
    rd = res["roads"][0]
    if not loop or not _runs(res, loop["design"], REALISTIC, rd):
        return None
    c = loop["design"]
    _, by = _main_rows(res, rd)
    _, cells, _ = _class_rows(res, c)
    me = by[c]
    n = sum(1 for (cls, e) in cells if e == REALISTIC)
    better = sum(1 for (cls, e), (h, _, _) in cells.items() if e == REALISTIC and h <= 1.0)
    earlier = [x for x in EARLIER if x in by and by[x]["rms_sma"] is not None]
    best = min(earlier, key=lambda x: by[x]["rms_sma"], default=None)
    return (f"- **What holds on the real car:** `{c}`, LQG on the loop's own plant (motor lag, sensor filter, "
            f"latency, bias) with the road's roughness estimated from its readings, is at "
            f"{fmt(me['rms_sma'], 3)} × passive RMS heave on the realistic car ({rd}) with every limit "
            f"{'met' if me['met'] else '**missed**'} in every run"
            + (f" (the best earlier design, `{best}`: {fmt(by[best]['rms_sma'], 3)} ×, limits "
               f"{'met' if by[best]['met'] else 'missed'})" if best else "")
            + f", and no worse than passive's RMS SMA on {better} of {n} ISO classes. Section 15.")


def holds_section(res) -> str:
    """What holds on the real car: conclusions first, then the evidence."""
    loop = res.get("loop")
    rd = res["roads"][0]
    if not loop or not _runs(res, loop["design"], REALISTIC, rd):
        return ""
    c = loop["design"]
    main, by = _main_rows(res, rd)
    classes, cells, engines = _class_rows(res, c)
    events, ev_cells = _event_rows(res, c)
    me = by[c]
    frontier = loop["frontier_heave"]
    best_earlier = min((x for x in EARLIER if x in by and by[x]["rms_sma"] is not None), key=lambda x: by[x]["rms_sma"],
                       default=None)
    lines = ["## 15. What holds on the real car (Sim)\n"]
    concl = [f"- **`{c}` on the realistic car** ({rd}, {res['seeds']} seeds × {res['duration_s']:g} s): RMS heave "
             f"{fmt(me['rms_sma'], 3)} × passive, below 4 Hz {fmt(me['rms_sma_lt4hz'], 3)} ×, RMS pitch acceleration "
             f"{fmt(me['rms_pitch_acc'], 3)} ×, worst travel {fmt(me['worst'], 4)} m: every limit in every run "
             f"{'met' if me['met'] else '**missed**'}."
             + (f" The best earlier design there, `{best_earlier}`, is at {fmt(by[best_earlier]['rms_sma'], 3)} × with "
                f"its limits {'met' if by[best_earlier]['met'] else 'missed'}." if best_earlier else "")
             + f" Target ≤ {HEAVE_TARGET:g} ×: {'met' if me['rms_sma'] <= HEAVE_TARGET and me['met'] else '**not met**'}."]
    concl.append(_frontier_line(loop, me["rms_sma"], frontier))
    for e in engines:
        worse = [cls for (cls, ee), (h, tr, tp) in sorted(cells.items()) if ee == e and h > 1.0]
        travel_worse = [cls for (cls, ee), (h, tr, tp) in sorted(cells.items()) if ee == e and tr > tp]
        over = [cls for (cls, ee), (h, tr, tp) in sorted(cells.items()) if ee == e and tr > THESIS_LIMITS.travel_m]
        pas_over = [cls for (cls, ee), (h, tr, tp) in sorted(cells.items()) if ee == e and tp > THESIS_LIMITS.travel_m]
        concl.append(f"- **Every class on {e}**: RMS SMA ≤ passive's on "
                     f"{sum(1 for (cls, ee) in cells if ee == e) - len(worse)} of "
                     f"{sum(1 for (cls, ee) in cells if ee == e)} classes"
                     + (f" (above it on {words(worse)})" if worse else "")
                     + f"; worst travel above passive's on {words(travel_worse) or 'none'}; beyond the 0.05 m limit "
                       f"on {words(over) or 'none'} (passive itself on {words(pas_over) or 'none'}).")
    if ev_cells:
        bad = [f"{n} at {v:g} km/h ({fmt(p, 2)} ×)" for (n, v), (p, s, sp) in sorted(ev_cells.items())
               if not (p <= PEAK_TARGET and s <= sp + STOP_MARGIN_S)]
        concl.append(f"- **Events on {REALISTIC}**: {len(ev_cells) - len(bad)} of {len(ev_cells)} meet peak SMA ≤ "
                     f"{PEAK_TARGET:g} × passive's with no more time on a stop"
                     + (f"; missed: {words(bad)}." if bad else "."))
    robust, rsum = _robust_table(res)
    if c in rsum:
        w, m, failed, n, case = rsum[c]
        concl.append(f"- **Robustness** (the realistic car with its masses, springs, dampers and tires perturbed, "
                     f"20 and 100 km/h, 5 ms of latency, twice the sensor noise; `{c}` built for the nominal car): "
                     f"worst case {fmt(w, 3)} × the perturbed passive car's RMS heave ({case}), mean {fmt(m, 3)} ×, "
                     f"{failed} of {n} runs failed (target: worst ≤ {ROBUST_TARGET:g} ×, nothing unstable: "
                     f"{'met' if w is not None and w <= ROBUST_TARGET and not failed else '**not met**'}).")
    lines.append("\n".join(concl) + "\n")
    lines.append(f"`{c}` is LQG on the loop's design plant (`linear_design.loop_plant`: the 8 states, the motor's "
                 f"lag, the sensors' 40 Hz filter and 1 ms latency, the bias of each sensor: {loop['loop']['states']} "
                 "states), its filter's road noise the design road's (a number: no oracle). A stiff design for the "
                 f"next class ({loop['rough_class']}, 3σ rear travel ≤ 0.03 m) takes over as the road's roughness "
                 "(the filter's innovations) approaches that class or as the estimated rear travel nears the stops, "
                 "and the passive car's law (the motor emulating the passive rear damper) on roads rougher than both "
                 f"(`linear_design.loop_lqg`). {_ROUGHNESS_WORDS[loop.get('roughness_estimate', 'nis')]}\n")
    lines.append(f"The realistic car, {rd}:\n\n" + main + "\n")
    lines.append(f"`{c}` over the ISO classes (the amplitude sweep's runs, {_sweep_seeds(res)} seeds each):\n\n"
                 + classes + "\n")
    if ev_cells:
        lines.append(f"`{c}` over the events on the realistic car:\n\n" + events + "\n")
    rl = loop.get("rl_real")
    if rl:
        lines.append(f"`rl-real` is a policy trained for the realistic car with domain randomisation "
                     f"(`halfcar_gym.randomization`: masses × {words([f'{x:g}' for x in rl['randomization']['mass_scales']])}, "
                     f"{words([f'{x:g}' for x in rl['randomization']['speeds_kmh']])} km/h, ISO classes A–F and the "
                     f"events): {rl['algorithm']}, {rl['timesteps']} steps in {rl['wall_s']:g} s with {rl['n_envs']} "
                     f"environments on a 2-core machine, the policy of step {rl['kept_step']} kept "
                     "(`figures/rl_real_learning_curve.png`). Its observation is the nominal car's 8-state Kalman "
                     "estimate; it is in the tables beside the designed controllers.\n")
    if robust:
        lines.append("The robustness set (each controller built for the nominal realistic car and Table 3.1's sensors; "
                     f"each case's passive car is the perturbed one; deployable: {words([f'`{x}`' for x in DEPLOYABLE])}; "
                     "`lqg` and `mpc-preview` filter with the run's road, `rl` was trained on the thesis car):\n\n"
                     + robust + "\n")
    return "\n".join(lines) + "\n"
