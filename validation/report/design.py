"""The report's sections on the design space: the LQ frontier, the comfort trade-off and the learned policy."""

from __future__ import annotations

from validation import realcar
from validation.report.common import CAR, REALISTIC, agg, fmt, limits_met_every_run, mean, table, words


def frontier_section(res) -> str:
    fr = res.get("frontier")
    if not fr:
        return ""
    pas = fr["passive"]
    lines = ["## 12. What comfort costs: the LQ frontier\n",
             "A **bound for linear time-invariant full-state feedback** under stated assumptions, not for every "
             f"controller: the Eq 2.9 plant (physical coupling), full state known, ISO {fr['road_class']} at "
             f"{fr['speed_kmh']:g} km/h with the displacement PSD G_d(n0)(n/n0)⁻² at every wavenumber (white road "
             f"velocity), the rear wheel on the same road a wheelbase later (the delay as {fr['pade_order']//2} cascaded "
             f"second-order Padé sections, order {fr['pade_order']}), the force limit as {fr['sigma_force']:g}σ of the "
             "force = 2·2150 N. Every value is exact (Riccati and Lyapunov equations; `linear_design/frontier.py`), "
             "as a ratio over the passive car on the same road (passive RMS: heave "
             f"{fmt(pas['heave'])} m/s², pitch {fmt(pas['pitch'])} rad/s², rear travel {fmt(pas['travel_rear'], 5)} m, "
             f"rear tire load {fmt(pas['tire_rear'])} of static) (**Sim**). *Preview*: the gain also uses the road "
             "between the wheels, known from the front wheel's passage.\n"]
    head = ["rear travel ≤", "heave (no preview)", "pitch", "travel", "tire load", "heave (preview)", "pitch", "travel",
            "tire load"]
    rows = []
    for t in (1.0, 2.0, 3.0):
        r = [f"{t:g} × passive"]
        for preview in (False, True):
            hit = next((x for x in fr["table"] if x["preview"] == preview and x["travel_max"] == t), None)
            r += [fmt(v, 3) for v in hit["ratio"]] if hit and hit["ratio"] else ["infeasible"] + ["–"] * 3
        rows.append(r)
    lines.append("### The frontier's heave at pitch ≤ passive\n\n" + table(head, rows) + "\n")
    rows = []
    for c in fr["thesis_claims"]:
        lp, lt = c["least_pitch"], c["least_travel"]
        rows.append([f"{c['heave_ratio']:g}", "yes" if c["preview"] else "no",
                     f"{fmt(lp[1], 2)} (travel {fmt(lp[2], 2)})" if lp else "unreachable",
                     f"{fmt(lt[2], 2)} (pitch {fmt(lt[1], 2)})" if lt else "unreachable"])
    claimed = [f"{h:g}" for h in sorted({c["heave_ratio"] for c in fr["thesis_claims"]})]
    lines.append("### What the thesis' heave ratios cost\n\nThe thesis' best ratios over passive ("
                 + (words(claimed) if claimed else "none") + "; **Paper**) on the frontier: the least pitch (× passive) any LQ design with that heave ratio or "
                 "better has, and the least rear travel (**Sim**).\n\n"
                 + table(["heave ratio", "preview", "least pitch (its travel)", "least travel (its pitch)"], rows) + "\n")
    placed = fr.get("placed") or []
    if placed:
        rows = []
        for c in placed:
            best = c.get("frontier_heave")
            rows.append([f"`{c['controller']}`", c["engine"], fmt(c["heave"], 3), fmt(c["pitch"], 3), fmt(c["travel"], 3),
                         fmt(c["tire"], 3), fmt(best, 3) if best is not None else "–"])
        lines.append("### Every controller on the frontier\n\nRatios over the passive runs on the same engine and road "
                     f"({res['roads'][0]}, mean over seeds; **Sim**); last column: the frontier's heave at no more "
                     "pitch and rear travel than the controller's (no preview; the grid's best feasible design refined "
                     "by Nelder–Mead), i.e. how far the controller is from what its pitch and travel could buy; – : no "
                     "LQ design on the search reaches so little pitch and travel together. Figure `figures/lq_frontier.png`.\n\n"
                     + table(["controller", "engine", "heave", "pitch", "rear travel", "rear tire load",
                               "frontier heave at ≤ its pitch and travel"], rows) + "\n")
    return "\n".join(lines) + "\n"


def comfort_section(res) -> str:
    """The whole comfort trade-off of every controller, the filters, and the target table."""
    rd = res["roads"][0]
    e = "mujoco-physical"
    base = agg(res, "passive", e)
    if not base or not base["n_ok"]:
        return ""
    keys = [("rms_sma", "heave"), ("rms_pitch_acc", "pitch acc."), ("rms_acc_driver_seat_wk", "driver seat W_k"),
            ("vibration_total_value", "VTV"), ("vdv_driver_seat", "VDV"), ("rms_acc_front_body", "front body"),
            ("rms_tire_load_ratio_front", "tire load f"), ("rms_tire_load_ratio_rear", "tire load r")]
    rows = []
    names = sorted({k.split("|")[0] for k in res["aggregates"] if k.split("|")[1] == e and k.split("|")[2] == rd})
    for c in names:
        a = agg(res, c, e)
        if not a or not a["n_ok"]:
            rows.append([f"`{c}`"] + ["diverged"] + ["–"] * (len(keys) + 1))
            continue
        r = [f"`{c}`"] + [fmt(a[k]["mean"] / base[k]["mean"], 3) if base[k]["mean"] else "–" for k, _ in keys]
        r += [fmt(a["travel_used"]["max"], 3), f"{a['mean_actuator_power']['mean']:.0f}"]
        rows.append(r)
    parts = ["## 13. The whole comfort trade-off\n",
             f"Every controller on {e}, road {rd}, {res['duration_s']:g} s, {res['seeds']} seeds: each metric's mean over "
             "the passive car's (**Sim**); travel used: the worst run's largest deflection or wheel travel over the "
             "0.05 m limit; power: mean of force × rear strut rate [W] (negative: the motors absorb energy). Seats at "
             f"{CAR.driver_seat_x:+g} m and {CAR.rear_seat_x:+g} m from the CG; VTV with the seated factors (z 1.0, "
             "pitch 0.40 m/rad); VDV of the W_k weighted driver's seat.\n\n"
             + table(["controller"] + [lab for _, lab in keys] + ["travel used (worst)", "mean power [W]"], rows) + "\n"]
    # Filters: thesis' q against the road-matched one, and true states.
    rows = []
    for c in names:
        if c.startswith(("matched:", "oracle:")) or c == "passive":
            continue
        m, mm, mo = mean(res, c, e), mean(res, f"matched:{c}", e), mean(res, f"oracle:{c}", e)
        mr = mean(res, c, realcar.RIDE_HEIGHT_ENGINE)
        if mm is None and mo is None and mr is None:
            continue
        p0 = base["rms_sma"]["mean"]
        rows.append([f"`{c}`", fmt(m / p0, 3) if m else "diverged", fmt(mm / p0, 3) if mm else "–",
                     fmt(mr / p0, 3) if mr else "–", fmt(mo / p0, 3) if mo else "–",
                     f"{(m - mm) / (m - mo) * 100:.0f} %" if m and mm and mo and abs(m - mo) > 1e-9 else "–"])
    if rows:
        parts.append("### The estimator's share\n\nRMS heave over passive on " + e + " with the thesis' Kalman filter "
                     "(q = 0.076), with the filter whose process noise matches the road class and speed "
                     "(`matched:`), with the controller's own filter given the ride-height sensor preset (a front hub "
                     "accelerometer and both suspension deflections, σ 0.5 mm, besides Table 3.1's three; "
                     "`--sensors ride_height`), and with true states (`oracle:`; state-feedback designs only). Last "
                     "column: the share of the estimator's cost (thesis filter − true states) the matched filter "
                     "recovers (**Sim**). `lqg` and `mpc-preview` use the matched filter by design.\n\n"
                     + table(["controller", "thesis filter", "matched filter", "ride-height sensors", "true states",
                               "recovered"], rows)
                     + "\n")
    # The target.
    fr = res.get("frontier") or {}
    p_heave, p_pitch = base["rms_sma"]["mean"], base["rms_pitch_acc"]["mean"]
    p_seat = base["rms_acc_driver_seat_wk"]["mean"]
    cands = []
    for c in names:
        a = agg(res, c, e)
        if c == "passive" or not a or not a["n_ok"]:
            continue
        ok, worst = limits_met_every_run(res, c, e, rd)
        pitch_ok = a["rms_pitch_acc"]["mean"] <= p_pitch
        cands.append((c, a["rms_sma"]["mean"] / p_heave, a["rms_acc_driver_seat_wk"]["mean"] / p_seat, ok, pitch_ok,
                      worst))
    good = [x for x in cands if x[3] and x[4]]
    tgt = {t["preview"]: t for t in fr.get("target", [])}
    rows = []
    for label, idx, key in (("RMS heave", 1, "heave_ratio"), ("driver seat W_k", 2, "seat_wk_ratio")):
        best = min(good, key=lambda x: x[idx]) if good else None
        rows.append([label, f"`{best[0]}` {best[idx]:.3f}" if best else "no design meets every condition",
                     fmt((tgt.get(False) or {}).get(key), 3), fmt((tgt.get(True) or {}).get(key), 3),
                     "0.38" if idx == 1 else "–",
                     ("**met**" if best[idx] <= 0.38 else "missed") if best and idx == 1 else "–"])
    near = sorted([x for x in cands if not (x[3] and x[4])], key=lambda x: x[1])[:5]
    parts.append("### The target: every limit in every run, pitch no worse than passive\n\n"
                 f"On {e}, road {rd}, {res['seeds']} seeds × {res['duration_s']:g} s, Table 3.1 sensors with the filter "
                 "each design uses: the best design whose every run meets every limit (travel and deflections ≤ 0.05 m, "
                 "pitch rate ≤ 0.2 rad/s, ≤ 2150 N per motor) and whose mean RMS pitch acceleration is no worse than "
                 "passive (**Sim**), beside the LQ frontier's value for the same constraints (pitch ≤ passive, 3σ of "
                 "the rear travel at 0.05 m, 3σ force at the motors' limit; full state, no noise: what no estimator "
                 "can beat; the W_k column is the frontier of the W_k weighted seat itself).\n\n"
                 + table(["measure", "best design (ratio to passive)", "frontier, no preview", "frontier, preview",
                           "target", "target met"], rows) + "\n")
    if near:
        parts.append("Closest designs that miss a condition: " + "; ".join(
            f"`{c}` heave {h:.3f} ({'limits met' if ok else f'a limit missed, worst travel {fmt(w, 4)} m'}, "
            f"pitch {'≤' if pk else '>'} passive)" for c, h, _, ok, pk, w in near) + ".\n")
    return "\n".join(parts) + "\n"


#: The controllers the learned policy is compared with, beside passive.
RL_PEERS = ("lqr-ga", "lqg", "mpc-preview", "hinf-switch", "skyhook")


def rl_section(res) -> str:
    """The learned policy beside the designed controllers: trained roads, unseen roads, events."""
    info = res.get("rl")
    if not info or not agg(res, "rl", "mujoco-physical"):
        return ""
    tr = info.get("trained") or {}
    ctrls = ["rl", *[c for c in RL_PEERS if agg(res, c, "mujoco-physical")]]
    keys = [("rms_sma", "heave"), ("rms_acc_driver_seat_wk", "seat W_k"), ("rms_pitch_acc", "pitch acc."),
            ("rms_tire_load_ratio_rear", "tire load r")]
    trained_roads = tr.get("roads", [])
    lines = ["## 14. A learned policy beside the designed controllers\n",
             f"`rl` is a {tr.get('algorithm', 'reinforcement-learning')} policy trained on `HalfCarSuspension-v0` "
             f"(`import halfcar_gym`): the MuJoCo thesis car (`{tr.get('params', 'thesis_code')}`), Table 3.1's noisy "
             f"sensors through the same Kalman filter as the estimating controllers (its observation: "
             f"`{info.get('observation')}`), {tr.get('episode_s', 10):g} s episodes on "
             f"{' and '.join(f'`{r}`' for r in trained_roads) or 'its roads'} with a new seed each, "
             f"{tr.get('timesteps', 0):,} steps in {tr.get('wall_s', 0) / 60:.0f} min on this 2-core machine. "
             "Its reward is minus a comfort cost made of the study's metrics (heave, pitch acceleration, strut travel, "
             "dynamic tire load, a steep price beyond the 0.05 m travel limit; `halfcar_gym.reward`). The exported "
             "network runs with numpy as the controller `rl` on both engines, so every table of this report has it; "
             "below, the comparison in one place (**Sim**).\n"]
    if (res.get("figures") or {}).get("rl_learning_curve"):
        lines.append(f"Learning curve: `figures/{res['figures']['rl_learning_curve']}`.\n")
    rows = []
    for e in ("mujoco-physical", REALISTIC):
        for road in res["roads"]:
            base = agg(res, "passive", e, road)
            if not base or not base["n_ok"]:
                continue
            seen = "trained class" if road in trained_roads else "unseen class"
            for c in ctrls:
                a = agg(res, c, e, road)
                if not a or not a["n_ok"]:
                    rows.append([e, f"`{road}` ({seen})", f"`{c}`"] + ["diverged"] * (len(keys) + 1))
                    continue
                ok, worst = limits_met_every_run(res, c, e, road)
                rows.append([e, f"`{road}` ({seen})", f"`{c}`"]
                            + [fmt(a[k]["mean"] / base[k]["mean"], 3) if base[k]["mean"] else "–" for k, _ in keys]
                            + [fmt(a["travel_used"]["max"], 3), "yes" if ok else "no"])
    lines.append("### On the study's roads, thesis car and realistic car\n\n"
                 f"{res['seeds']} seeds × {res['duration_s']:g} s; each metric's mean over the passive car's on the "
                 "same engine and road; travel used: the worst run's over the 0.05 m limit; limits: every run within "
                 "every limit of Section 7.2. The realistic car (motor lag and force envelope, stops, dampers, imperfect "
                 "sensors) is a car the policy never saw.\n\n"
                 + table(["engine", "road", "controller"] + [lab for _, lab in keys] + ["travel used", "limits met"],
                          rows) + "\n")
    # The amplitude sweep: classes it never saw.
    sw = [x for x in res.get("sweep") or [] if x["controller"] in ("passive", *ctrls)]
    classes = sorted({x["road_class"] for x in sw})
    if sw and any(x["controller"] == "rl" for x in sw):
        rows = []
        for e in ("mujoco-physical", REALISTIC):
            for c in ctrls:
                r = [e, f"`{c}`"]
                for k in classes:
                    mine = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == c and x["road_class"] == k]
                    pas = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == "passive" and x["road_class"] == k]
                    mine, pas = [v for v in mine if v is not None], [v for v in pas if v is not None]
                    r.append(fmt(sum(mine) / sum(pas), 3) if mine and pas and len(mine) == len(pas) else "–")
                rows.append(r)
        lines.append("### Every road class\n\nRMS heave over passive per ISO 8608 class (the amplitude sweep's runs; "
                     f"trained on {', '.join(trained_roads)}; **Sim**; – where a run failed).\n\n"
                     + table(["engine", "controller"] + [f"class {k}" for k in classes], rows) + "\n")
    ev = [x for x in res.get("events") or [] if x["controller"] in ("passive", *ctrls) and x["engine"] == "mujoco-physical"]
    if any(x["controller"] == "rl" for x in ev):
        rows = []
        for name in dict.fromkeys(x["event"] for x in ev):
            for v in sorted({x["speed_kmh"] for x in ev if x["event"] == name}):
                r = [name, f"{v:g}"]
                for c in ("passive", *ctrls):
                    hit = [x for x in ev if x["event"] == name and x["speed_kmh"] == v and x["controller"] == c]
                    r.append("–" if not hit else ("failed" if not hit[0]["ok"] else
                                                  f"{hit[0]['max_sma']:.2f} / {hit[0]['max_travel']:.3f}"))
                rows.append(r)
        lines.append("### Short obstacles it never saw\n\nOn mujoco-physical, seed 0: peak |SMA| [m/s²] / peak travel "
                     "[m] (**Sim**).\n\n" + table(["event", "km/h", *[f"`{c}`" for c in ("passive", *ctrls)]], rows)
                     + "\n")
    return "\n".join(lines) + "\n"
