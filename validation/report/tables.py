"""The report's numbered tables: the road, Table 7.2, the poles, the Kalman filter, the
constraints, the gap decomposition, the amplitude sweep, the MuJoCo-tuned design and H∞."""

from __future__ import annotations

import math

from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import named
from linear_design import thesis
from validation.report.common import (CAR, LIMITS, MAIN_ENGINES, REALISTIC, STOP_SOFTNESS_M, T72_ROWS, WEIGHTING, agg,
                                      class_span, fmt, mean, mean_sd, on_stop, table, words)


def road_section(res) -> str:
    r = res["thesis_road"]
    rows = {}
    for c in r["table"]:
        rows.setdefault(c["road_class"], {})[(c["weighting"], c["coupling"])] = c["rms"]
    head = ["ISO class (geometric mean)", "unweighted, thesis", "unweighted, physical", "W_k, thesis", "W_k, physical"]
    tab = [[k] + [fmt(v[(w, cp)]) for w, cp in (("none", "thesis"), ("none", "physical"), ("wk", "thesis"),
                                               ("wk", "physical"))] for k, v in rows.items()]
    tr, tx, lit, code = r["thesis_road"], r["text_road"], r["literal_code_cost_road"], r["code_road"]
    any72 = r["closest_any_to_table_7_2"]
    # Appendix F has the thesis coupling, unweighted cost: is the closest candidate that?
    written = any72["coupling"] == "thesis" and any72["weighting"] == "none"
    support = ("combination the thesis wrote (thesis coupling, unweighted cost)" if written else
               "combination with no support in the thesis (it wrote the thesis coupling and an unweighted cost)")
    # The step between neighbouring classes of Appendix F's literal cost, from the table.
    lit_rms = [rows[k][("none", "thesis")] for k in sorted(rows)]
    steps = [b / a for a, b in zip(lit_rms, lit_rms[1:]) if a]
    step = math.exp(sum(math.log(x) for x in steps) / len(steps)) if steps else float("nan")
    return f"""## 1. The thesis road, reconstructed

Passive car (`thesis_code`, c_r = c_f = 1000 N·s/m), 40 km/h, RMS of SMA [m/s²] by exact
integration of the output PSD over 0.011–2.83 cycles/m, both wheels with the exact
wheelbase delay (**Sim**). Targets: Table 7.2 passive **0.4787** (**Paper**), Section
7.2.3 text **0.4066** (**Paper**).

{table(head, tab)}

* Closest to the text's 0.4066: class {tx['road_class']}, weighting {tx['weighting']}, coupling
  {tx['coupling']}: {fmt(tx['rms'])} m/s² (**Sim**), {tx['rel_error'] * 100:+.2f} % — so the text's passive value is ISO class {tx['road_class']}, {WEIGHTING.get(tx['weighting'], tx['weighting'])}.
* Closest to Table 7.2's 0.4787 over all {len(r['table'])} candidates: class {any72['road_class']}, {any72['weighting']},
  {any72['coupling']}: {fmt(any72['rms'])} ({any72['rel_error'] * 100:+.1f} %, **Sim**) — a near miss of a
  {support}.
* With Appendix F's literal cost (unweighted, thesis coupling): class {lit['road_class']},
  {fmt(lit['rms'])} ({lit['rel_error'] * 100:+.1f} %, **Sim**); neighbouring classes differ by a factor {step:.3g}.
* Appendix F's own road emulated (white noise of variance 0.262144·V_x per 10 ms, mean
  removed, through 1/(s+2), displacement into ẋ3/ẋ4, rear zeroed for τ, 20 s, passive,
  thesis coupling): RMS of SMA {fmt(code['mean'])} ± {fmt(code['sd'])} m/s² over {code['seeds']} seeds (**Sim**);
  Table 7.2's 0.4787 {'lies' if r['code_road_contains_table_7_2'] else 'does not lie'} within 2 sd —
  {'so the printed value is consistent with one draw of the code' + chr(39) + 's random road' if r['code_road_contains_table_7_2'] else 'so the printed value is not explained by the code' + chr(39) + 's road'}.
* **Study's thesis road (Reconstructed): `{tr['spec']}`** — {tr['why']}. Its prediction for
  Table 7.2's passive value is {fmt(tr['rms'])} ({tr['rel_error'] * 100:+.1f} %, **Sim**). Roads run: {', '.join(f'`{x}`' for x in res['roads'])}.
"""


def t72_section(res) -> str:
    engines = [e for e in MAIN_ENGINES
               if any(k.split("|")[1] == e for k in res["aggregates"])]
    parts = ["## 2. Table 7.2: RMS of sprung mass acceleration [m/s²]\n",
             f"Road {res['roads'][0]} (**Reconstructed**, Section 1), 40 km/h, {res['duration_s']:g} s, "
             f"{res['seeds']} seeds, mean ± sd (**Sim**). Ratio = mean / mean passive on the same engine (**Sim**). "
             "Thesis values and ratios are **Paper**; `hinf-switch` is Table 7.2's \"H∞ control\" (K1/K2 switched at 3 Hz).\n"]
    pas = thesis.TABLE_7_2_RMS_SMA["passive"]
    for label, pick in (("thesis-printed gains (Tables 5.1, 5.2; passive and SMC have no printed gain: ours)", 1),
                        ("our designs (designs/*.json)", 2)):
        head = ["controller", "Table 7.2 (Paper)", "ratio (Paper)"]
        for e in engines:
            head += [f"{e} (Sim)", "ratio"]
        rows = []
        for row in T72_ROWS:
            key, name = row[0], row[pick]
            pv = thesis.TABLE_7_2_RMS_SMA[key]
            r = [f"{key} → `{name}`", f"{pv:.4f}", f"{pv / pas:.3f}"]
            for e in engines:
                a = agg(res, name, e)
                r.append(mean_sd(a))
                m, p0 = mean(res, name, e), mean(res, "passive", e)
                r.append(fmt(m / p0, 3) if m is not None and p0 else "–")
            rows.append(r)
        parts.append(f"### {label}\n\n" + table(head, rows) + "\n")
    # all controllers, all roads
    head = ["controller", "road"] + [f"{e} (Sim)" for e in engines]
    rows = []
    for rd in res["roads"]:
        for c in sorted({k.split("|")[0] for k in res["aggregates"] if not k.startswith("oracle:")}):
            if not any(agg(res, c, e, rd) for e in engines):
                continue
            rows.append([f"`{c}`", rd] + [mean_sd(agg(res, c, e, rd)) for e in engines])
    parts.append("### Every controller (RMS of SMA, mean ± sd)\n\n" + table(head, rows) + "\n")
    return "\n".join(parts)


def poles_section(res) -> str:
    rows = []
    for p in res["poles"]:
        extra = ""
        if p["name"] == "passive":
            extra = (f"physical coupling: {fmt(p['max_dev_physical'])}; printed Eq 2.9 (+b in row 4): "
                     f"{'stable' if p['printed_eq_2_9_stable'] else 'UNSTABLE'}, max Re {fmt(p['printed_eq_2_9_max_re'])}")
        else:
            extra = f"best of 8 variants: {p['best_variant']} → {fmt(p['best_variant_dev'])}"
        rows.append([p["name"], fmt(p["max_dev"]), "yes" if p["reproduces"] else "**no**",
                     "yes" if p["stable"] else "no", extra])
    return ("## 3. Table 7.3: closed-loop poles of the printed gains\n\n"
            "Printed gains (Tables 5.1, 5.2, **Paper**) on the thesis plant (coupling thesis, c_r = 50 active, "
            "c_r = 1000 passive, Appendix F's row 4), each set of poles matched to Table 7.3's (**Paper**); "
            "max |computed − printed| [1/s] (**Sim**); reproduces means < 5e-3 (the printed 4 decimals).\n\n"
            + table(["gain", "max deviation (Sim)", "reproduces", "stable", "notes (Sim)"], rows) + "\n")


def kalman_section(res) -> str:
    if not res.get("kalman"):
        return ""
    ref = thesis.TABLE_7_1_KALMAN_RMSE
    cases = [k for k in res["kalman"] if k.get("ok")]
    head = ["state", "Table 7.1 ×10⁻³ (Paper)"] + [f"{k['controller']} on {k['engine']} ×10⁻³ (Sim)" for k in cases]
    rows = []
    if cases:
        for i, row in enumerate(cases[0]["rows"]):
            rows.append([row["state"], fmt(ref.get(row["state"], (None,))[0])] +
                        [fmt(k["rows"][i]["rmse_e3"]) + f" ({fmt(k['rows'][i]['percent_of_rms'], 1)} % of RMS)"
                         for k in cases])
    bad = [f"{k['controller']} on {k['engine']}: {k.get('error')}" for k in res["kalman"] if not k.get("ok")]
    return ("## 4. Table 7.1: Kalman filter RMSE\n\n"
            f"Seed 0, road {res['roads'][0]}, {res['duration_s']:g} s; filter in the loop (its model: the gain's design "
            "coupling) (**Sim**).\n\n" + table(head, rows) + "\n" + ("\nFailed: " + "; ".join(bad) + "\n" if bad else ""))


def constraints_section(res) -> str:
    head = ["controller", "engine", "max θ̇ [rad/s]", "max defl f/r [m]", "max travel f/r [m]", "max force [N]",
            "sat. frac.", "lift-off f/r", "comfort line (worst seed)", "all limits met"]
    rows = []
    rd = res["roads"][0]
    for k, a in sorted(res["aggregates"].items()):
        c, e, r = k.split("|")
        if r != rd or e not in MAIN_ENGINES:
            continue
        if not a["n_ok"]:
            rows.append([f"`{c}`", e, "diverged"] + ["–"] * 7)
            continue
        m = {x: a[x].get("max", a[x]["mean"]) for x in LIMITS}  # the worst run
        ok = all(m[x] <= lim for x, lim in LIMITS.items())
        rows.append([f"`{c}`", e, fmt(m["max_pitch_rate"], 3),
                     f"{fmt(m['max_susp_defl_front'], 3)}/{fmt(m['max_susp_defl_rear'], 3)}",
                     f"{fmt(m['max_wheel_travel_front'], 4)}/{fmt(m['max_wheel_travel_rear'], 4)}",
                     f"{m['max_force']:.0f}", fmt(a["saturated_fraction"]["mean"], 3),
                     f"{fmt(a['liftoff_fraction_front']['mean'], 3)}/{fmt(a['liftoff_fraction_rear']['mean'], 3)}",
                     str(a["comfort_line_worst"] or "none met"), "yes" if ok else "**no**"])
    return ("## 5. Constraint checks (Section 7.2)\n\n"
            f"Road {rd}, the worst run's maximum over the seeds (a limit is met only if every run meets it; "
            "**Sim**). Limits (**Paper**): pitch rate "
            f"≤ {THESIS_LIMITS.pitch_rate_rad_s:g} rad/s, deflections and wheel travels ≤ {THESIS_LIMITS.travel_m:g} m, "
            f"total force ≤ {CAR.total_force_max:.0f} N ({CAR.motor_force_max:.0f} N per motor). Comfort line: strictest "
            "ISO 2631 (1985) PSD boundary (8h < 4h < 1h) that the W_k-weighted Welch PSD of SMA meets on 1–50 Hz.\n\n"
            + table(head, rows) + "\n" + _stops_note(res))


def _stops_note(res: dict) -> str:
    """How many of the study's runs reach the stops, counted from every run's summary (**Sim**).

    The linear engine has no stops: its fraction is the time beyond the stops' clearances.
    """
    # A diverged run has no summary to count; it is named as such.
    runs = [x for x in res["runs"] if x.get("ok")]
    n_bad = len(res["runs"]) - len(runs)
    if not runs:
        return ""
    mj = [x for x in runs if not x["engine"].startswith("linear")]
    lin = [x for x in runs if x["engine"].startswith("linear")]
    rd, e = res["roads"][0], "mujoco-physical"
    main = [x for x in mj if x["engine"] == e and x["road"] == rd]
    hit_main = [x for x in main if on_stop(x)]
    who = sorted({x["controller"] for x in hit_main})
    prm = named(res.get("params") or "thesis_code")
    return (f"\nStops (**Sim**): {sum(map(on_stop, runs))} of the {len(runs)} completed runs"
            + (f" ({n_bad} diverged)" if n_bad else "") + " spend time on a bump or rebound "
            f"stop ({words(sorted({f'{prm.bump_stop_clearance:g} m', f'{prm.rebound_stop_clearance:g} m'}))} "
            "from static): "
            f"{sum(map(on_stop, mj))} of {len(mj)} MuJoCo runs, {sum(map(on_stop, lin))} of {len(lin)} linear runs "
            "(no stops: the time beyond their clearances); on "
            f"{e}, road {rd}, {len(hit_main)} of {len(main)}"
            + (f" ({', '.join(f'`{c}`' for c in who)})" if who else "") + ".\n")


DECOMP = (
    ("V_x·θ̇ coupling", "linear-thesis", "linear-physical", None),
    ("multibody / pitch geometry", "linear-physical", "mujoco-physical-lintire", None),
    ("tire lift-off", "mujoco-physical-lintire", "mujoco-physical", None),
    ("motor saturation", "mujoco-physical-nosat", "mujoco-physical", None),
    ("estimation (true states → Kalman filter)", "mujoco-physical", "mujoco-physical", "oracle"),
    ("sampling (10 ms ZOH vs continuous)", "linear-physical-continuous", "linear-physical", "oracle-b"),
)


def decomp_section(res) -> str:
    ctrls = sorted({k.split("|")[0] for k in res["aggregates"] if k.split("|")[1] == "mujoco-physical-nosat"})
    head = ["controller"] + [f"{n}: {a} → {b}" for n, a, b, _ in DECOMP]
    rows = []
    for c in ctrls:
        r = [f"`{c}`"]
        for _, ea, eb, special in DECOMP:
            ca, cb = c, c
            if special == "oracle":
                ca = f"oracle:{c}"
            if special == "oracle-b":
                cb = f"oracle:{c}"
            rd = res["roads"][0]
            ra = {x["seed"]: x["rms_sma"] for x in res["runs"]
                  if x["controller"] == ca and x["engine"] == ea and x["road"] == rd and x.get("ok")}
            rb = {x["seed"]: x["rms_sma"] for x in res["runs"]
                  if x["controller"] == cb and x["engine"] == eb and x["road"] == rd and x.get("ok")}
            na = sum(1 for x in res["runs"] if x["controller"] == ca and x["engine"] == ea and x["road"] == rd)
            nb = sum(1 for x in res["runs"] if x["controller"] == cb and x["engine"] == eb and x["road"] == rd)
            common = sorted(set(ra) & set(rb))
            if not na or not nb:
                r.append("–")
            elif not common:
                r.append("diverged")
            else:
                ma = sum(ra[k] for k in common) / len(common)
                mb = sum(rb[k] for k in common) / len(common)
                n_all = max(na, nb)
                note = f" [paired on {len(common)}/{n_all} seeds; others diverged]" if len(common) < n_all else ""
                r.append(f"{mb - ma:+.4f} ({(mb / ma - 1) * 100:+.1f} %){note}")
        rows.append(r)
    return ("## 6. The gap decomposed\n\n"
            f"Change in mean RMS of SMA [m/s²] (and relative), one effect toggled at a time, road {res['roads'][0]}, "
            "paired over the seeds that ran on both sides (**Sim**). Estimation: the oracle (true states) → the Kalman filter; "
            "sampling: continuous u = −Kx → sampled oracle (state-feedback gains only).\n\n"
            + table(head, rows) + "\n" + _diverged_note(res))


def _diverged_note(res) -> str:
    bad = [r for r in res["runs"] if not r.get("ok")]
    if not bad:
        return ""
    lines = [f"- `{r['controller']}` on {r['engine']}, {r['road']}, seed {r['seed']}: {r['error']}" for r in bad]
    return ("\nRuns that diverged (excluded from the means above; **Sim**):\n\n" + "\n".join(lines[:40])
            + (f"\n- … and {len(lines) - 40} more" if len(lines) > 40 else "") + "\n")


def sweep_section(res) -> str:
    sw = res.get("sweep") or []
    if not sw:
        return ""
    classes = sorted({r["road_class"] for r in sw})
    ctrls = sorted({r["controller"] for r in sw})
    head = ["controller"] + [f"{k}" for k in classes] + ["first class > 10 %"]
    rows = []
    for c in ctrls:
        r = [f"`{c}`"]
        first = None
        for k in classes:
            vals = [x.get("nrmse_mujoco-physical") for x in sw if x["controller"] == c and x["road_class"] == k]
            lt = [x.get("nrmse_mujoco-physical-lintire") for x in sw if x["controller"] == c and x["road_class"] == k]
            lo = [x.get("liftoff_mujoco-physical") for x in sw if x["controller"] == c and x["road_class"] == k]
            vals = [v for v in vals if v is not None]
            lt = [v for v in lt if v is not None]
            lo = [v for v in lo if v is not None]
            if not vals:
                # The linear reference passed 0.5 m (no stops): no prediction holds; the
                # MuJoCo car, with stops, still ran: its own numbers.
                own = [x for x in sw if x["controller"] == c and x["road_class"] == k
                       and x.get("rms_sma_mujoco-physical") is not None]
                if own:
                    r.append(f"linear model out of range; MuJoCo ran: RMS "
                             f"{sum(x['rms_sma_mujoco-physical'] for x in own) / len(own):.3g} m/s², on the stops "
                             f"{max(x['stops_mujoco-physical'] for x in own) * 100:.1f} %, lift-off "
                             f"{max(x['liftoff_mujoco-physical'] for x in own) * 100:.1f} %")
                else:
                    r.append("out of range (> 0.5 m travel)")
                first = first or k
                continue
            v = sum(vals) / len(vals)
            r.append(f"{v * 100:.1f} % (lin. tire {sum(lt) / len(lt) * 100 if lt else float('nan'):.1f} %, "
                     f"lift-off {max(lo) * 100 if lo else 0:.1f} %)")
            if v > 0.10 and first is None:
                first = k
        r.append(first or "none")
        rows.append(r)
    # The realistic car over the same classes: every cell a run (its stops hold the struts),
    # with its distance from the linear prediction where that exists.
    real_rows = []
    for c in ctrls:
        r = [f"`{c}`"]
        for k in classes:
            own = [x for x in sw if x["controller"] == c and x["road_class"] == k]
            done = [x for x in own if x.get(f"rms_sma_{REALISTIC}") is not None]
            if not done:
                errs = sorted({str(x.get(f"error_{REALISTIC}")) for x in own})
                r.append("failed: " + "; ".join(errs) if errs else "–")
                continue
            nr = [x[f"nrmse_{REALISTIC}"] for x in done if x.get(f"nrmse_{REALISTIC}") is not None]
            rms = sum(x[f"rms_sma_{REALISTIC}"] for x in done) / len(done)
            versus = f"NRMSE {sum(nr) / len(nr) * 100:.0f} %" if nr else "linear model out of range"
            r.append(f"RMS {rms:.3g}, {versus}, stops {max(x[f'stops_{REALISTIC}'] for x in done) * 100:.1f} %, "
                     f"lift-off {max(x[f'liftoff_{REALISTIC}'] for x in done) * 100:.1f} %, travel "
                     f"{max(x[f'max_travel_{REALISTIC}'] for x in done):.3f} m")
        real_rows.append(r)
    real_table = ""
    failed = [(r[0], k) for r in real_rows for k, cell in zip(classes, r[1:]) if cell.startswith("failed")]
    # A strut ends at clearance plus travel; larger "travel" is a wheel's gap above the road.
    prm = (res.get("realistic") or {}).get("params") or {}
    reach = max((prm.get(f"{s}_stop_clearance", 0.0) + prm.get(f"{s}_stop_travel", 0.0) for s in ("bump", "rebound")),
                default=0.0)
    gap_classes = [k for k in classes if reach and any(
        (x.get(f"max_travel_{REALISTIC}") or 0.0) > reach + STOP_SOFTNESS_M for x in sw if x["road_class"] == k)]
    gap = (f" (on class{'es' if len(gap_classes) > 1 else ''} {class_span(gap_classes)} the largest travel exceeds the "
           f"stops' reach, {reach:g} m + {STOP_SOFTNESS_M * 1e3:g} mm of the solid limit's softness: it is that gap, "
           "not a strut)" if gap_classes else "")
    completeness = ("Every cell is a completed run: the stops bound the struts, and a wheel off the road may rise any "
                    f"height above it{gap}." if not failed else
                    f"{len(failed)} cells failed (their message says why): "
                    + ", ".join(f"{c} {k}" for c, k in failed) + ".")
    if any(x.get(f"rms_sma_{REALISTIC}") is not None for x in sw):
        real_table = ("\n### The realistic car over the classes\n\nRMS SMA [m/s²] of the realistic car (every "
                      "element, docs/car.md), its NRMSE against the linear prediction where the linear model stays in "
                      "range, the largest fraction of time on a stop and off the road, and the largest deflection or "
                      f"travel (**Sim**). {completeness}\n\n"
                      + table(["controller"] + classes, real_rows) + "\n")
    return ("## 7. Amplitude sweep: where the linear prediction stops holding\n\n"
            "NRMSE of the SMA time series of MuJoCo (physical coupling, contact tire; in brackets: linear tire) "
            "against the linear-physical engine on the same road and noise seed, ISO classes at the geometric "
            "mean, 40 km/h (**Sim**); lift-off = max fraction of samples with an axle off the road.\n\n"
            + table(head, rows) + "\n" + real_table)


def nonlinear_tuning_section(res) -> str:
    """The LQR tuned on MuJoCo (designs/lqr-ga-mujoco.json) beside the linear-tuned one."""
    engines = [e for e in ("linear-physical", "mujoco-physical", "mujoco-thesis")
               if any(k.split("|")[1] == e for k in res["aggregates"])]
    if not any(k.startswith("lqr-ga-mujoco|") for k in res["aggregates"]):
        return ""
    head = ["design"] + [f"{e}: RMS SMA (Sim)" for e in engines] + ["mujoco-physical: max travel/defl [m]", "limits met"]
    rows = []
    for c in ("lqr-ga", "lqr-ga-mujoco"):
        r = [f"`{c}`"] + [mean_sd(agg(res, c, e)) for e in engines]
        runs = [x for x in res["runs"] if x["controller"] == c and x["engine"] == "mujoco-physical" and x.get("ok")]
        if runs:
            travel = max(max(x["max_susp_defl_front"], x["max_susp_defl_rear"], x["max_wheel_travel_front"],
                             x["max_wheel_travel_rear"]) for x in runs)
            pitch = max(x["max_pitch_rate"] for x in runs)
            r += [f"{travel:.4f}", "yes" if travel <= THESIS_LIMITS.travel_m and pitch <= THESIS_LIMITS.pitch_rate_rad_s else "**no**"]
        else:
            r += ["–", "–"]
        rows.append(r)
    return ("## 9. Tuned on the nonlinear model\n\n"
            "`lqr-ga-mujoco`: the same GA (PyGAD, log10 q in [−3, 9], R = 1e-7) with fitness from batches of "
            "MuJoCo runs (contact tires, motor limits, Kalman filter; peaks measured in the runs), started "
            "from a random population that includes `lqr-ga`'s weights (**Sim**). Road "
            f"{res['roads'][0]}, {res['duration_s']:g} s, {res['seeds']} seeds per engine here" + tuner_runs(res)
            + ".\n\n" + table(head, rows) + "\n")


def tuner_runs(res) -> str:
    """What the tuner's own fitness runs were (the design file's ``solver``), against the study's."""
    sv = (res.get("nonlinear_tuning") or {}).get("solver")
    if not sv:
        return " (the tuner used other runs: see the design file)"
    margin = sv.get("travel_margin", 0.0)
    # Out of sample only if no (road, seed) of the tuner's is one the study ran it on.
    ran = {(x["road"], x["seed"]) for x in res["runs"] if x["controller"] == "lqr-ga-mujoco"}
    shared = sorted(seed for road, seed in ran if road == sv["road"] and seed in set(sv["seeds"]))
    return (f"; the tuner's fitness runs were {'other ones' if not shared else 'partly these'}: {sv['road']}, "
            f"{len(sv['seeds'])} seeds ({', '.join(map(str, sv['seeds']))}) × {sv['duration_s']:g} s, a "
            f"{sv['population']} × {sv['generations']} GA ({sv['evaluations_runs']:,} runs)"
            + (f", their peak travel held to (1 − {margin:g}) × 0.05 m, since a peak over a few random roads "
               "understates the peak over others" if margin else "")
            + (". Meeting the limits here is therefore out of sample" if not shared else
               f". Seed{'s' if len(shared) > 1 else ''} {', '.join(map(str, shared))} of {sv['road']} the tuner saw "
               "too: meeting the limits there is in sample"))


def hinf_section(res) -> str:
    """Section 5.3: certified γ of our designs; norms, poles, crossover of the printed gains."""
    h = res.get("hinf")
    if not h:
        return ""
    drows = []
    for name, d in h["designs"].items():
        band = "all frequencies" if d["band_hz"] is None else f"{d['band_hz'][0]:g}–{d['band_hz'][1]:g} Hz"
        drows.append([f"`{name}`", band, d["coupling"], fmt(d["gamma"]), fmt(d["gamma_minimised"]),
                      f"{d['phase1_status']} → {d['status']}", fmt(d["rho"], 3), fmt(d["certified_energy_m2_per_s"], 3)])
    nrows = []
    for r in h["rows"]:
        def pair(k):
            if r[f"{k}_sweep"] is None:
                return "unstable"
            kyp = "–" if r[f"{k}_kyp"] is None else fmt(r[f"{k}_kyp"])
            return f"{fmt(r[f'{k}_sweep'])} @ {r[f'{k}_sweep_hz']:.2f} Hz / {kyp}"
        nrows.append([f"`{r['gain']}`", r["coupling"], pair("entire"), pair("band"),
                      fmt(r["max_re"]), fmt(r["min_damping"], 3)])
    cx = "; ".join(f"{lab}: K2 better from **{fmt(c['k2_better_from_hz'], 3)} Hz** (all crossings "
                   f"{', '.join(f'{x:.2f}' for x in c['all_hz'][:6])} Hz)" for lab, c in h["crossover"].items())
    return ("## 10. H∞ (Section 5.3): certified γ, the printed gains' norms and poles, Figure 5.5\n\n"
            "Our designs (`designs/`, **Sim**): γ is the LMI bound of Eq 5.24 / 5.27 (corrected, see "
            "`linear_design/hinf.py`), certified by a solve that ended with status optimal; *minimised* is the "
            "minimising solve's γ (the certificate is at most 0.1 % above it when that solve was inaccurate). "
            "The constraints are certified for road-velocity energies up to the last column [m²/s].\n\n"
            + table(["design", "bound over", "plant coupling", "γ (Sim)", "γ minimised (Sim)", "solver status",
                      "ρ", "certified energy"], drows)
            + "\n\nClosed-loop ‖T_z1w‖ from road velocity [m/s] to [SMA, pitch acceleration] [m/s², rad/s²] of "
            "each gain (**Sim**): dense-sweep peak (a lower bound) / KYP-lemma certificate of the fixed gain "
            "(an upper bound, status optimal); the two bracket the true norm. Printed gains are **Paper** "
            "(Table 5.2), ours from `designs/`.\n\n"
            + table(["gain", "plant coupling", "all frequencies: sweep @ f / KYP", "4–8 Hz: sweep @ f / KYP",
                      "max Re(pole) [1/s]", "min damping ratio"], nrows)
            + f"\n\nFigure 5.5 (closed-loop SMA PSD of K1 vs K2, `figures/fig5_5_crossover.png`; the road spectrum "
            f"cancels in the comparison): {cx}. Thesis: 4–4.5 Hz (Section 5.3; 3 Hz used for switching, "
            "Section 7.2.2; **Paper**).\n")
