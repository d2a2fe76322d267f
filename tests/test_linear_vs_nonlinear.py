"""The MuJoCo car against the thesis' linear plant: Jacobians and time responses."""

from __future__ import annotations

import numpy as np
import pytest

from halfcar_mj import road
from halfcar_mj.linearize import linearize
from halfcar_mj.metrics import summarize
from linear_design.engine import simulate_open_loop
from linear_design.plant import plant
from mj_helpers import V40, build, nrmse, passive_run


@pytest.mark.parametrize("coupling", ["physical", "thesis"])
@pytest.mark.parametrize("active", [True, False])
def test_linearisation_matches_the_plant_entry_by_entry(code_params, coupling, active):
    L = linearize(code_params, speed_mps=V40, coupling=coupling, active=active)
    P = plant(code_params, speed_mps=V40, coupling=coupling, active=active)
    row_norm = np.linalg.norm(P.A, axis=1)
    # Required: within 1% of each row's norm. Measured: ~4e-11 (finite differences), i.e.
    # no physical effect of the multibody model is missing from the linear plant.
    assert np.max(np.abs(L.A - P.A) / row_norm[:, None]) < 1e-6
    assert np.max(np.abs(L.B - P.B)) < 1e-6 * np.max(np.abs(P.B))
    assert np.array_equal(L.G, P.G)
    assert L.road_height_residual < 1e-6  # road height enters only through tire deflection


def test_the_multibody_model_has_no_vx_term(code_params):
    # Eq 2.1's V_x·θ̇ term: A[8,7] (1-based) of the thesis carries +V_x; the MuJoCo car
    # driving at V_x has only the damper terms 2(c_f a − c_r b)/M_s there.
    L = linearize(code_params, speed_mps=V40, coupling="physical", active=True)
    p = code_params
    damper_term = 2 * (p.c_f * p.a - p.c_r_active * p.b) / p.sprung_mass
    assert L.A[7, 6] == pytest.approx(damper_term, rel=1e-8)
    assert abs(L.A[7, 6] - (damper_term + V40)) > 10.0


def _linear_engine(params, x, h, duration, coupling, active=False):
    t = np.arange(int(round(duration / 0.001)) + 1) * 0.001
    z0f, z0r = road.wheel_inputs(x, h, t, speed_mps=V40, wheelbase_m=params.wheelbase)
    P = plant(params, speed_mps=V40, coupling=coupling, active=active)
    run = simulate_open_loop(P, t, z0f, z0r)
    c, _ = P.output("sma")
    return run.x[::10], run.x[::10] @ c


@pytest.mark.parametrize("coupling", ["physical", "thesis"])
def test_passive_linear_tire_iso_a_matches_linear_engine(code_params, coupling):
    """Required: passive, tire linear, iso:A, 10 s at 40 km/h: SMA and pitch rate NRMSE < 3%."""
    car = build(code_params, "iso:A", duration=10.0, tire="linear")
    s = passive_run(car, 10.0, coupling=coupling).series
    x, h = road.profile("iso:A", road.required_length(10.0, V40, code_params.wheelbase), 0.05, 0)  # the car's road
    x_lin, sma_lin = _linear_engine(code_params, x, h, 10.0, coupling)
    # Measured 1.4% (physical) and 2.5% (thesis): the semi-implicit 1 ms step, not physics.
    assert nrmse(s.sma, sma_lin) < 0.03
    assert nrmse(s.x[:, 6], x_lin[:, 6]) < 0.03


def test_contact_and_linear_tire_agree_without_liftoff(code_params):
    out = {}
    for tire in ("contact", "linear"):
        car = build(code_params, "iso:A", duration=10.0, tire=tire)
        out[tire] = passive_run(car, 10.0).series
    assert summarize(out["contact"], code_params).liftoff_fraction_front == 0.0
    # Required: NRMSE < 5%. Without lift-off the unilateral tire is the linear one exactly.
    assert nrmse(out["contact"].sma, out["linear"].sma) < 1e-12


def test_half_millisecond_step_agrees_within_one_percent(code_params):
    res = {}
    for dt in (0.001, 0.0005):
        car = build(code_params, "iso:C", duration=10.0, timestep=dt)
        res[dt] = summarize(passive_run(car, 10.0).series, code_params).to_dict()
    for key in ("rms_sma", "rms_sma_wk", "rms_pitch_rate", "max_susp_defl_front", "max_susp_defl_rear"):
        assert res[0.0005][key] == pytest.approx(res[0.001][key], rel=0.01), key
