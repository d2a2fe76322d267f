"""Runtime controllers on both engines; the sampled linear engine; design files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from halfcar_mj import model, road, sim
from halfcar_mj.errors import InputError
from halfcar_mj.metrics import summarize
from halfcar_mj.sensors import TABLE_3_1
from halfcar_mj.protocol import Passive
from linear_design import controllers, thesis
from linear_design.engine import run_sampled, simulate_open_loop
from linear_design.plant import plant

V = 40 / 3.6
CONTROLLERS = ["thesis-lqr-ga", "thesis-lqr-gd", "thesis-hinf-k1", "thesis-hinf-k2", "thesis-hinf-switch",
               "lqr-ga", "lqr-gd", "hinf-k1", "hinf-k2", "hinf-switch", "smc"]


@pytest.fixture(scope="module")
def iso_c(code_params):
    x, h = road.profile("iso:C", road.required_length(20.0, V, code_params.wheelbase), 0.05, 0)
    return x, h


def _linear(code_params, x, h, ctrl, duration=20.0, coupling="physical"):
    t = np.arange(int(round(duration / 0.001)) + 1) * 0.001
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=code_params.wheelbase)
    P = plant(code_params, speed_mps=V, coupling=coupling, active=ctrl.active)
    return run_sampled(P, t, z0f, z0r, ctrl, rng=np.random.default_rng(0), noise=TABLE_3_1, control_dt=0.01,
                       force_limit_per_motor=code_params.motor_force_max, tire_static=code_params.static_axle_load())


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_runs_on_both_engines_within_motor_limits(code_params, iso_c, name):
    spec = controllers.resolve(name)
    x, h = iso_c
    lin, _ = _linear(code_params, x, h, spec.build(code_params, speed_mps=V))
    car = model.build(code_params, x, h, speed_mps=V, active=True)
    mj = sim.run(car, spec.build(code_params, speed_mps=V), duration_s=20.0, rng=np.random.default_rng(0)).series
    for s in (lin, mj):
        assert np.all(np.isfinite(s.x)) and s.t[-1] == pytest.approx(20.0)
        # Applied total force never exceeds 2 × 2150 N; and per motor: half of it each.
        assert np.max(np.abs(s.u)) <= 2 * code_params.motor_force_max + 1e-9
        assert summarize(s, code_params).rms_force > 0


def test_passive_sampled_engine_equals_open_loop_engine(code_params, iso_c):
    x, h = iso_c
    sampled, y = _linear(code_params, x, h, Passive(), duration=5.0)
    t = np.arange(5001) * 0.001
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=code_params.wheelbase)
    ref = simulate_open_loop(plant(code_params, speed_mps=V, coupling="physical", active=False), t, z0f, z0r)
    assert np.allclose(sampled.x, ref.x[::10], rtol=0, atol=1e-12)
    assert y.shape == (501, 3)


def test_oracle_state_feedback_is_the_continuous_loop_when_sampling_is_fast(code_params, iso_c):
    # With true states and a gain that hardly acts at 10 ms, the sampled loop tracks
    # the continuous u = -Kx loop: checks the zero-order-hold wiring and the signs.
    x, h = iso_c
    K = 0.05 * thesis.gain("lqr-gd")
    ctrl = controllers.StateFeedback(K=K, estimator=None, force_limit_per_motor=1e9)
    s, _ = _linear(code_params, x, h, ctrl, duration=5.0)
    t = np.arange(5001) * 0.001
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V, wheelbase_m=code_params.wheelbase)
    ref = simulate_open_loop(plant(code_params, speed_mps=V, coupling="physical", active=True), t, z0f, z0r, K=K)
    err = np.sqrt(np.mean((s.x[:, 7] - ref.x[::10, 7]) ** 2)) / np.sqrt(np.mean(ref.x[::10, 7] ** 2))
    assert err < 0.05


def test_clipping_is_per_motor_and_logged(code_params, iso_c):
    x, h = iso_c
    ctrl = controllers.StateFeedback(K=50 * thesis.gain("lqr-gd"), estimator=None, force_limit_per_motor=code_params.motor_force_max)
    s, _ = _linear(code_params, x, h, ctrl, duration=3.0)
    summ = summarize(s, code_params).to_dict()
    assert summ["saturated_fraction"] > 0
    assert summ["max_force"] == pytest.approx(2 * code_params.motor_force_max)
    assert np.all((np.abs(s.u_cmd) > 4300) == (np.abs(s.u) == 4300.0))


def test_thesis_gains_are_converted_and_designed_on_thesis_coupling():
    spec = controllers.resolve("thesis-hinf-k1")
    assert spec.coupling == "thesis" and "Table 5.2" in spec.source
    assert np.array_equal(spec.K, -np.asarray(thesis.PRINTED_GAINS["hinf-k1"], float))
    assert controllers.resolve("oracle:thesis-lqr-ga").oracle


@pytest.mark.parametrize("bad", ["pid-magic", "oracle:passive", "/nonexistent/design.json"])
def test_unknown_controller_is_an_input_error(bad):
    with pytest.raises(InputError, match="controller"):
        controllers.resolve(bad)


def test_malformed_design_file_is_an_input_error(tmp_path):
    p = tmp_path / "d.json"
    p.write_text(json.dumps({"K": [1, 2, 3]}))
    with pytest.raises(InputError, match="8 numbers"):
        controllers.resolve(str(p))


def test_a_design_file_read_again_is_checked_by_its_bytes(tmp_path):
    """load_design's memo of checked bytes: a file that passed is only parsed again (a
    new dict each time); a failure is never kept, and other bytes at the same path are
    checked anew."""
    p = tmp_path / "d.json"
    good = {"controller": "lqr", "K": [1.0] * 8}
    p.write_text(json.dumps(good))
    a, b = controllers.load_design(str(p)), controllers.load_design(str(p))
    assert a == b == good and a is not b and a["K"] is not b["K"]
    import hashlib

    assert hashlib.sha256(p.read_bytes()).digest() in controllers._VALID_DESIGNS
    p.write_text(json.dumps({**good, "K": [1.0] * 7}))
    for _ in range(2):
        with pytest.raises(InputError, match="line 1 key 'K'.*8 numbers"):
            controllers.load_design(str(p))
    p.write_text(json.dumps(good))
    assert controllers.load_design(str(p)) == good


@pytest.mark.parametrize("name", ["lqr-ga", "lqr-gd"])
def test_committed_designs_satisfy_their_constraints_independently(name):
    from linear_design import checks

    d = controllers.load_design(controllers.DESIGNS_DIR / f"{name}.json")
    chk = checks.check_design(d)
    assert chk.all_hold, chk.holds
    assert chk.rms["sma"] == pytest.approx(d["rms_sma"], rel=1e-3)
    assert d["command"].startswith("halfcar-mj design " + name)


def test_switching_records_gain_switch_events_on_both_engines(code_params, iso_c):
    x, h = iso_c
    spec = controllers.resolve("hinf-switch")
    lin_ctrl = spec.build(code_params, speed_mps=V)
    _linear(code_params, x, h, lin_ctrl)
    car = model.build(code_params, x, h, speed_mps=V, active=True)
    res = sim.run(car, spec.build(code_params, speed_mps=V), duration_s=20.0, rng=np.random.default_rng(0))
    for events in (lin_ctrl.events, res.events):
        switches = [e for e in events if e["event"] == "gain_switch"]
        assert switches and all({"t", "from", "to", "dominant_hz"} <= set(e) for e in switches)


def test_smc_design_K_is_the_law_inside_the_boundary_layer(code_params):
    from linear_design import smc

    d = controllers.load_design(controllers.DESIGNS_DIR / "smc.json")
    P = plant(code_params, speed_mps=V, coupling=d["coupling"], active=True)
    surf = smc.sliding_surface(P, deltas=tuple(d["deltas"]))
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(size=8) * 1e-4
        assert abs(surf.S(x)) < d["boundary_layer"]  # inside the layer
        u = smc.reaching_law(surf, x, eta=d["eta"], boundary_layer=d["boundary_layer"])
        assert u == pytest.approx(-np.dot(d["K"], x), rel=1e-9, abs=1e-9)
