"""Hardening of the input readers: every bad input is one InputError, nothing else.

The readers are ``halfcar_mj.params.from_toml``/``load``, ``halfcar_mj.road.parse_spec``/
``profile`` (with the road CSV reader behind ``file:``) and
``linear_design.controllers.load_design``. The project's contract
(``halfcar_mj/errors.py``): a user's mistake raises ``InputError`` whose message is one
line naming the user's parameter (for a file: the file and, where there is one, the line
and key), the value and what is allowed.

Two kinds of tests: tables of concrete bad inputs, each checking the exact parameter the
message names; and hypothesis properties that feed arbitrary or mutated input and accept
only a valid result or an InputError.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from halfcar_mj import road
from halfcar_mj.errors import InputError
from halfcar_mj.params import MAX_PARAMS_FILE_BYTES, NAMED_SETS, VehicleParams, from_toml, load
from linear_design import controllers
from linear_design.controllers import DESIGNS_DIR, MAX_DESIGN_FILE_BYTES, load_design

REPO = Path(__file__).resolve().parents[1]
LQR_GA = json.loads((REPO / "designs" / "lqr-ga.json").read_text())
SMC = json.loads((REPO / "designs" / "smc.json").read_text())
FULL_TOML = "\n".join(f"{k} = {v!r}" for k, v in NAMED_SETS["thesis_code"].to_dict().items()) + "\n"
BASE = 'base = "thesis_code"\n'
BINARY = b"\xff\xfe\x00\x01\x80\x81binary\x00\xc3\x28"

# Hypothesis: no example database (it would write .hypothesis/ into the repository) and
# no per-example deadline (file I/O timing varies); example counts keep the file ~10 s.
# derandomize: the same examples on every run (CI must not pass or fail by luck); the
# examples found by earlier random runs are kept as explicit cases (test_bad_inputs.py).
FUZZ = dict(deadline=None, database=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _one_line(exc: InputError) -> str:
    """The message, checked to be one line of the documented shape."""
    msg = str(exc)
    assert len(msg.splitlines()) == 1 and "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(exc.parameter + ": got ") and "; allowed: " in msg, msg
    # Values are clipped: no message grows with the size of the input.
    assert len(msg) < 400, msg
    return msg


def _write(path: Path, data: bytes | str) -> Path:
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """A directory for the hypothesis tests (function fixtures are not reset per example)."""
    return tmp_path_factory.mktemp("readers")


# ======================================================================================
# Tables: params TOML
# ======================================================================================

_PK = "params file {path} line {line} key '{key}'"
PARAMS_BAD = [
    # (id, file content, parameter the message must name)
    ("binary", BINARY, "params file {path} line 1"),
    ("invalid-utf8-line-3", b'base = "thesis_code"\n\nk_t = "\xff"\n', "params file {path} line 3"),
    ("invalid-toml", BASE + "k_t = = 3\n", "params file {path} line 2"),
    ("unterminated", BASE + "k_t = [1,\n", "params file {path} line 3"),
    ("bool", BASE + "k_t = true\n", _PK.format(path="{path}", line=2, key="k_t")),
    ("huge-int", BASE + "k_t = " + "1" + "0" * 400 + "\n", _PK.format(path="{path}", line=2, key="k_t")),
    ("int-over-4300-digits", BASE + "k_t = " + "9" * 5000 + "\n", "params file {path} line 2"),
    ("string", BASE + 'k_sf = "stiff"\n', _PK.format(path="{path}", line=2, key="k_sf")),
    ("array", BASE + "a = [1.2, 1.3]\n", _PK.format(path="{path}", line=2, key="a")),
    ("table", BASE + "[gravity]\nvalue = 9.81\n", _PK.format(path="{path}", line=2, key="gravity")),
    ("dotted", BASE + "b.x = 1.5\n", _PK.format(path="{path}", line=2, key="b")),
    ("date", BASE + "k_t = 1979-05-27\n", _PK.format(path="{path}", line=2, key="k_t")),
    ("nan", BASE + "c_f = nan\n", _PK.format(path="{path}", line=2, key="c_f")),
    ("inf", BASE + "c_f = -inf\n", _PK.format(path="{path}", line=2, key="c_f")),
    ("float-overflow", BASE + "c_f = 1e400\n", _PK.format(path="{path}", line=2, key="c_f")),
    ("out-of-range", BASE + "\n\nsprung_mass = -5.0\n", _PK.format(path="{path}", line=4, key="sprung_mass")),
    ("unknown-key", BASE + "spring = 3.0\n", _PK.format(path="{path}", line=2, key="spring")),
    ("unknown-key-newline", BASE + '"a\\nb" = 3.0\n', "params file {path} key 'a\\nb'"),
    ("missing-key", "sprung_mass = 1000.0\n", "params file {path} key 'unsprung_mass'"),
    ("base-not-string", "base = 3\n", _PK.format(path="{path}", line=1, key="base")),
    ("base-unknown", "# set\nbase = 'thesis_paper'\n", _PK.format(path="{path}", line=2, key="base")),
    ("deep-nesting", BASE + "x = " + "[" * 5000 + "\n", "params file {path}"),
    ("huge-string", BASE + 'k_t = "' + "x" * 100_000 + '"\n', _PK.format(path="{path}", line=2, key="k_t")),
]


@pytest.mark.parametrize("content,parameter", [c[1:] for c in PARAMS_BAD], ids=[c[0] for c in PARAMS_BAD])
def test_params_file_errors_name_file_line_key(tmp_path, content, parameter):
    path = _write(tmp_path / "p.toml", content)
    with pytest.raises(InputError) as exc:
        from_toml(path)
    _one_line(exc.value)
    assert exc.value.parameter == parameter.format(path=path)


def test_params_unreadable_paths_name_the_path(tmp_path):
    big = _write(tmp_path / "big.toml", b"#" * (MAX_PARAMS_FILE_BYTES + 1))
    cases = [tmp_path, tmp_path / "missing.toml", big, "bad\x00name.toml"]
    if os.path.exists("/dev/null"):
        cases.append("/dev/null")  # a character device: refused without reading
    for path in cases:
        with pytest.raises(InputError) as exc:
            from_toml(path)
        msg = _one_line(exc.value)
        assert exc.value.parameter == "params" and repr(str(path))[1:-1] in msg
    for spec in (None, 3, ["thesis_code"]):
        for reader in (load, from_toml):  # from_toml(3) would otherwise stat descriptor 3
            with pytest.raises(InputError) as exc:
                reader(spec)  # type: ignore[arg-type]
            assert exc.value.parameter == "params"
            _one_line(exc.value)


def test_params_valid_files_still_load(tmp_path):
    assert from_toml(_write(tmp_path / "full.toml", FULL_TOML)) == NAMED_SETS["thesis_code"]
    # A byte-order mark (some editors write one) and integer values are fine.
    p = from_toml(_write(tmp_path / "bom.toml", "\ufeff" + BASE + "k_t = 200000\n"))
    assert p.k_t == 200000.0 and isinstance(p.k_t, float)


# ======================================================================================
# Tables: road specs and profile()
# ======================================================================================

ROAD_BAD = [
    # (spec, length_m, dx_m, seed, parameter)
    ("iso:C:nmin=1e-12", 20.0, 0.05, 0, "road option 'nmin'"),  # was a 149 GiB allocation
    ("iso:C:nmin=2e-6", 20.0, 0.05, 0, "road option 'nmin'"),  # inside the band, padded record too long
    ("iso:C:nmin=5e-324", 20.0, 0.05, 0, "road option 'nmin'"),
    ("iso:C", 20.0, 0.18, 0, "road option 'nmax'"),  # Nyquist: names the road option, not dx
    ("iso:C:nmax=1e4", 20.0, 0.05, 0, "road option 'nmax'"),
    ("iso:C:seed=" + str(2**63), 20.0, 0.05, 0, "road option 'seed'"),
    ("iso:C:seed=" + "9" * 5000, 20.0, 0.05, 0, "road option 'seed'"),
    ("iso:C:seed=true", 20.0, 0.05, 0, "road option 'seed'"),
    ("iso:C", 20.0, 0.05, 2**64, "seed"),
    ("iso:C", 20.0, 0.05, True, "seed"),
    ("iso:C:gen=shape:alpha=1e-300", 20.0, 0.05, 0, "road option 'alpha'"),  # variance overflow
    ("iso:C:gen=shape:alpha=1e300", 20.0, 0.05, 0, "road option 'alpha'"),
    ("bump:height=3,length=1", 20.0, 0.05, 0, "road option 'height'"),
    ("bump:height=1e400,length=1", 20.0, 0.05, 0, "road option 'height'"),
    ("bump:height=0.1,length=1e300", 20.0, 0.05, 0, "road option 'length'"),
    ("bump:height=0.1,length=1,start=inf", 20.0, 0.05, 0, "road option 'start'"),
    ("sine:amplitude=2.5,wavelength=5", 20.0, 0.05, 0, "road option 'amplitude'"),
    ("sine:amplitude=0.1,wavelength=" + "1" * 400, 20.0, 0.05, 0, "road option 'wavelength'"),
    ("sine:amplitude=0.1,wavelength=nan", 20.0, 0.05, 0, "road option 'wavelength'"),
    ("iso:C:foo\nbar=1", 20.0, 0.05, 0, "road option 'foo\\nbar'"),
    ("iso:C:" + "k" * 10_000 + "=1", 20.0, 0.05, 0, "road option '" + "k" * 27 + "...'"),
    ("x" * 100_000, 20.0, 0.05, 0, "road"),
    ("flat", 1e9, 0.05, 0, "length_m"),  # beyond MAX_PROFILE_SAMPLES
    ("flat", 1e300, 1e-300, 0, "length_m"),  # length/dx overflows to inf
    ("flat", 10**400, 0.05, 0, "length_m"),  # float(10**400) overflows
    ("flat", 20.0, "0.05", 0, "dx_m"),
]


@pytest.mark.parametrize("spec,length,dx,seed,parameter", ROAD_BAD, ids=[f"{i}" for i in range(len(ROAD_BAD))])
def test_road_spec_errors_name_the_option(spec, length, dx, seed, parameter):
    with pytest.raises(InputError) as exc:
        road.profile(spec, length, dx, seed)
    _one_line(exc.value)
    assert exc.value.parameter == parameter


def test_road_limits_are_stated_in_messages():
    with pytest.raises(InputError) as exc:
        road.profile("flat", 1e9, 0.05, 0)
    assert str(road.MAX_PROFILE_SAMPLES) in str(exc.value)
    with pytest.raises(InputError) as exc:
        road.profile("iso:C:nmin=2e-6", 20.0, 0.05, 0)
    assert str(road.MAX_SPECTRAL_FFT) in str(exc.value)
    with pytest.raises(InputError) as exc:
        road.profile("iso:C", 20.0, 0.18, 0)
    assert "2.77778" in str(exc.value) and "dx_m" in str(exc.value)


def test_spectral_record_limit_is_exact():
    # The padded record ceil(2/(nmin·dx)) may reach max(N, MAX_SPECTRAL_FFT), not more.
    spectrum = road.ISO8608Spectrum("C", n_min=1.0, n_max=2.0)
    dx, m = 0.05, road.MAX_SPECTRAL_FFT
    at_limit = road.ISO8608Spectrum("C", n_min=2.0 / (dx * m) * (1 + 1e-12), n_max=2.0)
    assert road._spectral_fft_length(at_limit, 401, dx) <= m
    beyond = road.ISO8608Spectrum("C", n_min=2.0 / (dx * m) * (1 - 1e-9), n_max=2.0)
    with pytest.raises(InputError) as exc:
        road._spectral_fft_length(beyond, 401, dx)
    assert exc.value.parameter == "road option 'nmin'"
    # A profile longer than MAX_SPECTRAL_FFT is padded only to an FFT-friendly length.
    from scipy.fft import next_fast_len

    assert road._spectral_fft_length(spectrum, m + 10, dx) == next_fast_len(m + 10, real=True)


def test_road_values_valid_before_stay_valid():
    for spec in ("bump:height=0.15,length=1", "bump:height=1,length=1", "bump:height=2,length=0.5",
                 "sine:amplitude=0.6,wavelength=5", "iso:H:level=lower:nmin=0.02:nmax=1.5:seed=9",
                 "iso:A:gen=shape:alpha=0.3", f"iso:C:seed={2**63 - 1}", "iso:C:nmin=1e-5"):
        x, h = road.profile(spec, 20.0, 0.05, 0)
        assert np.all(np.isfinite(h)) and x.size == 401
    # A 400 km road (3600 s at 400 km/h, 2.7 m wheelbase) fits MAX_PROFILE_SAMPLES on the
    # default grid (a run itself is limited further: validation.experiment.MAX_ROAD_SAMPLES).
    x, _ = road.profile("flat", road.required_length(3600.0, 400 / 3.6, 2.7), 0.05, 0)
    assert x.size <= road.MAX_PROFILE_SAMPLES


# ======================================================================================
# Tables: road CSV files
# ======================================================================================

_RF = "road file {path} line {line}"
CSV_BAD = [
    # (id, content, parameter)
    ("binary", BINARY, _RF.format(path="{path}", line=1)),
    ("binary-line-3", b"x,h\n0,0\n\xff\xfe,1\n", _RF.format(path="{path}", line=3)),
    ("field-200KiB", b"x,h\n0,0\n1," + b"1" * 200 * 1024 + b"\n", _RF.format(path="{path}", line=3)),
    ("three-columns", "0,0,0\n20,0,0\n", _RF.format(path="{path}", line=1)),
    ("one-column", "x,h\n0,0\n5\n20,0\n", _RF.format(path="{path}", line=3)),
    ("not-a-number", "x,h\n0,0\n5,abc\n20,0\n", _RF.format(path="{path}", line=3)),
    ("nan", "0,0\n5,nan\n20,0\n", _RF.format(path="{path}", line=2)),
    ("inf-x", "0,0\ninf,0\n", _RF.format(path="{path}", line=2)),
    ("overflow", "0,0\n1e999,0\n", _RF.format(path="{path}", line=2)),
    ("non-increasing", "0,0\n\n10,0\n10,1\n20,0\n", _RF.format(path="{path}", line=4)),
    ("decreasing", "x,h\n0,0\n5,0\n4,0\n", _RF.format(path="{path}", line=4)),
    ("second-header", "x,h\n0,0\nx,h\n20,0\n", _RF.format(path="{path}", line=3)),
    ("quoted-newline", 'x,h\n0,0\n"5\n6",1\n20,0\n', _RF.format(path="{path}", line=3)),
    ("huge-cell", "0,0\n5," + "z" * 100_000 + "\n", _RF.format(path="{path}", line=2)),
    ("line-over-2MiB", b"0,0\n" + b"1" * (3 * 2**20) + b"\n", _RF.format(path="{path}", line=2)),
    ("cr-line-ends", b"x,h\r0,0\r5,abc\r20,0\r", _RF.format(path="{path}", line=3)),
    ("one-row", "x,h\n0,0\n", "road file {path}"),
    ("empty", "", "road file {path}"),
    ("too-short", "0,0\n5,0\n", "road file {path}"),  # does not cover the 10 m asked for
]


@pytest.mark.parametrize("content,parameter", [c[1:] for c in CSV_BAD], ids=[c[0] for c in CSV_BAD])
def test_road_file_errors_name_file_and_line(tmp_path, content, parameter):
    path = _write(tmp_path / "r.csv", content)
    with pytest.raises(InputError) as exc:
        road.profile(f"file:{path}", 10.0, 0.1, 0)
    _one_line(exc.value)
    assert exc.value.parameter == parameter.format(path=path)


def test_road_file_unreadable_paths_name_the_path(tmp_path):
    cases = [str(tmp_path), str(tmp_path / "missing.csv"), "bad\x00name.csv", "\ud800.csv"]
    if os.path.exists("/dev/zero"):
        cases.append("/dev/zero")  # endless: refused by type, never read
    for path in cases:
        with pytest.raises(InputError) as exc:
            road.profile(f"file:{path}", 10.0, 0.1, 0)
        msg = _one_line(exc.value)
        assert exc.value.parameter == "road file" and "allowed: a readable CSV file" in msg


def test_road_file_size_and_row_limits(tmp_path, monkeypatch):
    # Checked from the size before reading (a sparse file: no disk used).
    big = tmp_path / "big.csv"
    with big.open("wb") as fh:
        fh.truncate(road.MAX_ROAD_FILE_BYTES + 1)
    with pytest.raises(InputError) as exc:
        road.profile(f"file:{big}", 10.0, 0.1, 0)
    assert exc.value.parameter == "road file" and "256 MiB" in _one_line(exc.value)
    # The row limit, shown with a small limit (the real one is 10 million rows).
    monkeypatch.setattr(road, "MAX_PROFILE_SAMPLES", 5)
    rows = _write(tmp_path / "rows.csv", "x,h\n" + "".join(f"{i},0\n" for i in range(6)))
    with pytest.raises(InputError) as exc:
        road._read_csv(str(rows))
    assert exc.value.parameter == f"road file {rows} line 7" and "5 data rows" in _one_line(exc.value)


def test_road_file_valid_still_reads(tmp_path):
    # Header, blank lines, a byte-order mark, CRLF endings and quoted numbers are fine.
    path = _write(tmp_path / "ok.csv", "\ufeffx,h\r\n\r\n0,0\r\n5,\"0.01\"\r\n20,0\r\n")
    x, h = road.profile(f"file:{path}", 10.0, 0.1, 0)
    assert x.size == 101 and h[50] == pytest.approx(0.01)
    # Old Mac line ends (a lone CR), which the csv module accepts through universal newlines.
    path = _write(tmp_path / "cr.csv", b"x,h\r0,0\r5,0.01\r20,0\r")
    assert road.profile(f"file:{path}", 10.0, 0.1, 0)[1][50] == pytest.approx(0.01)


# ======================================================================================
# Tables: design JSON
# ======================================================================================


def _design(base: dict, **changes) -> str:
    d = {**base, **changes}
    return json.dumps({k: v for k, v in d.items() if v is not _DROP}, indent=2)


_DROP = object()
_DK = "design file {path} line {line} key '{key}'"


def _key_line(text: str, key: str) -> int:
    """Line of a top-level key as json.dumps(indent=2) writes it."""
    for number, line in enumerate(text.split("\n"), 1):
        if line.startswith(f'  "{key}":'):
            return number
    raise AssertionError(key)


DESIGN_BAD = [
    # (id, text, parameter) — "{line:KEY}" is replaced by the line of KEY in the text
    ("K-bools", _design(LQR_GA, K=[True] * 8), "K"),
    ("K-huge-int", _design(LQR_GA, K=[10**400] * 8), "K"),
    ("K-strings", _design(LQR_GA, K=["1"] * 8), "K"),
    ("K-nested", _design(LQR_GA, K=[[1.0]] * 8), "K"),
    ("K-short", _design(LQR_GA, K=[1.0] * 7), "K"),
    ("K-nan", _design(LQR_GA, K=[float("nan")] + [1.0] * 7), "K"),
    ("K-infinity", _design(LQR_GA, K=[float("inf")] * 8), "K"),
    ("K-object", _design(LQR_GA, K={"0": 1}), "K"),
    ("K-null", _design(LQR_GA, K=None), "K"),
    ("gamma-string", _design(LQR_GA, gamma="11"), "gamma"),
    ("gamma-bool", _design(LQR_GA, gamma=False), "gamma"),
    ("Q-short", _design(LQR_GA, Q=[1.0] * 3), "Q"),
    ("log10_Q-null", _design(LQR_GA, log10_Q=None), "log10_Q"),
    ("R-list", _design(LQR_GA, R=[1e-7]), "R"),
    ("coupling-bad", _design(LQR_GA, coupling="sideways"), "coupling"),
    ("controller-int", _design(LQR_GA, controller=5), "controller"),
    ("smc-coupling", _design(SMC, coupling="thesis-ish"), "coupling"),  # checked for smc too
    ("smc-coupling-list", _design(SMC, coupling=["physical"]), "coupling"),
    ("smc-Ka-bools", _design(SMC, Ka=[True] * 8), "Ka"),
    ("smc-Ka-short", _design(SMC, Ka=[1.0] * 7), "Ka"),
    ("smc-Ka-string", _design(SMC, Ka="1,2,3"), "Ka"),
    ("smc-eta-bool", _design(SMC, eta=True), "eta"),
    ("smc-eta-negative", _design(SMC, eta=-1.0), "eta"),
    ("smc-eta-huge", _design(SMC, eta=10**400), "eta"),
    ("smc-boundary-zero", _design(SMC, boundary_layer=0), "boundary_layer"),
    ("smc-boundary-string", _design(SMC, boundary_layer="0.5"), "boundary_layer"),
    ("smc-deltas-short", _design(SMC, deltas=[30.0, 30.0, 100.0]), "deltas"),
    ("smc-deltas-negative", _design(SMC, deltas=[30.0, -30.0, 100.0, 5.0]), "deltas"),
    ("smc-deltas-null", _design(SMC, deltas=None), "deltas"),
    ("smc-unused-K-string", _design(SMC, K="gain"), "K"),  # unused at run time, still typed
    ("smc-K-bools", _design(SMC, K=[False] * 8), "K"),
]
DESIGN_BAD_MISSING = [
    ("K-missing", _design(LQR_GA, K=_DROP), "K"),
    ("smc-Ka-missing", _design(SMC, Ka=_DROP), "Ka"),
    ("smc-eta-missing", _design(SMC, eta=_DROP), "eta"),
]
DESIGN_BAD_TEXT = [
    ("binary", BINARY, "design file {path} line 1"),
    ("invalid-json", '{\n  "K": [1, 2,\n  ]\n}\n', "design file {path} line 3"),
    ("truncated", _design(LQR_GA)[:200], f"design file {{path}} line {_design(LQR_GA)[:200].count(chr(10)) + 1}"),
    ("int-over-4300-digits", '{\n"K": [' + "1" * 5000 + "]}", "design file {path} line 2"),
    ("deep-nesting", "[" * 5000, "design file {path}"),
    ("not-an-object", "[1, 2, 3]", "design file {path}"),
    ("string", '"K"', "design file {path}"),
]


@pytest.mark.parametrize("text,key", [c[1:] for c in DESIGN_BAD], ids=[c[0] for c in DESIGN_BAD])
def test_design_field_errors_name_file_line_key(tmp_path, text, key):
    path = _write(tmp_path / "d.json", text)
    with pytest.raises(InputError) as exc:
        load_design(path)
    _one_line(exc.value)
    assert exc.value.parameter == _DK.format(path=path, line=_key_line(text, key), key=key)


@pytest.mark.parametrize("text,key", [c[1:] for c in DESIGN_BAD_MISSING], ids=[c[0] for c in DESIGN_BAD_MISSING])
def test_design_missing_fields_name_file_and_key(tmp_path, text, key):
    path = _write(tmp_path / "d.json", text)
    with pytest.raises(InputError) as exc:
        load_design(path)
    assert "missing" in _one_line(exc.value)
    assert exc.value.parameter == f"design file {path} key '{key}'"


@pytest.mark.parametrize("text,parameter", [c[1:] for c in DESIGN_BAD_TEXT], ids=[c[0] for c in DESIGN_BAD_TEXT])
def test_design_text_errors_name_file_and_line(tmp_path, text, parameter):
    path = _write(tmp_path / "d.json", text)
    with pytest.raises(InputError) as exc:
        load_design(path)
    _one_line(exc.value)
    assert exc.value.parameter == parameter.format(path=path)


def test_design_unreadable_paths_name_the_path(tmp_path):
    big = tmp_path / "big.json"
    with big.open("wb") as fh:
        fh.truncate(MAX_DESIGN_FILE_BYTES + 1)
    cases = [tmp_path, tmp_path / "missing.json", big, "bad\x00name.json"]
    if os.path.exists("/dev/null"):
        cases.append("/dev/null")
    for path in cases:
        with pytest.raises(InputError) as exc:
            load_design(path)
        msg = _one_line(exc.value)
        assert exc.value.parameter == "controller" and repr(str(path))[1:-1] in msg
    with pytest.raises(InputError) as exc:
        load_design(3)  # type: ignore[arg-type]
    assert exc.value.parameter == "controller"


def test_design_valid_files_still_load(tmp_path):
    for name in controllers.design_names():
        assert isinstance(load_design(DESIGNS_DIR / f"{name}.json"), dict)
    minimal = {"controller": "my-gain", "K": [0, 0, 0, 0, 0, 0, 5000, 20000], "coupling": "physical"}
    assert load_design(_write(tmp_path / "m.json", json.dumps(minimal)))["K"][7] == 20000
    # smc: boundary_layer null (pure sign(S)), no deltas, no K.
    smc_min = {"controller": "smc", "Ka": [1.0] * 8, "eta": 0, "boundary_layer": None}
    assert load_design(_write(tmp_path / "s.json", "\ufeff" + json.dumps(smc_min)))["eta"] == 0


# ======================================================================================
# Properties
# ======================================================================================

_NUMBER_TEXT = st.one_of(
    st.sampled_from(["0", "-1", "1", "0.15", "0.6", "2", "2.0000001", "10", "1e6", "1e400", "-1e400", "nan",
                     "inf", "-inf", "1e-12", "1e-7", "5e-324", "0.011", "2.83", "+3", "1_0", "0x10", "",
                     str(2**63), str(2**63 - 1), "9" * 5000, "true", "٣"]),
    # Tiny positive numbers would make valid but slow spectral records (up to 2**23
    # points): the table above covers those limits; keep the fuzz fast.
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not 0 < abs(v) < 1e-3).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.text(max_size=8),
)
_VALID_NUMBER = st.sampled_from(["0.05", "0.15", "0.6", "1", "2", "5", "10", "0", "0.011", "2.83", "0.3"])
_WORDS = st.sampled_from(["spectral", "shape", "mean", "lower", "upper", "fft", "SHAPE"])
_KEYS_OF = {
    "iso": ("seed", "gen", "level", "nmin", "nmax", "alpha"),
    "bump": ("height", "length", "start"),
    "sine": ("amplitude", "wavelength", "start"),
}


@st.composite
def grammar_specs(draw) -> str:
    """Spec strings near the grammar: a kind, then key=value options with mostly sane values.

    Each option is valid more often than not, so that the examples reach the value
    checks and the generators rather than stopping at the first malformed option.
    """
    kind = draw(st.sampled_from(["iso", "bump", "sine"] * 3 + ["flat", "file", "ISO", "nope", ""]))
    if kind == "file":
        return "file:" + draw(st.text(max_size=20))
    head = kind
    if kind.lower() == "iso":
        head += ":" + draw(st.sampled_from(["C", "a", "H", "A", "D"] * 3 + ["Z", "CC"]))
    keys = list(draw(st.permutations(_KEYS_OF.get(kind.lower(), ("seed",)))))
    keys = keys[: draw(st.integers(0, len(keys)))]
    if draw(st.integers(0, 5)) == 0:  # now and then an unknown, empty or repeated key
        keys.insert(draw(st.integers(0, len(keys))), draw(st.sampled_from(["foo", "", "SEED", "seed"])))
    options = []
    for key in keys:
        value = draw(st.one_of(_VALID_NUMBER, _VALID_NUMBER, _WORDS, _NUMBER_TEXT))
        form = draw(st.sampled_from(["{k}={v}"] * 12 + [" {k} = {v} ", "{k}", "{k}=={v}"]))
        options.append(form.format(k=key, v=value))
    sep = st.sampled_from([":", ","] * 8 + ["", "::", "\n"])
    if not options:
        return head + draw(st.sampled_from(["", "", ":", " "]))
    return head + (":" if kind.lower() != "iso" else draw(sep)) + "".join(
        [options[0]] + [draw(sep) + o for o in options[1:]])


ANY_SPEC = st.one_of(st.text(), grammar_specs(), grammar_specs(), grammar_specs(),
                     st.text(alphabet=st.characters(categories=["Cs", "Zl", "Zp", "Cc", "L", "N", "P"]),
                             max_size=30))


@settings(max_examples=1000, **FUZZ)
@given(ANY_SPEC)
def test_parse_spec_gives_roadspec_or_input_error(spec):
    try:
        rs = road.parse_spec(spec)
    except InputError as exc:
        _one_line(exc)
        return
    assert isinstance(rs, road.RoadSpec)
    # Whatever is accepted has a canonical text naming the same road.
    assert road.parse_spec(rs.canonical()) == rs


@settings(max_examples=500, **FUZZ)
@given(ANY_SPEC, st.floats(min_value=0.5, max_value=30.0), st.sampled_from([0.01, 0.05, 0.1, 0.5]),
       st.one_of(st.integers(min_value=-5, max_value=2**64), st.sampled_from([True, 1.5, None])))
def test_profile_gives_arrays_or_input_error(spec, length, dx, seed):
    try:
        x, h = road.profile(spec, length, dx, seed)
    except InputError as exc:
        _one_line(exc)
        return
    assert x.shape == h.shape and x.size >= 2 and np.all(np.isfinite(h))


# ---- params TOML mutations ------------------------------------------------------------

_TOML_VALUES = st.one_of(
    st.sampled_from(["true", "false", "nan", "inf", "-inf", "1e400", "1" + "0" * 400, "9" * 5000, '"text"',
                     "[1, 2]", "{ a = 1 }", "1979-05-27", "0", "-1", "1500.0", "[[[]]]", '"""\nk_t = 1\n"""',
                     "'\\n'", "0x10", "1_000", ""]),
    st.integers(min_value=-(10**400), max_value=10**400).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.text(max_size=10).map(json.dumps),
)
_TOML_KEYS = st.sampled_from([*VehicleParams.__dataclass_fields__, "base", "unknown", '"k_t"', "k_t.x", "[k_t]"])


def _mutate_bytes(data: bytes, ops: list[tuple[int, int, bytes]]) -> bytes:
    """Apply (kind, position, payload) edits: 0 flip a byte, 1 delete a span, 2 insert."""
    buf = bytearray(data)
    for kind, pos, payload in ops:
        i = pos % (len(buf) + 1)
        if kind == 0 and buf:
            buf[i % len(buf)] ^= (payload[0] if payload else 0xFF) or 0x80
        elif kind == 1:
            del buf[i:i + 1 + len(payload)]
        else:
            buf[i:i] = payload
    return bytes(buf)


_PAYLOAD = st.one_of(st.binary(max_size=12), st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126),
                                                      max_size=12).map(str.encode))
_BYTE_OPS = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10**6), _PAYLOAD), max_size=6)


@st.composite
def toml_files(draw) -> bytes:
    seed_text = draw(st.sampled_from([FULL_TOML, BASE + "k_t = 200000.0\nsprung_mass = 1200\n"]))
    how = draw(st.integers(0, 3))
    if how == 0:  # replace values, or add keys
        lines = seed_text.splitlines()
        for key, value in draw(st.lists(st.tuples(_TOML_KEYS, _TOML_VALUES), min_size=1, max_size=3)):
            at = [i for i, line in enumerate(lines) if line.startswith(f"{key} =")]
            if at:
                lines[at[0]] = f"{key} = {value}"
            else:
                lines.insert(draw(st.integers(0, len(lines))), f"{key} = {value}")
        return ("\n".join(lines) + "\n").encode()
    if how == 1:
        return _mutate_bytes(seed_text.encode(), draw(_BYTE_OPS))
    if how == 2:  # delete lines
        lines = seed_text.splitlines()
        keep = draw(st.lists(st.booleans(), min_size=len(lines), max_size=len(lines)))
        return "\n".join(l for l, k in zip(lines, keep) if k).encode()
    return draw(st.binary(max_size=200))


@settings(max_examples=600, **FUZZ)
@given(toml_files())
def test_from_toml_gives_params_or_input_error(scratch, content):
    path = _write(scratch / "fuzz.toml", content)
    try:
        p = from_toml(path)
    except InputError as exc:
        _one_line(exc)
        assert exc.parameter.startswith("params")
        return
    assert isinstance(p, VehicleParams) and all(math.isfinite(v) for v in p.to_dict().values())


# ---- design JSON mutations ------------------------------------------------------------

_JSON_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=10),
    st.sampled_from(["physical", "thesis", "smc", "lqr-ga"]),
)
_JSON_VALUES = st.recursive(
    _JSON_SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=9), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=12,
)
_DESIGN_KEYS = st.sampled_from(["controller", "K", "coupling", "gamma", "Q", "R", "log10_Q", "Ka", "eta",
                                "boundary_layer", "deltas", "params_values", "other"])


def _valid_numbers(v, n, positive=False) -> bool:
    return (isinstance(v, list) and len(v) == n
            and all(type(e) in (int, float) and math.isfinite(float(e)) and (not positive or e > 0) for e in v))


def _satisfies_documented_types(d: dict) -> bool:
    """Independent statement of docs/formats.md Section 3, for what load_design accepts."""
    def num(v):
        return type(v) in (int, float) and math.isfinite(float(v))
    if "controller" in d and not isinstance(d["controller"], str):
        return False
    if d.get("coupling", "physical") not in ("physical", "thesis") or not isinstance(d.get("coupling", ""), str):
        return False
    if d.get("controller") == "smc":
        return (_valid_numbers(d.get("Ka"), 8) and num(d.get("eta")) and d["eta"] >= 0
                and (d.get("boundary_layer") is None or (num(d["boundary_layer"]) and d["boundary_layer"] > 0))
                and ("deltas" not in d or _valid_numbers(d["deltas"], 4, positive=True))
                and ("K" not in d or _valid_numbers(d["K"], 8)))
    return (_valid_numbers(d.get("K"), 8) and all(num(d[k]) for k in ("gamma", "R") if k in d)
            and all(_valid_numbers(d[k], 8) for k in ("Q", "log10_Q") if k in d))


@st.composite
def design_files(draw) -> bytes:
    base = dict(draw(st.sampled_from([LQR_GA, SMC])))
    how = draw(st.integers(0, 3))
    if how == 0:  # set, add or delete fields
        for key, value in draw(st.lists(st.tuples(_DESIGN_KEYS, _JSON_VALUES), min_size=1, max_size=3)):
            if draw(st.booleans()) and key in base:
                del base[key]
            else:
                base[key] = value
        return json.dumps(base).encode()
    if how == 1:  # change one element of a gain list
        key = "Ka" if base.get("controller") == "smc" and draw(st.booleans()) else "K"
        gains = list(base[key])
        gains[draw(st.integers(0, 7))] = draw(_JSON_SCALARS)
        base[key] = gains
        return json.dumps(base).encode()
    if how == 2:  # raw byte edits of the file as written
        return _mutate_bytes(json.dumps(base, indent=2).encode(), draw(_BYTE_OPS))
    return draw(st.binary(max_size=200))


@settings(max_examples=500, **FUZZ)
@given(design_files())
def test_load_design_gives_dict_or_input_error(scratch, content):
    path = _write(scratch / "fuzz.json", content)
    try:
        d = load_design(path)
    except InputError as exc:
        _one_line(exc)
        assert exc.parameter.startswith("design file ") or exc.parameter == "controller"
        return
    assert isinstance(d, dict) and _satisfies_documented_types(d)


# ---- road CSV mutations ---------------------------------------------------------------

_CSV_SEED = "x,h\n" + "".join(f"{i * 1.5!r},{0.01 * math.sin(i)!r}\n" for i in range(16))
_CSV_INSERTS = st.one_of(
    st.binary(max_size=10),
    st.sampled_from([b",", b"\n", b'"', b"nan", b"inf", b"1e999", b"\r\n", b"\xff", b"\x00", b",,,\n", b"x,h\n",
                     b"\n\n", b'"a\nb"', b"-", b"1_0"]),
)


@st.composite
def csv_files(draw) -> bytes:
    how = draw(st.integers(0, 3))
    if how == 0:
        ops = draw(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10**6), _CSV_INSERTS), max_size=6))
        return _mutate_bytes(_CSV_SEED.encode(), ops)
    if how == 1:  # shuffle or duplicate rows
        rows = _CSV_SEED.splitlines()
        return ("\n".join(draw(st.lists(st.sampled_from(rows), min_size=0, max_size=20))) + "\n").encode()
    if how == 2:  # a long field somewhere
        pos = draw(st.integers(0, len(_CSV_SEED)))
        field = "7" * draw(st.sampled_from([10, 131_072, 131_073, 140_000]))
        return (_CSV_SEED[:pos] + field + _CSV_SEED[pos:]).encode()
    return draw(st.binary(max_size=200))


@settings(max_examples=500, **FUZZ)
@given(csv_files(), st.sampled_from([1.0, 10.0, 20.0]))
def test_road_file_gives_profile_or_input_error(scratch, content, length):
    path = _write(scratch / "fuzz.csv", content)
    try:
        x, h = road.profile(f"file:{path}", length, 0.1, 0)
    except InputError as exc:
        _one_line(exc)
        assert exc.parameter.startswith("road file")
        return
    assert x.shape == h.shape and np.all(np.isfinite(h))



# ------------------------------------------------------------------ sweep specs, MCAP
_GOOD_SWEEP = """[sweep]
mode = "grid"
controllers = ["passive", "lqr-ga"]
roads = ["iso:B"]
speeds_kmh = [40]
seeds = [0, 1]
engine = "linear"
duration_s = 2
[perturbation]
sprung_mass = [0.9, 1.1]
"""

_SWEEP_VALUES = st.one_of(st.booleans(), st.integers(-10, 10**30), st.floats(allow_nan=True), st.text(max_size=8),
                          st.lists(st.one_of(st.integers(-3, 3), st.text(max_size=3), st.booleans()), max_size=4))


@st.composite
def sweep_files(draw) -> bytes:
    how = draw(st.integers(0, 2))
    if how == 0:  # a key of the spec given another value, written as TOML
        lines = _GOOD_SWEEP.splitlines()
        i = draw(st.integers(1, len(lines) - 1))
        if "=" in lines[i]:
            key = lines[i].split("=")[0].strip()
            value = draw(_SWEEP_VALUES)
            lines[i] = f"{key} = {json.dumps(value) if not isinstance(value, float) or math.isfinite(value) else 'nan'}"
        return ("\n".join(lines) + "\n").encode()
    if how == 1:
        return _mutate_bytes(_GOOD_SWEEP.encode(), draw(_BYTE_OPS))
    return draw(st.binary(max_size=300))


@settings(max_examples=300, **FUZZ)
@given(sweep_files())
def test_sweep_spec_gives_a_spec_or_input_error(scratch, content):
    from validation.sweep import load_spec

    path = _write(scratch / "fuzz_sweep.toml", content)
    try:
        load_spec(path)
    except InputError as exc:
        _one_line(exc)


@pytest.fixture(scope="module")
def mcap_bytes(tmp_path_factory):
    from validation.experiment import RunConfig, simulate

    out = tmp_path_factory.mktemp("mcap") / "run"
    simulate(RunConfig(engine="linear", duration_s=0.2), "lqr-ga").write(out)
    return (out / "run.mcap").read_bytes()


@settings(max_examples=200, **FUZZ)
@given(st.data())
def test_a_damaged_mcap_reads_or_gives_input_error(scratch, mcap_bytes, data):
    from halfcar_mj.telemetry import read_mcap

    n = len(mcap_bytes)
    how = data.draw(st.integers(0, 2))
    b = bytearray(mcap_bytes)
    if how == 0:  # flip bytes
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, n - 1))
            b[i] ^= data.draw(st.integers(1, 255))
    elif how == 1:  # cut it short
        b = b[: data.draw(st.integers(0, n - 1))]
    else:  # bytes inserted
        i = data.draw(st.integers(0, n))
        b[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    path = _write(scratch / "fuzz.mcap", bytes(b))
    try:
        read_mcap(path)
    except InputError as exc:  # LogFileError: "<what is wrong> '<file>': <detail>", one line
        text = str(exc)
        assert "\n" not in text and str(path) in text and text.split(" '")[0] in (
            "corrupt MCAP file", "truncated MCAP file", "not an MCAP file"), text
