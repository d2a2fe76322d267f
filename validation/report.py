"""report.md of the validation study, rendered from the results dictionary.

Every number carries a provenance tag: **Paper** (printed in the thesis),
**Reconstructed** (chosen by us to match the thesis, with the reason), **Sim**
(computed by this project).
"""

from __future__ import annotations

import math
from typing import Any

from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.params import named
from halfcar_mj.road import ISO8608Spectrum
from halfcar_mj.states import STATE_NAMES
from linear_design import thesis
from validation import realcar

#: The engines of the main tables (validation.study.MAIN_ENGINES, here as the report's
#: own list: the report renders any results file, whatever study wrote it).
MAIN_ENGINES = ("linear-thesis", "linear-physical", "mujoco-physical", "mujoco-thesis", "mujoco-realistic")
REALISTIC = "mujoco-realistic"


def road_gd0(c: str) -> float:
    return ISO8608Spectrum(c).gd0


def appendix_f_road_class() -> str:
    """The ISO 8608 class whose mean G_d(n0) is Appendix F's road coefficient (Sim)."""
    return min("ABCDEFGH", key=lambda c: abs(math.log(road_gd0(c) / thesis.APPENDIX_F_ROAD_GD0)))

__all__ = ["render"]

T72_ROWS = (("passive", "passive", "passive"), ("lqr-ga", "thesis-lqr-ga", "lqr-ga"),
            ("lqr-gd", "thesis-lqr-gd", "lqr-gd"), ("hinf-switch", "thesis-hinf-switch", "hinf-switch"),
            ("smc", "smc", "smc"))
#: Section 7.2 limits on the summary keys; the force limit is the study car's two motors'.
_CAR = named("thesis_code")
LIMITS = {"max_pitch_rate": THESIS_LIMITS.pitch_rate_rad_s,
          **{k: THESIS_LIMITS.travel_m for k in ("max_susp_defl_front", "max_susp_defl_rear",
                                                 "max_wheel_travel_front", "max_wheel_travel_rear")},
          "max_force": _CAR.total_force_max}


def _f(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float) and (abs(v) >= 1e4 or (abs(v) < 1e-3 and v != 0)):
        return f"{v:.3g}"
    return f"{v:.{nd}f}"


def _ms(a: dict | None, key: str = "rms_sma", nd: int = 4) -> str:
    if not a or a.get("n_ok", 0) == 0:
        return "diverged" if a else "–"
    m = a[key]
    s = f"{_f(m['mean'], nd)} ± {_f(m['sd'], nd)}"
    return s + (f" ({a['n_ok']}/{a['n']} ok)" if a["n_ok"] < a["n"] else "")


def _agg(res, c, e, road=None):
    return res["aggregates"].get(f"{c}|{e}|{road or res['roads'][0]}")


def _mean(res, c, e, key="rms_sma", road=None):
    a = _agg(res, c, e, road)
    if not a or not a["n_ok"]:
        return None
    return a[key]["mean"]


def _table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


# --- What the findings conclude, each from the numbers it states --------------------

#: Poles "reproduce" Table 7.3 below this deviation [1/s] (its printed 4 decimals; the
#: study's own flag ``reproduces`` uses the same bound).
POLE_TOL = 5e-3
#: MuJoCo's A[8,7] "is" a plant's when it lies within this fraction of the V_x·θ̇ term
#: (the difference of the two plants' A[8,7]) from it: the finite-difference error is
#: ~1e-9 of it, a term present or absent moves it by the whole term.
VX_MATCH_TOL = 0.01
#: A Kalman RMSE "reproduces" Table 7.1's when within this fraction of it.
KALMAN_TOL = 0.10
#: NRMSE above which the MuJoCo SMA no longer follows the linear prediction (Section 7).
NRMSE_LIMIT = 0.10
#: How far a strut may pass its stop's clearance + travel into the solid limit [m]
#: (docs/car.md measures at most 12 mm; tests/test_validation.py allows 15 mm).
STOP_SOFTNESS_M = 0.015
#: How Section 1's candidate roads are named in sentences.
_WEIGHTING = {"wk": "W_k-weighted", "none": "unweighted"}
_COUPLING_TERM = {"thesis": "with", "physical": "without"}


def _words(items: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``: a list as a sentence names it ('' for none)."""
    if len(items) < 2:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def _stability(max_re: float) -> str:
    """'stable' or 'unstable' from the largest real part of the poles [1/s]."""
    return "stable" if max_re < 0 else "unstable"


def _vx_term(lin: dict) -> str:
    """Whether the MuJoCo car's own heave row holds Eq 2.1's V_x·θ̇ term.

    Parameters
    ----------
    lin : dict
        ``results["linearization"]`` (``validation.study.linearization_check``): per
        coupling, A[8,7] of the MuJoCo linearisation and of the Eq 2.9 plant. The
        physical MuJoCo model has nothing injected, so its A[8,7] is the multibody car's.

    Returns
    -------
    str
        ``"absent"`` when MuJoCo's A[8,7] is the physical plant's, ``"present"`` when it
        is the thesis plant's (physical + V_x), ``"neither"`` otherwise.
    """
    ph, th = lin["physical"], lin["thesis"]
    term = abs(th["A87_plant"] - ph["A87_plant"])
    tol = VX_MATCH_TOL * term
    mj = ph["A87_mujoco"]
    near_ph, near_th = abs(mj - ph["A87_plant"]) <= tol, abs(mj - th["A87_plant"]) <= tol
    if near_ph and not near_th:
        return "absent"
    if near_th and not near_ph:
        return "present"
    return "neither"


def _controllers_on(res: dict, e: str, road: str | None = None) -> list[tuple[float, str]]:
    """(mean RMS SMA / passive's, controller) of every controller Section 2's full table has on ``e``.

    That table lists every controller but the ``oracle:`` runs (true states, not a
    controller a car can have); passive is the reference, so it is left out too.
    """
    rd = road or res["roads"][0]
    p0 = _mean(res, "passive", e, road=rd)
    if not p0:
        return []
    out = []
    for k in res["aggregates"]:
        c, eng, r = k.split("|")
        if eng != e or r != rd or c == "passive" or c.startswith("oracle:"):
            continue
        m = _mean(res, c, e, road=rd)
        if m is not None:
            out.append((m / p0, c))
    return sorted(out)


def _paper_best_ratio() -> tuple[float, str]:
    """Table 7.2's best ratio to passive and its row (**Paper**)."""
    pas = thesis.TABLE_7_2_RMS_SMA["passive"]
    return min((v / pas, k) for k, v in thesis.TABLE_7_2_RMS_SMA.items() if k != "passive")


def _class_span(classes: list[str]) -> str:
    """ISO classes as a sentence names them: ``E–H`` for a run of letters, else a list."""
    idx = ["ABCDEFGH".index(k) for k in classes]
    if len(classes) > 2 and idx == list(range(idx[0], idx[0] + len(idx))):
        return f"{classes[0]}–{classes[-1]}"
    return _words(classes)


def _first_departures(res: dict) -> dict[str, str]:
    """Each swept controller's first ISO class where the MuJoCo SMA leaves the linear prediction.

    The class whose mean NRMSE (contact tire) exceeds :data:`NRMSE_LIMIT`, or where the
    linear model went out of range (no NRMSE); controllers that never depart are absent.
    """
    sw = res.get("sweep") or []
    firsts = {}
    for c in sorted({r["controller"] for r in sw}):
        for kc in sorted({r["road_class"] for r in sw}):
            v = [r.get("nrmse_mujoco-physical") for r in sw if r["controller"] == c and r["road_class"] == kc]
            v = [x for x in v if x is not None]
            if not v or sum(v) / len(v) > NRMSE_LIMIT:
                firsts[c] = kc
                break
    return firsts


def _road_section(res) -> str:
    r = res["thesis_road"]
    rows = {}
    for c in r["table"]:
        rows.setdefault(c["road_class"], {})[(c["weighting"], c["coupling"])] = c["rms"]
    head = ["ISO class (geometric mean)", "unweighted, thesis", "unweighted, physical", "W_k, thesis", "W_k, physical"]
    tab = [[k] + [_f(v[(w, cp)]) for w, cp in (("none", "thesis"), ("none", "physical"), ("wk", "thesis"),
                                               ("wk", "physical"))] for k, v in rows.items()]
    tr, tx, lit, code = r["thesis_road"], r["text_road"], r["literal_code_cost_road"], r["code_road"]
    any72 = r["closest_any_to_table_7_2"]
    # Appendix F writes the thesis coupling and an unweighted cost: whether the closest
    # candidate is that combination decides what its near miss says.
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

{_table(head, tab)}

* Closest to the text's 0.4066: class {tx['road_class']}, weighting {tx['weighting']}, coupling
  {tx['coupling']}: {_f(tx['rms'])} m/s² (**Sim**), {tx['rel_error'] * 100:+.2f} % — so the text's passive value is ISO class {tx['road_class']}, {_WEIGHTING.get(tx['weighting'], tx['weighting'])}.
* Closest to Table 7.2's 0.4787 over all {len(r['table'])} candidates: class {any72['road_class']}, {any72['weighting']},
  {any72['coupling']}: {_f(any72['rms'])} ({any72['rel_error'] * 100:+.1f} %, **Sim**) — a near miss of a
  {support}.
* With Appendix F's literal cost (unweighted, thesis coupling): class {lit['road_class']},
  {_f(lit['rms'])} ({lit['rel_error'] * 100:+.1f} %, **Sim**); neighbouring classes differ by a factor {step:.3g}.
* Appendix F's own road emulated (white noise of variance 0.262144·V_x per 10 ms, mean
  removed, through 1/(s+2), displacement into ẋ3/ẋ4, rear zeroed for τ, 20 s, passive,
  thesis coupling): RMS of SMA {_f(code['mean'])} ± {_f(code['sd'])} m/s² over {code['seeds']} seeds (**Sim**);
  Table 7.2's 0.4787 {'lies' if r['code_road_contains_table_7_2'] else 'does not lie'} within 2 sd —
  {'so the printed value is consistent with one draw of the code' + chr(39) + 's random road' if r['code_road_contains_table_7_2'] else 'so the printed value is not explained by the code' + chr(39) + 's road'}.
* **Study's thesis road (Reconstructed): `{tr['spec']}`** — {tr['why']}. Its prediction for
  Table 7.2's passive value is {_f(tr['rms'])} ({tr['rel_error'] * 100:+.1f} %, **Sim**). Roads run: {', '.join(f'`{x}`' for x in res['roads'])}.
"""


def _t72_section(res) -> str:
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
                a = _agg(res, name, e)
                r.append(_ms(a))
                m, p0 = _mean(res, name, e), _mean(res, "passive", e)
                r.append(_f(m / p0, 3) if m is not None and p0 else "–")
            rows.append(r)
        parts.append(f"### {label}\n\n" + _table(head, rows) + "\n")
    # all controllers, all roads
    head = ["controller", "road"] + [f"{e} (Sim)" for e in engines]
    rows = []
    for rd in res["roads"]:
        for c in sorted({k.split("|")[0] for k in res["aggregates"] if not k.startswith("oracle:")}):
            if not any(_agg(res, c, e, rd) for e in engines):
                continue
            rows.append([f"`{c}`", rd] + [_ms(_agg(res, c, e, rd)) for e in engines])
    parts.append("### Every controller (RMS of SMA, mean ± sd)\n\n" + _table(head, rows) + "\n")
    return "\n".join(parts)


def _poles_section(res) -> str:
    rows = []
    for p in res["poles"]:
        extra = ""
        if p["name"] == "passive":
            extra = (f"physical coupling: {_f(p['max_dev_physical'])}; printed Eq 2.9 (+b in row 4): "
                     f"{'stable' if p['printed_eq_2_9_stable'] else 'UNSTABLE'}, max Re {_f(p['printed_eq_2_9_max_re'])}")
        else:
            extra = f"best of 8 variants: {p['best_variant']} → {_f(p['best_variant_dev'])}"
        rows.append([p["name"], _f(p["max_dev"]), "yes" if p["reproduces"] else "**no**",
                     "yes" if p["stable"] else "no", extra])
    return ("## 3. Table 7.3: closed-loop poles of the printed gains\n\n"
            "Printed gains (Tables 5.1, 5.2, **Paper**) on the thesis plant (coupling thesis, c_r = 50 active, "
            "c_r = 1000 passive, Appendix F's row 4), each set of poles matched to Table 7.3's (**Paper**); "
            "max |computed − printed| [1/s] (**Sim**); reproduces means < 5e-3 (the printed 4 decimals).\n\n"
            + _table(["gain", "max deviation (Sim)", "reproduces", "stable", "notes (Sim)"], rows) + "\n")


def _kalman_section(res) -> str:
    if not res.get("kalman"):
        return ""
    ref = thesis.TABLE_7_1_KALMAN_RMSE
    cases = [k for k in res["kalman"] if k.get("ok")]
    head = ["state", "Table 7.1 ×10⁻³ (Paper)"] + [f"{k['controller']} on {k['engine']} ×10⁻³ (Sim)" for k in cases]
    rows = []
    if cases:
        for i, row in enumerate(cases[0]["rows"]):
            rows.append([row["state"], _f(ref.get(row["state"], (None,))[0])] +
                        [_f(k["rows"][i]["rmse_e3"]) + f" ({_f(k['rows'][i]['percent_of_rms'], 1)} % of RMS)"
                         for k in cases])
    bad = [f"{k['controller']} on {k['engine']}: {k.get('error')}" for k in res["kalman"] if not k.get("ok")]
    return ("## 4. Table 7.1: Kalman filter RMSE\n\n"
            f"Seed 0, road {res['roads'][0]}, {res['duration_s']:g} s; filter in the loop (its model: the gain's design "
            "coupling) (**Sim**).\n\n" + _table(head, rows) + "\n" + ("\nFailed: " + "; ".join(bad) + "\n" if bad else ""))


def _constraints_section(res) -> str:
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
        rows.append([f"`{c}`", e, _f(m["max_pitch_rate"], 3),
                     f"{_f(m['max_susp_defl_front'], 3)}/{_f(m['max_susp_defl_rear'], 3)}",
                     f"{_f(m['max_wheel_travel_front'], 4)}/{_f(m['max_wheel_travel_rear'], 4)}",
                     f"{m['max_force']:.0f}", _f(a["saturated_fraction"]["mean"], 3),
                     f"{_f(a['liftoff_fraction_front']['mean'], 3)}/{_f(a['liftoff_fraction_rear']['mean'], 3)}",
                     str(a["comfort_line_worst"] or "none met"), "yes" if ok else "**no**"])
    return ("## 5. Constraint checks (Section 7.2)\n\n"
            f"Road {rd}, the worst run's maximum over the seeds (a limit is met only if every run meets it; "
            "**Sim**). Limits (**Paper**): pitch rate "
            f"≤ {THESIS_LIMITS.pitch_rate_rad_s:g} rad/s, deflections and wheel travels ≤ {THESIS_LIMITS.travel_m:g} m, "
            f"total force ≤ {_CAR.total_force_max:.0f} N ({_CAR.motor_force_max:.0f} N per motor). Comfort line: strictest "
            "ISO 2631 (1985) PSD boundary (8h < 4h < 1h) that the W_k-weighted Welch PSD of SMA meets on 1–50 Hz.\n\n"
            + _table(head, rows) + "\n" + _stops_note(res))


def _on_stop(run: dict) -> bool:
    """Whether a run spent any time on a bump or rebound stop (its summary's stop fractions)."""
    return max(run.get("stop_fraction_front") or 0.0, run.get("stop_fraction_rear") or 0.0) > 0.0


def _stops_note(res: dict) -> str:
    """How many of the study's runs reach the stops, counted from every run's summary (**Sim**).

    The MuJoCo cars have progressive stops; the linear engine has none, and its stop
    fraction is the time it spends beyond the stops' clearances.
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
    hit_main = [x for x in main if _on_stop(x)]
    who = sorted({x["controller"] for x in hit_main})
    prm = named(res.get("params") or "thesis_code")
    return (f"\nStops (**Sim**): {sum(map(_on_stop, runs))} of the {len(runs)} completed runs"
            + (f" ({n_bad} diverged)" if n_bad else "") + " spend time on a bump or rebound "
            f"stop ({_words(sorted({f'{prm.bump_stop_clearance:g} m', f'{prm.rebound_stop_clearance:g} m'}))} "
            "from static): "
            f"{sum(map(_on_stop, mj))} of {len(mj)} MuJoCo runs, {sum(map(_on_stop, lin))} of {len(lin)} linear runs "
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


def _decomp_section(res) -> str:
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
            + _table(head, rows) + "\n" + _diverged_note(res))


def _diverged_note(res) -> str:
    bad = [r for r in res["runs"] if not r.get("ok")]
    if not bad:
        return ""
    lines = [f"- `{r['controller']}` on {r['engine']}, {r['road']}, seed {r['seed']}: {r['error']}" for r in bad]
    return ("\nRuns that diverged (excluded from the means above; **Sim**):\n\n" + "\n".join(lines[:40])
            + (f"\n- … and {len(lines) - 40} more" if len(lines) > 40 else "") + "\n")


def _sweep_section(res) -> str:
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
                # The linear reference went beyond 0.5 m of deflection or travel (it has no
                # stops): no linear prediction holds there. The MuJoCo car, which has stops,
                # still ran: its own numbers.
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
    # The realistic car over the same classes: every cell a run (its stops hold the
    # struts), with its distance from the linear prediction where that exists.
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
    # A strut ends at its stop's clearance plus travel; a larger "travel" in a class is
    # then a wheel's gap above the road. Which classes those are comes from the runs.
    prm = (res.get("realistic") or {}).get("params") or {}
    reach = max((prm.get(f"{s}_stop_clearance", 0.0) + prm.get(f"{s}_stop_travel", 0.0) for s in ("bump", "rebound")),
                default=0.0)
    gap_classes = [k for k in classes if reach and any(
        (x.get(f"max_travel_{REALISTIC}") or 0.0) > reach + STOP_SOFTNESS_M for x in sw if x["road_class"] == k)]
    gap = (f" (on class{'es' if len(gap_classes) > 1 else ''} {_class_span(gap_classes)} the largest travel exceeds the "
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
                      + _table(["controller"] + classes, real_rows) + "\n")
    return ("## 7. Amplitude sweep: where the linear prediction stops holding\n\n"
            "NRMSE of the SMA time series of MuJoCo (physical coupling, contact tire; in brackets: linear tire) "
            "against the linear-physical engine on the same road and noise seed, ISO classes at the geometric "
            "mean, 40 km/h (**Sim**); lift-off = max fraction of samples with an axle off the road.\n\n"
            + _table(head, rows) + "\n" + real_table)


def _nonlinear_tuning_section(res) -> str:
    """The LQR tuned on MuJoCo (designs/lqr-ga-mujoco.json) beside the linear-tuned one."""
    engines = [e for e in ("linear-physical", "mujoco-physical", "mujoco-thesis")
               if any(k.split("|")[1] == e for k in res["aggregates"])]
    if not any(k.startswith("lqr-ga-mujoco|") for k in res["aggregates"]):
        return ""
    head = ["design"] + [f"{e}: RMS SMA (Sim)" for e in engines] + ["mujoco-physical: max travel/defl [m]", "limits met"]
    rows = []
    for c in ("lqr-ga", "lqr-ga-mujoco"):
        r = [f"`{c}`"] + [_ms(_agg(res, c, e)) for e in engines]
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
            f"{res['roads'][0]}, {res['duration_s']:g} s, {res['seeds']} seeds per engine here" + _tuner_runs(res)
            + ".\n\n" + _table(head, rows) + "\n")


def _tuner_runs(res) -> str:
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


def _gain_groups(res) -> tuple[list[str], list[tuple[str, str, float]], list[dict], int]:
    """The printed gains by what Section 3 found.

    Returns
    -------
    rep : list of str
        Gains whose poles reproduce Table 7.3 as printed.
    by_variant : list of (str, str, float)
        Gains that do only under a variant: (gain, variant, deviation [1/s]).
    never : list of dict
        Pole rows of the gains that do under none of the variants.
    n_variants : int
        How many variants each gain was tried under.
    """
    gains = [p for p in res["poles"] if p["name"] != "passive"]
    rep = [p["name"] for p in gains if p["reproduces"]]
    by_variant = [(p["name"], p["best_variant"], p["best_variant_dev"]) for p in gains
                  if not p["reproduces"] and p.get("best_variant_dev", math.inf) < POLE_TOL]
    never = [p for p in gains if not p["reproduces"] and p.get("best_variant_dev", math.inf) >= POLE_TOL]
    return rep, by_variant, never, max((len(p.get("variants") or {}) for p in gains), default=0)


def _finding_eq29(res) -> str:
    """Finding 1: Eq 2.9's sign of b in row 4, and whether the passive poles need the V_x term."""
    pas = {p["name"]: p for p in res["poles"]}["passive"]
    match, printed_stable = pas["max_dev"] < POLE_TOL, pas["printed_eq_2_9_stable"]
    printed = (f"with Eq 2.9's printed +b the passive plant is {_stability(pas['printed_eq_2_9_max_re'])} (max Re "
               f"{_f(pas['printed_eq_2_9_max_re'])} 1/s, **Sim**)")
    if match and not printed_stable:
        head, verdict = "Eq 2.9 has a sign typo in row 4 (+b where Appendix F has −b).", \
            ": the printed equation has a sign typo."
    elif match:
        head, verdict = "Appendix F's −b in row 4 of Eq 2.9 reproduces Table 7.3.", \
            ": stability alone does not tell which sign is the typo."
    else:
        head, verdict = "Appendix F's −b in row 4 of Eq 2.9 does not reproduce Table 7.3.", "."
    fit = (f"match Table 7.3 to {_f(pas['max_dev'])} 1/s" if match else
           f"deviate from Table 7.3 by up to {_f(pas['max_dev'])} 1/s")
    dev_ph = pas["max_dev_physical"]
    if not match:
        vx = f"Without the V_x·θ̇ term the deviation is {_f(dev_ph)} 1/s."
    elif dev_ph >= POLE_TOL:
        vx = f"The passive poles need the V_x·θ̇ term: without it the deviation is {_f(dev_ph)} 1/s."
    else:
        vx = f"The passive poles do not need the V_x·θ̇ term: without it they match too ({_f(dev_ph)} 1/s)."
    return (f"1. **{head}** With Appendix F's −b the passive poles {fit} (**Sim** vs **Paper**); "
            f"{printed}{verdict} {vx}")


def _finding_gains(res) -> str:
    """Finding 2: which printed gains produce their Table 7.3 poles, as printed or under a variant."""
    rep, by_variant, never, nv = _gain_groups(res)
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
                + "; ".join(f"{g} ({v}: {_f(d, 3)})" for g, v, d in by_variant) + ".")
    if never or not by_variant:
        nrep = [f"{p['name']} ({_f(p['max_dev'], 3)}; best variant {_f(p['best_variant_dev'], 3)})" for p in never]
        out += (f" Do not, as printed or under any of {nv} variants (u = ±Kx, c_r ∈ {{50, 1000}}, "
                f"either coupling), max deviation [1/s] (**Sim**): {'; '.join(nrep) or 'none'}.")
    return out


def _finding_vx(res) -> str:
    """Finding 3: whether the MuJoCo car's own linearisation has Eq 2.1's V_x·θ̇ heave term."""
    lin = res["linearization"]
    ph, th = lin["physical"], lin["thesis"]
    verdict = _vx_term(lin)
    term = th["A87_plant"] - ph["A87_plant"]
    if verdict == "absent":
        out = ("3. **The V_x·θ̇ heave term of Eq 2.1 is a modelling error.** The MuJoCo linearisation of the "
               f"multibody car has A[8,7] = {_f(ph['A87_mujoco'])} vs the physical plant's {_f(ph['A87_plant'])} "
               f"(max |ΔA| {_f(ph['max_abs_A_diff'])}, **Sim**): a car moving at constant speed has no such term; ")
    elif verdict == "present":
        out = ("3. **The V_x·θ̇ heave term of Eq 2.1 is in the multibody car too.** The MuJoCo linearisation of the "
               f"multibody car, nothing injected, has A[8,7] = {_f(ph['A87_mujoco'])}: the thesis plant's "
               f"{_f(th['A87_plant'])} (the physical plant's {_f(ph['A87_plant'])} + V_x {_f(term)}), not the "
               f"physical plant's (max |ΔA| to it {_f(ph['max_abs_A_diff'])}, **Sim**), so Eq 2.1's term is what "
               "the car moving at constant speed has; ")
    else:
        out = ("3. **The MuJoCo car's heave row matches neither plant.** The MuJoCo linearisation of the multibody "
               f"car has A[8,7] = {_f(ph['A87_mujoco'])}, the physical plant {_f(ph['A87_plant'])}, the thesis plant "
               f"{_f(th['A87_plant'])} (its V_x term {_f(term)}; max |ΔA| to the physical plant "
               f"{_f(ph['max_abs_A_diff'])}, **Sim**): it neither confirms nor rules out Eq 2.1's term; ")
    injected = abs(th["A87_mujoco"] - th["A87_plant"]) <= VX_MATCH_TOL * abs(term)
    if verdict == "absent":
        out += ("MuJoCo reproduces the thesis' +V_x only when it is injected as a force" if injected else
                "injected as a force, the term does not reproduce the thesis plant in MuJoCo")
    else:
        out += ("with the term injected as a force MuJoCo matches the thesis plant" if injected else
                "with the term injected as a force on top MuJoCo no longer matches the thesis plant")
    return (out + f" (A[8,7] {_f(th['A87_mujoco'])}, thesis plant {_f(th['A87_plant'])}). Open loop, active c_r = 50: "
            f"max Re pole {_f(th['max_re_pole_plant'])} 1/s with the term ({_stability(th['max_re_pole_plant'])}) "
            f"vs {_f(ph['max_re_pole_plant'])} without ({_stability(ph['max_re_pole_plant'])}; **Sim**).")


def _finding_roads(res) -> str:
    """Finding 5: what Table 7.2's passive value and the text's are, from Section 1's matches."""
    road = res["thesis_road"]
    code, tr, tx = road["code_road"], road["thesis_road"], road["text_road"]
    t72 = road.get("table_7_2_passive", thesis.TABLE_7_2_RMS_SMA["passive"])
    txt = road.get("text_7_2_3_passive", thesis.TEXT_7_2_3_PASSIVE_RMS)
    draw = road["code_road_contains_table_7_2"]
    return (f"5. **Table 7.2's passive {t72:.4f} {'is' if draw else 'is not'} one draw of Appendix F's road; the "
            f"text's {txt:.4f} is ISO class {tx['road_class']}, {_WEIGHTING.get(tx['weighting'], tx['weighting'])}, "
            f"{_COUPLING_TERM.get(tx['coupling'], tx['coupling'])} the V_x·θ̇ term.** Table 7.2's {t72:.4f} (**Paper**) "
            f"{'lies' if draw else 'does not lie'} within 2 sd of the code road's "
            f"{_f(code['mean'])} ± {_f(code['sd'])} (**Sim**). The text's {txt:.4f} (**Paper**) is class "
            f"{tx['road_class']}, {_WEIGHTING.get(tx['weighting'], tx['weighting'])}, {tx['coupling']} coupling: "
            f"{_f(tx['rms'])} ({tx['rel_error'] * 100:+.2f} %, **Sim**). "
            f"The study's road `{tr['spec']}` is **Reconstructed** from that match.")


def _printed_ratio_hits(res) -> list[tuple[str, str, str, float, float, bool]]:
    """Every Table 7.2 row, gain and main engine whose ratio to passive is at most the printed one.

    Returns (row, controller, engine, ratio (**Sim**), printed ratio (**Paper**), whether
    the controller is our design) for the printed gains and our designs of
    :data:`T72_ROWS`, on every main engine the results have.
    """
    pas_paper = thesis.TABLE_7_2_RMS_SMA["passive"]
    engines = [e for e in MAIN_ENGINES if any(k.split("|")[1] == e for k in res["aggregates"])]
    hits = []
    for e in engines:
        p0 = _mean(res, "passive", e)
        if not p0:
            continue
        for key, pr, ours in T72_ROWS[1:]:
            target = thesis.TABLE_7_2_RMS_SMA[key] / pas_paper
            for c in dict.fromkeys((pr, ours)):
                m = _mean(res, c, e)
                if m is not None and m / p0 <= target:
                    hits.append((key, c, e, m / p0, target, c == ours))
    return hits


def _finding_table_7_2(res) -> str:
    """Finding 6: Table 7.2 on the nonlinear model, and which ratios to passive are reached."""
    e = "mujoco-physical"
    vals = []
    for key, pr, ours in T72_ROWS:
        m1, m2 = _mean(res, pr, e), _mean(res, ours, e)
        vals.append(f"{key}: Paper {thesis.TABLE_7_2_RMS_SMA[key]:.4f}, printed {_f(m1)}, ours {_f(m2)}")
    hits = _printed_ratio_hits(res)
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

    At each controller's first departing class the linear-tire MuJoCo car tells the
    causes apart: it cannot lift off, so if it still follows the linear prediction
    (NRMSE ≤ :data:`NRMSE_LIMIT`), lift-off is the cause; if it departs too, something
    else (the multibody car, switching, ...) does.
    """
    sw = res.get("sweep") or []
    if not sw:
        return ""
    firsts = _first_departures(res)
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
    # The loop of gain and filter is to blame only if true states keep every run and the
    # linear engine, with the filter, also goes beyond the travel limit.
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
               + _words([x for x, bad in (("it diverges with true states too", not oracle_clean),
                                          (f"the linear engine stays within {THESIS_LIMITS.travel_m:g} m",
                                           not linear_large)) if bad]) + ". ")
    return ("9. **Motor limit as a safeguard (Sim):** without the "
            f"{_CAR.motor_force_max:.0f} N limit (engines *-nosat; a "
            "deflection or travel beyond 0.5 m counts as diverged, Section 6) — " + "; ".join(parts) + ". "
            + why + "Slow dynamics of that loop (**Sim**): the filter's slowest pole "
            f"{sm['pole']:.5f} per 10 ms tick (τ ≈ {sm['tau_s']:.0f} s; mode {', '.join(sm['states'])}, a "
            "common vertical velocity the accelerometers and pitch gyro hardly observe) and the gain's "
            f"slowest closed-loop pole (max Re, physical plant: {slow_txt or 'see Section 10'}). With the "
            "limit, " + (f"{n_lim_bad} MuJoCo (contact tire) runs diverged." if n_lim_bad else
                         "every MuJoCo (contact tire) run completes.") + "\n")


def _findings(res) -> str:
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
        f"{_f(code['mean'])} ± {_f(code['sd'])} m/s² (**Sim**).")
    lines += [_finding_roads(res), _finding_table_7_2(res)]
    lines += [x for x in (_finding_kalman(res), _finding_sweep(res), _finding_nosat(res)) if x]
    return "\n".join(lines) + "\n"


def _hinf_section(res) -> str:
    """Section 5.3: certified γ of our designs; norms, poles, crossover of the printed gains."""
    h = res.get("hinf")
    if not h:
        return ""
    drows = []
    for name, d in h["designs"].items():
        band = "all frequencies" if d["band_hz"] is None else f"{d['band_hz'][0]:g}–{d['band_hz'][1]:g} Hz"
        drows.append([f"`{name}`", band, d["coupling"], _f(d["gamma"]), _f(d["gamma_minimised"]),
                      f"{d['phase1_status']} → {d['status']}", _f(d["rho"], 3), _f(d["certified_energy_m2_per_s"], 3)])
    nrows = []
    for r in h["rows"]:
        def pair(k):
            if r[f"{k}_sweep"] is None:
                return "unstable"
            kyp = "–" if r[f"{k}_kyp"] is None else _f(r[f"{k}_kyp"])
            return f"{_f(r[f'{k}_sweep'])} @ {r[f'{k}_sweep_hz']:.2f} Hz / {kyp}"
        nrows.append([f"`{r['gain']}`", r["coupling"], pair("entire"), pair("band"),
                      _f(r["max_re"]), _f(r["min_damping"], 3)])
    cx = "; ".join(f"{lab}: K2 better from **{_f(c['k2_better_from_hz'], 3)} Hz** (all crossings "
                   f"{', '.join(f'{x:.2f}' for x in c['all_hz'][:6])} Hz)" for lab, c in h["crossover"].items())
    return ("## 10. H∞ (Section 5.3): certified γ, the printed gains' norms and poles, Figure 5.5\n\n"
            "Our designs (`designs/`, **Sim**): γ is the LMI bound of Eq 5.24 / 5.27 (corrected, see "
            "`linear_design/hinf.py`), certified by a solve that ended with status optimal; *minimised* is the "
            "minimising solve's γ (the certificate is at most 0.1 % above it when that solve was inaccurate). "
            "The constraints are certified for road-velocity energies up to the last column [m²/s].\n\n"
            + _table(["design", "bound over", "plant coupling", "γ (Sim)", "γ minimised (Sim)", "solver status",
                      "ρ", "certified energy"], drows)
            + "\n\nClosed-loop ‖T_z1w‖ from road velocity [m/s] to [SMA, pitch acceleration] [m/s², rad/s²] of "
            "each gain (**Sim**): dense-sweep peak (a lower bound) / KYP-lemma certificate of the fixed gain "
            "(an upper bound, status optimal); the two bracket the true norm. Printed gains are **Paper** "
            "(Table 5.2), ours from `designs/`.\n\n"
            + _table(["gain", "plant coupling", "all frequencies: sweep @ f / KYP", "4–8 Hz: sweep @ f / KYP",
                      "max Re(pole) [1/s]", "min damping ratio"], nrows)
            + f"\n\nFigure 5.5 (closed-loop SMA PSD of K1 vs K2, `figures/fig5_5_crossover.png`; the road spectrum "
            f"cancels in the comparison): {cx}. Thesis: 4–4.5 Hz (Section 5.3; 3 Hz used for switching, "
            "Section 7.2.2; **Paper**).\n")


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
    base = _agg(res, "passive", e)
    if base and base["n_ok"]:
        rd = res["roads"][0]
        good = []
        for k, a in res["aggregates"].items():
            c, eng, r = k.split("|")
            if eng != e or r != rd or c == "passive" or not a["n_ok"]:
                continue
            ok, _ = _limits_met_every_run(res, c, e, rd)
            if ok and a["rms_pitch_acc"]["mean"] <= base["rms_pitch_acc"]["mean"]:
                good.append((a["rms_sma"]["mean"] / base["rms_sma"]["mean"], c))
        if good:
            r, c = min(good)
            out.append(f"- **The target on MuJoCo:** with every limit met in every run and pitch no worse than passive, "
                       f"the best design is `{c}` at {r:.3f} × passive RMS heave (target 0.38: "
                       f"{'met' if r <= 0.38 else 'missed'}). Section 13.")
    return out


def _summary_vx(res) -> str:
    """Summary line of finding 3: the V_x·θ̇ heave term and the open-loop stability it brings."""
    lin = res["linearization"]
    ph, th = lin["physical"], lin["thesis"]
    verdict = _vx_term(lin)
    head = {"absent": "The thesis' plant has a heave term a real car does not have.",
            "present": "The thesis' V_x·θ̇ heave term is in the multibody car too.",
            "neither": "The MuJoCo car's heave row matches neither plant."}[verdict]
    return (f"- **{head}** The MuJoCo car's linearisation has A[8,7] = {_f(ph['A87_mujoco'])}, the thesis' Eq 2.1 "
            f"{_f(th['A87_plant'])}"
            + ("" if verdict == "absent" else f", the plant without the term {_f(ph['A87_plant'])}")
            + f"; with it the active car is open-loop {_stability(th['max_re_pole_plant'])} (max Re "
            f"{_f(th['max_re_pole_plant'])} 1/s), without it {_stability(ph['max_re_pole_plant'])} "
            f"({_f(ph['max_re_pole_plant'])} 1/s). Section 8, finding 3.")


def _summary_gains(res) -> str:
    """Summary line of Section 3: how many printed gains produce their printed poles."""
    rep, by_variant, never, nv = _gain_groups(res)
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
    cands = _controllers_on(res, e)
    if not cands:
        return ""
    r, c = cands[0]
    paper, paper_row = _paper_best_ratio()
    return (f"- **The published comfort gains are {'not ' if r > paper else ''}reached on the nonlinear car.** Best "
            f"of the {len(cands)} controllers the study runs on {e}, road `{res['roads'][0]}` (Section 2, every "
            f"controller): `{c}` at {r:.3f} × passive RMS SMA (**Sim**); the thesis' best ratio is {paper:.3f} "
            f"({paper_row}, **Paper**). Section 2.")


def _summary(res) -> str:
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
                 f"{txt:.4f} m/s² is class {tx['road_class']} {_WEIGHTING.get(tx['weighting'], tx['weighting'])} "
                 f"{_COUPLING_TERM.get(tx['coupling'], tx['coupling'])} the V_x term ({tx['rel_error'] * 100:+.2f} %); "
                 f"Table 7.2's {t72:.4f} "
                 + ("is consistent with" if road["code_road_contains_table_7_2"] else "is not explained by")
                 + " one draw of Appendix F's random road. Sections 1 and 8.")
    firsts = [f"`{c}` {k}" for c, k in _first_departures(res).items()]
    if firsts:
        lines.append("- **Where the linear prediction stops holding:** the first ISO class whose MuJoCo SMA "
                     "departs from the linear engine's by NRMSE > 10 %: " + ", ".join(firsts) + ". Section 7.")
    lines += _summary_tradeoff(res)
    lines += _summary_rl(res)
    return "\n".join(lines) + "\n"


def _summary_rl(res) -> list[str]:
    """The learned policy in one line: its heave on the trained class, an unseen one, the realistic car."""
    e, rd = "mujoco-physical", res["roads"][0]
    rl, pas = _mean(res, "rl", e), _mean(res, "passive", e)
    if not (rl and pas and res.get("rl")):
        return []
    ok, _ = _limits_met_every_run(res, "rl", e, rd)
    peers = [(c, _mean(res, c, e)) for c in ("lqg", "mpc-preview")]
    peers = [(c, m / pas) for c, m in peers if m]
    sw = [x for x in res.get("sweep") or [] if x["controller"] in ("rl", "passive")]
    worse = []
    for k in sorted({x["road_class"] for x in sw}):
        mine = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == "rl" and x["road_class"] == k]
        base = [x.get(f"rms_sma_{e}") for x in sw if x["controller"] == "passive" and x["road_class"] == k]
        if mine and base and None not in mine + base and sum(mine) > sum(base):
            worse.append(f"{k} ({sum(mine) / sum(base):.2f})")
    real, real_pas = _mean(res, "rl", REALISTIC), _mean(res, "passive", REALISTIC)
    tr = res["rl"]["trained"]
    trained = ", ".join(tr.get("roads", []))
    # "unseen" and "rougher" from the trained roads: an ISO class is seen if an
    # ``iso:<class>`` road was trained on, rougher if its letter is past every trained one.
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


def _real_car_section(res) -> str:
    """What a real car changes: conclusions first, then the evidence."""
    real = res.get("realistic")
    if not real or not any(k.split("|")[1] == REALISTIC for k in res["aggregates"]):
        return ""
    rd = res["roads"][0]
    el_engines = real["element_engines"]
    ctrls = [c for c in real["element_controllers"] if _agg(res, c, "mujoco-physical")]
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
    decomposition = _table(["controller"] + [f"{e} (Sim)" for e in el_engines] + ["all: realistic car (Sim)"], rows)
    # Every controller: thesis car vs realistic car.
    t_rows, ratio = [], {}
    pas_t, pas_r = _mean(res, "passive", "mujoco-physical"), _mean(res, "passive", REALISTIC)
    for c in sorted({k.split("|")[0] for k in res["aggregates"] if k.split("|")[1] == REALISTIC
                     and not k.startswith("oracle:")}):
        mt, mr = _mean(res, c, "mujoco-physical"), _mean(res, c, REALISTIC)
        a = _agg(res, c, REALISTIC)
        worst = None
        runs = [x for x in res["runs"] if x["controller"] == c and x["engine"] == REALISTIC and x["road"] == rd
                and x.get("ok")]
        if runs:
            worst = max(max(x[k] for k in ("max_susp_defl_front", "max_susp_defl_rear", "max_wheel_travel_front",
                                            "max_wheel_travel_rear")) for x in runs)
        if mr is not None and mt:
            ratio[c] = mr / mt
        t_rows.append([f"`{c}`", _ms(_agg(res, c, "mujoco-physical")), _ms(a),
                       _f(mr / mt, 3) if mr is not None and mt else "–",
                       _f(mr / pas_r, 3) if mr is not None and pas_r else "–",
                       _f(worst, 4), _f(a["saturated_fraction"]["mean"], 3) if a and a["n_ok"] else "–"])
    per_ctrl = _table(["controller", "thesis car: RMS SMA (Sim)", "realistic car: RMS SMA (Sim)", "realistic / thesis car",
                       "realistic / its passive", "worst run's max travel [m]", "saturated fraction"], t_rows)
    # Designs on the right plant.
    d = real.get("designs") or {}
    d_rows = []
    for name in ("lqr-realistic-lin", "lqr-realistic-eq29"):
        a = _agg(res, name, REALISTIC)
        if a:
            d_rows.append([f"`{name}`", d.get("source", {}).get(name, ""), _ms(a),
                           _f(a["max_susp_defl_rear"]["max"], 4) if a["n_ok"] else "–"])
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
                     f"({_f(pas_t)} → {_f(pas_r)} m/s²).")
        beaten = [c for c in ratio if c != "passive" and pas_r and _mean(res, c, REALISTIC) is not None
                  and _mean(res, c, REALISTIC) > pas_r]
        if beaten:
            lines.append(f"- Designs that are **worse than the passive car** on the realistic car: "
                         f"{', '.join(f'`{c}`' for c in sorted(beaten))}.")
    if design_pair and design_pair[0] is not None:
        a, b, _, _ = design_pair
        lines.append(f"- The realistic car's own MuJoCo linearisation differs from Eq 2.9 at rest by at most "
                     f"{_f(d.get('max_abs_dA'))} in A (entry {d.get('dA_at')}: {_dA_entry(res)}) and "
                     f"{_f(d.get('max_abs_dB'))} in B: stops and the motor envelope are not engaged at rest, the "
                     "kinked dampers linearise to their mean slope. An LQR with `lqr-ga`'s weights designed on it gives "
                     f"{_f(b)} m/s² on the realistic car, the one designed on Eq 2.9 {_f(a)} ({(b / a - 1) * 100:+.1f} %)"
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
        lines.append("### Designs on the right plant\n\n" + _table(["design", "plant", "realistic car: RMS SMA (Sim)",
                                                                    "worst run's max rear deflection [m] (Sim)"], d_rows) + "\n")
    lines.append(_sensor_table(res))
    lines.append(_events_table(res))
    return "\n".join(lines) + "\n"


def _dA_entry(res) -> str:
    """What the largest |ΔA| entry between the realistic car's linearisation and Eq 2.9 is.

    Named by its states; "tire damping" only where the entry is an unsprung velocity's
    own term and its size is the realistic tire's damping over the unsprung mass (the
    term Eq 2.9 lacks).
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

    ``a``, ``b``: RMS SMA on the realistic car of the LQR designed on Eq 2.9 and of the one
    designed on the realistic car's linearisation. The cost is ``a`` less ``lqr-ga`` on the
    thesis car; the share recovered says whether the loss is in the plant at rest.
    """
    t = _mean(res, "lqr-ga", "mujoco-physical")
    if t is None or a - t <= 0:
        return ""
    share = (a - b) / (a - t)
    tail = (f", recovering {share * 100:.0f} % of the {a - t:.4f} m/s² the realistic car adds to `lqr-ga`'s "
            f"{_f(t)} on the thesis car: ")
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
    hit = [x for x in runs if _on_stop(x)]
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
            "40 Hz + 1 ms.\n\n" + _table(["controller"] + variants, rows) + "\n")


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
        parts.append(f"**{name}** (`{road}`)\n\n" + _table(["km/h", "controller"] + engines, rows) + "\n")
    return "\n".join(parts)


def _frontier_section(res) -> str:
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
             f"{_f(pas['heave'])} m/s², pitch {_f(pas['pitch'])} rad/s², rear travel {_f(pas['travel_rear'], 5)} m, "
             f"rear tire load {_f(pas['tire_rear'])} of static) (**Sim**). *Preview*: the gain also uses the road "
             "between the wheels, known from the front wheel's passage.\n"]
    head = ["rear travel ≤", "heave (no preview)", "pitch", "travel", "tire load", "heave (preview)", "pitch", "travel",
            "tire load"]
    rows = []
    for t in (1.0, 2.0, 3.0):
        r = [f"{t:g} × passive"]
        for preview in (False, True):
            hit = next((x for x in fr["table"] if x["preview"] == preview and x["travel_max"] == t), None)
            r += [_f(v, 3) for v in hit["ratio"]] if hit and hit["ratio"] else ["infeasible"] + ["–"] * 3
        rows.append(r)
    lines.append("### The frontier's heave at pitch ≤ passive\n\n" + _table(head, rows) + "\n")
    rows = []
    for c in fr["thesis_claims"]:
        lp, lt = c["least_pitch"], c["least_travel"]
        rows.append([f"{c['heave_ratio']:g}", "yes" if c["preview"] else "no",
                     f"{_f(lp[1], 2)} (travel {_f(lp[2], 2)})" if lp else "unreachable",
                     f"{_f(lt[2], 2)} (pitch {_f(lt[1], 2)})" if lt else "unreachable"])
    claimed = [f"{h:g}" for h in sorted({c["heave_ratio"] for c in fr["thesis_claims"]})]
    lines.append("### What the thesis' heave ratios cost\n\nThe thesis' best ratios over passive ("
                 + (_words(claimed) if claimed else "none") + "; **Paper**) on the frontier: the least pitch (× passive) any LQ design with that heave ratio or "
                 "better has, and the least rear travel (**Sim**).\n\n"
                 + _table(["heave ratio", "preview", "least pitch (its travel)", "least travel (its pitch)"], rows) + "\n")
    placed = fr.get("placed") or []
    if placed:
        rows = []
        for c in placed:
            best = c.get("frontier_heave")
            rows.append([f"`{c['controller']}`", c["engine"], _f(c["heave"], 3), _f(c["pitch"], 3), _f(c["travel"], 3),
                         _f(c["tire"], 3), _f(best, 3) if best is not None else "–"])
        lines.append("### Every controller on the frontier\n\nRatios over the passive runs on the same engine and road "
                     f"({res['roads'][0]}, mean over seeds; **Sim**); last column: the frontier's heave at no more "
                     "pitch and rear travel than the controller's (no preview; the grid's best feasible design refined "
                     "by Nelder–Mead), i.e. how far the controller is from what its pitch and travel could buy; – : no "
                     "LQ design on the search reaches so little pitch and travel together. Figure `figures/lq_frontier.png`.\n\n"
                     + _table(["controller", "engine", "heave", "pitch", "rear travel", "rear tire load",
                               "frontier heave at ≤ its pitch and travel"], rows) + "\n")
    return "\n".join(lines) + "\n"


def _limits_met_every_run(res, c: str, e: str, road: str) -> tuple[bool, float | None]:
    """Whether every run of (c, e) meets the thesis' limits, and the worst run's largest travel."""
    runs = [x for x in res["runs"] if x["controller"] == c and x["engine"] == e and x["road"] == road]
    if not runs or not all(x.get("ok") for x in runs):
        return False, None
    worst = max(max(x[k] for k in ("max_susp_defl_front", "max_susp_defl_rear", "max_wheel_travel_front",
                                    "max_wheel_travel_rear")) for x in runs)
    ok = all(x["max_pitch_rate"] <= THESIS_LIMITS.pitch_rate_rad_s and x["max_force"] <= _CAR.total_force_max + 1e-6
             for x in runs) and worst <= THESIS_LIMITS.travel_m
    return ok, worst


def _comfort_section(res) -> str:
    """The whole comfort trade-off of every controller, the filters, and the target table."""
    rd = res["roads"][0]
    e = "mujoco-physical"
    base = _agg(res, "passive", e)
    if not base or not base["n_ok"]:
        return ""
    keys = [("rms_sma", "heave"), ("rms_pitch_acc", "pitch acc."), ("rms_acc_driver_seat_wk", "driver seat W_k"),
            ("vibration_total_value", "VTV"), ("vdv_driver_seat", "VDV"), ("rms_acc_front_body", "front body"),
            ("rms_tire_load_ratio_front", "tire load f"), ("rms_tire_load_ratio_rear", "tire load r")]
    rows = []
    names = sorted({k.split("|")[0] for k in res["aggregates"] if k.split("|")[1] == e and k.split("|")[2] == rd})
    for c in names:
        a = _agg(res, c, e)
        if not a or not a["n_ok"]:
            rows.append([f"`{c}`"] + ["diverged"] + ["–"] * (len(keys) + 1))
            continue
        r = [f"`{c}`"] + [_f(a[k]["mean"] / base[k]["mean"], 3) if base[k]["mean"] else "–" for k, _ in keys]
        r += [_f(a["travel_used"]["max"], 3), f"{a['mean_actuator_power']['mean']:.0f}"]
        rows.append(r)
    parts = ["## 13. The whole comfort trade-off\n",
             f"Every controller on {e}, road {rd}, {res['duration_s']:g} s, {res['seeds']} seeds: each metric's mean over "
             "the passive car's (**Sim**); travel used: the worst run's largest deflection or wheel travel over the "
             "0.05 m limit; power: mean of force × rear strut rate [W] (negative: the motors absorb energy). Seats at "
             f"{_CAR.driver_seat_x:+g} m and {_CAR.rear_seat_x:+g} m from the CG; VTV with the seated factors (z 1.0, "
             "pitch 0.40 m/rad); VDV of the W_k weighted driver's seat.\n\n"
             + _table(["controller"] + [lab for _, lab in keys] + ["travel used (worst)", "mean power [W]"], rows) + "\n"]
    # Filters: thesis' q against the road-matched one, and true states.
    rows = []
    for c in names:
        if c.startswith(("matched:", "oracle:")) or c == "passive":
            continue
        m, mm, mo = _mean(res, c, e), _mean(res, f"matched:{c}", e), _mean(res, f"oracle:{c}", e)
        mr = _mean(res, c, realcar.RIDE_HEIGHT_ENGINE)
        if mm is None and mo is None and mr is None:
            continue
        p0 = base["rms_sma"]["mean"]
        rows.append([f"`{c}`", _f(m / p0, 3) if m else "diverged", _f(mm / p0, 3) if mm else "–",
                     _f(mr / p0, 3) if mr else "–", _f(mo / p0, 3) if mo else "–",
                     f"{(m - mm) / (m - mo) * 100:.0f} %" if m and mm and mo and abs(m - mo) > 1e-9 else "–"])
    if rows:
        parts.append("### The estimator's share\n\nRMS heave over passive on " + e + " with the thesis' Kalman filter "
                     "(q = 0.076), with the filter whose process noise matches the road class and speed "
                     "(`matched:`), with the controller's own filter given the ride-height sensor preset (a front hub "
                     "accelerometer and both suspension deflections, σ 0.5 mm, besides Table 3.1's three; "
                     "`--sensors ride_height`), and with true states (`oracle:`; state-feedback designs only). Last "
                     "column: the share of the estimator's cost (thesis filter − true states) the matched filter "
                     "recovers (**Sim**). `lqg` and `mpc-preview` use the matched filter by design.\n\n"
                     + _table(["controller", "thesis filter", "matched filter", "ride-height sensors", "true states",
                               "recovered"], rows)
                     + "\n")
    # The target.
    fr = res.get("frontier") or {}
    p_heave, p_pitch = base["rms_sma"]["mean"], base["rms_pitch_acc"]["mean"]
    p_seat = base["rms_acc_driver_seat_wk"]["mean"]
    cands = []
    for c in names:
        a = _agg(res, c, e)
        if c == "passive" or not a or not a["n_ok"]:
            continue
        ok, worst = _limits_met_every_run(res, c, e, rd)
        pitch_ok = a["rms_pitch_acc"]["mean"] <= p_pitch
        cands.append((c, a["rms_sma"]["mean"] / p_heave, a["rms_acc_driver_seat_wk"]["mean"] / p_seat, ok, pitch_ok,
                      worst))
    good = [x for x in cands if x[3] and x[4]]
    tgt = {t["preview"]: t for t in fr.get("target", [])}
    rows = []
    for label, idx, key in (("RMS heave", 1, "heave_ratio"), ("driver seat W_k", 2, "seat_wk_ratio")):
        best = min(good, key=lambda x: x[idx]) if good else None
        rows.append([label, f"`{best[0]}` {best[idx]:.3f}" if best else "no design meets every condition",
                     _f((tgt.get(False) or {}).get(key), 3), _f((tgt.get(True) or {}).get(key), 3),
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
                 + _table(["measure", "best design (ratio to passive)", "frontier, no preview", "frontier, preview",
                           "target", "target met"], rows) + "\n")
    if near:
        parts.append("Closest designs that miss a condition: " + "; ".join(
            f"`{c}` heave {h:.3f} ({'limits met' if ok else f'a limit missed, worst travel {_f(w, 4)} m'}, "
            f"pitch {'≤' if pk else '>'} passive)" for c, h, _, ok, pk, w in near) + ".\n")
    return "\n".join(parts) + "\n"


#: The controllers the learned policy is compared with, beside passive.
RL_PEERS = ("lqr-ga", "lqg", "mpc-preview", "hinf-switch", "skyhook")


def _rl_section(res) -> str:
    """The learned policy beside the designed controllers: trained roads, unseen roads, events."""
    info = res.get("rl")
    if not info or not _agg(res, "rl", "mujoco-physical"):
        return ""
    tr = info.get("trained") or {}
    ctrls = ["rl", *[c for c in RL_PEERS if _agg(res, c, "mujoco-physical")]]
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
            base = _agg(res, "passive", e, road)
            if not base or not base["n_ok"]:
                continue
            seen = "trained class" if road in trained_roads else "unseen class"
            for c in ctrls:
                a = _agg(res, c, e, road)
                if not a or not a["n_ok"]:
                    rows.append([e, f"`{road}` ({seen})", f"`{c}`"] + ["diverged"] * (len(keys) + 1))
                    continue
                ok, worst = _limits_met_every_run(res, c, e, road)
                rows.append([e, f"`{road}` ({seen})", f"`{c}`"]
                            + [_f(a[k]["mean"] / base[k]["mean"], 3) if base[k]["mean"] else "–" for k, _ in keys]
                            + [_f(a["travel_used"]["max"], 3), "yes" if ok else "no"])
    lines.append("### On the study's roads, thesis car and realistic car\n\n"
                 f"{res['seeds']} seeds × {res['duration_s']:g} s; each metric's mean over the passive car's on the "
                 "same engine and road; travel used: the worst run's over the 0.05 m limit; limits: every run within "
                 "every limit of Section 7.2. The realistic car (motor lag and force envelope, stops, dampers, imperfect "
                 "sensors) is a car the policy never saw.\n\n"
                 + _table(["engine", "road", "controller"] + [lab for _, lab in keys] + ["travel used", "limits met"],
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
                    r.append(_f(sum(mine) / sum(pas), 3) if mine and pas and len(mine) == len(pas) else "–")
                rows.append(r)
        lines.append("### Every road class\n\nRMS heave over passive per ISO 8608 class (the amplitude sweep's runs; "
                     f"trained on {', '.join(trained_roads)}; **Sim**; – where a run failed).\n\n"
                     + _table(["engine", "controller"] + [f"class {k}" for k in classes], rows) + "\n")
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
                     "[m] (**Sim**).\n\n" + _table(["event", "km/h", *[f"`{c}`" for c in ("passive", *ctrls)]], rows)
                     + "\n")
    return "\n".join(lines) + "\n"


def _render_extra(res: dict) -> str:
    return (_nonlinear_tuning_section(res) + "\n" + _hinf_section(res) + "\n" + _real_car_section(res) + "\n"
            + _frontier_section(res) + "\n" + _comfort_section(res) + "\n" + _rl_section(res))


def _versions_line(res: dict) -> str:
    """The libraries that made the numbers below (results.json ``versions``)."""
    v = res.get("versions")
    if not v:
        return "Library versions: not recorded in these results.\n"
    return "Made with " + ", ".join(f"{k} {v[k]}" for k in v) + " (docs/versions.md).\n"


def render(res: dict) -> str:
    figs = res.get("figures") or {}
    flist = [f"- `figures/{v}`" for v in (figs.get("overlay") or {}).values()]
    for k in ("sma_psd", "crossover", "root_loci", "frontier", "rl_learning_curve"):
        if figs.get(k):
            flist.append(f"- `figures/{figs[k]}` ({k})")
    if figs.get("crossover_hz"):
        flist.append("- K1/K2 SMA-PSD crossover frequencies [Hz] (Sim): " +
                     "; ".join(f"{k}: {', '.join(f'{x:.2f}' for x in v) or 'none'}" for k, v in figs["crossover_hz"].items()))
    return "\n".join([
        "# halfcar-mj validation study\n",
        f"Mode **{res['mode']}**: {res['duration_s']:g} s per run, {res['seeds']} seed(s), 40 km/h, `thesis_code` "
        f"parameters, {len(res['runs'])} runs + {len(res.get('sweep', []))} sweep points, "
        f"{res.get('runtime_s', 0):.0f} s. Tags: **Paper** = printed in the thesis, **Reconstructed** = chosen by us "
        "to match the thesis (reason given), **Sim** = computed here. Engines: linear-thesis / linear-physical = "
        "the linear model with / without Eq 2.1's V_x·θ̇ term; mujoco-physical = MuJoCo with the unilateral contact "
        "tire; mujoco-thesis = MuJoCo with a linear tire and the V_x·θ̇ term injected.\n",
        _versions_line(res),
        _summary(res), _road_section(res), _t72_section(res), _poles_section(res), _kalman_section(res), _constraints_section(res),
        _decomp_section(res), _sweep_section(res), _findings(res), _render_extra(res),
        "## Figures\n\n" + ("\n".join(flist) if flist else "(none)") + "\n",
    ])
