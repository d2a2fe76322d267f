"""Every command and file type, given bad input: one line, exit 2, no traceback, nothing left.

Each case runs the command line in process (``validation.cli.main``) from a fresh
temporary directory holding the bad files, and asserts: exit status 2, exactly one
line on stderr starting ``halfcar-mj: error:`` and naming the offending parameter, no
traceback, and that the directory holds afterwards exactly what it held before (no
output, no temporary leftovers, an existing output untouched).
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from halfcar_mj import atomic
from halfcar_mj.errors import InputError
from cli_helpers import assert_one_line, run_cli, tree as _tree
from lock_helpers import held_by_another_writer
from validation import study as study_mod, sweep as sweep_mod
from validation.experiment import RunConfig, simulate, simulate_to

ROOT = Path(__file__).resolve().parents[1]
GOOD_TOML = "base = \"thesis_code\"\n"


def _files(d: Path) -> None:
    """The bad (and a few good) input files every case may name."""
    (d / "binary.toml").write_bytes(b"\xff\xfe\x00\x01garbage\x80\x81")
    (d / "invalid.toml").write_text("k_t = = 3\n")
    (d / "bool.toml").write_text(GOOD_TOML + "k_t = true\n")
    (d / "string.toml").write_text(GOOD_TOML + 'k_t = "stiff"\n')
    (d / "huge.toml").write_text(GOOD_TOML + f"k_t = {10**400}\n")
    (d / "negative.toml").write_text(GOOD_TOML + "k_t = -5\n")
    (d / "stop.toml").write_text(GOOD_TOML + "bump_stop_rate_end = 16\n")  # found by the fuzz test
    (d / "unknown.toml").write_text(GOOD_TOML + "wheel_count = 4\n")
    (d / "base.toml").write_text('base = "nope"\n')
    (d / "basenum.toml").write_text("base = 3\n")
    (d / "nan.toml").write_text(GOOD_TOML + "k_t = nan\n")
    (d / "array.toml").write_text(GOOD_TOML + "k_t = [1, 2]\n")
    (d / "missing_key.toml").write_text("k_t = 180000\n")
    (d / "dir.toml").mkdir()
    (d / "binary.csv").write_bytes(b"\x00\xff" * 200)
    (d / "bigfield.csv").write_text("x,h\n" + "0," + "1" * 200_000 + "\n")
    (d / "short.csv").write_text("x,h\n0,0\n1,0\n")
    (d / "nonincreasing.csv").write_text("x,h\n0,0\n5,0\n3,0\n10000,0\n")
    (d / "nan.csv").write_text("x,h\n0,0\n5,nan\n10000,0\n")
    (d / "binary.json").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    design = json.loads((ROOT / "designs" / "lqr-ga.json").read_text())
    (d / "bools.json").write_text(json.dumps({**design, "K": [True] * 8}))
    (d / "bigint.json").write_text(json.dumps({**design, "K": [10**400] + design["K"][1:]}))
    (d / "shortK.json").write_text(json.dumps({**design, "K": design["K"][:5]}))
    (d / "stringK.json").write_text(json.dumps({**design, "K": ["1"] * 8}))
    (d / "notobject.json").write_text("[1, 2, 3]")
    (d / "invalid.json").write_text('{"K": [1, 2,,]}')
    smc = json.loads((ROOT / "designs" / "smc.json").read_text())
    (d / "smc_badKa.json").write_text(json.dumps({**smc, "Ka": [1, 2, 3]}))
    (d / "smc_stringK.json").write_text(json.dumps({**smc, "K": "gain"}))
    (d / "smc_coupling.json").write_text(json.dumps({**smc, "coupling": "warp"}))
    layer = lambda o, i: {"W": [[0.1] * i for _ in range(o)], "b": [0.0] * o}  # noqa: E731
    pol = {"controller": "rl", "kind": "mlp-policy", "observation": "kalman", "activation": "tanh",
           "layers": [layer(4, 8), layer(1, 4)]}
    (d / "mlp_obs.json").write_text(json.dumps({**pol, "observation": "camera"}))
    (d / "mlp_chain.json").write_text(json.dumps({**pol, "layers": [layer(4, 8), layer(1, 5)]}))
    (d / "mlp_bool.json").write_text(json.dumps({**pol, "layers": [{"W": [[True] * 8] * 4, "b": [0.0] * 4},
                                                                 layer(1, 4)]}))
    (d / "mlp_inputs.json").write_text(json.dumps({**pol, "observation": "sensors"}))
    (d / "mlp_ok.json").write_text(json.dumps(pol))
    (d / "a_file").write_text("not a directory")
    home = d / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("a user's work")
    frames = d / "frames"
    frames.mkdir()
    (frames / "holiday.jpg").write_text("a user's photo")
    (d / "binary.mcap").write_bytes(os.urandom(64))
    (d / "truncated.mcap").write_bytes(bytes([137, 77, 67, 65, 80, 48, 13, 10]) + b"\x01" * 40)
    (d / "a_dir.mcap").mkdir()
    (d / "sweeps").mkdir()
    for name, body in {
        "binary": None, "seeds_str": 'seeds = ["a"]', "seeds_scalar": "seeds = 3", "seeds_dup": "seeds = [1, 1]",
        "speeds_bool": "speeds_kmh = [true]", "duration_str": 'duration_s = "long"', "road_bad": 'roads = ["iso:Q"]',
        "controllers_num": "controllers = [3]", "duration_odd": "duration_s = 2.005", "mode": 'mode = "zigzag"',
        "engine": 'engine = "warp"', "controller_bad": 'controllers = ["pid-magic"]', "unknown": "colour = 3",
        "road_file_missing": 'roads = ["file:missing.csv"]', "road_file_short": 'roads = ["file:short.csv"]',
        "design_missing": 'controllers = ["passive", "missing.json"]',
        "huge": "seeds = [" + ", ".join(str(i) for i in range(400)) + "]\n[perturbation]\nk_t = ["
                + ", ".join(f"{1 + i / 1000:g}" for i in range(300)) + "]",
    }.items():
        path = d / "sweeps" / f"{name}.toml"
        if body is None:
            path.write_bytes(b"\xff\xfe[sweep]\x00")
        else:
            path.write_text("[sweep]\n" + body + "\n")
    (d / "sweeps" / "pert_scalar.toml").write_text("perturbation = 3\n[sweep]\n")
    (d / "sweeps" / "pert_str.toml").write_text('[sweep]\n[perturbation]\nk_t = ["x"]\n')
    (d / "sweeps" / "pert_field.toml").write_text("[sweep]\n[perturbation]\nwheel_count = [1.0]\n")
    (d / "sweeps" / "good.toml").write_text('[sweep]\ncontrollers = ["passive"]\nengine = "linear"\nduration_s = 1\n')
    other = d / "other_sweep"
    other.mkdir()
    (other / "results.csv").write_text("run_id,controller\nabc,passive\n")


S, R, D = "simulate", "render", "design"
CASES: list[tuple[list[str], str]] = [
    # simulate: run options
    ([S, "--out", "o", "--speed", "-1"], "speed"),
    ([S, "--out", "o", "--speed", "0"], "speed"),
    ([S, "--out", "o", "--speed", "nan"], "speed"),
    ([S, "--out", "o", "--speed", "1e9"], "speed"),
    ([S, "--out", "o", "--duration", "0"], "duration"),
    ([S, "--out", "o", "--duration", "-5"], "duration"),
    ([S, "--out", "o", "--duration", "0.005"], "duration"),
    ([S, "--out", "o", "--duration", "2.005"], "duration"),
    ([S, "--out", "o", "--duration", "inf"], "duration"),
    ([S, "--out", "o", "--duration", "5000"], "duration"),
    ([S, "--out", "o", "--duration", "3600", "--speed", "400"], "duration × speed"),
    ([S, "--out", "o", "--seed", "-1"], "seed"),
    ([S, "--out", "o", "--seed", str(2**70)], "seed"),
    ([S, "--out", "o", "--engine", "warp"], "engine"),
    ([S, "--out", "o", "--engine", "continuous"], "engine: got 'continuous'; allowed: one of ['mujoco', 'linear']"),
    ([S, "--out", "o", "--engine", "Linear"], "engine: got 'Linear'; allowed: one of ['mujoco', 'linear']"),
    (["kalman", "--engine", "continuous"], "engine: got 'continuous'; allowed: one of ['linear', 'mujoco']"),
    ([S, "--out", "o", "--tire", "square"], "tire"),
    ([S, "--out", "o", "--sensors", "lidar"], "sensors"),
    (["kalman", "--sensors", "ride-height"], "sensors"),
    ([S, "--out", "o", "--coupling", "magic"], "coupling"),
    # simulate: parameter files
    ([S, "--out", "o", "--params", "nope"], "params"),
    ([S, "--out", "o", "--params", "missing.toml"], "params"),
    ([S, "--out", "o", "--params", "binary.toml"], "binary.toml"),
    ([S, "--out", "o", "--params", "invalid.toml"], "invalid.toml"),
    ([S, "--out", "o", "--params", "bool.toml"], "k_t"),
    ([S, "--out", "o", "--params", "string.toml"], "k_t"),
    ([S, "--out", "o", "--params", "huge.toml"], "k_t"),
    ([S, "--out", "o", "--params", "negative.toml"], "k_t"),
    ([S, "--out", "o", "--params", "stop.toml"], "params file stop.toml line 2 key 'bump_stop_rate_end'"),
    ([S, "--out", "o", "--params", "unknown.toml"], "wheel_count"),
    ([S, "--out", "o", "--params", "base.toml"], "base"),
    ([S, "--out", "o", "--params", "basenum.toml"], "base"),
    ([S, "--out", "o", "--params", "nan.toml"], "k_t"),
    ([S, "--out", "o", "--params", "array.toml"], "k_t"),
    ([S, "--out", "o", "--params", "missing_key.toml"], "missing_key.toml"),
    ([S, "--out", "o", "--params", "dir.toml"], "dir.toml"),
    # simulate: roads and road files
    ([S, "--out", "o", "--road", "iso:Z"], "road"),
    ([S, "--out", "o", "--road", "iso:C:seed=-1"], "seed"),
    ([S, "--out", "o", "--road", "iso:C:nmin=1e-12"], "nmin"),
    ([S, "--out", "o", "--road", "iso:C:nmax=100"], "nmax"),
    ([S, "--out", "o", "--road", "bump:height=5,length=1"], "height"),
    ([S, "--out", "o", "--road", "bump:height=0.1"], "length"),
    ([S, "--out", "o", "--road", "sine:amplitude=0.1,wavelength=0.01"], "wavelength"),
    ([S, "--out", "o", "--road", "file:missing.csv"], "road file: got 'missing.csv'; allowed: a readable CSV file of at "
                                                        f"most 256 MiB ({os.strerror(errno.ENOENT)})"),
    ([S, "--out", "o", "--road", "file:binary.csv"], "binary.csv"),
    ([S, "--out", "o", "--road", "file:bigfield.csv"], "bigfield.csv"),
    ([S, "--out", "o", "--road", "file:short.csv"], "short.csv"),
    ([S, "--out", "o", "--road", "file:nonincreasing.csv"], "line"),
    ([S, "--out", "o", "--road", "file:nan.csv"], "nan.csv"),
    ([S, "--out", "o", "--road", ""], "road"),
    ([S, "--out", "o", "--road", "flat:extra"], "road"),
    # simulate: controllers and design files
    ([S, "--out", "o", "--controller", "nope"], "controller"),
    ([S, "--out", "o", "--controller", "oracle:passive"], "controller"),
    ([S, "--out", "o", "--controller", "missing.json"], "controller: got 'missing.json'; allowed: a readable design JSON "
                                                          f"file of at most 4 MiB ({os.strerror(errno.ENOENT)})"),
    ([S, "--out", "o", "--controller", "binary.json"], "binary.json"),
    ([S, "--out", "o", "--controller", "bools.json"], "K"),
    ([S, "--out", "o", "--controller", "bigint.json"], "K"),
    ([S, "--out", "o", "--controller", "shortK.json"], "K"),
    ([S, "--out", "o", "--controller", "stringK.json"], "K"),
    ([S, "--out", "o", "--controller", "notobject.json"], "notobject.json"),
    ([S, "--out", "o", "--controller", "invalid.json"], "line"),
    ([S, "--out", "o", "--controller", "smc_badKa.json"], "Ka"),
    ([S, "--out", "o", "--controller", "smc_stringK.json"], "K"),
    ([S, "--out", "o", "--controller", "smc_coupling.json"], "coupling"),
    ([S, "--out", "o", "--controller", "mlp_obs.json"], "observation"),
    ([S, "--out", "o", "--controller", "mlp_chain.json"], "layers"),
    ([S, "--out", "o", "--controller", "mlp_bool.json"], "layers"),
    ([S, "--out", "o", "--controller", "mlp_inputs.json"], "layers"),
    ([S, "--out", "o", "--controller", "oracle:mlp_ok.json"], "oracle"),
    # simulate: output paths
    ([S, "--out", ""], "out"),
    ([S, "--out", "/"], "out"),
    ([S, "--out", "a_file"], "out"),
    ([S, "--out", "/proc/halfcar-test"], "out"),
    ([S, "--out", "a_file/run"], "out"),
    ([S, "--out", "home"], "out"),
    # validate
    (["validate", "--out", ""], "out"),
    (["validate", "--out", "a_file"], "out"),
    (["validate", "--out", "/"], "out"),
    (["validate", "--out", "home"], "out"),
    (["validate", "--out", "v", "--workers", "0"], "workers"),
    (["validate", "--out", "v", "--workers", "two"], "workers"),
    (["validate", "--out", "v", "--workers", "100000"], "workers"),
    (["validate", "--out", "v", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "workers"),
    # sweep specs, output and scheduler
    (["sweep", "--spec", "missing.toml", "--out", "sw"], "spec"),
    (["sweep", "--spec", "sweeps/binary.toml", "--out", "sw"], "spec"),
    (["sweep", "--spec", "sweeps/seeds_str.toml", "--out", "sw"], "sweep.seeds"),
    (["sweep", "--spec", "sweeps/seeds_scalar.toml", "--out", "sw"], "sweep.seeds"),
    (["sweep", "--spec", "sweeps/seeds_dup.toml", "--out", "sw"], "sweep.seeds"),
    (["sweep", "--spec", "sweeps/speeds_bool.toml", "--out", "sw"], "sweep.speeds_kmh"),
    (["sweep", "--spec", "sweeps/duration_str.toml", "--out", "sw"], "sweep.duration_s"),
    (["sweep", "--spec", "sweeps/road_bad.toml", "--out", "sw"], "road"),
    (["sweep", "--spec", "sweeps/controllers_num.toml", "--out", "sw"], "sweep.controllers"),
    (["sweep", "--spec", "sweeps/duration_odd.toml", "--out", "sw"], "duration"),
    (["sweep", "--spec", "sweeps/mode.toml", "--out", "sw"], "sweep.mode"),
    (["sweep", "--spec", "sweeps/engine.toml", "--out", "sw"], "sweep.engine"),
    (["sweep", "--spec", "sweeps/controller_bad.toml", "--out", "sw"], "controller"),
    (["sweep", "--spec", "sweeps/road_file_missing.toml", "--out", "sw"], "spec key 'sweep.roads': got 'missing.csv'"),
    (["sweep", "--spec", "sweeps/road_file_short.toml", "--out", "sw"], "spec key 'sweep.roads', road file short.csv"),
    (["sweep", "--spec", "sweeps/design_missing.toml", "--out", "sw"], "spec key 'sweep.controllers': got 'missing.json'"),
    (["sweep", "--spec", "sweeps/unknown.toml", "--out", "sw"], "sweep.colour"),
    (["sweep", "--spec", "sweeps/huge.toml", "--out", "sw"], "spec"),
    (["sweep", "--spec", "sweeps/pert_scalar.toml", "--out", "sw"], "perturbation"),
    (["sweep", "--spec", "sweeps/pert_str.toml", "--out", "sw"], "perturbation.k_t"),
    (["sweep", "--spec", "sweeps/pert_field.toml", "--out", "sw"], "perturbation.wheel_count"),
    (["sweep", "--spec", "sweeps/good.toml", "--out", "sw", "--scheduler", "tcp://127.0.0.1:1"], "scheduler"),
    (["sweep", "--spec", "sweeps/good.toml", "--out", "sw", "--scheduler", "localhost"], "scheduler"),
    (["sweep", "--spec", "sweeps/good.toml", "--out", "other_sweep"], "out"),
    (["sweep", "--spec", "sweeps/good.toml", "--out", "a_file"], "out"),
    (["sweep", "--spec", "sweeps/good.toml", "--out", "home"], "out"),
    # design
    ([D, "nope", "--out", "d.json"], "design"),
    ([D, "lqr-ga-mujoco", "--out", "d.json", "--fitness-seeds", "3,3"], "fitness-seeds"),
    ([D, "lqr-ga-mujoco", "--out", "d.json", "--fitness-seeds", "a"], "fitness-seeds"),
    ([D, "lqr-ga-mujoco", "--out", "d.json", "--fitness-duration", "0.005"], "duration"),
    ([D, "lqr-ga", "--out", "d.txt"], "out"),
    ([D, "lqr-ga", "--out", "d.json", "--population", "1"], "population"),
    ([D, "lqr-ga", "--out", "d.json", "--population", "100000", "--generations", "1000"], "population × generations"),
    ([D, "lqr-gd", "--out", "d.json", "--max-iter", "0"], "max-iter"),
    ([D, "hinf-k1", "--out", "d.json", "--road", "flat"], "road"),
    ([D, "lqr-ga-mujoco", "--out", "d.json", "--coupling", "thesis"], "coupling"),
    ([D, "smc", "--out", "/"], "out"),
    ([D, "smc", "--out", "a_file/d.json"], "out"),
    ([D, "lqr-ga", "--out", "d.json", "--seed", "-3"], "seed"),
    ([D, "lqr-ga", "--out", "d.json", "--params", "bool.toml"], "k_t"),
    # poles, kalman
    (["poles", "--controller", "oracle:lqr-ga"], "controller"),
    (["poles", "--speed", "0"], "speed"),
    (["poles", "--controller", "smc"], "controller"),
    (["poles", "--params", "huge.toml"], "k_t"),
    (["kalman", "--controller", "oracle:lqr-ga"], "controller"),
    (["kalman", "--duration", "0"], "duration"),
    (["kalman", "--road", "file:binary.csv"], "binary.csv"),
    # inspect
    (["inspect", "missing.mcap"], "missing.mcap"),
    (["inspect", "binary.mcap"], "not an MCAP"),
    (["inspect", "truncated.mcap"], "truncated"),
    (["inspect", "a_dir.mcap"], "a_dir.mcap"),
    # render
    ([R], "out"),
    ([R, "--out", "clip.avi"], "out"),
    ([R, "--out", "clip.mp4", "--fps", "0"], "fps"),
    ([R, "--out", "clip.mp4", "--width", "641"], "width"),
    ([R, "--out", "clip.mp4", "--height", "99999"], "height"),
    ([R, "--frames", "frames"], "frames"),
    ([R, "--out", "clip.mp4", "--duration", "3600", "--fps", "240", "--speed", "10"], "duration × fps"),
    ([R, "--out", "clip.mp4", "--compare", "nope"], "controller"),
    ([R, "--out", "a_file/clip.mp4"], "out"),
    ([R, "--out", "clip.mp4", "--engine", "linear"], "engine: got 'linear'; allowed: 'mujoco'"),
    ([R, "--out", "clip.mp4", "--controller", "missing.json"], "controller: got 'missing.json'"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_inputs")
    _files(d)
    return d


def test_there_are_at_least_80_cases_over_every_command():
    assert len(CASES) >= 80
    assert {c[0][0] for c in CASES} >= {"simulate", "validate", "sweep", "design", "poles", "kalman", "inspect",
                                        "render"}


@pytest.mark.parametrize("argv,needle", CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(argv, needle, inputs, monkeypatch, capsys):
    monkeypatch.chdir(inputs)
    before = _tree(inputs)
    rc, _, err = run_cli(argv, capsys)
    assert_one_line(rc, err, needle, prefix="halfcar-mj")
    assert _tree(inputs) == before  # nothing written, nothing left behind, nothing replaced


# --- readers, API and environments ---
# Design files of every kind with each schema fault, FIFOs, names too long for the file
# system and MCAP files of another program (the command line), then the Python API and
# the Gymnasium environments (InputError, one line, naming the parameter).



LONG = "n" * 300  # over NAME_MAX (255) as one component
DEEP = "d/" * 2100  # over PATH_MAX (4096) in all


def _put_first(d: dict, key: str, value) -> dict:
    """``d`` with ``key`` set to ``value`` second (after ``controller``): line 3 of indent=2 JSON."""
    rest = {k: v for k, v in d.items() if k not in ("controller", key)}
    return {"controller": d["controller"], key: value, **rest}


def _drop(d: dict, key: str) -> dict:
    return {k: v for k, v in d.items() if k != key}


def _mcap33(path: Path, *, topics=None, encoding: str = "json", schema_encoding: str = "jsonschema",
            schema_name=None, payload: bytes = b'{"t": 0.0}') -> None:
    """An MCAP file written with the mcap library: well-formed, content as asked."""
    from mcap.writer import Writer

    from halfcar_mj.telemetry import _TOPIC_SCHEMAS

    topics = list(_TOPIC_SCHEMAS) if topics is None else topics
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="someone else")
        for topic in topics:
            name = schema_name or _TOPIC_SCHEMAS.get(topic, "other.Type")
            sid = w.register_schema(name=name, encoding=schema_encoding, data=b"{}")
            cid = w.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
            w.add_message(channel_id=cid, log_time=0, publish_time=0, data=payload)
        w.finish()


def _files33(d: Path) -> None:
    """Every file a case of this section names (FIFOs included: never read them here)."""
    load = lambda name: json.loads((ROOT / "designs" / f"{name}.json").read_text())  # noqa: E731
    lqr, lqg, smc, mpc, rl = (load(n) for n in ("lqr-ga", "lqg", "smc", "mpc-preview", "rl"))
    designs = {
        # state feedback
        "sf_Q_short": _put_first(lqr, "Q", lqr["Q"][:7]),
        "sf_R_string": _put_first(lqr, "R", "1e-7"),
        "sf_kind_other": _put_first(lqr, "kind", "lqr"),
        "lqg_q_list": _put_first(lqg, "kalman_q", [0.076]),
        "lqg_q_word": _put_first(lqg, "kalman_q", "auto"),
        "lqg_q_zero": _put_first(lqg, "kalman_q", 0),
        # sliding mode
        "smc_named_lqg": {**smc, "controller": "lqg"},
        "smc_eta_string": _put_first(smc, "eta", "5.7"),
        "smc_q_bool": _put_first(smc, "kalman_q", True),
        "smc_kind_mpc": {**smc, "kind": "mpc"},
        # MPC
        "mpc_no_weights": _drop(mpc, "weights"),
        "mpc_weight_string": _put_first(mpc, "weights", {**mpc["weights"], "pitch": "0.41"}),
        "mpc_weights_list": _put_first(mpc, "weights", [1.0, 0.4, 6.2, 0.0]),
        "mpc_weight_missing": _put_first(mpc, "weights", _drop(mpc["weights"], "travel_rear")),
        "mpc_no_kind": _drop(mpc, "kind"),
        "mpc_travel_negative": _put_first(mpc, "travel_limit_m", -1),
        "mpc_horizon_float": _put_first(mpc, "horizon", 2.5),
        "mpc_horizon_zero": _put_first(mpc, "horizon", 0),
        "mpc_no_horizon": _drop(mpc, "horizon"),
        "mpc_R_zero": _put_first(mpc, "R", 0.0),
        "mpc_preview_string": _put_first(mpc, "preview", "yes"),
        "mpc_no_K": _drop(mpc, "K"),
        # learned policy
        "mlp_no_kind": _drop(rl, "kind"),
        "mlp_named_smc": {**rl, "controller": "smc"},
        "mlp_q_list": _put_first(rl, "kalman_q", ["matched"]),
        "mlp_activation": _put_first(rl, "activation", "sigmoid"),
    }
    (d / "designs").mkdir()
    for name, body in designs.items():
        (d / "designs" / f"{name}.json").write_text(json.dumps(body, indent=2) + "\n")
    os.mkfifo(d / "fifo.mcap")
    os.mkfifo(d / "fifo.toml")
    os.mkfifo(d / "fifo.json")
    (d / "mcap").mkdir()
    _mcap33(d / "mcap" / "camera.mcap", topics=["/camera"], encoding="protobuf", schema_encoding="protobuf",
            payload=b"\x08\x01")
    _mcap33(d / "mcap" / "cdr.mcap", encoding="cdr", payload=b"\x00\x01")
    _mcap33(d / "mcap" / "no_control.mcap", topics=["/state", "/sensors", "/road", "/events"])
    _mcap33(d / "mcap" / "schema_name.mcap", schema_name="foxglove.Pose")
    _mcap33(d / "mcap" / "schema_proto.mcap", schema_encoding="protobuf")
    _mcap33(d / "mcap" / "payload_list.mcap", payload=b"[1, 2, 3]")
    _mcap33(d / "mcap" / "payload_number.mcap", payload=b"5")
    _mcap33(d / "mcap" / "payload_text.mcap", payload=b"hello")
    _mcap33(d / "mcap" / "twice.mcap", topics=["/state", "/state", "/sensors", "/control", "/road", "/events"])
    (d / "good_sweep.toml").write_text('[sweep]\ncontrollers = ["passive"]\nengine = "linear"\nduration_s = 1\n')


def _l3(key: str) -> str:
    return f"line 3 key '{key}'"


DS = [S, "--out", "o", "--duration", "0.1", "--controller"]
CASES_33: list[tuple[list[str], str]] = [
    # design files: state feedback
    ([*DS, "designs/sf_Q_short.json"], _l3("Q")),
    ([*DS, "designs/sf_R_string.json"], _l3("R")),
    ([*DS, "designs/sf_kind_other.json"], _l3("kind")),
    ([*DS, "designs/lqg_q_list.json"], _l3("kalman_q")),
    ([*DS, "designs/lqg_q_word.json"], _l3("kalman_q")),
    ([*DS, "designs/lqg_q_zero.json"], _l3("kalman_q")),
    # sliding mode
    ([*DS, "designs/smc_named_lqg.json"], "line 2 key 'controller': got 'lqg'"),
    ([*DS, "designs/smc_eta_string.json"], _l3("eta")),
    ([*DS, "designs/smc_q_bool.json"], _l3("kalman_q")),
    ([*DS, "designs/smc_kind_mpc.json"], "key 'controller': got 'smc'"),
    # MPC
    ([*DS, "designs/mpc_no_weights.json"], "key 'weights': got 'missing'"),
    ([*DS, "designs/mpc_weight_string.json"], _l3("weights") + ": got \"pitch: '0.41'\""),
    ([*DS, "designs/mpc_weights_list.json"], _l3("weights")),
    ([*DS, "designs/mpc_weight_missing.json"], "travel_rear: 'missing'"),
    ([*DS, "designs/mpc_no_kind.json"], "key 'kind': got 'missing'; allowed: 'mpc'"),
    ([*DS, "designs/mpc_travel_negative.json"], _l3("travel_limit_m")),
    ([*DS, "designs/mpc_horizon_float.json"], _l3("horizon")),
    ([*DS, "designs/mpc_horizon_zero.json"], _l3("horizon")),
    ([*DS, "designs/mpc_no_horizon.json"], "key 'horizon': got 'missing'"),
    ([*DS, "designs/mpc_R_zero.json"], _l3("R")),
    ([*DS, "designs/mpc_preview_string.json"], _l3("preview")),
    ([*DS, "designs/mpc_no_K.json"], "key 'K': got 'missing'"),
    # learned policy
    ([*DS, "designs/mlp_no_kind.json"], "key 'kind': got 'missing'; allowed: 'mlp-policy'"),
    ([*DS, "designs/mlp_named_smc.json"], "line 2 key 'controller': got 'smc'"),
    ([*DS, "designs/mlp_q_list.json"], _l3("kalman_q")),
    ([*DS, "designs/mlp_activation.json"], _l3("activation")),
    # the same schema through the sweep's and the design-reading commands' doors
    (["kalman", "--controller", "designs/lqg_q_word.json"], _l3("kalman_q")),
    (["poles", "--controller", "designs/mpc_no_weights.json"], "key 'weights'"),
    # non-regular files: refused before they are opened (each in a subprocess: a hang times out)
    (["inspect", "fifo.mcap"], "cannot read MCAP file 'fifo.mcap': it is not a regular file"),
    (["sweep", "--spec", "fifo.toml", "--out", "sw"], "spec: got 'fifo.toml'; allowed: a readable TOML file (it is "
                                                      "not a regular file)"),
    ([*DS, "fifo.json"], "controller: got 'fifo.json'"),
    ([S, "--out", "o", "--params", "fifo.toml"], "params: got 'fifo.toml'"),
    # names too long for the file system
    (["inspect", LONG + ".mcap"], "File name too long"),
    (["inspect", DEEP + "x.mcap"], "File name too long"),
    (["sweep", "--spec", LONG + ".toml", "--out", "sw"], "spec"),
    ([*DS, LONG + ".json"], "controller"),
    ([*DS, DEEP + "x.json"], "controller"),
    ([*DS, LONG], "controller: got 'nnnn"),
    ([*DS, "oracle:" + LONG], "controller"),
    ([S, "--out", "o", "--duration", "0.1", "--params", LONG + ".toml"], "params"),
    ([S, "--out", "o", "--duration", "0.1", "--road", "file:" + LONG + ".csv"], "road file"),
    # output names too long for the file system: refused before any work
    ([S, "--out", LONG, "--duration", "0.1"], "out: got '...nnn"),
    ([S, "--out", DEEP + "o", "--duration", "0.1"], "shorter than 4096 bytes in all"),
    (["sweep", "--spec", "good_sweep.toml", "--out", LONG], "out"),
    ([D, "smc", "--out", LONG + ".json"], "its name at most 229 bytes"),
    ([R, "--out", LONG + ".mp4"], "out"),
    (["validate", "--quick", "--out", LONG], "out"),
    # MCAP files of another program: well-formed, unexpected content
    (["inspect", "mcap/camera.mcap"], "not a halfcar-mj MCAP log 'mcap/camera.mcap': channel '/camera'"),
    (["inspect", "mcap/cdr.mcap"], "message encoding 'cdr'"),
    (["inspect", "mcap/no_control.mcap"], "no channel for /control"),
    (["inspect", "mcap/schema_name.mcap"], "schema 'foxglove.Pose'"),
    (["inspect", "mcap/schema_proto.mcap"], "(jsonschema)"),
    (["inspect", "mcap/payload_list.mcap"], "is JSON list, not an object"),
    (["inspect", "mcap/payload_number.mcap"], "is JSON int, not an object"),
    (["inspect", "mcap/payload_text.mcap"], "is not JSON"),
    (["inspect", "mcap/twice.mcap"], "topic /state has more than one channel"),
]
#: Cases that name a FIFO: run in a subprocess with a timeout, so a regression hangs no test.
_FIFOS = ("fifo.mcap", "fifo.toml", "fifo.json")


@pytest.fixture(scope="module")
def inputs33(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_inputs_33")
    _files33(d)
    return d


def test_issue33_table_size():
    assert len(CASES_33) + len(API_CASES_33) >= 60


@pytest.mark.parametrize("argv,needle", CASES_33, ids=[" ".join(a)[:60] for a, _ in CASES_33])
def test_issue33_reader_refusal_is_one_line_exit_2(argv, needle, inputs33, monkeypatch, capsys):
    monkeypatch.chdir(inputs33)
    before = _tree(inputs33)
    if any(a in _FIFOS for a in argv):
        code = f"import sys; from validation.cli import main; sys.exit(main({argv!r}))"
        try:
            done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                                  cwd=inputs33, env={**os.environ, "PYTHONPATH": str(ROOT)})
        except subprocess.TimeoutExpired:
            pytest.fail(f"{argv} waited on the FIFO (no answer in 60 s)")
        rc, err = done.returncode, done.stderr
    else:
        rc, _, err = run_cli(argv, capsys)
    assert_one_line(rc, err, needle)
    assert _tree(inputs33) == before


def test_issue33_committed_designs_fit_the_schema():
    from linear_design import controllers

    kinds = {controllers.design_kind(controllers.load_design(controllers.DESIGNS_DIR / f"{n}.json"))
             for n in controllers.design_names()}
    assert kinds == set(controllers.DESIGN_SCHEMA)  # every kind of the table has a committed file


# ---------------------------------------------------------------- the API and the environments
class _Sky:
    """A user's controller: a sky-hook-like law on the pitch rate reading."""

    name = "user-sky"

    def __init__(self) -> None:
        self.events: list = []

    def tick(self, t, y, x_true):
        return -400.0 * float(y[1])


class _EventsNumber(_Sky):
    def __init__(self) -> None:
        self.events = 5


class _Returns(_Sky):
    def __init__(self, value) -> None:
        super().__init__()
        self.value = value

    def tick(self, t, y, x_true):
        return self.value


def _cfg(**kw):
    from validation.experiment import RunConfig

    return RunConfig(**{"duration_s": 0.1, "engine": "linear", **kw})


def _sim(*a, **kw):
    from validation.experiment import simulate

    return simulate(*a, **kw)


def _many(*a, **kw):
    from validation.experiment import simulate_many

    return simulate_many(*a, **kw)


@pytest.fixture(scope="module")
def envs33():
    from halfcar_gym.env import HalfCarSuspensionEnv
    from halfcar_gym.vector import HalfCarSuspensionVectorEnv

    env = HalfCarSuspensionEnv(duration_s=0.5)
    venv = HalfCarSuspensionVectorEnv(2, duration_s=0.5)
    env.reset(seed=0)
    venv.reset(seed=0)
    yield {"env": env, "venv": venv}
    venv.close()


API_CASES_33: list[tuple[str, object, type, str]] = [
    # config
    ("simulate dict config", lambda e: _sim({"road": "iso:C"}), InputError, "config: got {'road': 'iso:C'}"),
    ("simulate str config", lambda e: _sim("iso:C"), InputError, "config"),
    ("simulate None config", lambda e: _sim(None), InputError, "config"),
    ("simulate_many dict item", lambda e: _many([_cfg(), {"road": "iso:C"}]), InputError, "configs[1]"),
    ("simulate_many one config", lambda e: _many(_cfg()), InputError, "configs"),
    ("simulate_many int", lambda e: _many(5), InputError, "configs"),
    ("simulate_many nthread 0", lambda e: _many([_cfg()], nthread=0), InputError, "nthread"),
    ("RunConfig duration str", lambda e: _cfg(duration_s="2"), InputError, "duration"),
    ("RunConfig duration 10**400", lambda e: _cfg(duration_s=10**400), InputError, "duration"),
    ("RunConfig speed np.nan", lambda e: _cfg(speed_kmh=np.float64("nan")), InputError, "speed"),
    ("RunConfig speed np.bool_", lambda e: _cfg(speed_kmh=np.bool_(True)), InputError, "speed"),
    ("RunConfig engine list", lambda e: _cfg(engine=["linear"]), InputError, "engine"),
    ("RunConfig tire array", lambda e: _cfg(tire=np.array(["contact"])), InputError, "tire"),
    # controller
    ("simulate int controller", lambda e: _sim(_cfg(), 42), InputError, "controller"),
    ("simulate object controller", lambda e: _sim(_cfg(), object()), InputError, "controller"),
    ("simulate_many object controller", lambda e: _many([_cfg()], object()), InputError, "controller"),
    ("simulate long controller name", lambda e: _sim(_cfg(), LONG), InputError, "controller"),
    ("simulate long controller path", lambda e: _sim(_cfg(), DEEP + "x.json"), InputError, "controller"),
    ("simulate events not iterable", lambda e: _sim(_cfg(), _EventsNumber()), InputError,
     "controller 'user-sky' events: got 5"),
    ("simulate_many events not iterable", lambda e: _many([_cfg()], _EventsNumber()), InputError, "events"),
    ("simulate_many controllers too few", lambda e: _many([_cfg(), _cfg()], [_Sky()]), InputError, "controller"),
    # controller output: the broken protocol is an InputError at the tick it appears, on either loop
    ("simulate returns str", lambda e: _sim(_cfg(), _Returns("100")), InputError,
     "controller 'user-sky' output at tick 0, t = 0.0000 s"),
    ("simulate_many returns None", lambda e: _many([_cfg()], _Returns(None)), InputError,
     "controller 'user-sky' output at tick 0"),
    ("simulate_many mujoco returns list", lambda e: _many([_cfg(engine="mujoco")], _Returns([1.0, 2.0])),
     InputError, "controller 'user-sky' output at tick 0"),
    # the single environment
    ("env step str number", lambda e: e["env"].step("0.5"), InputError, "action: got '0.5'"),
    ("env step str", lambda e: e["env"].step("abc"), InputError, "action"),
    ("env step two", lambda e: e["env"].step([0.1, 0.2]), InputError, "action"),
    ("env step ragged", lambda e: e["env"].step([[0.1], [0.2, 0.3]]), InputError, "action"),
    ("env step None", lambda e: e["env"].step(None), InputError, "action"),
    ("env step nan", lambda e: e["env"].step(np.array([np.nan])), InputError, "action"),
    ("env step bool", lambda e: e["env"].step(True), InputError, "action"),
    ("env reset options str", lambda e: e["env"].reset(options="road"), InputError, "options: got 'road'"),
    ("env reset options list", lambda e: e["env"].reset(options=["road"]), InputError, "options"),
    ("env reset options unknown", lambda e: e["env"].reset(options={"speed": 3}), InputError, "options"),
    ("env reset options road", lambda e: e["env"].reset(options={"road": 5}), InputError, "road"),
    # the vector environment
    ("venv step str", lambda e: e["venv"].step("ab"), InputError, "actions: got 'ab'"),
    ("venv step three", lambda e: e["venv"].step(np.zeros(3)), InputError, "actions"),
    ("venv step (2, 2)", lambda e: e["venv"].step(np.zeros((2, 2))), InputError, "actions"),
    ("venv step ragged", lambda e: e["venv"].step([[1.0], [2.0, 3.0]]), InputError, "actions"),
    ("venv step strs", lambda e: e["venv"].step(["0.1", "0.2"]), InputError, "actions"),
    ("venv reset options str", lambda e: e["venv"].reset(options="x"), InputError, "options: got 'x'"),
    ("venv reset options dict", lambda e: e["venv"].reset(options={"road": "iso:B"}), InputError, "options"),
]


@pytest.mark.parametrize("call,exc_type,needle", [c[1:] for c in API_CASES_33], ids=[c[0] for c in API_CASES_33])
def test_issue33_api_refusal_is_one_line_naming_the_parameter(call, exc_type, needle, envs33):
    with pytest.raises(exc_type) as exc:
        call(envs33)
    assert type(exc.value) is exc_type  # the project's error, not a subclass from elsewhere
    msg = str(exc.value)
    assert "\n" not in msg and needle in msg, msg
    if exc_type is InputError:
        assert needle.split(":")[0].split(" ")[0] in exc.value.parameter, exc.value.parameter


def test_issue33_user_object_in_simulate_many_matches_simulate():
    from validation.experiment import simulate, simulate_many

    configs = [_cfg(engine=engine, seed=seed, duration_s=0.5) for engine in ("mujoco", "linear") for seed in (0, 1)]
    many = simulate_many(configs, _Sky())
    each = simulate_many(configs, [_Sky() for _ in configs])
    for config, a, b in zip(configs, many, each):
        one = simulate(config, _Sky())
        assert a.metrics == one.metrics == b.metrics
        assert a.controller.name == "user-sky" and a.controller.source.startswith("python:")


def test_issue33_numpy_scalars_are_numbers_in_run_config():
    assert _cfg(duration_s=np.int64(2)) == _cfg(duration_s=2.0)
    assert _cfg(speed_kmh=np.float32(40.0), seed=np.int64(3)) == _cfg(speed_kmh=40.0, seed=3)


# --- physical exits and valid JSON ---
# A run that leaves the model's range stops with one line (exit 3), a design whose result
# is not finite is refused with one line (exit 2); either way nothing is written and no
# file ever holds NaN or Infinity (docs/conventions.md section 11, halfcar_mj/limits.py).

def _physical_files(d: Path) -> None:
    """Extreme-but-valid cars and roads with spikes the model cannot stand for."""
    (d / "stiff.toml").write_text(GOOD_TOML + "k_sf = 1e8\nk_sr = 1e8\nk_t = 1e9\n")  # every stiffness at its maximum
    (d / "tiny.toml").write_text(GOOD_TOML + "sprung_mass = 1e-6\nunsprung_mass = 1e-6\npitch_inertia = 1e-6\n")
    for name, x0, h in (("spike6", 0.05, 1e6), ("spike300", 0.05, 1e300), ("front6", 2.7, 1e6),
                        ("late6", 8.0, 1e6), ("late300", 8.0, 1e300), ("mid300", 6.0, 1e300)):
        (d / f"{name}.csv").write_text(f"x,h\n-1,0\n{x0 - 0.05:g},0\n{x0:g},{h:g}\n{x0 + 0.05:g},0\n400,0\n")
    (d / "run").mkdir()  # a previous run directory: a failed run leaves it as it was
    (d / "run" / "summary.json").write_text('{"rms_sma": 1.0}\n')


_STOP = "halfcar-mj: simulation stopped: "
_DIV, _WHEEL, _WARN = "beyond the divergence bound 0.5 m", "beyond the wheel-travel bound 100 m", "MuJoCo warning"

#: (argv, exit status, needle in the one line).
PHYSICAL_CASES: list[tuple[list[str], int, str]] = [
    # every stiffness at its documented maximum: before, exit 0 with the wheels 326 m in the air
    ([S, "--out", "o", "--params", "stiff.toml", "--controller", "lqr-ga", "--duration", "3"], 3, _WHEEL),
    ([S, "--out", "o", "--params", "stiff.toml", "--duration", "3"], 3, _DIV),
    ([S, "--out", "o", "--params", "stiff.toml", "--controller", "lqg", "--duration", "3"], 3, _DIV),
    ([S, "--out", "o", "--params", "stiff.toml", "--controller", "lqr-ga", "--tire", "linear", "--duration", "3"], 3,
     _WARN),
    ([S, "--out", "run", "--params", "stiff.toml", "--controller", "smc", "--duration", "3"], 3, _DIV),
    # road spikes of 1e6 m and 1e300 m, both engines
    ([S, "--out", "o", "--road", "file:spike6.csv", "--duration", "1"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:spike6.csv", "--duration", "1", "--engine", "linear"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:late6.csv", "--duration", "1"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:late6.csv", "--duration", "1", "--engine", "linear"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:front6.csv", "--duration", "1"], 3, "at step 0, t = 0.0000 s"),
    ([S, "--out", "o", "--road", "file:spike6.csv", "--duration", "1", "--tire", "linear"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:spike6.csv", "--duration", "1", "--coupling", "thesis"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:spike6.csv", "--duration", "1", "--controller", "lqr-ga"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:spike300.csv", "--duration", "1", "--engine", "linear"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:late300.csv", "--duration", "1", "--engine", "linear"], 3, _DIV),
    ([S, "--out", "run", "--road", "file:late300.csv", "--duration", "1", "--engine", "linear",
      "--controller", "hinf-k1"], 3, _DIV),
    ([S, "--out", "o", "--road", "file:spike300.csv", "--duration", "1"], 3, "at step 0, t = 0.0000 s"),
    # the warning is named where MuJoCo raised it (the front wheel on the spike), not at the end of the rollout's block
    ([S, "--out", "o", "--road", "file:mid300.csv", "--duration", "2"], 3, "Time = 0.2930.) at step 293, t = 0.2930 s"),
    # a car of micrograms goes unstable in MuJoCo's first steps
    ([S, "--out", "o", "--params", "tiny.toml", "--duration", "2"], 3, "at step 1, t = 0.0010 s"),
    # designs whose results are not finite on that car: before, "heave": Infinity in the file
    ([D, "skyhook", "--out", "d.json", "--params", "tiny.toml"], 2, "params: got 'tiny.toml'"),
    ([D, "groundhook", "--out", "d.json", "--params", "tiny.toml"], 2, "params: got 'tiny.toml'"),
    ([D, "lqg", "--out", "d.json", "--params", "tiny.toml"], 2, "params: got 'tiny.toml'"),
    ([D, "mpc-preview", "--out", "d.json", "--params", "tiny.toml"], 2, "params: got 'tiny.toml'"),
]


@pytest.fixture(scope="module")
def physical_inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("physical")
    _physical_files(d)
    return d


def test_there_are_at_least_15_physical_cases():
    assert len(PHYSICAL_CASES) >= 15
    assert {status for _, status, _ in PHYSICAL_CASES} == {2, 3}


@pytest.mark.parametrize("argv,status,needle", PHYSICAL_CASES,
                         ids=[" ".join(a)[:70] for a, _, _ in PHYSICAL_CASES])
def test_a_run_outside_the_model_is_one_line_and_leaves_nothing(argv, status, needle, physical_inputs, monkeypatch,
                                                                capsys):
    monkeypatch.chdir(physical_inputs)
    before = _tree(physical_inputs)
    rc, _, err = run_cli(argv, capsys)
    assert_one_line(rc, err, needle, status=status, prefix=_STOP if status == 3 else "halfcar-mj: error:")
    assert _tree(physical_inputs) == before  # nothing written, nothing left behind, nothing replaced


# --- writers ---
# Every writer, the API's too, refuses what the command line refuses: a user's file in
# the target, a file where a directory is meant (or the reverse), a link, a previous
# output of another kind, someone else's entry named like a staging entry, a target
# another process is writing, a name longer than the file system allows. Each case runs
# from its own directory tree; the command line's cases as above (exit 2, one line), the
# API's raise InputError with a one-line message naming the parameter; afterwards the
# tree holds exactly what it held (the user's files byte for byte, no staging entry, no
# lock file).


W_CONFIG = RunConfig(engine="linear", duration_s=0.5)
USER_BYTES = b"a user's work, not an output\n"
NEAR = "n" * 240  # fits the file system, not its staging name (26 bytes more)


def _writer_files(d: Path) -> None:
    home = d / "home"
    home.mkdir()
    (home / "thesis.tex").write_bytes(USER_BYTES)
    (d / "a_file").write_bytes(USER_BYTES)
    (d / "dir.json").mkdir()
    (d / "dir.json" / "thesis.tex").write_bytes(USER_BYTES)
    (d / "hidden").mkdir()
    (d / "hidden" / ".bashrc").write_bytes(USER_BYTES)
    os.symlink("home", d / "link")
    os.symlink("loop", d / "loop")  # a link to itself
    run = d / "run_and_notes"
    for name in ("summary.json", "timeseries.csv", "run.mcap", "notes.txt"):
        (run / name).parent.mkdir(exist_ok=True)
        (run / name).write_bytes(USER_BYTES)
    (d / "a_run").mkdir()
    for name in ("summary.json", "timeseries.csv", "run.mcap"):
        (d / "a_run" / name).write_bytes(USER_BYTES)
    (d / "a_study").mkdir()
    (d / "a_study" / "results.json").write_bytes(USER_BYTES)
    # Someone else's entry inside an output, named like a staging entry of its file but
    # not marked: not a leftover of this program, so not a previous output either.
    (d / "staged_like").mkdir()
    (d / "staged_like" / "summary.json").write_bytes(USER_BYTES)
    (d / "staged_like" / ".summary.json.partial-1-mine").mkdir()
    (d / "staged_like" / ".summary.json.partial-1-mine" / "draft.txt").write_bytes(USER_BYTES)
    (d / "staged_file_like").mkdir()
    (d / "staged_file_like" / ".run.mcap.partial-1-x").write_bytes(USER_BYTES)
    (d / "good.toml").write_text('[sweep]\ncontrollers = ["passive"]\nengine = "linear"\nduration_s = 1\n')


@pytest.fixture(scope="module")
def writer_inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_writers")
    _writer_files(d)
    return d


@pytest.fixture(scope="module")
def a_result():
    return simulate(W_CONFIG, "passive")


def _locked_write(target: str):
    """A write to ``target`` while another writer (a thread here) holds its lock."""
    def call(result):
        with held_by_another_writer(Path(target)):
            result.write(target)
    return call


SW = ["sweep", "--spec", "good.toml", "--out"]
# (argv for the command line | a call given the module's RunResult, text the line must hold)
WRITER_CASES: list[tuple[list[str] | Any, str]] = [
    # the command line: files in place of directories, links, other outputs, staging-like entries
    ([S, "--out", "link"], "out: got 'link'; allowed: a new directory, an empty one, or a previous output of this "
                           "command (it is a symbolic link)"),
    ([S, "--out", "hidden"], "it holds '.bashrc'"),
    ([S, "--out", "run_and_notes"], "it holds 'notes.txt'"),
    ([S, "--out", "a_study"], "it holds 'results.json'"),
    ([S, "--out", "staged_like"], "it holds '.summary.json.partial-1-mine'"),
    ([S, "--out", "staged_file_like"], "it holds '.run.mcap.partial-1-x'"),
    (["validate", "--out", "a_run"], "it holds 'run.mcap'"),
    (["validate", "--out", "link"], "symbolic link"),
    (SW + ["a_run"], "it holds 'run.mcap'"),
    (SW + ["link"], "symbolic link"),
    ([S, "--out", "loop"], "symbolic link"),
    (["validate", "--out", "loop/study"], "under a directory (loop is a link that leads to no directory)"),
    ([D, "smc", "--out", "dir.json"], "not an existing directory"),
    # the command line: names longer than the file system allows
    ([S, "--out", LONG], "bytes"),
    ([S, "--out", NEAR], "at most 229 bytes"),
    ([S, "--out", LONG + "/run"], "bytes"),
    (["validate", "--out", LONG], "bytes"),
    (SW + [LONG], "bytes"),
    ([D, "smc", "--out", LONG + ".json"], "bytes"),
    ([R, "--out", "clip.mp4", "--frames", LONG], "frames"),
    ([R, "--out", LONG + ".mp4"], "bytes"),
    # the API: a user's file in the target, a file in place of a directory, ...
    (lambda r: r.write("home"), "out: got 'home'; allowed: a new directory, an empty one, or a previous output of "
                                "this command (it holds 'thesis.tex')"),
    (lambda r: r.write("a_file"), "(it is a file)"),
    (lambda r: r.write("a_file/run"), "a_file is a file"),
    (lambda r: r.write("link"), "symbolic link"),
    (lambda r: r.write("run_and_notes"), "it holds 'notes.txt'"),
    (lambda r: r.write("staged_like"), "it holds '.summary.json.partial-1-mine'"),
    (lambda r: r.write("/"), "out: got '/'"),
    (lambda r: r.write(""), "out: got ''"),
    (lambda r: r.write(LONG), "bytes"),
    (lambda r: r.write(NEAR), "at most 229 bytes"),
    (lambda r: simulate_to(W_CONFIG, "passive", "home"), "it holds 'thesis.tex'"),
    (lambda r: simulate_to(W_CONFIG, "passive", "a_file"), "(it is a file)"),
    (lambda r: simulate_to(W_CONFIG, "passive", "a_study"), "it holds 'results.json'"),
    (lambda r: simulate_to(W_CONFIG, "passive", LONG), "bytes"),
    (lambda r: sweep_mod.run_sweep("good.toml", "home", progress=False), "it holds 'thesis.tex'"),
    (lambda r: sweep_mod.run_sweep("good.toml", "a_file", progress=False), "(it is a file)"),
    (lambda r: study_mod.run_study("home", "quick"), "it holds 'thesis.tex'"),
    (lambda r: study_mod.run_study("a_run", "quick"), "it holds 'run.mcap'"),
    (lambda r: atomic.write_text("home", "{}"), "not an existing directory"),
    (lambda r: atomic.write_text("dir.json", "{}"), "not an existing directory"),
    (lambda r: atomic.write_text(LONG + ".json", "{}"), "bytes"),
    (lambda r: atomic.write_text("a_file/d.json", "{}"), "a_file is a file"),
    # ... and a target another process (here: this one, as another writer would) is writing
    (_locked_write("busy"), "is writing it now"),
]


def _case_id(case: tuple[Any, str]) -> str:
    what = case[0]
    if isinstance(what, list):
        return " ".join(a[:20] for a in what)[:60]
    return f"api:{case[1]}"[:60]


def test_there_are_at_least_20_writer_cases():
    assert len(WRITER_CASES) >= 20
    assert sum(callable(c[0]) for c in WRITER_CASES) >= 10  # the API's writers, not only the command line


@pytest.mark.parametrize("what,needle", WRITER_CASES, ids=[_case_id(c) for c in WRITER_CASES])
def test_a_writer_refuses_a_bad_target_in_one_line_and_leaves_everything(what, needle, writer_inputs, a_result,
                                                                         monkeypatch, capsys):
    monkeypatch.chdir(writer_inputs)
    before = _tree(writer_inputs)
    if callable(what):
        with pytest.raises(InputError) as info:
            what(a_result)
        message = str(info.value)
        assert "\n" not in message and len(message) < 500, message
        assert message.startswith(("out: got ", "frames: got ")), message
        assert needle in message, message
    else:
        rc, _, err = run_cli(what, capsys)
        assert_one_line(rc, err, needle)
    assert _tree(writer_inputs) == before  # the user's files byte for byte; nothing written, nothing left
