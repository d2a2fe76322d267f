"""The Chapter 3 Kalman filter: discretisation, gain conventions, consistency, Table 7.1."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from halfcar_mj import road
from halfcar_mj.errors import InputError
from halfcar_mj.sensors import TABLE_3_1
from linear_design import kalman, thesis
from linear_design.engine import discretize, simulate_open_loop
from linear_design.plant import STATE_NAMES, plant

V = 40 / 3.6  # Appendix F: Vx = 40/3.6 m/s


@pytest.fixture(scope="module")
def active_design(code_params):
    return kalman.design(plant(code_params, speed_mps=V, coupling="physical", active=True))


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b))


@pytest.mark.parametrize("coupling", ["physical", "thesis"])
def test_converged_filterpy_gain_equals_dlqe(code_params, coupling):
    d = kalman.design(plant(code_params, speed_mps=V, coupling=coupling, active=True))
    g = kalman.dlqe_gain(d)
    # filterpy's own predict/update recursion from P0 = Cᵀ R C, iterated until the gain
    # changes by < 1e-12 per step; with the per-step contraction ≈ 0.9993 (slowest
    # estimator pole |z| ≈ 0.99964, squared) the remaining error is ≈ 1.4e-9, far
    # inside the 1e-6 asked for.
    K_fp, steps = kalman.iterate_gain_filterpy(d, tol=1e-12)
    assert steps > 5000  # the slow pole is real: convergence takes > 50 s of filter time
    assert _rel(K_fp, g.K_filtered) <= 1e-6
    # The design's steady gain (scipy DARE) is the same filtered gain (rounding-level).
    assert _rel(d.L, g.K_filtered) <= 1e-10
    # dlqe returns the *predictor* gain L_p = Ad·K_f (x̂[k+1|k] form), not K_f: the
    # identity holds to rounding, and the two differ by tens of percent here, so a
    # comparison without the conversion would fail.
    assert _rel(g.L_predictor, d.Ad @ g.K_filtered) <= 1e-12
    assert _rel(g.L_predictor, g.K_filtered) > 0.1
    # Same steady poles: eig(Ad − L_p C) = eig((I − K_f C) Ad).
    np.testing.assert_allclose(np.sort_complex(g.poles), np.sort_complex(d.poles), rtol=0, atol=1e-9)
    assert np.abs(d.poles).max() < 1.0


def test_van_loan_qd_exact_psd_and_first_order(code_params):
    P = plant(code_params, speed_mps=V, coupling="physical", active=True)
    q, dt = thesis.ROAD_PROCESS_NOISE_Q, 0.01
    Ad, Qd = kalman.van_loan(P.A, P.G, q, dt)
    # Same transition as the engine's ZOH (both are expm(A dt), different block sizes).
    np.testing.assert_allclose(Ad, discretize(P, dt).Ad, rtol=0, atol=1e-13)
    assert np.array_equal(Qd, Qd.T)
    ev = np.linalg.eigvalsh(Qd)
    assert ev.min() >= -1e-14 * ev.max()
    # Independent check of the integral: composite Simpson on 400 intervals (h = 25 µs,
    # |λ|max·h ≈ 1.6e-3, Simpson error ~ (|λ|h)⁴/180 ≈ 4e-14 relative).
    n = 400
    h = dt / n
    Eh = scipy.linalg.expm(P.A * h)
    GQG = q * P.G @ P.G.T
    E = np.eye(8)
    acc = np.zeros((8, 8))
    for i in range(n + 1):
        w = 1 if i in (0, n) else (4 if i % 2 else 2)
        acc += w * (E @ GQG @ E.T)
        E = Eh @ E
    np.testing.assert_allclose(Qd, acc * h / 3, rtol=0, atol=1e-10 * np.abs(Qd).max())
    # At 10 ms the crude G q Gᵀ dt is far off: no noise at all on the unsprung velocities.
    crude = GQG * dt
    assert crude[4, 4] == 0.0 and Qd[4, 4] > 0.25  # (m/s)² per step, Van Loan: 0.305
    # First order for small dt: relative error of the crude form ∝ dt (halving dt
    # halves it, to 1 %), and the second-order term (A GQGᵀ + GQGᵀ Aᵀ) dt²/2 leaves an
    # O(dt³) residual (halving dt divides it by 8, to 2 %).
    errs1, errs2 = [], []
    for dts in (2e-6, 1e-6):
        _, Qs = kalman.van_loan(P.A, P.G, q, dts)
        second = (P.A @ GQG + GQG @ P.A.T) * dts**2 / 2
        errs1.append(np.linalg.norm(Qs - GQG * dts) / np.linalg.norm(GQG * dts))
        errs2.append(np.linalg.norm(Qs - GQG * dts - second))
    assert errs1[1] < 0.02
    assert errs1[0] / errs1[1] == pytest.approx(2.0, rel=0.01)
    assert errs2[0] / errs2[1] == pytest.approx(8.0, rel=0.02)


def test_initialisation_and_first_step_convention(active_design):
    d = active_design
    C, R, D = d.C, d.R, d.D
    # Eq 3.7 exactly, and its rank: 3 (C is 3×8), zero prior variance on null(C).
    assert np.array_equal(d.P0, C.T @ R @ C)
    # (Its eigenvalues span 1e-4 … 6e6, so a relative rank tolerance is unreliable:
    # check the two subspaces instead.) P0 vanishes on the 5-dim null space of C ...
    N = scipy.linalg.null_space(C)
    assert N.shape == (8, 5)
    np.testing.assert_allclose(d.P0 @ N, 0.0, atol=1e-9)
    # ... and is positive definite on range(Cᵀ) (Cholesky of the 3×3 restriction).
    Rc = scipy.linalg.orth(C.T)
    np.linalg.cholesky(Rc.T @ d.P0 @ Rc)
    est = kalman.KalmanEstimator(d)
    assert np.array_equal(est.x_hat, np.zeros(8))
    # First call: no prediction. A reading that equals what x = 0 with u_{−1} applied
    # gives (y = D u_{−1}) leaves x̂ exactly 0; a prediction Ad·0 + Bd·u would not.
    assert np.array_equal(est.step(d.D[:, 0] * 500.0, 500.0), np.zeros(8))
    est.reset()
    y0, u_m1 = np.array([1.5, -0.02, 0.3]), 200.0
    x0 = est.step(y0, u_m1)
    # The gains in filterpy's operation order (as the filter computes them): S = C P0 Cᵀ + R
    # has a condition number ~5e17 (P0 = Cᵀ R C), so another order of the same products
    # moves K0 by ~1e-8 relative on some BLAS builds; what is checked here is the convention.
    dot, inv = np.dot, np.linalg.inv
    PHT = dot(d.P0, C.T)
    K0 = dot(PHT, inv(dot(C, PHT) + R))
    np.testing.assert_allclose(x0, K0.dot((y0 - D[:, 0] * u_m1) - C.dot(np.zeros(8))), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(est.K, K0, rtol=1e-12, atol=1e-18)
    # Second call: predict with u_prev, then update (Joseph form P as filterpy).
    y1, u0 = np.array([-0.7, 0.01, -0.1]), -300.0
    I_KH = np.eye(8) - dot(K0, C)
    P0_post = dot(dot(I_KH, d.P0), I_KH.T) + dot(dot(K0, R), K0.T)
    Pp = 1.0 * dot(dot(d.Ad, P0_post), d.Ad.T) + d.Qd
    PHT = dot(Pp, C.T)
    K1 = dot(PHT, inv(dot(C, PHT) + R))
    xp = d.Ad @ x0 + d.Bd[:, 0] * u0
    x1 = est.step(y1, u0)
    np.testing.assert_allclose(x1, xp + K1 @ (y1 - D[:, 0] * u0 - C @ xp), rtol=1e-10, atol=1e-14)
    assert est.k == 2
    with pytest.raises(ValueError):
        x1[0] = 1.0  # the returned estimate is read-only


def test_numpy_and_filterpy_backends_identical(active_design):
    rng = np.random.default_rng(3)
    n = 2000  # 20 s, the length of a default run
    Y = rng.standard_normal((n, 3)) * np.sqrt(TABLE_3_1.variances) * 10
    U = rng.standard_normal(n) * 500
    fast = kalman.KalmanEstimator(active_design, backend="numpy")
    ref = kalman.KalmanEstimator(active_design, backend="filterpy")
    Xf = np.array([fast.step(Y[k], U[k - 1] if k else 0.0) for k in range(n)])
    Xr = np.array([ref.step(Y[k], U[k - 1] if k else 0.0) for k in range(n)])
    # Same equations in the same order; only BLAS rounding differs (estimates are
    # O(0.01–1) in SI, rounding O(1e-16) per step through a stable filter).
    assert np.abs(Xr).max() > 1e-2
    assert np.abs(Xf - Xr).max() <= 1e-12
    np.testing.assert_allclose(fast.P, ref.P, rtol=0, atol=1e-12 * np.abs(ref.P).max())
    # reset() replays the same run bitwise on the cached gains.
    fast.reset()
    assert np.array_equal(np.array([fast.step(Y[k], U[k - 1] if k else 0.0) for k in range(n)]), Xf)


def test_filter_consistent_on_its_own_noise_model(active_design):
    # x[k+1] = Ad x + Bd u_k + w_k, w ~ N(0, Qd); y_k = C x_k + D u_{k−1} + v_k,
    # v ~ N(0, R); u a known random force; M independent runs from x0 = 0.
    d = active_design
    M, N, k0 = 300, 250, 100
    rng = np.random.default_rng(11)
    ev, V_ = np.linalg.eigh(d.Qd)
    Wq = V_ * np.sqrt(np.clip(ev, 0.0, None))
    sr = np.sqrt(np.diag(d.R))
    Bd, Dd = d.Bd[:, 0], d.D[:, 0]
    ests = [kalman.KalmanEstimator(d) for _ in range(M)]
    X = np.zeros((M, 8))
    X_ol = np.zeros((M, 8))  # open-loop prediction: the model with the known u, no y
    u_prev = np.zeros(M)
    nees, e_kf, e_ol = [], [], []
    for k in range(N):
        Y = X @ d.C.T + u_prev[:, None] * Dd + rng.standard_normal((M, 3)) * sr
        Xh = np.array([e.step(Y[i], u_prev[i]) for i, e in enumerate(ests)])
        if k >= k0:
            err = X - Xh
            nees.append(np.einsum("ij,ij->i", err, np.linalg.solve(ests[0].P, err.T).T))
            e_kf.append(err)
            e_ol.append(X - X_ol)
        u = rng.standard_normal(M) * 300.0
        X = X @ d.Ad.T + u[:, None] * Bd + rng.standard_normal((M, 8)) @ Wq.T
        X_ol = X_ol @ d.Ad.T + u[:, None] * Bd
        u_prev = u
    # After k0 = 100 steps the filter's P_k and the true error covariance agree: the
    # expected NEES tr(P_k⁻¹ Σ_k) computed by the covariance recursion is 7.99997 there.
    # Each run's NEES at one step is χ²(8) (mean 8, var 16); averaging over M independent
    # runs gives std 4/√M = 0.23, and a time average of correlated samples has no larger
    # variance; accept ±4 std = ±0.92. A filter using the crude G q Gᵀ dt gives NEES ≫ 8.
    mean_nees = float(np.mean(nees))
    assert abs(mean_nees - 8.0) <= 4 * 4 / np.sqrt(M), mean_nees
    rmse_kf = np.sqrt(np.mean(np.square(e_kf), axis=(0, 1)))
    rmse_ol = np.sqrt(np.mean(np.square(e_ol), axis=(0, 1)))
    ratio = rmse_kf / rmse_ol
    # Measured: ratio 0.36 for front wheel travel (seen only through the dynamics),
    # 0.008–0.08 for the others. Assert < 0.5 for all, < 0.15 for all but x1.
    assert np.all(ratio < 0.5), ratio
    assert np.all(ratio[1:] < 0.15), ratio


def test_iso_c_rmse_table(code_params):
    # Passive car (u = 0, c_r = c_r_passive) on ISO 8608 class C at 40 km/h, 20 s, true
    # states from the linear engine at 1 ms, readings every 10 ms with Table 3.1 noise.
    P = plant(code_params, speed_mps=V, coupling="physical", active=False)
    dur, dtp = 20.0, 0.001
    x, h = road.profile("iso:C", road.required_length(dur, V, code_params.wheelbase), 0.05, 7)
    t = np.arange(int(round(dur / dtp)) + 1) * dtp
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=code_params.wheelbase)
    xs = simulate_open_loop(P, t, z0f, z0r).x[::10]
    y = xs @ P.C.T + np.random.default_rng(42).standard_normal((xs.shape[0], 3)) * np.sqrt(TABLE_3_1.variances)
    est = kalman.KalmanEstimator(kalman.design(P))
    xh = np.array([est.step(yk, 0.0) for yk in y])
    rows = kalman.rmse_table(xs, xh)
    assert [r.state for r in rows] == list(STATE_NAMES)
    assert all(np.isfinite([r.rmse, r.rmse_e3, r.thesis_percent, r.percent_of_rms]).all() for r in rows)
    by = {r.state: r for r in rows}
    # The gyro alone would give 0.01 rad/s (Table 3.1: variance 1e-4 rad²/s²).
    assert by["pitch_rate"].rmse < 0.01
    for r in rows:
        assert r.rmse_e3 == pytest.approx(r.rmse * 1e3, rel=1e-15)
        assert r.thesis_percent == pytest.approx(r.rmse * 100, rel=1e-15)
        assert r.percent_of_rms == pytest.approx(100 * r.rmse / r.rms_true, rel=1e-15)
    # Measured (seed 7 road, seed 42 noise), ours vs Table 7.1, RMSE ×10⁻³ SI:
    #   wheel travel f 1.62 vs 0.1001, r 1.23 vs 0.0521; susp defl f 2.82 vs 1.6389,
    #   r 2.71 vs 0.4408; unsprung vel f 193 vs 2.255, r 184 vs 0.6886; pitch rate
    #   8.34 vs 1.2729; sprung vel 11.87 vs 11.9365. RMSE/RMS: 18–47 % on heights and
    #   body rates, ≈ 90 % on the unsprung velocities. With q = 0.076 m²/s the filter
    #   assumes ~100× the road-velocity intensity of an ISO C road at 40 km/h
    #   (≈ 5.6e-4 m²/s), so it barely smooths the 0.63 m/s² z̈_r noise; with q = 5.6e-4
    #   the unsprung velocity RMSE drops to ≈ 0.04 m/s. Table 7.1 is not reproduced
    #   except for the sprung velocity.
    assert 0.05 < by["unsprung_vel_front"].rmse < 0.5
    text = kalman.format_table_7_1(rows)
    assert f"{by['sprung_vel'].rmse_e3:.4f}" in text and "11.9365" in text
    assert len(text.splitlines()) == 2 + 8


def test_table_7_1_error_percentage_is_rmse_times_100():
    # Table 7.1: "Error Percentage" = RMSE[SI] × 100 within one unit of its last printed
    # digit (0.001 %), e.g. 0.1001e-3 m ↔ 0.010 %; two rows round the other way
    # (0.16389 → 0.164, 1.19365 → 1.193), so the bound is one unit, not half.
    for name, (rmse_e3, pct) in thesis.TABLE_7_1_KALMAN_RMSE.items():
        assert abs(pct - rmse_e3 * 1e-3 * 100) <= 0.001 + 1e-12, name


def test_bad_input_raises(code_params, active_design):
    P = plant(code_params, speed_mps=V, active=True)
    for kw in ({"dt": 0.0}, {"dt": -0.01}, {"dt": float("nan")}, {"q": -1e-3}, {"q": float("inf")}):
        with pytest.raises(InputError) as ei:
            kalman.design(P, **kw)
        assert ei.value.parameter == next(iter(kw))
    with pytest.raises(InputError):
        kalman.design("not a plant")  # type: ignore[arg-type]
    est = kalman.KalmanEstimator(active_design)
    for y in (np.zeros(2), np.zeros((3, 1)), np.zeros(4), [0.0, np.nan, 0.0]):
        with pytest.raises(InputError) as ei:
            est.step(y, 0.0)
        assert ei.value.parameter == "y"
    with pytest.raises(InputError):
        est.step(np.zeros(3), float("inf"))
    assert est.k == 0  # rejected readings do not advance the filter
    with pytest.raises(InputError):
        kalman.KalmanEstimator(active_design, backend="matlab")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        kalman.rmse_table(np.zeros((10, 8)), np.zeros((10, 7)))
    with pytest.raises(InputError):
        kalman.rmse_table(np.zeros((10, 3)), np.zeros((10, 3)))


def test_designs_of_the_same_matrices_share_one_gain_schedule_with_the_same_gains(code_params, monkeypatch):
    """A design built again (each run builds its controller's) takes the schedule of the
    first: the same gains bit for bit as a schedule computed on its own, computed once."""
    from collections import OrderedDict

    monkeypatch.setattr(kalman, "_SCHEDULES", OrderedDict())  # none kept from other tests
    build = lambda: kalman.design(plant(code_params, speed_mps=V, coupling="physical", active=True))  # noqa: E731
    a, b = build(), build()
    assert a is not b and a._schedule is b._schedule
    Ka, _ = a.gain_sequence(1500, covariances=False)
    n_after = b._schedule.n
    Kb, _ = b.gain_sequence(1500, covariances=False)
    assert b._schedule.n == n_after  # nothing computed again
    fresh = kalman._GainSchedule(a.Ad, a.C, a.Qd, a.R, a.P0, a.L, kalman.SCHEDULE_TOL, kalman.SCHEDULE_MAX_STEPS)
    fresh.extend(1500)
    assert np.array_equal(Ka, fresh.K[:1500]) and np.array_equal(Kb, Ka)
    # another noise intensity: another schedule
    other = kalman.design(plant(code_params, speed_mps=V, coupling="physical", active=True), q=0.01)
    assert other._schedule is not a._schedule
    # bounded: the least recently used go first
    monkeypatch.setattr(kalman, "_SCHEDULES_KEPT", 1)
    c = kalman.design(plant(code_params, speed_mps=V, coupling="thesis", active=True))
    assert len(kalman._SCHEDULES) == 1 and build()._schedule is not c._schedule


def test_a_schedule_extended_from_several_threads_has_the_gains_of_one_extended_alone(code_params):
    """Runs on threads share a schedule; extensions that grow its array side by side
    keep every gain (the schedule's lock), the same bits as one thread's."""
    import threading

    d = kalman.design(plant(code_params, speed_mps=V, coupling="physical", active=True))

    def schedule():
        return kalman._GainSchedule(d.Ad, d.C, d.Qd, d.R, d.P0, d.L, kalman.SCHEDULE_TOL, kalman.SCHEDULE_MAX_STEPS)

    alone, shared = schedule(), schedule()
    alone.extend(3000)
    start = threading.Barrier(4)

    def worker(i):
        start.wait()
        for n in range(100 + i, 3000, 97):  # small steps: many grows, each racing the others
            shared.extend(n)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    m = min(alone.n, shared.n)
    assert m >= 2900 and np.array_equal(shared.K[:m], alone.K[:m])


def test_a_design_built_again_is_the_kept_one_with_the_callers_plant(code_params, monkeypatch):
    """kalman.design keeps its designs: a plant with the same numbers gets the same arrays
    (read-only) and its own plant; other numbers (q, the channels, the plant) another."""
    from halfcar_mj.kept import Kept
    from halfcar_mj.sensors import RIDE_HEIGHT

    monkeypatch.setattr(kalman, "_DESIGNS", Kept(64))
    p1 = plant(code_params, speed_mps=V, coupling="physical", active=True)
    p2 = plant(code_params, speed_mps=V, coupling="physical", active=True)
    a = kalman.design(p1)
    fresh = kalman._design(p2, np.asarray(p2.C), np.asarray(p2.D), np.array(TABLE_3_1.R, float), TABLE_3_1.period_s,
                           thesis.ROAD_PROCESS_NOISE_Q)
    b = kalman.design(p2)
    assert b.plant is p2 and a.plant is p1 and b.L is a.L and not b.L.flags.writeable
    for f in ("Ad", "Bd", "C", "D", "G", "Qd", "R", "P0", "L", "P", "P_prior"):
        assert np.array_equal(getattr(b, f), getattr(fresh, f)), f
    assert len(kalman._DESIGNS) == 1
    assert kalman.design(p1, q=0.01).L is not a.L
    assert kalman.design(p1, noise=RIDE_HEIGHT).C.shape[0] == len(RIDE_HEIGHT.channels)
    # the physical plant's matrices do not depend on the speed (only its road delay does):
    assert kalman.design(plant(code_params, speed_mps=2 * V, coupling="physical", active=True)).L is a.L
    assert kalman.design(plant(code_params, speed_mps=V, coupling="thesis", active=True)).L is not a.L
    assert len(kalman._DESIGNS) == 4
    monkeypatch.setattr(kalman._DESIGNS, "limit", 2)
    kalman.design(p1, q=0.02)
    assert len(kalman._DESIGNS) == 2 and kalman.design(p1).L is not a.L  # the oldest went first
