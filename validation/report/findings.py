"""The report's findings: what each concludes, from the numbers it states."""

from __future__ import annotations

from halfcar_mj.limits import THESIS_LIMITS
from linear_design import thesis
from validation.report.common import (CAR, COUPLING_TERM, KALMAN_TOL, MAIN_ENGINES, NRMSE_LIMIT, POLE_TOL, T72_ROWS,
                                      VX_MATCH_TOL, WEIGHTING, appendix_f_road_class, first_departures, fmt,
                                      gain_groups, mean, road_gd0, stability, vx_verdict, words)


def _finding_eq29(res) -> str:
    """Finding 1: Eq 2.9's sign of b in row 4, and whether the passive poles need the V_x term."""
    pas = {p["name"]: p for p in res["poles"]}["passive"]
    match, printed_stable = pas["max_dev"] < POLE_TOL, pas["printed_eq_2_9_stable"]
    printed = (f"with Eq 2.9's printed +b the passive plant is {stability(pas['printed_eq_2_9_max_re'])} (max Re "
               f"{fmt(pas['printed_eq_2_9_max_re'])} 1/s, **Sim**)")
    if match and not printed_stable:
        head, verdict = "Eq 2.9 has a sign typo in row 4 (+b where Appendix F has −b).", \
            ": the printed equation has a sign typo."
    elif match:
        head, verdict = "Appendix F's −b in row 4 of Eq 2.9 reproduces Table 7.3.", \
            ": stability alone does not tell which sign is the typo."
    else:
        head, verdict = "Appendix F's −b in row 4 of Eq 2.9 does not reproduce Table 7.3.", "."
    fit = (f"match Table 7.3 to {fmt(pas['max_dev'])} 1/s" if match else
           f"deviate from Table 7.3 by up to {fmt(pas['max_dev'])} 1/s")
    dev_ph = pas["max_dev_physical"]
    if not match:
        vx = f"Without the V_x·θ̇ term the deviation is {fmt(dev_ph)} 1/s."
    elif dev_ph >= POLE_TOL:
        vx = f"The passive poles need the V_x·θ̇ term: without it the deviation is {fmt(dev_ph)} 1/s."
    else:
        vx = f"The passive poles do not need the V_x·θ̇ term: without it they match too ({fmt(dev_ph)} 1/s)."
    return (f"1. **{head}** With Appendix F's −b the passive poles {fit} (**Sim** vs **Paper**); "
            f"{printed}{verdict} {vx}")


def _finding_gains(res) -> str:
    """Finding 2: which printed gains produce their Table 7.3 poles, as printed or under a variant."""
    rep, by_variant, never, nv = gain_groups(res)
    n = len(rep) + len(by_variant) + len(never)
    if len(rep) == n:
        head = "All the printed gains (Tables 5.1, 5.2) produce their Table 7.3 poles."
    elif not rep:
        head = "None of the printed gains (Tables 5.1, 5.2) produces its Table 7.3 poles as printed."
    else:
        head = (f"Of the printed gains (Tables 5.1, 5.2), only {', '.join(rep)} "
                f"produce{'s its' if len(rep) == 1 else ' their'} Table 7.3 poles.")
    out = f"2. **{head}** Reproduce Table 7.3 (< 5e-3): {', '.join(rep) or 'none'}."
    if by_variant:
        out += (" Only under a variant (**Sim**): "
                + "; ".join(f"{g} ({v}: {fmt(d, 3)})" for g, v, d in by_variant) + ".")
    if never or not by_variant:
        nrep = [f"{p['name']} ({fmt(p['max_dev'], 3)}; best variant {fmt(p['best_variant_dev'], 3)})" for p in never]
        out += (f" Do not, as printed or under any of {nv} variants (u = ±Kx, c_r ∈ {{50, 1000}}, "
                f"either coupling), max deviation [1/s] (**Sim**): {'; '.join(nrep) or 'none'}.")
    return out


def _finding_vx(res) -> str:
    """Finding 3: whether the MuJoCo car's own linearisation has Eq 2.1's V_x·θ̇ heave term."""
    ph, th, verdict = vx_verdict(res)
    term = th["A87_plant"] - ph["A87_plant"]
    if verdict == "absent":
        out = ("3. **The V_x·θ̇ heave term of Eq 2.1 is a modelling error.** The MuJoCo linearisation of the "
               f"multibody car has A[8,7] = {fmt(ph['A87_mujoco'])} vs the physical plant's {fmt(ph['A87_plant'])} "
               f"(max |ΔA| {fmt(ph['max_abs_A_diff'])}, **Sim**): a car moving at constant speed has no such term; ")
    elif verdict == "present":
        out = ("3. **The V_x·θ̇ heave term of Eq 2.1 is in the multibody car too.** The MuJoCo linearisation of the "
               f"multibody car, nothing injected, has A[8,7] = {fmt(ph['A87_mujoco'])}: the thesis plant's "
               f"{fmt(th['A87_plant'])} (the physical plant's {fmt(ph['A87_plant'])} + V_x {fmt(term)}), not the "
               f"physical plant's (max |ΔA| to it {fmt(ph['max_abs_A_diff'])}, **Sim**), so Eq 2.1's term is what "
               "the car moving at constant speed has; ")
    else:
        out = ("3. **The MuJoCo car's heave row matches neither plant.** The MuJoCo linearisation of the multibody "
               f"car has A[8,7] = {fmt(ph['A87_mujoco'])}, the physical plant {fmt(ph['A87_plant'])}, the thesis plant "
               f"{fmt(th['A87_plant'])} (its V_x term {fmt(term)}; max |ΔA| to the physical plant "
               f"{fmt(ph['max_abs_A_diff'])}, **Sim**): it neither confirms nor rules out Eq 2.1's term; ")
    injected = abs(th["A87_mujoco"] - th["A87_plant"]) <= VX_MATCH_TOL * abs(term)
    if verdict == "absent":
        out += ("MuJoCo reproduces the thesis' +V_x only when it is injected as a force" if injected else
                "injected as a force, the term does not reproduce the thesis plant in MuJoCo")
    else:
        out += ("with the term injected as a force MuJoCo matches the thesis plant" if injected else
                "with the term injected as a force on top MuJoCo no longer matches the thesis plant")
    return (out + f" (A[8,7] {fmt(th['A87_mujoco'])}, thesis plant {fmt(th['A87_plant'])}). Open loop, active c_r = 50: "
            f"max Re pole {fmt(th['max_re_pole_plant'])} 1/s with the term ({stability(th['max_re_pole_plant'])}) "
            f"vs {fmt(ph['max_re_pole_plant'])} without ({stability(ph['max_re_pole_plant'])}; **Sim**).")


def _finding_roads(res) -> str:
    """Finding 5: what Table 7.2's passive value and the text's are, from Section 1's matches."""
    road = res["thesis_road"]
    code, tr, tx = road["code_road"], road["thesis_road"], road["text_road"]
    t72 = road.get("table_7_2_passive", thesis.TABLE_7_2_RMS_SMA["passive"])
    txt = road.get("text_7_2_3_passive", thesis.TEXT_7_2_3_PASSIVE_RMS)
    draw = road["code_road_contains_table_7_2"]
    return (f"5. **Table 7.2's passive {t72:.4f} {'is' if draw else 'is not'} one draw of Appendix F's road; the "
            f"text's {txt:.4f} is ISO class {tx['road_class']}, {WEIGHTING.get(tx['weighting'], tx['weighting'])}, "
            f"{COUPLING_TERM.get(tx['coupling'], tx['coupling'])} the V_x·θ̇ term.** Table 7.2's {t72:.4f} (**Paper**) "
            f"{'lies' if draw else 'does not lie'} within 2 sd of the code road's "
            f"{fmt(code['mean'])} ± {fmt(code['sd'])} (**Sim**). The text's {txt:.4f} (**Paper**) is class "
            f"{tx['road_class']}, {WEIGHTING.get(tx['weighting'], tx['weighting'])}, {tx['coupling']} coupling: "
            f"{fmt(tx['rms'])} ({tx['rel_error'] * 100:+.2f} %, **Sim**). "
            f"The study's road `{tr['spec']}` is **Reconstructed** from that match.")


def printed_ratio_hits(res) -> list[tuple[str, str, str, float, float, bool]]:
    """Every Table 7.2 row, gain and main engine whose ratio to passive is at most the printed one.

    (row, controller, engine, ratio (**Sim**), printed ratio (**Paper**), our design?) for
    the printed gains and our designs of :data:`T72_ROWS`, on every main engine present.
    """
    pas_paper = thesis.TABLE_7_2_RMS_SMA["passive"]
    engines = [e for e in MAIN_ENGINES if any(k.split("|")[1] == e for k in res["aggregates"])]
    hits = []
    for e in engines:
        p0 = mean(res, "passive", e)
        if not p0:
            continue
        for key, pr, ours in T72_ROWS[1:]:
            target = thesis.TABLE_7_2_RMS_SMA[key] / pas_paper
            for c in dict.fromkeys((pr, ours)):
                m = mean(res, c, e)
                if m is not None and m / p0 <= target:
                    hits.append((key, c, e, m / p0, target, c == ours))
    return hits


def _finding_table_7_2(res) -> str:
    """Finding 6: Table 7.2 on the nonlinear model, and which ratios to passive are reached."""
    e = "mujoco-physical"
    vals = []
    for key, pr, ours in T72_ROWS:
        m1, m2 = mean(res, pr, e), mean(res, ours, e)
        vals.append(f"{key}: Paper {thesis.TABLE_7_2_RMS_SMA[key]:.4f}, printed {fmt(m1)}, ours {fmt(m2)}")
    hits = printed_ratio_hits(res)
    if not hits:
        reach = "Neither the printed gains nor our designs reach the printed ratios to passive on any engine"
    else:
        reach = ("The printed ratio to passive is reached by "
                 + "; ".join(f"{'our' if mine else 'the printed'} `{c}`{'' if c == key else f' ({key} row)'} on "
                             f"{eng}: {r:.3f} ≤ {t:.3f} (**Paper**)" for key, c, eng, r, t, mine in hits)
                 + ", by no other row, gain and engine")
    return (f"6. **Table 7.2 on the nonlinear model ({e}, {res['roads'][0]}, Sim):** " + "; ".join(vals) + ". "
            + reach + "; the passive value itself depends on the road (Section 1), so ratios are the comparable "
            "quantity.")


def _finding_kalman(res) -> str:
    """Finding 7: Table 7.1's Kalman RMSE against ours, reproduced where within :data:`KALMAN_TOL`."""
    kal = [k for k in res.get("kalman", []) if k.get("ok")]
    if not kal:
        return ""
    ref = thesis.TABLE_7_1_KALMAN_RMSE
    k = kal[-1] if len(kal) < 2 else kal[1]
    ratios = [(r["state"], r["rmse_e3"] / ref[r["state"]][0]) for r in k["rows"] if r["state"] in ref]
    near = [s for s, q in ratios if abs(q - 1) <= KALMAN_TOL]
    tol = f"{KALMAN_TOL * 100:g} %"
    if ratios and len(near) == len(ratios):
        head = f"reproduced (every state within {tol})"
    elif near:
        head = f"reproduced for {', '.join(near)} only (within {tol})"
    else:
        head = f"not reproduced (no state within {tol})"
    return (f"7. **Table 7.1 Kalman RMSE: {head}.** With {k['controller']} on {k['engine']} our RMSE / "
            "Table 7.1's (**Sim** / **Paper**): " + ", ".join(f"{s} {q:.3g}×" for s, q in ratios) +
            ". Table 7.1's 'error percentage' equals RMSE × 100 in SI units (not a percentage of the signal), "
            "and its road and run length are not stated, so its absolute values are not checkable.")


def _finding_sweep(res) -> str:
    """Finding 8: where the linear designs stop holding, and whether tire lift-off is why.

    At each controller's first departing class the linear-tire MuJoCo car (which cannot
    lift off) tells: still following the prediction (NRMSE ≤ :data:`NRMSE_LIMIT`) means
    lift-off is the cause; departing too, something else (multibody car, switching, ...).
    """
    sw = res.get("sweep") or []
    if not sw:
        return ""
    firsts = first_departures(res)
    liftoff, other, out_of_range = [], [], []
    for c, kc in firsts.items():
        cell = [r for r in sw if r["controller"] == c and r["road_class"] == kc]
        v = [r["nrmse_mujoco-physical"] for r in cell if r.get("nrmse_mujoco-physical") is not None]
        lt = [r["nrmse_mujoco-physical-lintire"] for r in cell if r.get("nrmse_mujoco-physical-lintire") is not None]
        if not v:
            out_of_range.append(f"{c}")
        elif lt and sum(lt) / len(lt) <= NRMSE_LIMIT:
            liftoff.append(f"{c} ({sum(lt) / len(lt) * 100:.1f} %)")
        else:
            other.append(f"{c} ({sum(lt) / len(lt) * 100:.1f} %)" if lt else f"{c} (no run)")
    causes = []
    if liftoff:
        causes.append("stays within 10 % for " + ", ".join(liftoff) + ": tire lift-off is the cause")
    if other:
        causes.append("it departs too for " + ", ".join(other) + ": lift-off is not the only cause")
    if out_of_range:
        causes.append("the linear model is out of range (> 0.5 m travel) first for " + ", ".join(out_of_range))
    return ("8. **Validity of the linear designs by road amplitude (Sim):** first ISO class where the "
            "MuJoCo (contact tire) SMA departs from the linear prediction by NRMSE > 10 %: "
            + (", ".join(f"{c} {k}" for c, k in firsts.items()) or "none") + " (Section 7)"
            + ("; at that class the MuJoCo car with the linear tire (NRMSE in brackets) " + "; ".join(causes)
               if causes else "")
            + ".")


def _finding_nosat(res) -> str:
    """Finding 9: the runs that diverge without the motor limit, and what the loop's evidence says."""
    nosat_bad = sorted({r["controller"] for r in res["runs"] if not r.get("ok") and r["engine"] == "mujoco-physical-nosat"
                        and not r["controller"].startswith("oracle:")})
    if not nosat_bad:
        return ""

    def runs_of(c, e):
        return [r for r in res["runs"] if r["controller"] == c and r["engine"] == e and r["road"] == res["roads"][0]]

    def defl(rs):
        ok = [r for r in rs if r.get("ok")]
        return max((max(r["max_susp_defl_front"], r["max_susp_defl_rear"]) for r in ok), default=float("nan"))

    n_lim_bad = sum(not r.get("ok") for r in res["runs"] if r["engine"] == "mujoco-physical")
    sm = res.get("estimator_slow_mode", {}).get("thesis") or {"pole": float("nan"), "tau_s": float("nan"), "states": []}
    parts = []
    # Gain and filter are to blame only if true states keep every run and the filtered
    # linear engine also passes the travel limit.
    oracle_clean, linear_large = True, True
    for c in nosat_bad:
        kf, orc = runs_of(c, "mujoco-physical-nosat"), runs_of(f"oracle:{c}", "mujoco-physical-nosat")
        lin = runs_of(c, "linear-physical-nosat")
        nbad = sum(not r.get("ok") for r in kf)
        obad = sum(not r.get("ok") for r in orc)
        oracle_clean &= bool(orc) and obad == 0
        linear_large &= bool(lin) and defl(lin) > THESIS_LIMITS.travel_m
        parts.append(f"`{c}`: {nbad}/{len(kf)} seeds diverged with the Kalman filter, {obad}/{len(orc)} with "
                     f"the true states (max deflection {defl(orc):.3f} m); the *linear* engine without the limit, "
                     f"with the filter, reached {defl(lin):.3f} m ({sum(not r.get('ok') for r in lin)} diverged)")
    slow = {r["gain"]: r["max_re"] for r in (res.get("hinf") or {}).get("rows", []) if r["coupling"] == "physical"}
    # a switched controller is judged by both of its gains
    gains = {g for c in nosat_bad for g in ((c[:-6] + "k1", c[:-6] + "k2") if c.endswith("switch") else (c,))}
    slow_txt = ", ".join(f"`{g}` {v:.3f} 1/s" for g, v in sorted(slow.items()) if g in gains)
    if oracle_clean and linear_large:
        why = ("So the large, slow excursion of the rear deflection is a property of the sampled loop of gain "
               "and Kalman filter — it appears in the linear engine too, and not with true states — and "
               "MuJoCo diverges where it carries the struts (spatial tendons, `halfcar_mj/model.py`) out of their "
               "linear range (the linear model has no such limit). ")
    else:
        why = ("So the excursion is not shown to be the loop of gain and Kalman filter alone: "
               + words([x for x, bad in (("it diverges with true states too", not oracle_clean),
                                          (f"the linear engine stays within {THESIS_LIMITS.travel_m:g} m",
                                           not linear_large)) if bad]) + ". ")
    return ("9. **Motor limit as a safeguard (Sim):** without the "
            f"{CAR.motor_force_max:.0f} N limit (engines *-nosat; a "
            "deflection or travel beyond 0.5 m counts as diverged, Section 6) — " + "; ".join(parts) + ". "
            + why + "Slow dynamics of that loop (**Sim**): the filter's slowest pole "
            f"{sm['pole']:.5f} per 10 ms tick (τ ≈ {sm['tau_s']:.0f} s; mode {', '.join(sm['states'])}, a "
            "common vertical velocity the accelerometers and pitch gyro hardly observe) and the gain's "
            f"slowest closed-loop pole (max Re, physical plant: {slow_txt or 'see Section 10'}). With the "
            "limit, " + (f"{n_lim_bad} MuJoCo (contact tire) runs diverged." if n_lim_bad else
                         "every MuJoCo (contact tire) run completes.") + "\n")


def findings_section(res) -> str:
    """Section 8: each discrepancy with the thesis, worded from the numbers it states."""
    road = res["thesis_road"]
    code = road["code_road"]
    lines = ["## 8. Findings: discrepancies with the thesis\n", _finding_eq29(res), _finding_gains(res),
             _finding_vx(res)]
    lines.append(
        f"4. **Appendix F's road is ISO class {appendix_f_road_class()} (the text says {thesis.TEXT_ROAD_CLASS}) and enters as "
        "displacement.** The code feeds road displacement "
        "into ẋ3, ẋ4 (Eq 2.9: road velocity into ẋ1, ẋ2), zeroes the first τ of the rear input instead of delaying "
        f"it, and uses white noise of variance {thesis.APPENDIX_F_ROAD_GD0:g}·V_x through 1/(s+2); "
        f"{thesis.APPENDIX_F_ROAD_GD0:g} = G_d(n0) of class {appendix_f_road_class()} "
        f"({road_gd0(appendix_f_road_class()):.6g} m³, Table 2.2) while the text says class {thesis.TEXT_ROAD_CLASS} "
        f"({road_gd0(thesis.TEXT_ROAD_CLASS):.6g} m³); its PSD "
        "constraint uses 0.262144·V_x/(ω² + 0.139²) instead. Emulated on the passive car: "
        f"{fmt(code['mean'])} ± {fmt(code['sd'])} m/s² (**Sim**).")
    lines += [_finding_roads(res), _finding_table_7_2(res)]
    lines += [x for x in (_finding_kalman(res), _finding_sweep(res), _finding_nosat(res)) if x]
    return "\n".join(lines) + "\n"
