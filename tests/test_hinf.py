"""H∞ LMIs: certified γ verified independently; infeasible requests refused."""

from __future__ import annotations

import numpy as np
import pytest

from linear_design import hinf, thesis
from linear_design.plant import plant

V = 40 / 3.6


def _problem(params, coupling: str) -> hinf.HinfProblem:
    return hinf.problem_from_plant(plant(params, speed_mps=V, coupling=coupling, active=True), w_max=0.35)


@pytest.fixture(scope="module", params=["physical", "thesis"])
def problem(request, code_params):
    return _problem(code_params, request.param)


# The syntheses on both plants: the physical one in the default suite, the thesis one
# (the same code on the other coupling, ~11 s of LMI solves) with the slow checks. The
# analyses of the printed gains below run on both plants by default.
@pytest.fixture(scope="module", params=["physical", pytest.param("thesis", marks=pytest.mark.slow)])
def design_problem(request, code_params):
    return _problem(code_params, request.param)


@pytest.fixture(scope="module")
def entire(design_problem):
    return hinf.design_entire(design_problem)


def test_entire_frequency_certificate_holds(entire):
    r = entire
    v = r.verification
    assert r.status == "optimal" and v["passed"] and v["stable"]
    # The sweep peak never exceeds γ (1e-3) and, for the entire-frequency design, the
    # bound is tight (the LMI minimises exactly the H∞ norm when ρ costs little): ≥ 0.9 γ.
    assert v["sweep_peak"] <= r.gamma * (1 + 1e-3)
    assert v["sweep_peak"] >= 0.9 * r.gamma
    assert max(v["lmi_max_eigenvalues"].values()) < 0
    # The KYP analysis of the gain brackets the true norm with the sweep.
    assert v["sweep_peak"] <= v["kyp_norm"] <= r.gamma * (1 + 1e-3 + v["kyp_relaxation"])
    assert r.gamma <= r.gamma_minimised * (1 + r.gamma_relaxation) * (1 + 1e-12)


@pytest.fixture(scope="module")
def finite(design_problem, entire):
    return hinf.design_finite(design_problem, rho=entire.rho)


def test_finite_frequency_certificate_holds_in_band(finite):
    r = finite
    v = r.verification
    # The certifying solve ends 'optimal' (the minimising one may not: it is only the
    # starting value, and γ is then relaxed by at most 1e-3, or 1e-2 as the last try).
    assert r.status == "optimal" and v["passed"] and v["stable"]
    assert r.band_hz == (4.0, 8.0)
    assert r.gamma <= r.gamma_minimised * (1 + r.gamma_relaxation) * (1 + 1e-12)
    assert r.gamma_relaxation in (0.0, *hinf.GAMMA_RELAXATION)
    assert v["sweep_peak"] <= r.gamma * (1 + 1e-3)
    assert 4.0 <= v["sweep_peak_hz"] <= 8.0
    assert max(v["lmi_max_eigenvalues"].values()) < 0
    assert v["sweep_peak"] <= v["kyp_norm"] <= r.gamma * (1 + 1e-3 + v["kyp_relaxation"])


def test_finite_frequency_design_beats_entire_in_band(design_problem, entire, finite):
    # K2's purpose: a lower 4–8 Hz peak than K1 (both KYP-certified), at a price
    # outside the band.
    k1_band = hinf.certified_norm(design_problem, entire.K, band_hz=(4.0, 8.0)).gamma
    assert finite.verification["kyp_norm"] < k1_band
    k2_all = hinf.certified_norm(design_problem, finite.K).gamma
    assert k2_all > entire.gamma * (1 - 1e-3)


@pytest.mark.slow  # 7 s: every rho from 1e4 down is tried
def test_finite_frequency_infeasible_request_is_an_error(code_params):
    P = plant(code_params, speed_mps=V, coupling="physical", active=True)
    pb = hinf.problem_from_plant(P, w_max=0.35, susp_defl_max=1e-6)
    # Every ρ from 1e4 down to 1e-3 is tried (Clarabel only: SCS would take minutes).
    with pytest.raises(hinf.HinfError, match="H-infinity LMIs"):
        hinf.design_finite(pb, rho=1e4, solvers=("CLARABEL",))


@pytest.mark.parametrize("band", [None, (4.0, 8.0)])
def test_kyp_certificate_equals_the_sweep_for_the_printed_gains(problem, band):
    # KYP analysis is lossless for a fixed gain: the certified norm of the printed K1
    # and K2 equals the dense-sweep peak within the solver's relaxation.
    f = np.geomspace(1e-3, 1e3, 40001) if band is None else np.linspace(band[0], band[1], 20001)
    for name in ("hinf-k1", "hinf-k2"):
        K = thesis.gain(name)
        c = hinf.certified_norm(problem, K, band_hz=band)
        peak, _ = hinf.hinf_norm(problem, K, f)
        assert c.status == "optimal" and c.lmi_max_eigenvalue < 0
        assert peak <= c.gamma <= peak * (1 + c.relaxation + 1e-3)


def test_kyp_certificate_refuses_an_unstable_loop(code_params):
    # No feedback on the thesis plant (its V_x θ̇ term makes the open loop unstable):
    # the bounded-real lemma has no solution, and a certificate must not be issued.
    P = plant(code_params, speed_mps=V, coupling="thesis", active=True)
    pb = hinf.problem_from_plant(P, w_max=0.35)
    assert np.max(np.linalg.eigvals(pb.A).real) > 0
    with pytest.raises(hinf.HinfError):
        hinf.certified_norm(pb, np.zeros(8))


@pytest.mark.slow  # 11 s: every rho and both solvers are tried
def test_infeasible_request_is_an_error_not_a_gain(code_params):
    P = plant(code_params, speed_mps=V, coupling="physical", active=True)
    # A 1 micrometre deflection limit with a tiny force cannot be met.
    pb = hinf.problem_from_plant(P, w_max=0.35, susp_defl_max=1e-6)
    with pytest.raises(hinf.HinfError):
        hinf.design_entire(pb, rho=1e4)


def test_thesis_gains_norms_are_computed(problem):
    # For the record (and the validation report): the printed K1/K2 close stable loops
    # on the active plant, with finite norms.
    for name in ("hinf-k1", "hinf-k2"):
        K = thesis.gain(name)
        ev = np.linalg.eigvals(problem.A - problem.B @ K.reshape(1, -1))
        peak, _ = hinf.hinf_norm(problem, K, np.geomspace(1e-2, 1e3, 4001))
        assert np.all(ev.real < 0) and np.isfinite(peak) and peak > 0


@pytest.mark.parametrize("name", ["hinf-k1", "hinf-k2"])
def test_committed_hinf_designs_reverify(name):
    import json

    from halfcar_mj.params import VehicleParams
    from linear_design.controllers import DESIGNS_DIR

    d = json.loads((DESIGNS_DIR / f"{name}.json").read_text())
    P = plant(VehicleParams(**d["params_values"]), speed_mps=d["speed_kmh"] / 3.6, coupling=d["coupling"], active=True)
    pb = hinf.problem_from_plant(P, w_max=d["constraints"]["w_max_requested_m2_per_s"])
    # The recorded performance channel is the one rebuilt from the parameters.
    assert np.allclose(pb.C1, d["performance_channel"]["C1"]) and np.allclose(pb.D1[:, 0], d["performance_channel"]["D1"])
    K = np.asarray(d["K"])
    band = d["band_hz"]
    f = np.geomspace(1e-3, 1e3, 40001) if band is None else np.linspace(band[0], band[1], 40001)
    peak, _ = hinf.hinf_norm(pb, K, f)
    assert peak <= d["gamma"] * (1 + 1e-3)
    assert np.all(np.linalg.eigvals(pb.A - pb.B @ K.reshape(1, -1)).real < 0)
    assert d["solver"]["status"] == "optimal"
    # Recomputed KYP certificate of the committed gain: brackets the sweep peak.
    c = hinf.certified_norm(pb, K, band_hz=None if band is None else tuple(band))
    assert peak <= c.gamma <= d["gamma"] * (1 + 1e-3 + c.relaxation)
    assert d["command"].startswith(f"halfcar-mj design {name}")


@pytest.mark.slow  # 6 s each; thesis_code's certificates are checked in the default suite above
@pytest.mark.parametrize("coupling", ["physical", "thesis"])
def test_both_designs_certify_on_the_table_parameter_set(coupling):
    # Table 2.1's parameters (the other set): both designs end with an 'optimal'
    # certifying solve whose gain's KYP norm is within the certificate. Measured for
    # the finite-frequency design: γ 10.4 (physical), 4.82–5.99 (thesis, 20–80 km/h),
    # relaxation 1e-3 in every one of 24 combinations tried (set, coupling,
    # 20/40/80 km/h, iso:B/iso:D).
    from halfcar_mj.params import named

    P = plant(named("thesis_table"), speed_mps=V, coupling=coupling, active=True)
    pb = hinf.problem_from_plant(P, w_max=0.35)
    e = hinf.design_entire(pb)
    f = hinf.design_finite(pb, rho=e.rho)
    for r in (e, f):
        v = r.verification
        assert r.status == "optimal" and v["passed"]
        assert v["sweep_peak"] <= v["kyp_norm"] <= r.gamma * (1 + 1e-3 + v["kyp_relaxation"])


def test_kyp_certificate_starts_from_the_sweep_when_the_minimising_solve_falls_short(code_params):
    # Printed K1 on the physical plant over 1.0–1.3 Hz, the band that holds its global
    # peak (21.8 at 1.13 Hz): the minimising GKYP solve does not certify there, so the
    # certifying solve starts from the sweep peak (a lower bound) and must still end
    # 'optimal' within the largest relaxation of it.
    P = plant(code_params, speed_mps=V, coupling="physical", active=True)
    pb = hinf.problem_from_plant(P, w_max=0.35)
    K = thesis.gain("hinf-k1")
    peak, _ = hinf.hinf_norm(pb, K, np.geomspace(1.0, 1.3, 100001))
    c = hinf.certified_norm(pb, K, band_hz=(1.0, 1.3))
    assert c.status == "optimal" and c.lmi_max_eigenvalue < 0
    assert peak <= c.gamma <= peak * (1 + max(hinf.GAMMA_RELAXATION)) * (1 + 1e-12)

