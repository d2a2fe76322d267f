"""Controllers beyond the thesis: skyhook, groundhook, lqg, mpc-preview, and the road-matched filter."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj.params import named
from halfcar_mj.road import velocity_intensity
from linear_design import baselines, frontier
from linear_design.controllers import DESIGNS_DIR, load_design, resolve
from validation.experiment import RunConfig, prepare, simulate

P = named("thesis_code")
V = 40 / 3.6


@pytest.mark.parametrize("name", ["skyhook", "groundhook", "lqg", "mpc-preview"])
def test_committed_designs_reproduce_their_exact_figures(name):
    d = load_design(DESIGNS_DIR / f"{name}.json")
    prob = frontier.problem(P, speed_mps=V, road_class="B")
    passive = frontier.passive_point(P, speed_mps=V)
    rms, su = frontier.exact_rms(prob, np.concatenate([np.asarray(d["K"]), np.zeros(prob.A.shape[0] - 8)]))
    assert np.allclose(rms, [d["rms_exact"][k] for k in frontier.OUTPUTS], rtol=1e-6)
    assert d["constraints"]["met"]
    if name == "lqg":  # on the frontier at the thesis' limits: pitch ≤ passive, 3σ rear travel ≤ 0.05 m
        assert rms[1] <= passive[1] * (1 + 1e-6) and 3 * rms[2] <= 0.05 * (1 + 1e-6)


def test_groundhook_without_its_ground_damper_is_the_passive_car():
    prob = frontier.problem(P, speed_mps=V)
    rms, _ = frontier.exact_rms(prob, np.concatenate([baselines.groundhook_gain(P, 0.0), np.zeros(prob.A.shape[0] - 8)]))
    assert np.allclose(rms, frontier.passive_point(P, speed_mps=V), rtol=1e-9)


def test_matched_filter_takes_the_road_class_and_speed():
    spec = resolve("matched:lqr-ga")
    assert spec.matched and spec.filter_q("iso:C", V) == pytest.approx(velocity_intensity("C", V))
    assert resolve("lqr-ga").filter_q("iso:C", V) == 0.076  # Table 5.3
    assert resolve("lqg").filter_q("iso:B", V) == pytest.approx(velocity_intensity("B", V))  # its design says so
    a = simulate(RunConfig(road="iso:B", duration_s=3.0, seed=1), "lqr-ga")
    b = simulate(RunConfig(road="iso:B", duration_s=3.0, seed=1), "matched:lqr-ga")
    assert not np.array_equal(a.series.u, b.series.u)


def test_mpc_meets_its_constraints_in_every_tick_on_the_linear_engine():
    """True states (the model is the plant's): every force within the motors' limit and the rear
    strut within the 0.05 m limit at every tick, where the unconstrained LQR of the same weights
    goes beyond it; each QP solved well inside the 10 ms tick."""
    p = prepare(RunConfig(road="iso:C", duration_s=6.0, seed=1, engine="linear"), "oracle:mpc-preview")
    r = p.run()
    assert np.all(np.abs(r.series.u_cmd) <= 2 * P.motor_force_max + 1e-9)
    assert np.max(np.abs(r.series.x[:, 3])) <= 0.05 + 5e-4  # the prediction's error over one tick
    assert not [e for e in p.runtime.events if "infeasible" in e["event"]]
    assert np.percentile(p.runtime.solve_s, 99) < 0.005
    lqr = simulate(RunConfig(road="iso:C", duration_s=6.0, seed=1, engine="linear"), "oracle:lqg")
    assert np.max(np.abs(lqr.series.x[:, 3])) > 0.055


def test_mpc_without_active_constraints_is_its_lqr():
    """Small road: no constraint active, so the first move is the LQR of the same stage cost
    (discrete, with the Riccati cost-to-go): the runs agree closely with the continuous lqg."""
    a = simulate(RunConfig(road="iso:A", duration_s=4.0, seed=2, engine="linear"), "oracle:mpc-preview")
    b = simulate(RunConfig(road="iso:A", duration_s=4.0, seed=2, engine="linear"), "oracle:lqg")
    assert a.metrics.rms_sma == pytest.approx(b.metrics.rms_sma, rel=0.1)


def _clarabel_qp(H, q, T, l, u):
    """min ½ vᵀHv + qᵀv s.t. l ≤ [v; T v] ≤ u by Clarabel (an interior-point solver,
    independent of DAQP), rows at ±1e30 left out: (status, v)."""
    import clarabel
    import scipy.sparse as sp

    G = np.vstack([np.eye(H.shape[0]), T])
    keep_u, keep_l = u < 1e29, l > -1e29
    A = sp.csc_matrix(np.vstack([G[keep_u], -G[keep_l]]))
    b = np.concatenate([u[keep_u], -l[keep_l]])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(H)), q, A, b, [clarabel.NonnegativeConeT(b.size)], settings)
    sol = solver.solve()
    return str(sol.status), np.asarray(sol.x)


def test_mpc_ticks_are_the_qps_optima_by_an_independent_solver(monkeypatch):
    """The solves of a run whose travel rows bind (a bump at 60 km/h), every third and
    every infeasible one: where DAQP finds an optimum, Clarabel (interior point,
    tolerances 1e-10) finds the same forces to 1e-6 of the limit; where DAQP finds the
    rows infeasible, so does Clarabel."""
    from linear_design import mpc

    config = RunConfig(road="bump:height=0.08,length=0.5", speed_kmh=60, duration_s=2.0, seed=1, engine="linear")
    p = prepare(config, "mpc-preview")
    qp = p.runtime._qp
    H, T = qp._setup[0], qp._setup[1]
    seen: list = []
    state: dict = {}
    update, solve = mpc._QP.update, mpc._QP.solve

    def record_update(self, q, l, u):
        if q is not None:
            state["q"] = q.copy()
        state["lu"] = (l.copy(), u.copy())
        return update(self, q, l, u)

    def record_solve(self):
        solved, x = solve(self)
        seen.append((state["q"], *state["lu"], solved, x.copy()))
        return solved, x

    monkeypatch.setattr(mpc._QP, "update", record_update)
    monkeypatch.setattr(mpc._QP, "solve", record_solve)
    p.run()
    infeasible = [s for s in seen if not s[3]]
    assert 0 < len(infeasible) < len(seen), "the bump makes some tick's travel rows infeasible, not all"
    for q, l, u, solved, x in seen[::3] + infeasible:
        status, v = _clarabel_qp(H, q, T, l, u)
        if solved:
            assert status == "Solved"
            assert np.max(np.abs(x - v)) < 1e-6
        else:
            assert status == "PrimalInfeasible"


def test_mpc_relaxed_travel_rows_last_one_tick(monkeypatch):
    """A tick that cannot meet its travel rows drops them for its own solves only: the
    controller keeps its bounds in buffers it rewrites every tick, and the next tick's
    first solve has every travel row back, at −1 − t and 1 − t (t the predicted travel
    without force, in units of the limit)."""
    from linear_design import mpc

    config = RunConfig(road="bump:height=0.08,length=0.5", speed_kmh=60, duration_s=2.0, seed=1, engine="linear")
    p = prepare(config, "mpc-preview")
    ctl = p.runtime
    calls: list[tuple[int, np.ndarray, np.ndarray]] = []
    update = mpc._QP.update

    def record(self, q, l, u):
        calls.append((len(ctl.solve_s), l.copy(), u.copy()))
        return update(self, q, l, u)

    monkeypatch.setattr(mpc._QP, "update", record)
    p.run()
    N = ctl._N
    relaxed = {tick for tick, l, _ in calls if np.any(l[N:] <= -1e30)}
    assert relaxed, "the bump makes some tick drop its travel rows"
    firsts = {}
    for tick, l, u in calls:
        firsts.setdefault(tick, (l, u))
    after = [firsts[t + 1] for t in sorted(relaxed) if t + 1 in firsts and t + 1 not in relaxed]
    assert after, "a tick after a relaxed one solves with every row"
    for l, u in after:
        # Each travel row's band is 2 wide (a relaxed row's is 2e30).
        np.testing.assert_allclose(u[N:] - l[N:], 2.0, rtol=1e-12)
        np.testing.assert_array_equal(l[:N], -np.ones(N))
        np.testing.assert_array_equal(u[:N], np.ones(N))


@pytest.mark.parametrize("case", ["between", "on", "beyond"])
@pytest.mark.parametrize("preview", [True, False])
def test_mpc_compiled_qp_vectors_have_the_numpy_bits(case, preview):
    """laws.qp_vectors (compiled, as the MPC and the kernel call it) against the same QP
    vectors in NumPy (np.roll of the history, np.interp of the rear preview, the products):
    the same front history, linear term and bounds, bit for bit, over random states and
    road velocities, with NaN and ±inf among them (np.interp's NaN branches), at speeds
    whose wheelbase delay puts the preview points between the history's samples (40 km/h),
    on them (a delay of exactly 25 ticks) and partly beyond its newest one (200 km/h: 4.9
    ticks)."""
    from halfcar_mj import jit, laws
    from linear_design import mpc
    from linear_design.plant import plant as make_plant

    speed = {"between": 40 / 3.6, "on": P.wheelbase / 0.25, "beyond": 200 / 3.6}[case]
    design = resolve("mpc-preview").design
    w = design["weights"]
    pl = make_plant(P, speed_mps=speed, coupling="physical", active=True)
    kw = dict(force_limit_per_motor=P.motor_force_max, rho=float(design["R"]), preview=preview,
              weights=(float(w["pitch"]), float(w["travel_rear"]), float(w["tire_rear"])))
    a, b = mpc.PreviewMPC(pl, None, **kw), mpc.PreviewMPC(pl, None, **kw)
    kind = a._at[3]
    assert {"between": np.all(kind == 0), "on": np.all(kind == 1),
            "beyond": np.any(kind == 0) and np.any(kind == 1)}[case]
    rng = np.random.default_rng(7 + preview)
    special = [np.nan, np.inf, -np.inf]
    for k in range(400):
        x = rng.standard_normal(8) * 10.0 ** rng.uniform(-6, 1)
        v = float(rng.standard_normal() * 10.0 ** rng.uniform(-4, 1))
        if k in (150, 151, 300):
            v = special[k % 3]
        with np.errstate(invalid="ignore"):
            a._front[:] = np.roll(a._front, -1)
            a._front[-1] = v
            wr = a.rear_preview()
            q_ref = a._fx @ x + a._fw @ wr
            tx = a._tx @ x + a._tw @ wr
            N = a._N
            a._l[N:], a._u[N:] = a._l0[N:] - tx, a._u0[N:] - tx
        q = np.zeros_like(b._q)
        jit.compiled(laws.qp_vectors)(x, v, b._front, *b._at, b.preview, b._fx, b._fw, b._tx, b._tw, b._l0, b._u0,
                                      q, b._l, b._u)
        for got, ref in ((q, q_ref), (b._front, a._front), (b._l, a._l), (b._u, a._u)):
            assert got.tobytes() == ref.tobytes(), k
        if k == 320:  # the history keeps no NaN or inf from here on
            a._front[:] = b._front[:] = 0.0


def test_mpc_run_is_the_same_with_and_without_its_compiled_vectors(monkeypatch):
    """A run of the Python loop whose QP vectors come from laws.qp_vectors run as Python
    (no Numba) is the compiled loop's run: the same forces, events and estimates."""
    from halfcar_mj import jit, laws

    config = RunConfig(road="bump:height=0.08,length=0.5", speed_kmh=60, duration_s=2.0, seed=1, engine="linear")
    ra = prepare(config, "mpc-preview").run()
    monkeypatch.setitem(jit._COMPILED, laws.qp_vectors, laws.qp_vectors)
    b = prepare(config, "mpc-preview")
    b.runtime.compiled_law = lambda: None
    rb = b.run()
    np.testing.assert_array_equal(ra.series.u_cmd, rb.series.u_cmd)
    np.testing.assert_array_equal(ra.series.x, rb.series.x)
