"""VehicleParams: published sets, validation, TOML loading."""

from __future__ import annotations

import dataclasses
import math

import pytest

from halfcar_mj.errors import InputError
from halfcar_mj.params import NAMED_SETS, VehicleParams, field_names, from_toml, load, named


def test_thesis_code_matches_appendix_f(code_params):
    p = code_params
    # Appendix F: M = 1500 total, M_s = M - 2*mf - 2*mr, ksr = 20074, cf = 1000, cr = 50.
    assert p.sprung_mass == 1500 - 4 * 46
    assert p.total_mass == 1500
    assert (p.k_sf, p.k_sr, p.k_t) == (15000, 20074, 180000)
    assert (p.c_f, p.c_r(active=True), p.c_r(active=False)) == (1000, 50, 1000)
    assert (p.a, p.b, p.pitch_inertia, p.motor_force_max) == (1.2, 1.5, 2000, 2150)
    assert p.total_force_max == 4300  # Section 7.2: total actuator force <= 4300 N


def test_thesis_table_matches_table_2_1():
    p = named("thesis_table")
    # Table 2.1: vehicle mass 1600 (read as total), ksr 20000, damping 1100.
    assert p.total_mass == 1600
    assert (p.k_sr, p.c_f, p.c_r_passive) == (20000, 1100, 1100)
    assert p.wheelbase == pytest.approx(2.7)  # Table 2.1 wheelbase


def test_static_axle_loads_sum_to_weight(code_params):
    f, r = code_params.static_axle_load()
    assert f + r == pytest.approx(code_params.total_mass * code_params.gravity, rel=1e-12)
    # Moment balance of the sprung weight about the CG.
    mu_w = 2 * code_params.unsprung_mass * code_params.gravity
    assert (f - mu_w) * code_params.a == pytest.approx((r - mu_w) * code_params.b, rel=1e-12)


def test_every_field_has_unit_bounds_doc():
    for f in dataclasses.fields(VehicleParams):
        assert {"unit", "low", "high", "doc"} <= set(f.metadata), f.name
        assert f.metadata["doc"]


def test_frozen(code_params):
    with pytest.raises(dataclasses.FrozenInstanceError):
        code_params.sprung_mass = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("field,value", [("sprung_mass", -5.0), ("k_t", 0.0), ("a", float("nan")), ("c_f", float("inf"))])
def test_out_of_range_rejected(code_params, field, value):
    with pytest.raises(InputError) as e:
        code_params.replace(**{field: value})
    msg = str(e.value)
    assert field in msg and "\n" not in msg


def _write(tmp_path, text):
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


def test_toml_full_roundtrip(tmp_path, code_params):
    text = "\n".join(f"{k} = {v!r}" for k, v in code_params.to_dict().items())
    assert from_toml(_write(tmp_path, text)) == code_params


def test_toml_base_override(tmp_path):
    p = from_toml(_write(tmp_path, 'base = "thesis_code"\nsprung_mass = 1200.0\n'))
    assert p.sprung_mass == 1200 and p.k_sr == 20074


@pytest.mark.parametrize(
    "text,needle",
    [
        ('base = "thesis_code"\nspring = 3.0\n', "spring"),  # unknown key
        ("sprung_mass = 1000.0\n", "unsprung_mass"),  # missing key (first missing one)
        ('base = "thesis_code"\nk_t = nan\n', "k_t"),  # NaN
        ('base = "thesis_code"\nk_t = -1.0\n', "k_t"),  # out of bounds
        ('base = "thesis_code"\nk_t = "stiff"\n', "k_t"),  # not a number
        ('base = "nope"\n', "params"),  # unknown base
        ("k_t = = 3\n", "params"),  # malformed TOML
    ],
)
def test_toml_errors_name_the_key(tmp_path, text, needle):
    with pytest.raises(InputError) as e:
        from_toml(_write(tmp_path, text))
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_load_resolves_names_and_rejects_others(tmp_path):
    assert load("thesis_code") is NAMED_SETS["thesis_code"]
    with pytest.raises(InputError, match="params"):
        load("thesis_paper")
    assert field_names()[0] == "sprung_mass"
    assert math.isfinite(load("thesis_table").total_mass)
