"""PID on SMA (thesis Section 5.1): transfer functions, exact loops, root loci, the claim."""

from __future__ import annotations

import control
import numpy as np
import pytest

from halfcar_mj.errors import InputError
from linear_design import analysis, pid
from linear_design.plant import plant

V = 40 / 3.6  # Appendix F: Vx = 40/3.6


@pytest.fixture(scope="module")
def plants(code_params):
    return {c: plant(code_params, speed_mps=V, coupling=c, active=True) for c in ("physical", "thesis")}


@pytest.fixture(scope="module")
def claims(code_params):
    return pid.pid_claim(code_params, speed_mps=V)


def _pid_tf(kp: float, ki: float, kd: float, tau_d: float) -> control.TransferFunction:
    # Eq 5.1 with the derivative filter, built independently of pid.py's realisation.
    return control.tf([kp], [1]) + control.tf([ki], [1, 0]) + control.tf([kd, 0], [tau_d, 1])


def _independent_cl_poles(P, kp, ki, kd, tau_d):
    """Poles of u = −C(s)·SMA via control.feedback (handles the D term itself)."""
    G_P, _ = pid.sma_transfer_functions(P)
    return control.feedback(G_P, control.ss(_pid_tf(kp, ki, kd, tau_d))).poles()


# ---------------------------------------------------------------- G_P and G_D
def test_gp_feedthrough_is_inverse_sprung_mass(plants, code_params):
    P = plants["thesis"]
    G_P, _ = pid.sma_transfer_functions(P)
    d = 1.0 / code_params.sprung_mass
    assert G_P.D[0, 0] == pytest.approx(d, rel=1e-15)
    # G_P(jω) − d ≈ c·b/(jω) at high frequency; |c·b|/(ω d) bounds the relative deviation.
    c, _ = P.output("sma")
    bound = abs(c @ P.B[:, 0]) / (1e4 * d)
    g = complex(G_P(1e4j))
    assert abs(abs(g) - d) / d <= 1.5 * bound
    assert bound < 1e-2  # so the check is a real "→ 1/M_s" check


def test_gp_poles_are_plant_poles_and_dc_gain_is_a_double_zero(plants):
    for P in plants.values():
        G_P, _ = pid.sma_transfer_functions(P)
        ref = analysis.poles(P)
        assert np.max(np.abs(analysis.match_poles(G_P.poles(), ref) - ref)) < 1e-9
        # Acceleration has no DC response to a constant force: G_P ~ s²·H(0) as s → 0,
        # so halving ω quarters |G_P| (to O(ω) relative).
        r = complex(G_P(1e-3j)) / complex(G_P(2e-3j))
        assert r == pytest.approx(0.25, rel=1e-2)


def test_gd_pade_matches_two_input_model_with_exact_delay(plants):
    P = plants["physical"]
    _, G_pade = pid.sma_transfer_functions(P, delay="pade", pade_order=6)
    _, G_two = pid.sma_transfer_functions(P, delay="none")
    assert G_pade.ninputs == 1 and G_two.ninputs == 2 and G_pade.nstates == 8 + 6
    w = 2.0  # rad/s: ωτ ≈ 0.49, where a 6th-order Padé is accurate to ~1e-12
    H2 = np.asarray(G_two(1j * w)).reshape(2)
    exact = H2[0] + H2[1] * np.exp(-1j * w * P.delay_s)
    assert abs(complex(G_pade(1j * w)) - exact) / abs(exact) < 1e-8


def test_bad_options_raise_input_error(plants):
    P = plants["physical"]
    with pytest.raises(InputError):
        pid.sma_transfer_functions(P, delay="exact")
    with pytest.raises(InputError):
        pid.root_locus_data(P, which="controller")
    with pytest.raises(InputError):
        pid.stability_map(P, [0.0], [0.0], [0.0], tau_d=0.0)
    with pytest.raises(InputError):
        pid.stability_map(P, [np.nan], [0.0], [0.0])
    with pytest.raises(InputError):
        pid.root_locus_data(P, gains=["a"])
    with pytest.raises(InputError):
        pid.pid_claim(P.params, couplings=("roll",))


# ---------------------------------------------------------------- exact loops
@pytest.mark.parametrize("k", [-500.0, 100.0, 1e4, -5e3])
def test_proportional_loop_matches_control_feedback(plants, k):
    # k = −5e3 < −M_s: 1 + k·d < 0, still an exact (if fragile) closed loop.
    P = plants["thesis"]
    c, d = P.output("sma")
    mine = np.linalg.eigvals(P.A - P.B @ (k * c[None, :]) / (1.0 + k * d))
    G_P, _ = pid.sma_transfer_functions(P)
    ref = control.feedback(k, G_P).poles()
    assert np.max(np.abs(analysis.match_poles(mine, ref) - ref)) < 1e-6
    rl = pid.root_locus_data(P, which="plant", gains=[k])
    assert np.max(np.abs(analysis.match_poles(rl.poles[0], ref) - ref)) < 1e-6


def test_root_locus_agrees_with_python_control(plants):
    P = plants["thesis"]
    gains = np.array([10.0, 300.0, 3e3])
    for which in ("plant", "plant_integral", "disturbance"):
        mine = pid.root_locus_data(P, which=which, gains=gains)
        ref = control.root_locus_map(mine.system, gains=gains).loci
        for i in range(gains.size):
            m = analysis.match_poles(mine.poles[i], ref[i])
            # Polynomial roots of an 8–14th-order den + k·num lose digits; 1e-5 relative.
            assert np.max(np.abs(m - ref[i]) / (1 + np.abs(ref[i]))) < 1e-5, which
    # Figure 5.4's loop keeps the integrator's pole at the origin for every gain,
    # because G_P has a zero there.
    rl = pid.root_locus_data(P, which="plant_integral", gains=[1.0, 1e3, 1e6])
    assert np.all(np.min(np.abs(rl.poles), axis=1) < 1e-8)


def test_stability_map_at_zero_gain_is_open_loop_stability(plants):
    for coupling, expect in (("physical", True), ("thesis", False)):
        P = plants[coupling]
        m = pid.stability_map(P, [0.0], [0.0], [0.0])
        assert bool(m.stable[0, 0, 0]) is expect
        assert m.max_real_part[0, 0, 0] == pytest.approx(analysis.poles(P).real.max(), abs=1e-9)
        assert not m.origin_pole[0, 0, 0] and m.lag_robust[0, 0, 0]


@pytest.mark.parametrize(
    "coupling, gains",
    [("thesis", (0.0, 1e4, 0.0)), ("thesis", (100.0, 1e4, 1.0)), ("physical", (-100.0, 10.0, -1.0)),
     ("physical", (1e3, 0.0, 10.0))],
)
def test_stability_map_matches_independent_pid_loop(plants, coupling, gains):
    P = plants[coupling]
    tau = pid.DEFAULT_TAU_D
    m = pid.stability_map(P, [gains[0]], [gains[1]], [gains[2]], tau_d=tau)
    ev = _independent_cl_poles(P, *gains, tau)
    if gains[1] != 0.0:
        # One closed-loop pole is pinned at s = 0: the integrator meets G_P's zero there.
        i0 = np.argmin(np.abs(ev))
        assert abs(ev[i0]) < 1e-6 and m.origin_pole[0, 0, 0]
        assert not m.asymptotically_stable[0, 0, 0]
        ev = np.delete(ev, i0)
    assert m.max_real_part[0, 0, 0] == pytest.approx(ev.real.max(), abs=1e-6)


def test_integral_gain_is_skyhook_damping_threshold_thesis_coupling(plants):
    # Pure integral control on SMA, thesis coupling: K_i = 1e3 N·s/m leaves the
    # unstable pair in the RHP, 1e4 N·s/m moves it left (root locus of Fig 5.4).
    m = pid.stability_map(plants["thesis"], [0.0], [1e3, 1e4], [0.0])
    assert m.max_real_part[0, 0, 0] > 0.0
    assert m.max_real_part[0, 1, 0] < -0.5


# ---------------------------------------------------------------- the claim
def test_claim_is_false_for_physical_coupling(claims, plants):
    c = claims["physical"]
    assert c.open_loop_stable and c.p_stabilises and c.pid_stabilises
    assert not c.claim_p_holds and not c.claim_pi_holds and not c.claim_pid_holds
    # Zero gain is stabilising: the open loop itself.
    i = c.stability.index(0.0, 0.0, 0.0)
    assert c.stability.stable[i] and c.stability.asymptotically_stable[i]
    assert 0.0 < c.stabilising_fraction < 1.0
    assert "false for this coupling" in c.reason


def test_thesis_coupling_p_fails_pi_stabilises(claims, plants, code_params):
    c = claims["thesis"]
    P = plants["thesis"]
    assert not c.open_loop_stable and len(c.unstable_poles) == 2
    # No open-RHP zero; the axis zeros are the origin (double) and ±j√(k_t/m_u).
    assert c.rhp_zeros == ()
    w_hop = np.sqrt(code_params.k_t / code_params.unsprung_mass)
    axis = np.array(c.axis_zeros)
    assert np.sum(np.abs(axis) < 1e-6) == 2
    assert np.min(np.abs(axis - 1j * w_hop)) < 1e-6 * w_hop
    # P: the claim holds; the best scanned gain still leaves Re > 0, near the axis.
    assert c.claim_p_holds and not c.p_stabilises
    assert 0.0 < c.p_best_max_real_part < 1e-2
    assert c.family_counts["P"][0] == 0 and c.family_counts["PD"][0] == 0
    # PI: the claim fails.
    assert not c.claim_pi_holds and c.family_counts["PI"][0] > 0
    assert c.example_gain is not None
    kp, ki, kd = c.example_gain
    ev = _independent_cl_poles(P, kp, ki, kd, c.tau_d)
    i0 = np.argmin(np.abs(ev))
    rest = np.delete(ev, i0)
    assert abs(ev[i0]) < 1e-6  # the fixed integrator pole
    assert rest.real.max() < 0.0
    assert rest.real.max() == pytest.approx(c.example_max_real_part, abs=1e-6)
    assert 1.0 + (kp + kd / c.tau_d) / code_params.sprung_mass > 0.0  # lag-robust
    # Marginal only: every stabilising loop here has an integrator.
    assert c.asymptotic_fraction == 0.0 < c.stabilising_fraction
    # The reason quotes the computed numbers.
    assert f"{c.p_best_max_real_part:.3g}" in c.reason and "holds for P" in c.reason
    assert "fails for PI" in c.reason


# ---------------------------------------------------------------- figure
def test_plot_root_loci_writes_png(plants, tmp_path):
    out = pid.plot_root_loci(plants["thesis"], tmp_path / "loci.png", gains=np.logspace(-2, 6, 80))
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["loci.png"]  # no temporary left behind


def test_origin_pole_reduction_equals_full_integrator_realisation(plants):
    # stability_map drops the fixed pole by replacing ∫SMA with v·x (v = c A⁻¹). The
    # general path (integrator kept as a state, used when G_P(0) ≠ 0) must give the
    # same poles plus one at s = 0.
    loop = pid._sma_loop(plants["thesis"])
    assert loop.v is not None and np.allclose(loop.v, np.eye(8)[7], atol=1e-12)  # ∫z̈_s = ż_s
    full = pid._SmaLoop(A=loop.A, b=loop.b, c=loop.c, d=loop.d, v=None)
    kp, ki, kd = np.array([0.0, 100.0]), np.array([1e4, 1e5]), np.array([0.0, 1.0])
    red, _, origin = pid._pid_poles(loop, kp, ki, kd, 1e-3)
    fulp, _, origin_full = pid._pid_poles(full, kp, ki, kd, 1e-3)
    assert origin.all() and not origin_full.any()
    for r, f in zip(red, fulp):
        i0 = np.argmin(np.abs(f))
        assert abs(f[i0]) < 1e-6
        rest = np.delete(f, i0)
        assert np.max(np.abs(analysis.match_poles(rest, r) - r)) < 1e-6
