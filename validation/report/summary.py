"""The report's summary: the findings that matter, one line each."""

from __future__ import annotations

from linear_design import thesis
from validation.report.holds import holds_summary
from validation.report.common import (COUPLING_TERM, REALISTIC, WEIGHTING, agg, appendix_f_road_class, controllers_on,
                                      first_departures, fmt, gain_groups, limits_met_every_run, mean, paper_best_ratio,
                                      stability, vx_verdict)


def _summary_tradeoff(res) -> list[str]:
    """Summary lines of the comfort trade-off, the realistic car and the estimator."""
    out = []
    fr = res.get("frontier") or {}
    tgt = {t["preview"]: t for t in fr.get("target", [])}
    if tgt.get(False):
        claims = [c for c in fr.get("thesis_claims", []) if not c["preview"] and c["least_pitch"]]
        claim = "; ".join(f"{c['heave_ratio']:g} costs ≥ {c['least_pitch'][1]:.2f}× pitch and "
                          f"{c['least_travel'][2]:.1f}× rear travel" for c in claims)
        out.append(f"- **What comfort costs (LQ frontier, full state):** at pitch ≤ passive and 3σ rear travel at the "
                   f"0.05 m limit the heave can fall to {tgt[False]['heave_ratio']:.3f} × passive "
                   f"({(tgt.get(True) or {}).get('heave_ratio', float('nan')):.3f} with preview), the driver seat's W_k "
                   f"to {tgt[False]['seat_wk_ratio']:.3f}; the thesis' heave ratios: {claim}. Section 12.")
    e = "mujoco-physical"
    base = agg(res, "passive", e)
    if base and base["n_ok"]:
        rd = res["roads"][0]
        good = []
        for k, a in res["aggregates"].items():
            c, eng, r = k.split("|")
            if eng != e or r != rd or c == "passive" or not a["n_ok"]:
                continue
            ok, _ = limits_met_every_run(res, c, e, rd)
            if ok and a["rms_pitch_acc"]["mean"] <= base["rms_pitch_acc"]["mean"]:
                good.append((a["rms_sma"]["mean"] / base["rms_sma"]["mean"], c))
        if good:
            r, c = min(good)
            out.append(f"- **The target on MuJoCo:** with every limit met in every run and pitch no worse than passive, "
                       f"the best design is `{c}` at {r:.3f} × passive RMS heave (target 0.38: "
                       f"{'met' if r <= 0.38 else 'missed'}). Section 13.")
    holds = holds_summary(res)
    if holds:
        out.append(holds)
    return out


def _summary_vx(res) -> str:
    """Summary line of finding 3: the V_x·θ̇ heave term and the open-loop stability it brings."""
    ph, th, verdict = vx_verdict(res)
    head = {"absent": "The thesis' plant has a heave term a real car does not have.",
            "present": "The thesis' V_x·θ̇ heave term is in the multibody car too.",
            "neither": "The MuJoCo car's heave row matches neither plant."}[verdict]
    return (f"- **{head}** The MuJoCo car's linearisation has A[8,7] = {fmt(ph['A87_mujoco'])}, the thesis' Eq 2.1 "
            f"{fmt(th['A87_plant'])}"
            + ("" if verdict == "absent" else f", the plant without the term {fmt(ph['A87_plant'])}")
            + f"; with it the active car is open-loop {stability(th['max_re_pole_plant'])} (max Re "
            f"{fmt(th['max_re_pole_plant'])} 1/s), without it {stability(ph['max_re_pole_plant'])} "
            f"({fmt(ph['max_re_pole_plant'])} 1/s). Section 8, finding 3.")


def _summary_gains(res) -> str:
    """Summary line of Section 3: how many printed gains produce their printed poles."""
    rep, by_variant, never, nv = gain_groups(res)
    n = len(rep) + len(by_variant) + len(never)
    n_bad = n - len(rep)
    if not n_bad:
        head = "Every printed gain produces its printed poles"
    elif not rep:
        head = "No printed gain produces its printed poles"
    elif 2 * n_bad > n:
        head = "Most printed gains do not produce their printed poles"
    elif 2 * n_bad == n:
        head = "Half the printed gains do not produce their printed poles"
    else:
        head = "Most printed gains produce their printed poles"
    parts = []
    if rep:
        parts.append(f"{'only ' if n_bad else ''}{', '.join(rep)} reproduce{'s' if len(rep) == 1 else ''} Table 7.3")
    else:
        parts.append("none reproduces Table 7.3 as printed")
    if never:
        parts.append(f"{', '.join(p['name'] for p in never)} do{'es' if len(never) == 1 else ''} not, under any of "
                     f"{nv} sign, damping and coupling variants")
    if by_variant:
        parts.append(", ".join(f"{g} only under a variant ({v})" for g, v, _ in by_variant))
    return f"- **{head}:** " + "; ".join(parts) + ". Section 3."


def _summary_best(res) -> str:
    """Summary line of Section 2: the best controller the study runs on MuJoCo against Table 7.2's best ratio."""
    e = "mujoco-physical"
    cands = controllers_on(res, e)
    if not cands:
        return ""
    r, c = cands[0]
    paper, paper_row = paper_best_ratio()
    return (f"- **The published comfort gains are {'not ' if r > paper else ''}reached on the nonlinear car.** Best "
            f"of the {len(cands)} controllers the study runs on {e}, road `{res['roads'][0]}` (Section 2, every "
            f"controller): `{c}` at {r:.3f} × passive RMS SMA (**Sim**); the thesis' best ratio is {paper:.3f} "
            f"({paper_row}, **Paper**). Section 2.")


def summary_section(res) -> str:
    """The findings that matter, conclusions first (each is argued in its section)."""
    road = res["thesis_road"]
    lines = ["## Summary: the findings that matter\n", _summary_vx(res), _summary_gains(res)]
    best = _summary_best(res)
    if best:
        lines.append(best)
    tx = road["text_road"]
    t72 = road.get("table_7_2_passive", thesis.TABLE_7_2_RMS_SMA["passive"])
    txt = road.get("text_7_2_3_passive", thesis.TEXT_7_2_3_PASSIVE_RMS)
    lines.append(f"- **The thesis' roads:** Appendix F's road is ISO class {appendix_f_road_class()} (the text says "
                 f"{thesis.TEXT_ROAD_CLASS}); the text's passive "
                 f"{txt:.4f} m/s² is class {tx['road_class']} {WEIGHTING.get(tx['weighting'], tx['weighting'])} "
                 f"{COUPLING_TERM.get(tx['coupling'], tx['coupling'])} the V_x term ({tx['rel_error'] * 100:+.2f} %); "
                 f"Table 7.2's {t72:.4f} "
                 + ("is consistent with" if road["code_road_contains_table_7_2"] else "is not explained by")
                 + " one draw of Appendix F's random road. Sections 1 and 8.")
    firsts = [f"`{c}` {k}" for c, k in first_departures(res).items()]
    if firsts:
        lines.append("- **Where the linear prediction stops holding:** the first ISO class whose MuJoCo SMA "
                     "departs from the linear engine's by NRMSE > 10 %: " + ", ".join(firsts) + ". Section 7.")
    lines += _summary_tradeoff(res)
    lines += _summary_rl(res)
    return "\n".join(lines) + "\n"


def _summary_rl(res) -> list[str]:
    """The learned policy in one line: its heave on the trained class, an unseen one, the realistic car."""
    e, rd = "mujoco-physical", res["roads"][0]
    rl, pas = mean(res, "rl", e), mean(res, "passive", e)
    if not (rl and pas and res.get("rl")):
        return []
    ok, _ = limits_met_every_run(res, "rl", e, rd)
    peers = [(c, mean(res, c, e)) for c in ("lqg", "mpc-preview")]
    peers = [(c, m / pas) for c, m in peers if m]
    sw = [x for x in res.get("sweep") or [] if x["controller"] in ("rl", "passive")]
    worse = []
    for k in sorted({x["road_class"] for x in sw}):
        mine = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == "rl" and x["road_class"] == k]
        base = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == "passive" and x["road_class"] == k]
        if mine and base and None not in mine + base and sum(mine) > sum(base):
            worse.append(f"{k} ({sum(mine) / sum(base):.2f})")
    real, real_pas = mean(res, "rl", REALISTIC), mean(res, "passive", REALISTIC)
    tr = res["rl"]["trained"]
    trained = ", ".join(tr.get("roads", []))
    # ISO classes "seen" (an ``iso:<class>`` road trained on) and "rougher" (letter past all).
    seen = {r.split(":", 1)[1] for r in tr.get("roads", []) if r.startswith("iso:")}
    unseen = [w for w in worse if w.split(" ", 1)[0] not in seen]
    rough = bool(seen) and all(w.split(" ", 1)[0] > max(seen) for w in worse)
    if worse and len(unseen) == len(worse):
        where = f"the {'rough ' if rough else ''}classes it never saw"
    elif worse:
        where = "classes " + ("it never saw and classes it trained on" if unseen else "it trained on")
    algorithm = tr.get("algorithm", "reinforcement learning").split(" (", 1)[0]
    obs = "Kalman-estimate" if "kalman" in str(res["rl"].get("observation", "")).lower() else \
        f"`{res['rl'].get('observation')}`"
    car = "the same car" if tr.get("params", res.get("params")) == res.get("params") else f"the `{tr['params']}` car"
    return [f"- **A learned policy on {car} and sensors** ({algorithm} on {trained}, {obs} input): `rl` "
            f"at {rl / pas:.3f} × passive RMS heave on {e}, `{rd}`"
            f"{', every limit met in every run' if ok else ', a limit missed'}"
            + ("; the designed " + ", ".join(f"`{c}` {r:.3f}" for c, r in peers) if peers else "")
            + (f"; on the realistic car {real / real_pas:.3f}" if real and real_pas else "")
            + (f"; worse than passive on {where}: {', '.join(worse)}" if worse else "")
            + ". Section 14."]
