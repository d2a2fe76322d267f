"""The thesis road, reconstructed (Table 7.2's passive 0.4787 and the text's 0.4066 of Section 7.2.3).

The thesis never states, in a form one can re-run, which road produced Table 7.2's
passive RMS of SMA (0.4787 m/s², **Paper**) or the 0.4066 m/s² of Section 7.2.3's text
(**Paper**). Two families of candidate roads are evaluated for the passive car
(``thesis_code`` parameters, c_r = c_f, 40 km/h):

* ISO 8608 classes A–H at the geometric mean (Table 2.2), band 0.011–2.83 cycles/m,
  both wheels with the exact wheelbase delay, RMS of SMA by exact integration of the
  output PSD (:func:`linear_design.analysis.exact_rms`), unweighted and W_k-weighted,
  on the plant with (``thesis``) and without (``physical``) Eq 2.1's V_x·θ̇ term.
* The Appendix F code's own road (Appendix F): white noise of variance 0.262144·V_x per
  10 ms sample, mean removed, through 1/(s+2), fed as road *displacement* into ẋ3 and
  ẋ4 through the code's G (rear input: the same signal with its first τ = (a+b)/V_x
  seconds zeroed), 20 s, simulated like MATLAB's ``lsim`` (zero-order hold); mean ± sd
  of the RMS over seeds.

Every number computed here is **Sim**; the choices made from them are **Reconstructed**.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from halfcar_mj import comfort, params as params_mod, road as road_mod, seeding
from linear_design import analysis, thesis
from linear_design.plant import plant

__all__ = ["CLASSES", "Candidate", "candidate_table", "code_road_rms", "reconstruct"]

CLASSES = tuple("ABCDEFGH")
SPEED_MPS = 40 / 3.6


@dataclass(frozen=True)
class Candidate:
    """One candidate road and the passive RMS of SMA it predicts [m/s²] (**Sim**)."""

    road_class: str
    weighting: str  # "none" | "wk"
    coupling: str  # "thesis" | "physical"
    rms: float


def passive_rms(road_class: str, *, weighting: str, coupling: str, prm=None, speed_mps: float = SPEED_MPS) -> float:
    """Exact stationary RMS of SMA of the passive linear car on an ISO class [m/s²]."""
    prm = prm or params_mod.named("thesis_code")
    P = plant(prm, speed_mps=speed_mps, coupling=coupling, active=False)
    spec = road_mod.parse_spec(f"iso:{road_class}").iso_spectrum()
    w = comfort.wk_magnitude if weighting == "wk" else None
    return analysis.exact_rms(P, "sma", spec, f_min_hz=spec.n_min * speed_mps, f_max_hz=spec.n_max * speed_mps,
                              weighting=w).rms


def candidate_table(prm=None) -> list[Candidate]:
    """All ISO candidates: classes A–H × weighting {none, wk} × coupling {thesis, physical}."""
    out = []
    for c in CLASSES:
        for wgt in ("none", "wk"):
            for cp in ("thesis", "physical"):
                out.append(Candidate(c, wgt, cp, passive_rms(c, weighting=wgt, coupling=cp, prm=prm)))
    return out


def code_road_rms(seeds: int = 20, *, coupling: str = "thesis", duration_s: float = 20.0, prm=None,
                  speed_mps: float = SPEED_MPS) -> dict:
    """Emulate Appendix F's cost pipeline for the passive car (Table 7.2's 0.4787).

    Returns
    -------
    dict with ``mean``, ``sd``, ``values`` (RMS of SMA per seed [m/s²], **Sim**),
    ``seeds`` and a description.
    """
    import scipy.signal

    prm = prm or params_mod.named("thesis_code")
    P = plant(prm, speed_mps=speed_mps, coupling=coupling, active=False)
    G = np.zeros((8, 2))
    G[2, 0] = 1.0  # Appendix F: G=[0;0;1;0;0;0;0;0],[0;0;0;1;0;0;0;0]
    G[3, 1] = 1.0
    c_sma, _ = P.output("sma")
    sys = scipy.signal.StateSpace(P.A, G, c_sma.reshape(1, 8), np.zeros((1, 2)))
    road_sys = scipy.signal.StateSpace([[-2.0]], [[1.0]], [[1.0]], [[0.0]])
    dt = 0.01  # Appendix F's own time grid (t=0:0.01:...), not this project's sensor period
    t = np.arange(int(round(duration_s / dt)) + 1) * dt
    tau = prm.wheelbase / speed_mps
    vals = []
    for s in range(seeds):
        rng = seeding.stream(s, seeding.ROAD)  # the road's stream of seed s, as road.profile's
        w = np.sqrt(thesis.APPENDIX_F_ROAD_GD0 * speed_mps) * rng.standard_normal(t.size)
        w = w - w.mean()
        _, z0f, _ = scipy.signal.lsim(road_sys, w, t, interp=False)
        z0r = z0f.copy()
        # the code's "delay": for t=0:0.01:tau, z0r(i)=0
        z0r[: int(np.floor(tau / dt + 1e-9)) + 1] = 0.0
        _, sma, _ = scipy.signal.lsim(sys, np.column_stack([z0f, z0r]), t, interp=False)
        vals.append(float(np.sqrt(np.mean(sma**2))))
    v = np.array(vals)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0, "values": vals,
            "seeds": seeds, "coupling": coupling,
            "description": "Appendix F road: sqrt(0.262144*Vx)*randn per 10 ms through 1/(s+2), "
                           "displacement into x3/x4 (code's G), rear zeroed for tau, 20 s, passive (c_r=c_f)"}


def reconstruct(prm=None, *, code_seeds: int = 20) -> dict:
    """Evaluate all candidates and pick the thesis road (see module docstring).

    Neighbouring ISO classes differ by a factor 2 in RMS, so the class depends on the
    assumptions. The text's 0.4066 is matched over all candidates first; the
    (weighting, coupling) of that match is the assumption set with independent
    support, and the study's *thesis road* is the class closest (in log ratio) to
    Table 7.2's 0.4787 under that set. The class closest under Appendix F's literal
    cost (unweighted, thesis coupling) is reported too.
    """
    table = candidate_table(prm)
    t72 = thesis.TABLE_7_2_RMS_SMA["passive"]
    txt = thesis.TEXT_7_2_3_PASSIVE_RMS

    def closest(target, cands):
        return min(cands, key=lambda c: abs(np.log(c.rms / target)))

    # The assumption set (weighting, coupling) independently corroborated: the one whose
    # best ISO class reproduces the text's 0.4066 most closely (Section 7.2.3).
    best_txt = closest(txt, table)
    same_set = [c for c in table if c.weighting == best_txt.weighting and c.coupling == best_txt.coupling]
    best_72 = closest(t72, same_set)
    best_72_any = closest(t72, table)
    literal = closest(t72, [c for c in table if c.weighting == "none" and c.coupling == "thesis"])
    code = code_road_rms(code_seeds, prm=prm)
    return {
        "table": [c.__dict__ for c in table],
        "table_7_2_passive": t72,
        "text_7_2_3_passive": txt,
        "thesis_road": {**best_72.__dict__, "spec": f"iso:{best_72.road_class}",
                        "rel_error": best_72.rms / t72 - 1.0,
                        "why": (f"closest ISO class to 0.4787 under the assumptions (weighting {best_72.weighting}, "
                                f"coupling {best_72.coupling}) that reproduce the text's 0.4066 with class "
                                f"{best_txt.road_class} to {abs(best_txt.rms / txt - 1) * 100:.2f} %")},
        "literal_code_cost_road": {**literal.__dict__, "spec": f"iso:{literal.road_class}",
                                   "rel_error": literal.rms / t72 - 1.0,
                                   "why": "closest to 0.4787 with Appendix F's cost J=rms(sma) (unweighted) "
                                          "on the thesis-coupling plant"},
        "closest_any_to_table_7_2": {**best_72_any.__dict__, "rel_error": best_72_any.rms / t72 - 1.0},
        "text_road": {**best_txt.__dict__, "spec": f"iso:{best_txt.road_class}", "rel_error": best_txt.rms / txt - 1.0},
        "code_road": code,
        "code_road_contains_table_7_2": bool(abs(code["mean"] - t72) <= 2 * code["sd"]),
    }


if __name__ == "__main__":  # pragma: no cover
    r = reconstruct()
    for row in r["table"]:
        print(row)
    print(json.dumps({k: v for k, v in r.items() if k != "table"}, indent=1, default=str)[:3000])
