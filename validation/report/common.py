"""What the report's sections share: number formatting, tables, look-ups in the results, and the
bounds the findings judge by."""

from __future__ import annotations

import math
from typing import Any

from halfcar_mj.limits import THESIS_LIMITS
from halfcar_mj.metrics import TRAVEL_KEYS, max_travel_of
from halfcar_mj.params import named
from halfcar_mj.road import ISO8608Spectrum
from linear_design import thesis
from validation import realcar
from validation.engines import MAIN_ENGINES

#: The realistic car's engine.
REALISTIC = realcar.REALISTIC


#: Table 7.2's rows: (our row's controller, the printed gain's, our design's).
T72_ROWS = (("passive", "passive", "passive"), ("lqr-ga", "thesis-lqr-ga", "lqr-ga"),
            ("lqr-gd", "thesis-lqr-gd", "lqr-gd"), ("hinf-switch", "thesis-hinf-switch", "hinf-switch"),
            ("smc", "smc", "smc"))
#: Section 7.2 limits on the summary keys; the force limit is the study car's two motors'.
CAR = named("thesis_code")
LIMITS = {"max_pitch_rate": THESIS_LIMITS.pitch_rate_rad_s,
          **dict.fromkeys(TRAVEL_KEYS, THESIS_LIMITS.travel_m),
          "max_force": CAR.total_force_max}


def road_gd0(c: str) -> float:
    return ISO8608Spectrum(c).gd0


def appendix_f_road_class() -> str:
    """The ISO 8608 class whose mean G_d(n0) is Appendix F's road coefficient (Sim)."""
    return min("ABCDEFGH", key=lambda c: abs(math.log(road_gd0(c) / thesis.APPENDIX_F_ROAD_GD0)))


def fmt(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float) and (abs(v) >= 1e4 or (abs(v) < 1e-3 and v != 0)):
        return f"{v:.3g}"
    return f"{v:.{nd}f}"


def mean_sd(a: dict | None, key: str = "rms_sma", nd: int = 4) -> str:
    if not a or a.get("n_ok", 0) == 0:
        return "diverged" if a else "–"
    m = a[key]
    s = f"{fmt(m['mean'], nd)} ± {fmt(m['sd'], nd)}"
    return s + (f" ({a['n_ok']}/{a['n']} ok)" if a["n_ok"] < a["n"] else "")


def agg(res, c, e, road=None):
    return res["aggregates"].get(f"{c}|{e}|{road or res['roads'][0]}")


def mean(res, c, e, key="rms_sma", road=None):
    a = agg(res, c, e, road)
    if not a or not a["n_ok"]:
        return None
    return a[key]["mean"]


def figure(res: dict, key: str, caption: str) -> str:
    """A study figure shown inline (Markdown image, relative to report.md), or '' where the
    study drew none: ``key`` of results' ``figures``, or ``overlay:<controller>``."""
    figs = res.get("figures") or {}
    kind, _, c = key.partition(":")
    name = (figs.get("overlay") or {}).get(c) if kind == "overlay" else figs.get(key)
    return f"\n![{caption}](figures/{name})\n\n*Figure: {caption}.*\n" if isinstance(name, str) else ""


def table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


# --- What the findings conclude, each from the numbers it states --------------------

#: Poles "reproduce" Table 7.3 below this deviation [1/s] (its printed 4 decimals; the
#: study's own flag ``reproduces`` uses the same bound).
POLE_TOL = 5e-3
#: MuJoCo's A[8,7] "is" a plant's within this fraction of the V_x·θ̇ term (the two plants'
#: A[8,7] difference): finite differences err by ~1e-9 of it, the term moves it by 1.
VX_MATCH_TOL = 0.01
#: A Kalman RMSE "reproduces" Table 7.1's when within this fraction of it.
KALMAN_TOL = 0.10
#: NRMSE above which the MuJoCo SMA no longer follows the linear prediction (Section 7).
NRMSE_LIMIT = 0.10
#: How far a strut may pass its stop's clearance + travel into the solid limit [m]
#: (docs/car.md measures at most 12 mm; tests/test_validation.py allows 15 mm).
STOP_SOFTNESS_M = 0.015
#: How Section 1's candidate roads are named in sentences.
WEIGHTING = {"wk": "W_k-weighted", "none": "unweighted"}
COUPLING_TERM = {"thesis": "with", "physical": "without"}


def words(items: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``: a list as a sentence names it ('' for none)."""
    if len(items) < 2:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def stability(max_re: float) -> str:
    """'stable' or 'unstable' from the largest real part of the poles [1/s]."""
    return "stable" if max_re < 0 else "unstable"


def vx_term(lin: dict) -> str:
    """Whether the MuJoCo car's own heave row holds Eq 2.1's V_x·θ̇ term.

    ``lin``: ``results["linearization"]`` (``validation.study.linearization_check``), per
    coupling A[8,7] of the MuJoCo linearisation and of Eq 2.9 (the physical MuJoCo model has
    nothing injected). Returns ``"absent"`` when MuJoCo's A[8,7] is the physical plant's,
    ``"present"`` when the thesis plant's (physical + V_x), ``"neither"`` otherwise.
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


def vx_verdict(res: dict) -> tuple[dict, dict, str]:
    """The linearisation check's physical and thesis rows and :func:`vx_term`'s verdict."""
    lin = res["linearization"]
    return lin["physical"], lin["thesis"], vx_term(lin)


def controllers_on(res: dict, e: str, road: str | None = None) -> list[tuple[float, str]]:
    """(mean RMS SMA / passive's, controller) of every controller Section 2's full table has on ``e``.

    All but the ``oracle:`` runs (true states, not a car's controller) and passive (the reference).
    """
    rd = road or res["roads"][0]
    p0 = mean(res, "passive", e, road=rd)
    if not p0:
        return []
    out = []
    for k in res["aggregates"]:
        c, eng, r = k.split("|")
        if eng != e or r != rd or c == "passive" or c.startswith("oracle:"):
            continue
        m = mean(res, c, e, road=rd)
        if m is not None:
            out.append((m / p0, c))
    return sorted(out)


def paper_best_ratio() -> tuple[float, str]:
    """Table 7.2's best ratio to passive and its row (**Paper**)."""
    pas = thesis.TABLE_7_2_RMS_SMA["passive"]
    return min((v / pas, k) for k, v in thesis.TABLE_7_2_RMS_SMA.items() if k != "passive")


def class_span(classes: list[str]) -> str:
    """ISO classes as a sentence names them: ``E–H`` for a run of letters, else a list."""
    idx = ["ABCDEFGH".index(k) for k in classes]
    if len(classes) > 2 and idx == list(range(idx[0], idx[0] + len(idx))):
        return f"{classes[0]}–{classes[-1]}"
    return words(classes)


def first_departures(res: dict) -> dict[str, str]:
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


def on_stop(run: dict) -> bool:
    """Whether a run spent any time on a bump or rebound stop (its summary's stop fractions)."""
    return max(run.get("stop_fraction_front") or 0.0, run.get("stop_fraction_rear") or 0.0) > 0.0


def gain_groups(res) -> tuple[list[str], list[tuple[str, str, float]], list[dict], int]:
    """The printed gains by what Section 3 found.

    Returns ``rep`` (gains whose poles reproduce Table 7.3 as printed), ``by_variant``
    ((gain, variant, deviation [1/s]) for gains that do only under a variant), ``never``
    (pole rows of gains that do under none) and ``n_variants`` (variants tried per gain).
    """
    gains = [p for p in res["poles"] if p["name"] != "passive"]
    rep = [p["name"] for p in gains if p["reproduces"]]
    by_variant = [(p["name"], p["best_variant"], p["best_variant_dev"]) for p in gains
                  if not p["reproduces"] and p.get("best_variant_dev", math.inf) < POLE_TOL]
    never = [p for p in gains if not p["reproduces"] and p.get("best_variant_dev", math.inf) >= POLE_TOL]
    return rep, by_variant, never, max((len(p.get("variants") or {}) for p in gains), default=0)


def limits_met_every_run(res, c: str, e: str, road: str) -> tuple[bool, float | None]:
    """Whether every run of (c, e) meets the thesis' limits, and the worst run's largest travel."""
    runs = [x for x in res["runs"] if x["controller"] == c and x["engine"] == e and x["road"] == road]
    if not runs or not all(x.get("ok") for x in runs):
        return False, None
    ok = not any(THESIS_LIMITS.missed(travel_m=max_travel_of(x), pitch_rate_rad_s=x["max_pitch_rate"],
                                      force_n=x["max_force"], force_max_n=CAR.total_force_max) for x in runs)
    return ok, max(max_travel_of(x) for x in runs)
