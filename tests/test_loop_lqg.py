"""The loop's design plant and the loop-aware LQG (linear_design.loop_plant, loop_lqg)."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj.errors import InputError
from halfcar_mj.params import named
from halfcar_mj.road import velocity_intensity
from linear_design import loop_lqg, loop_plant as lpm
from linear_design.controllers import resolve
from linear_design.engine import discretize
from linear_design.plant import plant

V = 40.0 / 3.6
Q_B = velocity_intensity("B", V, level="mean")


@pytest.fixture(scope="module")
def realistic():
    return named("realistic")


@pytest.fixture(scope="module")
def real_loop(realistic):
    return lpm.loop_plant(realistic, speed_mps=V, q=Q_B)


def test_an_ideal_loop_is_the_sampled_car():
    """Without lag, filter, latency or bias the loop's plant is the 8-state car sampled
    with the force held, read before the tick's command (the previous force in its D·u)."""
    p = named("thesis_code")
    lp = lpm.loop_plant(p, speed_mps=V, q=Q_B)
    assert (lp.n, lp.n_control, lp.n_bias, lp.delay_steps) == (9, 8, 0, 0)
    d = discretize(plant(p, speed_mps=V), 0.01)
    np.testing.assert_allclose(lp.Phi[:8, :8], d.Ad, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(lp.Gam[:8], d.Bd[:, 0], rtol=1e-9, atol=1e-15)
    assert lp.Gam[8] == 1.0 and not lp.Phi[8].any()  # f_{k+1} = u_k
    Cy, Dy = plant(p, speed_mps=V).outputs(("unsprung_acc_rear", "pitch_rate", "sma"))
    np.testing.assert_allclose(lp.C[:, :8], Cy)
    np.testing.assert_allclose(lp.C[:, 8], Dy[:, 0])


def test_the_realistic_chain_keeps_the_readings_steady_state(realistic, real_loop):
    """Motor lag, Butterworth filter and delay line all have unit DC gain: a held force's
    steady reading (bias aside) is the 8-state car's, and the chain's states are there."""
    lp = real_loop
    assert lp.n_control == 9 and lp.delay_steps == 1 and lp.n_bias == 3 and lp.n == 9 + 6 + 3 + 3
    k = lp.n - lp.n_bias
    X = np.linalg.solve(np.eye(k) - lp.Phi[:k, :k], lp.Gam[:k])
    P = plant(realistic, speed_mps=V)
    x = -np.linalg.solve(P.A, P.B[:, 0])
    Cy, Dy = P.outputs(("unsprung_acc_rear", "pitch_rate", "sma"))
    np.testing.assert_allclose(lp.C[:, :k] @ X, Cy @ x + Dy[:, 0], rtol=1e-7, atol=1e-12)


def test_the_filter_learns_the_body_accelerometers_bias_and_knows_the_others_are_slow(real_loop):
    """On its own model, from a 5 σ turn-on bias: the body accelerometer's (z̈_s, what heave
    feedback integrates) is found within 10 s; the hub accelerometer's and the gyro's are
    only weakly observable (the filter's own σ after 10 s still 73 % and 91 % of the prior)."""
    lp = real_loop
    rng = np.random.default_rng(3)
    n = lp.n
    b = 5.0 * np.sqrt(np.diag(lp.P0)[n - 3:])
    X = np.zeros(n)
    X[n - 3:] = b
    est = loop_lqg.loop_filter(lp)
    Lq = np.linalg.cholesky(lp.Qd + 1e-30 * np.eye(n))
    Lr = np.linalg.cholesky(lp.R)
    for _ in range(1000):
        y = lp.C @ X + Lr @ rng.standard_normal(3)
        x_hat = est.step(y, 0.0)
        X = lp.Phi @ X + Lq @ rng.standard_normal(n)
    err = np.abs(x_hat[n - 3:] - X[n - 3:])
    sigma = np.sqrt(np.diag(est.P)[n - 3:])
    prior = np.sqrt(np.diag(lp.P0)[n - 3:])
    assert err[2] < 0.05 * b[2], (err, b)
    assert sigma[2] < 0.1 * prior[2] and np.all(sigma[:2] > 0.7 * prior[:2]), sigma / prior
    # and they are still there: more than a quarter of each 5 σ bias unlearned
    assert np.all(err[:2] > 0.25 * b[:2]), (err, b)


def test_the_committed_design_sits_on_the_loop_frontier_within_its_constraints(realistic):
    from linear_design.controllers import DESIGNS_DIR, load_design

    d = load_design(DESIGNS_DIR / "lqg-real.json")
    r, c = d["ratio_to_passive"], d["constraints"]
    assert r["pitch"] <= 0.95 * (1 + 1e-6) and c["travel_rear_3sigma_m"] <= 0.045 * (1 + 1e-6)
    assert c["force_3sigma_N"] <= 2 * realistic.motor_force_max * (1 + 1e-3)
    # The file's numbers are the loop's: the gain of its weights gives them again.
    lp = lpm.loop_plant(realistic, speed_mps=V, q=d["kalman_q"])
    w = d["weights"]
    K = lpm.lq_gain(lp, (w["pitch"], w["travel_rear"], w["tire_rear"]), d["R"])
    rms, _ = lpm.loop_rms(lp, K)
    passive = lpm.passive_rms(realistic, speed_mps=V, q=d["kalman_q"])
    np.testing.assert_allclose(rms / passive, [r[k] for k in ("heave", "pitch", "travel_rear", "tire_rear")],
                               rtol=1e-6)
    # and the rough road's design keeps the same constraints on its own class' road
    lp_r = lpm.loop_plant(realistic, speed_mps=V, q=d["rough_q"])
    w = d["rough_weights"]
    rms_r, su_r = lpm.loop_rms(lp_r, lpm.lq_gain(lp_r, (w["pitch"], w["travel_rear"], w["tire_rear"]), d["rough_R"]))
    passive_r = lpm.passive_rms(realistic, speed_mps=V, q=d["rough_q"])
    assert rms_r[1] <= 0.95 * passive_r[1] * (1 + 1e-6) and 3 * rms_r[2] <= 0.045 * (1 + 1e-6)
    assert rms_r[0] < passive_r[0]


def test_lqg_real_holds_on_the_realistic_car_where_lqg_does_not():
    """The loop-aware design on the realistic car (iso:B, 2 seeds × 10 s): below lqg's RMS
    heave and within the 0.05 m travel that lqg exceeds, pitch no worse than passive."""
    from validation.study import run_one

    keys = ("max_susp_defl_front", "max_susp_defl_rear", "max_wheel_travel_front", "max_wheel_travel_rear")
    runs = {c: [run_one(c, "mujoco-realistic", "iso:B", s, 10.0).summary for s in (0, 1)]
            for c in ("passive", "lqg", "lqg-real")}
    assert all(r["ok"] for rs in runs.values() for r in rs)
    heave = {c: np.mean([r["rms_sma"] for r in rs]) / np.mean([r["rms_sma"] for r in runs["passive"]])
             for c, rs in runs.items()}
    travel = {c: max(r[k] for r in rs for k in keys) for c, rs in runs.items()}
    pitch = np.mean([r["rms_pitch_acc"] for r in runs["lqg-real"]]) / np.mean([r["rms_pitch_acc"]
                                                                               for r in runs["passive"]])
    assert heave["lqg-real"] < 0.45 and heave["lqg-real"] < heave["lqg"], heave
    assert travel["lqg-real"] <= 0.05 < travel["lqg"], travel
    assert pitch <= 1.0


def test_supervisor_weights_and_its_bad_input():
    sv = loop_lqg.Supervisor(travel_from_m=0.02, travel_to_m=0.04, rough_from=2.0, rough_to=8.0)
    assert sv.travel_weight(0.0) == 1.0 and sv.travel_weight(-0.02) == 1.0 and sv.travel_weight(-0.05) == 0.0
    assert sv.travel_weight(0.03) == pytest.approx(0.5) and sv.travel_weight(0.025) > sv.travel_weight(0.035)
    assert sv.rough_weight(1.0) == 1.0 and sv.rough_weight(5.0) == pytest.approx(0.5) and sv.rough_weight(9.0) == 0.0
    with pytest.raises(InputError, match="^supervisor: got"):
        loop_lqg.Supervisor(travel_from_m=0.04, travel_to_m=0.02)
    with pytest.raises(InputError, match="^supervisor.recover_s: got"):
        loop_lqg.Supervisor(recover_s=-1.0)


def test_the_passive_law_makes_the_active_car_the_passive_one(realistic):
    P_active, P_passive = plant(realistic, speed_mps=V, active=True), plant(realistic, speed_mps=V, active=False)
    K = loop_lqg.passive_gain(realistic, speed_mps=V)
    np.testing.assert_allclose(P_active.A - np.outer(P_active.B[:, 0], K), P_passive.A, atol=1e-9)


def test_the_blend_follows_the_readings(realistic):
    """A quiet road keeps the design's own law; a strut estimated past travel_to_m hands it
    to the stiff design at once (s = 1) and back no faster than recover_s; a road whose
    innovations are far rougher than both designs' hands it to the passive law (λ → 0)."""
    from linear_design.controllers import DESIGNS_DIR, load_design

    d = load_design(DESIGNS_DIR / "lqg-real.json")
    c = loop_lqg.build(d, realistic, speed_mps=V, q=d["kalman_q"])
    sv = c.supervisor
    c.tick(0.0, np.zeros(3), np.zeros(8))
    assert c._s == 0.0 and c._lam == 1.0
    n = c.lp.n
    x = np.zeros(n)
    x[3] = 1.2 * sv.travel_to_m
    c.estimator.set_state(x, 5)
    real_step = c.estimator.step
    c.estimator.step = lambda y, u: x  # the estimate as set
    u = c.tick(0.01, np.zeros(3), np.zeros(8))
    K_r, est_r, _ = c.rough
    assert c._s == 1.0 and c._lam == 1.0 and u == pytest.approx(-float(K_r @ est_r.x_hat), rel=1e-12)
    x[3] = 0.0
    c.tick(0.02, np.zeros(3), np.zeros(8))
    assert c._s == pytest.approx(1.0 - c.lp.dt / sv.recover_s)
    c.estimator.step = real_step
    c.reset()
    for k in range(400):  # 4 s of readings 30 σ out, each sign held for 0.5 s: a rough road's
        c.tick(0.01 * k, np.array([20.0, 0.3, 1.0]) * (-1) ** (k // 50), np.zeros(8))
    assert c._r > sv.rough_to and c._lam == 0.0


def test_covariance_matching_reads_the_models_own_road_and_noise_back(realistic, real_loop):
    """Under the design model the innovations' moments at lags 0 and 1 are affine in the
    road's intensity (a) and the sensors' noise (b): the moments of any (a, b) give (a, b)
    back; at the design's own (1, 1) the lag-1 moment vanishes and lag 0 is the filter's S."""
    rough = lpm.loop_plant(realistic, speed_mps=V, q=4.0 * Q_B)
    m = loop_lqg.roughness_match(real_loop, rough)
    ch = list(m.channels)
    for a, b in ((1.0, 1.0), (4.0, 1.0), (1.0, 4.0), (9.0, 0.5), (0.3, 2.5)):
        Qd = real_loop.Qd + (a - 1.0) / 3.0 * (rough.Qd - real_loop.Qd)
        E0, E1 = loop_lqg.innovation_moments(real_loop, Qd, b * real_loop.R)
        got = m.estimate(np.concatenate([np.diag(E0)[ch], np.diag(E1)[ch]]))
        assert got == pytest.approx((a, b), rel=1e-7, abs=1e-9), (a, b)
    E0, E1 = loop_lqg.innovation_moments(real_loop, real_loop.Qd, real_loop.R)
    S = real_loop.C @ real_loop.P_prior @ real_loop.C.T + real_loop.R
    np.testing.assert_allclose(E0, S, rtol=1e-6)
    assert np.abs(np.diag(E1)).max() < 1e-6 * np.diag(E0).min()
    with pytest.raises(ValueError, match="road intensity .* other than the filter's"):
        loop_lqg.roughness_match(real_loop, real_loop)
    # Qd is affine in q: a smaller intensity gives the same line, and a is reported over a reference road's
    smooth = lpm.loop_plant(realistic, speed_mps=V, q=0.5 * Q_B)
    m2 = loop_lqg.roughness_match(real_loop, smooth, reference_q=0.25 * Q_B)
    E0, E1 = loop_lqg.innovation_moments(real_loop, real_loop.Qd + 2.0 * (rough.Qd - real_loop.Qd) / 3.0, real_loop.R)
    a, b = m2.estimate(np.concatenate([np.diag(E0)[ch], np.diag(E1)[ch]]))
    assert a == pytest.approx(4.0 * 3.0, rel=1e-6) and b == pytest.approx(1.0, rel=1e-6)


def test_a_matched_filter_reads_the_roughness_over_the_design_road():
    """``matched:lqg-real``: its filter is the run's road's, so its roughness is scaled to the
    design road's (class C reads as the stiff design's road from the start), on class C,
    where its own road is the stiff design's, and beyond."""
    from halfcar_mj.sensors import TABLE_3_1

    spec = resolve("matched:lqg-real")
    q_design = spec.design["kalman_q"]
    for cls in "BCD":
        road = f"iso:{cls}"
        c = spec.build(named("realistic"), speed_mps=V, dt=TABLE_3_1.period_s, road=road, noise=TABLE_3_1)
        q = velocity_intensity(cls, V, level="mean")
        assert c.lp.q == q and c.match.unit == pytest.approx(q / q_design, rel=1e-12)
        assert c.rough[2] == pytest.approx(spec.design["rough_q"] / q_design, rel=1e-12)
        assert c.match.estimate(np.array(c.match.start))[0] == pytest.approx(q / q_design, rel=1e-9)


def test_the_committed_design_tells_noisy_sensors_from_a_rough_road():
    """On the realistic car (10 s each) the committed lqg-real's covariance matching reads twice
    the sensor noise (four times its variance) as noise, b ≈ 4 with the road still class B
    (a below the stiff design's 4), and class D as a road rougher than class C (a > 4)."""
    from halfcar_mj.sensors import TABLE_3_1
    from validation import realcar
    from validation.experiment import RunConfig, as_controller, simulate

    cases = {c.label: c for c in realcar.ROBUSTNESS}
    got = {}
    for label, road in (("nominal", "iso:B"), ("sensor noise × 2", "iso:B"), ("nominal", "iso:D")):
        case = cases[label]
        ctrl = as_controller("lqg-real").build(named("realistic"), speed_mps=V, dt=TABLE_3_1.period_s, road=road,
                                               noise=TABLE_3_1)
        trace = []
        tick = ctrl.tick
        ctrl.tick = lambda t, y, x, tick=tick, trace=trace: (tick(t, y, x), trace.append((ctrl._r, ctrl._noise)))[0]
        simulate(RunConfig(params=case.car(), road=road, duration_s=10.0, seed=1, sensors=case.sensors()), ctrl)
        got[label, road] = np.mean(np.array(trace)[300:], axis=0)  # after the first 3 s (1.5 windows)
    a_b, b_b = got["nominal", "iso:B"]
    a_n, b_n = got["sensor noise × 2", "iso:B"]
    a_d, _ = got["nominal", "iso:D"]
    assert 0.5 < a_b < 1.5 and 0.7 < b_b < 1.4, got
    assert 3.0 < b_n < 5.0 and a_n < 1.5, got
    assert a_d > 4.0, got


def test_the_roughness_of_the_design_road_is_one_and_grows_with_the_class(realistic, real_loop):
    rs = [loop_lqg.predicted_roughness(real_loop, lpm.loop_plant(realistic, speed_mps=V,
                                                                 q=velocity_intensity(c, V, level="mean")))
          for c in "ABCD"]
    assert rs[1] == pytest.approx(1.0, rel=1e-9)
    assert rs[0] < 1.0 < rs[2] < rs[3]


def test_oracle_is_refused_for_a_loop_design():
    with pytest.raises(InputError, match="^controller: got 'oracle:lqg-real'"):
        resolve("oracle:lqg-real")


@pytest.fixture(scope="module")
def wheelbase_loop(realistic):
    return lpm.loop_plant(realistic, speed_mps=V, q=Q_B, road="wheelbase", pade_order=16)


def test_the_wheelbase_road_is_the_continuous_frontiers_road(realistic):
    # Two computations of the passive car on the road it drives: the continuous frontier's
    # (linear_design.frontier, exact RMS) and the loop's (sampled at the tick), the same delay.
    from linear_design import frontier

    cont = np.array(frontier.passive_point(realistic, speed_mps=V, road_class="B")[:4])
    tick = lpm.passive_rms(realistic, speed_mps=V, q=Q_B, road="wheelbase", pade_order=frontier.PADE_ORDER)
    assert np.all(np.abs(tick / cont - 1.0) < 0.01), (tick, cont)
    # ... and not the independent road's (the correlation moves the heave by ~2 %).
    indep = lpm.passive_rms(realistic, speed_mps=V, q=Q_B)
    assert abs(indep[0] / cont[0] - 1.0) > 0.015


def test_the_preview_gain_is_the_augmented_riccati_solution(wheelbase_loop):
    import scipy.linalg

    lp = wheelbase_loop
    assert lp.n_road == 16 and lp.n == 21 + 16
    weights, rho = (0.35, 0.89, 0.0), 1e-8
    K = lpm.lq_gain(lp, weights, rho)
    w = np.array([1.0, *weights, rho])
    Q = np.tensordot(w, lp.cost, axes=1)
    nc = lp.n_control
    A, B = lp.Phi[:nc, :nc], lp.Gam[:nc, None]
    P = scipy.linalg.solve_discrete_are(A, B, Q[:nc, :nc], Q[nc:, nc:], s=Q[:nc, nc:])
    full = np.linalg.solve(Q[nc:, nc:] + B.T @ P @ B, B.T @ P @ A + Q[:nc, nc:].T).reshape(nc)
    assert np.max(np.abs(K[:nc] - full)) < 1e-7 * np.max(np.abs(full))
    assert np.abs(K[nc - 16:nc]).max() > 0 and not np.any(K[nc:])  # the road fed forward; the chain not


def test_on_the_road_the_car_drives_the_loop_allows_more(realistic):
    # The filter's road (independent wheels) reproduces the committed design's frontier; on
    # the wheelbase road the filter estimates the road ahead of the rear wheel and the
    # frontier's heave falls (the study reports it: report section 15).
    d = resolve("lqg-real").design
    indep = loop_lqg.road_frontier(realistic, speed_mps=V, road_spec="iso:B", road_model="independent")
    assert indep["heave"] == pytest.approx(d["ratio_to_passive"]["heave"], rel=1e-9)
    wb = loop_lqg.road_frontier(realistic, speed_mps=V, road_spec="iso:B", road_model="wheelbase", pade_order=16)
    assert wb["heave"] < 0.95 * indep["heave"] and wb["pitch"] <= 0.95 + 1e-9 and wb["travel_3sigma_m"] <= 0.045 + 1e-9


def test_a_wheelbase_design_file_runs_and_a_bad_road_model_is_refused(tmp_path):
    import json

    from validation.experiment import RunConfig, simulate

    d = dict(resolve("lqg-real").design, road_model="wheelbase", pade_order=8)
    p = tmp_path / "wb.json"
    p.write_text(json.dumps(d))
    m = simulate(RunConfig(params="realistic", road="iso:B", duration_s=1.0), str(p)).metrics
    assert m.rms_force > 0
    p.write_text(json.dumps(dict(d, road_model="ahead")))
    with pytest.raises(InputError, match="road_model.*independent"):
        resolve(str(p))


def test_the_roughness_estimate_of_a_design_file_is_one_of_two(tmp_path):
    """A file whose supervisor reads the mean NIS (the older estimate; absent: this) runs with
    it; any other estimate is refused by the file's schema and by the design command's record."""
    import json

    from halfcar_mj.sensors import TABLE_3_1

    d = dict(resolve("lqg-real").design, roughness_estimate="nis")
    p = tmp_path / "nis.json"
    p.write_text(json.dumps(d))
    c = resolve(str(p)).build(named("realistic"), speed_mps=V, dt=TABLE_3_1.period_s, road="iso:B", noise=TABLE_3_1)
    assert c.match is None and c.rough[2] == pytest.approx(loop_lqg.predicted_roughness(c.lp, lpm.loop_plant(
        named("realistic"), speed_mps=V, q=d["rough_q"])), rel=1e-12)
    assert resolve("lqg-real").build(named("realistic"), speed_mps=V, dt=TABLE_3_1.period_s, road="iso:B",
                                     noise=TABLE_3_1).match is not None
    p.write_text(json.dumps(dict(d, roughness_estimate="spectrum")))
    with pytest.raises(InputError, match="roughness_estimate.*covariance"):
        resolve(str(p))
    with pytest.raises(InputError, match="^roughness_estimate: got 'spectrum'"):
        loop_lqg.design_record(named("realistic"), params_name="realistic", speed_mps=V, road_spec="iso:B", command="",
                               roughness_estimate="spectrum")
