"""The report's findings say what its numbers show (validation/report/).

Each test renders a sentence from the committed results (validation/results/results.json,
read only, a fresh copy per test), then from results altered so that a different outcome
holds, and checks that the sentence follows: its words and the numbers it states, the
expected ones computed here from the altered results, not copied from a report.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from halfcar_mj.limits import THESIS_LIMITS
from linear_design import thesis
from validation import report

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "validation" / "results" / "results.json"
E = "mujoco-physical"


@pytest.fixture(scope="module")
def raw() -> str:
    return RESULTS.read_text()


@pytest.fixture()
def res(raw: str) -> dict:
    # A new dictionary each test: the alterations never reach another test or the file.
    return json.loads(raw)


def _summary_line(res: dict, start: str) -> str:
    """The summary's bullet that starts with ``start`` (its bold head)."""
    return next(line for line in report.summary_section(res).splitlines() if line.startswith(start))


def _finding(res: dict, n: int) -> str:
    """Section 8's finding ``n``."""
    return next(line for line in report.findings_section(res).splitlines() if line.startswith(f"{n}. "))


def _key(c: str, e: str = E, road: str = "iso:B") -> str:
    return f"{c}|{e}|{road}"


def _set_mean(res: dict, c: str, e: str, ratio: float) -> None:
    """Make ``c``'s mean RMS SMA on ``e`` (first road) ``ratio`` × passive's."""
    p0 = res["aggregates"][_key("passive", e, res["roads"][0])]["rms_sma"]["mean"]
    res["aggregates"][_key(c, e, res["roads"][0])]["rms_sma"]["mean"] = ratio * p0


# --- Finding 3 and its summary line: the V_x·θ̇ heave term --------------------------


def test_vx_finding_follows_the_mujoco_linearisation(res):
    ph, th = res["linearization"]["physical"], res["linearization"]["thesis"]
    # Committed: MuJoCo's heave row is the physical plant's, so the term is the error.
    assert abs(ph["A87_mujoco"] - ph["A87_plant"]) < abs(ph["A87_mujoco"] - th["A87_plant"])
    f3 = _finding(res, 3)
    assert "is a modelling error" in f3 and f"A[8,7] = {ph['A87_mujoco']:.4f}" in f3
    assert "a real car does not have" in _summary_line(res, "- **The thesis'")

    # (a) The MuJoCo car's own linearisation with the thesis' +V_x: no modelling error.
    ph["A87_mujoco"] = th["A87_plant"]
    f3 = _finding(res, 3)
    assert "modelling error" not in f3
    assert "3. **The V_x·θ̇ heave term of Eq 2.1 is in the multibody car too.**" in f3
    assert f"A[8,7] = {th['A87_plant']:.4f}" in f3
    assert f"+ V_x {th['A87_plant'] - ph['A87_plant']:.4f}" in f3
    line = _summary_line(res, "- **The thesis' V_x·θ̇ heave term")
    assert "is in the multibody car too" in line and "a real car does not have" not in line

    # Halfway between the plants: the linearisation decides nothing.
    ph["A87_mujoco"] = (ph["A87_plant"] + th["A87_plant"]) / 2
    assert "matches neither plant" in _finding(res, 3)
    assert "matches neither plant" in _summary_line(res, "- **The MuJoCo car's heave row")


def test_vx_stability_words_follow_the_poles(res):
    th = res["linearization"]["thesis"]
    assert "open-loop unstable" in _summary_line(res, "- **The thesis'")
    th["max_re_pole_plant"] = -0.25
    line = _summary_line(res, "- **The thesis'")
    assert "open-loop stable (max Re -0.2500 1/s)" in line
    assert "with the term (stable)" in _finding(res, 3)


# --- Finding 6 and the summary's best controller: the printed ratios ----------------


def _expected_hits(res: dict) -> list[tuple[str, str, float]]:
    """(controller, engine, ratio) of every Table 7.2 row at or below its printed ratio."""
    pas = thesis.TABLE_7_2_RMS_SMA["passive"]
    out = []
    for e in report.MAIN_ENGINES:
        pa = res["aggregates"].get(_key("passive", e, res["roads"][0]))
        if not pa or not pa["n_ok"]:
            continue
        for key, printed, ours in report.T72_ROWS[1:]:
            for c in dict.fromkeys((printed, ours)):
                a = res["aggregates"].get(_key(c, e, res["roads"][0]))
                if a and a["n_ok"] and a["rms_sma"]["mean"] / pa["rms_sma"]["mean"] <= thesis.TABLE_7_2_RMS_SMA[key] / pas:
                    out.append((c, e, a["rms_sma"]["mean"] / pa["rms_sma"]["mean"]))
    return out


def test_finding_6_names_every_design_that_reaches_its_printed_ratio(res):
    f6 = _finding(res, 6)
    hits = _expected_hits(res)
    # The committed results do have one: the old fixed sentence said none did.
    assert hits
    assert "Neither the printed gains nor our designs" not in f6
    for c, e, r in hits:
        assert f"`{c}` on {e}: {r:.3f} ≤" in f6

    # (b) Our H∞ switch reaches Table 7.2's ratio on the MuJoCo car as well.
    target = thesis.TABLE_7_2_RMS_SMA["hinf-switch"] / thesis.TABLE_7_2_RMS_SMA["passive"]
    _set_mean(res, "hinf-switch", E, 0.5 * target)
    f6 = _finding(res, 6)
    assert f"our `hinf-switch` on {E}: {0.5 * target:.3f} ≤ {target:.3f} (**Paper**)" in f6

    # None reaches it: the sentence says so.
    for c, e, _ in _expected_hits(res):
        _set_mean(res, c, e, 2.0)
    assert not _expected_hits(res)
    assert "Neither the printed gains nor our designs reach the printed ratios to passive on any engine" in _finding(res, 6)


def test_summary_best_is_chosen_over_every_controller(res):
    rd = res["roads"][0]
    p0 = res["aggregates"][_key("passive", E, rd)]["rms_sma"]["mean"]
    every = sorted((a["rms_sma"]["mean"] / p0, k.split("|")[0]) for k, a in res["aggregates"].items()
                   if k.split("|")[1:] == [E, rd] and a["n_ok"] and k.split("|")[0] != "passive"
                   and not k.startswith("oracle:"))
    thesis_style = min(every[i] for i, (_, c) in enumerate(every) if c in {row[2] for row in report.T72_ROWS})
    line = _summary_line(res, "- **The published comfort gains")
    r, c = every[0]
    assert f"`{c}` at {r:.3f} × passive" in line
    # The best controller is not one of Table 7.2's rows here: the old line named lqr-gd.
    assert c != thesis_style[1] and f"`{thesis_style[1]}` at" not in line
    assert f"Best of the {len(every)} controllers" in line
    paper = min(v for k, v in thesis.TABLE_7_2_RMS_SMA.items() if k != "passive") / thesis.TABLE_7_2_RMS_SMA["passive"]
    assert "are not reached" in line and f"{paper:.3f}" in line

    # (c) Another controller is best, and better than the thesis' best ratio.
    _set_mean(res, "skyhook", E, 0.5 * paper)
    line = _summary_line(res, "- **The published comfort gains")
    assert f"`skyhook` at {0.5 * paper:.3f} × passive" in line
    assert "gains are reached on the nonlinear car" in line

    # True states are no controller a car has: an oracle run is never the best.
    _set_mean(res, "oracle:lqg", E, 0.1 * paper)
    assert "`oracle:lqg`" not in _summary_line(res, "- **The published comfort gains")


# --- Sections 1 and 8 on the roads ---------------------------------------------------


def test_road_findings_follow_the_matches(res):
    road = res["thesis_road"]
    assert road["code_road_contains_table_7_2"]
    assert "is consistent with one draw" in _summary_line(res, "- **The thesis' roads")
    t72 = report.fmt(road.get("table_7_2_passive", thesis.TABLE_7_2_RMS_SMA["passive"]), 4)
    assert f"{t72} is one draw of Appendix F's road" in _finding(res, 5)

    road["code_road_contains_table_7_2"] = False
    road["text_road"].update(weighting="none", coupling="physical")
    line = _summary_line(res, "- **The thesis' roads")
    assert "is not explained by one draw" in line
    assert f"is class {road['text_road']['road_class']} unweighted without the V_x term" in line
    f5 = _finding(res, 5)
    assert f"{t72} is not one draw of Appendix F's road" in f5
    assert "unweighted, without the V_x·θ̇ term.**" in f5 and "unweighted, physical coupling" in f5
    assert "W_k-weighted" not in f5
    assert "ISO class B, unweighted." in report.road_section(res)


# --- Findings 1 and 2: Eq 2.9's sign and the printed gains' poles --------------------


def test_pole_findings_follow_the_deviations(res):
    poles = {p["name"]: p for p in res["poles"]}
    gd_never = f"lqr-gd ({report.fmt(poles['lqr-gd']['max_dev'], 3)};"  # as finding 2 lists one that never does
    assert gd_never in _finding(res, 2)
    line = _summary_line(res, "- **Most printed gains do not")
    bad = [p for p in poles.values() if p["name"] != "passive" and not p["reproduces"]]
    assert ", ".join(p["name"] for p in bad) + " do not, under any of 8" in line

    # Half of the four reproduce: the summary says half.
    poles["lqr-ga"]["reproduces"] = True
    assert "Half the printed gains do not produce" in report.summary_section(res)
    # One reproduces under a variant only: named with its variant, not "under any".
    poles["lqr-gd"]["best_variant_dev"] = 1e-4
    text = report.summary_section(res)
    assert f"lqr-gd only under a variant ({poles['lqr-gd']['best_variant']})" in text
    f2 = _finding(res, 2)
    assert f"lqr-gd ({poles['lqr-gd']['best_variant']}: {report.fmt(1e-4, 3)})" in f2
    assert gd_never not in f2  # no longer among those that never do
    # All reproduce.
    for p in poles.values():
        p["reproduces"] = True
    assert "Every printed gain produces its printed poles" in report.summary_section(res)
    assert "2. **All the printed gains" in report.findings_section(res)


def test_eq29_finding_follows_the_passive_poles(res):
    pas = next(p for p in res["poles"] if p["name"] == "passive")
    assert "the printed equation has a sign typo" in _finding(res, 1)
    assert "need the V_x·θ̇ term" in _finding(res, 1)
    pas["printed_eq_2_9_stable"], pas["printed_eq_2_9_max_re"] = True, -0.3
    pas["max_dev_physical"] = 1e-5
    f1 = _finding(res, 1)
    assert "sign typo" not in f1 and "the passive plant is stable (max Re -0.3000 1/s" in f1
    assert f"do not need the V_x·θ̇ term: without it they match too ({report.fmt(1e-5)} 1/s)" in f1
    pas["max_dev"] = 0.2
    assert "does not reproduce Table 7.3" in _finding(res, 1) and "deviate from Table 7.3 by up to 0.2000" in _finding(res, 1)


# --- Findings 7, 8, 9 -----------------------------------------------------------------


def test_kalman_finding_follows_the_ratios(res):
    assert "not reproduced (no state within 10 %)" in _finding(res, 7)
    k = [x for x in res["kalman"] if x.get("ok")][1]  # the case finding 7 reads
    ref = thesis.TABLE_7_1_KALMAN_RMSE
    for row in k["rows"]:
        row["rmse_e3"] = ref[row["state"]][0] * 1.05
    assert "7. **Table 7.1 Kalman RMSE: reproduced (every state within 10 %).**" in _finding(res, 7)
    k["rows"][0]["rmse_e3"] *= 3
    assert "reproduced for " + ", ".join(r["state"] for r in k["rows"][1:]) + " only" in _finding(res, 7)


def test_sweep_finding_tells_lift_off_from_other_causes(res):
    sw = res["sweep"]
    firsts = report.first_departures(res)

    def lin_tire(c, kc):
        v = [r["nrmse_mujoco-physical-lintire"] for r in sw if r["controller"] == c and r["road_class"] == kc]
        return sum(v) / len(v)

    liftoff = [c for c, kc in firsts.items() if lin_tire(c, kc) <= 0.10]
    f8 = _finding(res, 8)
    cause = f8.split("stays within 10 % for ")[1].split(": tire lift-off is the cause")[0]
    assert re.findall(r"([\w:-]+) \(", cause) == liftoff
    assert "lift-off is not the only cause" in f8  # the committed sweep has both kinds
    assert "switching instants" not in f8  # nothing in the results measures them

    # Linear tire within 10 % everywhere: lift-off is the whole cause.
    for r in sw:
        if r.get("nrmse_mujoco-physical-lintire") is not None:
            r["nrmse_mujoco-physical-lintire"] = 0.01
    f8 = _finding(res, 8)
    assert "not the only cause" not in f8
    assert all(f"{c} (1.0 %)" in f8 for c in firsts)


def test_nosat_finding_concludes_only_what_the_runs_show(res):
    assert not any(line.startswith("9. ") for line in report.findings_section(res).splitlines())
    rd = res["roads"][0]
    runs = [r for r in res["runs"] if r["road"] == rd]
    kf = [r for r in runs if r["controller"] == "lqr-ga" and r["engine"] == "mujoco-physical-nosat"]
    kf[0].update(ok=False, error="deflection beyond 0.5 m")
    lin = [r for r in runs if r["controller"] == "lqr-ga" and r["engine"] == "linear-physical-nosat"]
    for r in lin:
        r["max_susp_defl_rear"] = 0.3
    assert "is a property of the sampled loop of gain and Kalman filter" in _finding(res, 9)
    assert f"1/{len(kf)} seeds diverged with the Kalman filter" in _finding(res, 9)

    # The linear engine stays within the travel limit: the loop is not shown to be the cause.
    for r in lin:
        r["max_susp_defl_front"] = r["max_susp_defl_rear"] = 0.5 * THESIS_LIMITS.travel_m
    f9 = _finding(res, 9)
    assert "property of the sampled loop" not in f9
    assert f"the linear engine stays within {THESIS_LIMITS.travel_m:g} m" in f9
    orc = next(r for r in runs if r["controller"] == "oracle:lqr-ga" and r["engine"] == "mujoco-physical-nosat")
    orc.update(ok=False, error="deflection beyond 0.5 m")
    assert "it diverges with true states too" in _finding(res, 9)


# --- The stops ------------------------------------------------------------------------


def test_report_counts_the_runs_on_a_stop(res):
    def on_stop(r):
        return max(r.get("stop_fraction_front") or 0, r.get("stop_fraction_rear") or 0) > 0

    done = [r for r in res["runs"] if r.get("ok")]
    n = sum(map(on_stop, done))
    assert n > 0  # the README's old "never reached on the study's roads" was false
    text = report.constraints_section(res)
    assert f"Stops (**Sim**): {n} of the {len(done)} completed runs" in text
    main = [r for r in done if r["engine"] == E and r["road"] == res["roads"][0]]
    assert f"on {E}, road {res['roads'][0]}, {sum(map(on_stop, main))} of {len(main)}" in text

    # Section 11's decomposition: its controllers never reach them on the thesis car ...
    real = report.real_car_section(res)
    assert "on this road they are never reached: exactly 0" in real
    # ... until one run does.
    ctrl = res["realistic"]["element_controllers"][1]
    run = next(r for r in main if r["controller"] == ctrl)
    run["stop_fraction_rear"] = 0.01
    n_runs = sum(1 for r in res["runs"] if r["controller"] in res["realistic"]["element_controllers"]
                 and r["engine"] == E and r["road"] == res["roads"][0])
    real = report.real_car_section(res)
    assert "never reached" not in real and f"on this road 1 of these {n_runs} runs reach them" in real
    for r in res["runs"]:
        r["stop_fraction_front"] = r["stop_fraction_rear"] = 0.0
    assert f"Stops (**Sim**): 0 of the {len(done)} completed runs" in report.constraints_section(res)


def test_realistic_sweep_names_the_classes_beyond_the_stops(res):
    prm = res["realistic"]["params"]
    reach = max(prm["bump_stop_clearance"] + prm["bump_stop_travel"],
                prm["rebound_stop_clearance"] + prm["rebound_stop_travel"]) + report.STOP_SOFTNESS_M
    classes = sorted({r["road_class"] for r in res["sweep"]
                      if (r.get("max_travel_mujoco-realistic") or 0) > reach})
    text = report.sweep_section(res)
    assert f"on classes {classes[0]}–{classes[-1]} the largest travel exceeds the stops' reach" in text
    for r in res["sweep"]:
        if r["road_class"] != "H" and r.get("max_travel_mujoco-realistic") is not None:
            r["max_travel_mujoco-realistic"] = min(r["max_travel_mujoco-realistic"], 0.1)
    assert "on class H the largest travel exceeds" in report.sweep_section(res)


# --- The whole report -------------------------------------------------------------------


def test_render_keeps_the_committed_report_headings(res):
    """The rewording changes sentences, not the report's structure."""
    committed = (ROOT / "validation" / "results" / "report.md").read_text()
    heads = [line for line in report.render(res).splitlines() if line.startswith("#")]
    assert heads == [line for line in committed.splitlines() if line.startswith("#")]


# --- Section 11, the learned policy, the nonlinear tuner ---------------------------------


def _realistic_conclusion(res: dict) -> str:
    return next(line for line in report.real_car_section(res).splitlines()
                if line.startswith("- The realistic car's own MuJoCo linearisation"))


def test_realistic_plant_conclusions_follow_the_numbers(res):
    d, prm = res["realistic"]["designs"], res["realistic"]["params"]
    # The largest |ΔA| is the rear tire's damping over the unsprung mass: so named.
    assert abs(d["max_abs_dA"] - prm["tire_damping"] / prm["unsprung_mass"]) < 1e-6
    assert f"(entry {d['dA_at']}: tire damping)" in _realistic_conclusion(res)
    d["dA_at"] = [7, 8]
    assert "(entry [7, 8]: ∂ẋ7/∂x8, pitch_rate on sprung_vel)" in _realistic_conclusion(res)

    # The design on the realistic car's own plant recovers little of its cost: "the loop".
    line = _realistic_conclusion(res)
    assert "is not in the plant linearised at rest but in the loop" in line
    # Make it recover most of it: the conclusion turns.
    rd = res["roads"][0]
    t = res["aggregates"][_key("lqr-ga", E, rd)]["rms_sma"]["mean"]
    for r in res["runs"]:
        if r["controller"] == "lqr-realistic-lin" and r["engine"] == report.REALISTIC and r["road"] == rd:
            r["rms_sma"] = t
    line = _realistic_conclusion(res)
    assert "recovering 100 % of" in line and "most of what the thesis plant gives away is in the plant" in line
    assert "in the loop" not in line


def test_rl_summary_words_the_classes_from_the_trained_roads(res):
    line = _summary_line(res, "- **A learned policy")
    algorithm = res["rl"]["trained"]["algorithm"].split(" (")[0]
    assert f"({algorithm} on " in line and "worse than passive on the rough classes it never saw" in line
    worse = re.search(r"never saw: (.*)\. Section 14", line).group(1)
    # Train on the first class it is worse on: no longer "never saw".
    first = worse.split(" ")[0]
    res["rl"]["trained"]["roads"].append(f"iso:{first}")
    res["rl"]["trained"]["algorithm"] = "SAC (stable-baselines3)"
    line = _summary_line(res, "- **A learned policy")
    assert "(SAC on " in line and "never saw:" not in line
    assert "worse than passive on classes it never saw and classes it trained on: " + worse in line


def test_tuner_runs_say_whether_the_study_is_out_of_sample(res):
    sv = res["nonlinear_tuning"]["solver"]
    seeds = {r["seed"] for r in res["runs"] if r["controller"] == "lqr-ga-mujoco" and r["road"] == sv["road"]}
    assert not seeds & set(sv["seeds"])
    assert "were other ones" in report.tuner_runs(res) and "out of sample" in report.tuner_runs(res)
    sv["seeds"] = sorted(seeds)[:2] + [100]
    text = report.tuner_runs(res)
    shared = ", ".join(map(str, sorted(seeds)[:2]))
    assert "partly these" in text and f"Seeds {shared} of {sv['road']} the tuner saw too" in text
    assert "out of sample" not in text


def _holds_line(res: dict, start: str) -> str:
    from validation.report.holds import holds_section

    return next(line for line in holds_section(res).splitlines() if line.startswith(start))


def test_what_holds_states_the_deployable_designs_numbers_and_follows_them(res):
    rd = res["roads"][0]

    def runs(c):
        return [x for x in res["runs"] if x["controller"] == c and x["engine"] == "mujoco-realistic"
                and x["road"] == rd and x["ok"]]

    heave = sum(x["rms_sma"] for x in runs("lqg-real")) / sum(x["rms_sma"] for x in runs("passive")) * (
        len(runs("passive")) / len(runs("lqg-real")))
    line = _holds_line(res, "- **`lqg-real` on the realistic car**")
    assert f"RMS heave {heave:.3f} × passive" in line
    met = all(max(x[k] for k in ("max_susp_defl_front", "max_susp_defl_rear", "max_wheel_travel_front",
                                 "max_wheel_travel_rear")) <= THESIS_LIMITS.travel_m for x in runs("lqg-real"))
    assert ("every limit in every run met" in line) == met
    assert ("Target ≤ 0.4 ×: met" in line) == (met and heave <= 0.4)
    # Halve lqg-real's heave in every run: the target is met, and the sentence says so.
    for x in runs("lqg-real"):
        x["rms_sma"] *= 0.5
    line = _holds_line(res, "- **`lqg-real` on the realistic car**")
    assert f"RMS heave {heave / 2:.3f} × passive" in line and ("Target ≤ 0.4 ×: met" in line) == met
    # A run past the travel limit: the limits are missed.
    runs("lqg-real")[0]["max_susp_defl_rear"] = 0.06
    assert "every limit in every run **missed**" in _holds_line(res, "- **`lqg-real` on the realistic car**")


def test_what_holds_counts_the_classes_and_robustness_from_their_rows(res):
    e = "mujoco-realistic"
    cls = {}
    for c in ("lqg-real", "passive"):
        for x in res["sweep"]:
            if x["controller"] == c and x.get(f"rms_sma_{e}"):
                cls.setdefault((c, x["road_class"]), []).append(x[f"rms_sma_{e}"])
    worse = sorted(k for (c, k) in cls if c == "lqg-real"
                   and sum(cls[(c, k)]) / len(cls[(c, k)]) > sum(cls[("passive", k)]) / len(cls[("passive", k)]))
    line = _holds_line(res, f"- **Every class on {e}**")
    n = len([k for (c, k) in cls if c == "lqg-real"])
    assert f"RMS SMA ≤ passive's on {n - len(worse)} of {n} classes" in line
    rob = [x for x in res["robustness"] if x["controller"] == "lqg-real"]
    failed = sum(1 for x in rob if not x["ok"])
    assert f"{failed} of {len(rob)} runs failed" in _holds_line(res, "- **Robustness**")
    rob[0]["ok"] = False
    assert f"{failed + 1} of {len(rob)} runs failed" in _holds_line(res, "- **Robustness**")
