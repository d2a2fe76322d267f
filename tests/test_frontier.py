"""The LQ frontier: its exact RMS values against time-domain simulation, the delay's Padé model, preview."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj.params import named
from linear_design import frontier as F
from linear_design.engine import simulate_open_loop
from linear_design.plant import plant

P = named("thesis_code")
V = 40 / 3.6


@pytest.fixture(scope="module")
def prob():
    return F.problem(P, speed_mps=V, road_class="B")


def _simulate(K8, *, active, T=1500.0, seed=0):
    """The 8-state plant on a Brownian road (white velocity of the frontier's intensity) with the
    exact wheelbase delay: the rear wheel's road is the front's, shifted by a whole number of steps."""
    tau = P.wheelbase / V
    n_delay = 120
    dt = tau / n_delay
    n = int(T / dt)
    W = F.road_velocity_intensity("B", V)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(n + n_delay) * np.sqrt(W / dt)  # piecewise-constant white velocity
    h = np.concatenate([[0.0], np.cumsum(w * dt)])
    z0f = h[n_delay:n_delay + n]
    z0r = h[:n]
    t = np.arange(n) * dt
    Pl = plant(P, speed_mps=V, coupling="physical", active=active)
    s = simulate_open_loop(Pl, t, z0f, z0r, K=K8)
    cut = int(20.0 / dt)  # the start-up transient
    x, u = s.x[cut:], s.u[cut:]
    out = {}
    for name in ("sma", "pitch_acc", "susp_defl_rear"):
        c, d = Pl.output(name)
        out[name] = float(np.sqrt(np.mean((x @ c + d * u) ** 2)))
    return out


def test_passive_frontier_point_equals_time_domain_rms():
    exact = F.passive_point(P, speed_mps=V, road_class="B")
    sim = _simulate(None, active=False)
    assert sim["sma"] == pytest.approx(exact[0], rel=0.02)
    assert sim["pitch_acc"] == pytest.approx(exact[1], rel=0.02)
    assert sim["susp_defl_rear"] == pytest.approx(exact[2], rel=0.02)


def test_one_weighting_equals_time_domain_rms(prob):
    """No preview (8-state gain): the Lyapunov RMS of heave, pitch and rear travel within 2 %."""
    pt = F.evaluate(prob, (1.0, 1e3, 0.0), preview=False)
    sim = _simulate(pt.K[:8], active=True)
    assert sim["sma"] == pytest.approx(pt.rms[0], rel=0.02)
    assert sim["pitch_acc"] == pytest.approx(pt.rms[1], rel=0.02)
    assert sim["susp_defl_rear"] == pytest.approx(pt.rms[2], rel=0.02)


def test_force_is_held_to_its_three_sigma_bound(prob):
    pt = F.evaluate(prob, (0.0, 0.0, 0.0), preview=False)  # heave alone: the force bound is active
    assert F.SIGMA_FORCE * pt.rms_force == pytest.approx(2 * P.motor_force_max, rel=2e-3)


def test_delay_model_has_converged():
    """The stated order against twice it: the RMS values agree to 0.1 %, with and without preview."""
    for preview in (False, True):
        a = F.evaluate(F.problem(P, speed_mps=V), (1.0, 1e3, 0.0), preview=preview)
        b = F.evaluate(F.problem(P, speed_mps=V, pade_order=2 * F.PADE_ORDER), (1.0, 1e3, 0.0), preview=preview)
        assert np.allclose(a.rms, b.rms, rtol=1e-3)
    # One high-order Padé approximant would have been useless: the delay model is all-pass.
    import control
    A, B, C, D = F.delay_model(0.243, F.PADE_ORDER)
    w = 2 * np.pi * np.array([0.5, 5.0, 30.0])
    g = [C @ np.linalg.solve(1j * x * np.eye(A.shape[0]) - A, B) + D for x in w]
    assert np.allclose(np.abs(np.array(g)).ravel(), 1.0, atol=1e-9)


def test_preview_never_loses_and_heave_alone_costs_pitch(prob):
    passive = F.passive_point(P, speed_mps=V)
    grid = {pv: F.weight_grid(prob, preview=pv, log_pitch=np.array([-1.0, 0.0, 1.0]),
                              log_travel=np.array([1.0, 3.0, 5.0])) for pv in (False, True)}
    # Same weights: feeding back the road between the wheels never raises the LQ cost, and
    # the frontier's best heave at each constraint is at least as low with it.
    for a, b in zip(grid[False], grid[True]):
        w = np.array([1.0, *a.weights])
        cost = lambda p: float(w @ np.square(p.rms)) + p.rho * p.rms_force ** 2  # noqa: E731
        if a.rho == b.rho:
            assert cost(b) <= cost(a) * (1 + 1e-9)
    for travel in (2.0, 3.0):
        without = F.constrained_best(prob, passive, preview=False, travel_max=travel, grid=grid[False],
                                     max_evaluations=0)
        with_ = F.constrained_best(prob, passive, preview=True, travel_max=travel, grid=grid[True], max_evaluations=0)
        assert with_.heave <= without.heave * (1 + 1e-6)
        assert without.rms[1] <= passive[1] and without.rms[2] <= travel * passive[2]
    heave_only = F.evaluate(prob, (0.0, 0.0, 0.0), preview=False)
    assert heave_only.heave < 0.2 * passive[0]
    assert heave_only.rms[1] > passive[1] and heave_only.rms[2] > 3 * passive[2]


@pytest.mark.parametrize("objective", ["heave", "seat_wk"])
def test_split_riccati_gain_equals_the_augmented_solve(objective):
    # The preview gain from the vehicle's Riccati equation and a Sylvester equation is
    # the augmented system's LQR gain (control.lqr on all states), to rounding.
    import control

    prob = F.problem(P, speed_mps=V, objective=objective, pade_order=12)
    wts, rho = (0.3, 1e3, 0.0), 1e-9
    K = F._gain(prob, wts, rho, True)
    w = np.array([1.0, *wts])
    Q = (prob.C.T * w) @ prob.C
    N = ((prob.C.T * w) @ prob.D)[:, None]
    R = np.array([[float(w @ (prob.D * prob.D)) + rho]])
    K_full = np.asarray(control.lqr(prob.A, prob.B, 0.5 * (Q + Q.T), R, N)[0]).reshape(-1)
    assert np.max(np.abs(K - K_full)) <= 1e-6 * np.max(np.abs(K_full))
    K0 = F._gain(prob, wts, rho, False)
    assert np.array_equal(K0[:prob.n_plant], K[:prob.n_plant]) and not np.any(K0[prob.n_plant:])


@pytest.mark.slow  # 10 s: eight constrained searches
def test_frontier_table_is_monotone_in_the_travel_bound():
    out = F.study(P, speed_mps=V, fine=False, step=1.5, refine=10)
    for preview in (False, True):
        h = [r["ratio"][0] for r in out["table"] if r["preview"] == preview]
        assert all(r["ratio"][1] <= 1.0 + 1e-9 for r in out["table"] if r["preview"] == preview)
        assert h[0] >= h[1] >= h[2]
        target = next(t for t in out["target"] if t["preview"] == preview)
        assert target["heave_ratio"] <= h[2] + 1e-12  # its travel bound (3.3 × passive) is looser than 3 ×


def test_a_weighting_asked_for_again_is_the_design_computed_the_first_time():
    """evaluate's memo (``FrontierProblem.designs``): the same Point for the same bits, and
    that Point is the one a problem without a memo computes, ρ from the force bound included."""
    prob = F.problem(P, speed_mps=V)
    a = F.evaluate(prob, (1.0, 1e3, 0.0), preview=True)
    assert F.evaluate(prob, (1.0, 1e3, 0.0), preview=True) is a
    assert len(prob.designs) == 1
    fresh = F.evaluate(F.problem(P, speed_mps=V), (1.0, 1e3, 0.0), preview=True)
    assert (a.rho, a.rms, a.rms_force) == (fresh.rho, fresh.rms, fresh.rms_force)
    np.testing.assert_array_equal(a.K, fresh.K)
    # the gain and RMS handed back by the ρ search are those of ρ itself
    K = F._gain(prob, (1.0, 1e3, 0.0), a.rho, True)
    np.testing.assert_array_equal(K, a.K)
    assert tuple(float(x) for x in F._rms(prob, K)[0]) == a.rms
    # another weighting, preview or given ρ is another design; −0.0 is not 0.0 (its weights' bits)
    F.evaluate(prob, (1.0, 1e3, 0.0), preview=False)
    F.evaluate(prob, (1.0, 1e3, 0.0), preview=True, rho=a.rho)
    F.evaluate(prob, (1.0, 1e3, -0.0), preview=True)
    assert len(prob.designs) == 4
    # a copy of the problem (another road, another plant) does not share the memo
    import dataclasses

    assert dataclasses.replace(prob, W=2 * prob.W).designs == {}


def _rms_by_scipy(prob, K):
    """_rms as it was written with scipy's own calls: eigvals for the test, then
    solve_continuous_lyapunov."""
    import math

    import scipy.linalg

    Acl = prob.A - prob.B @ K[None, :]
    if np.max(np.linalg.eigvals(Acl).real) >= 0.0:
        return np.full(len(F.OUTPUTS), np.inf), math.inf
    X = scipy.linalg.solve_continuous_lyapunov(Acl, -(prob.W * prob.E @ prob.E.T))
    Ccl = prob.C - prob.D[:, None] * K[None, :]
    rms = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Ccl, X, Ccl), 0.0))
    return rms, math.sqrt(max(float(K @ X @ K), 0.0))


@pytest.mark.parametrize("objective", ["heave", "seat_wk"])
def test_rms_from_one_schur_form_has_scipys_bits(objective):
    """_rms's shared Schur form: the stability test agrees with eigvals and every RMS has
    the bits of solve_continuous_lyapunov's, stable and unstable loops, with and without
    preview, passive too."""
    prob = F.problem(P, speed_mps=V, objective=objective)
    n = prob.A.shape[0]
    gains = [np.zeros(n)]
    for wts, rho in (((1.0, 1e3, 0.0), 1e-8), ((0.01, 10.0, 1.0), 1e-10), ((100.0, 1e6, 0.0), 1e-7)):
        gains += [F._gain(prob, wts, rho, preview) for preview in (False, True)]
    unstable = gains[1].copy()
    unstable[7] -= 1e7  # u = +1e7·ż_s: positive feedback of the body's heave velocity
    gains.append(unstable)
    seen_unstable = 0
    for K in gains:
        rms, su = F._rms(prob, K)
        ref, ref_su = _rms_by_scipy(prob, K)
        np.testing.assert_array_equal(rms, ref)
        assert su == ref_su
        seen_unstable += not np.isfinite(su)
    assert seen_unstable == 1


def test_gains_with_and_without_preview_share_one_riccati_solve():
    """_gain's memo (``FrontierProblem.riccati``): K1 is computed once per weighting and ρ,
    and is the gain a problem without the memo computes."""
    prob = F.problem(P, speed_mps=V)
    wts, rho = (0.3, 1e3, 0.0), 1e-9
    K_no = F._gain(prob, wts, rho, False)
    K_pre = F._gain(prob, wts, rho, True)
    assert len(prob.riccati) == 1
    fresh = F.problem(P, speed_mps=V)
    np.testing.assert_array_equal(K_pre, F._gain(fresh, wts, rho, True))
    np.testing.assert_array_equal(K_no, F._gain(F.problem(P, speed_mps=V), wts, rho, False))
    F._gain(prob, wts, 2e-9, True)
    assert len(prob.riccati) == 2
