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
from pathlib import Path

import pytest

from validation.cli import main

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


def _tree(d: Path) -> dict[str, bytes | None]:
    out = {}
    for p in sorted(d.rglob("*")):
        out[str(p.relative_to(d))] = None if p.is_dir() else p.read_bytes()
    return out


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
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        rc = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("halfcar-mj: error:") or lines[0].startswith("halfcar-mj "), lines[0]
    assert needle in lines[0], lines[0]
    assert _tree(inputs) == before  # nothing written, nothing left behind, nothing replaced


# --- issue 33: writers ---
# Every writer, the API's too, refuses what the command line refuses: a user's file in
# the target, a file where a directory is meant (or the reverse), a link, a previous
# output of another kind, someone else's entry named like a staging entry, a target
# another process is writing, a name longer than the file system allows. Each case runs
# from its own directory tree; the command line's cases as above (exit 2, one line), the
# API's raise InputError with a one-line message naming the parameter; afterwards the
# tree holds exactly what it held (the user's files byte for byte, no staging entry, no
# lock file).
from typing import Any  # noqa: E402

from halfcar_mj import atomic  # noqa: E402
from halfcar_mj.errors import InputError  # noqa: E402
from validation import study as study_mod, sweep as sweep_mod  # noqa: E402
from validation.experiment import RunConfig, simulate, simulate_to  # noqa: E402

W_CONFIG = RunConfig(engine="linear", duration_s=0.5)
USER_BYTES = b"a user's work, not an output\n"
LONG = "n" * 300  # beyond any name the file system allows (255 bytes)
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


def _wtree(d: Path) -> dict[str, bytes | str | None]:
    """As ``_tree``, with links as their targets (a link to itself cannot be read)."""
    return {str(p.relative_to(d)): f"-> {os.readlink(p)}" if p.is_symlink() else None if p.is_dir() else p.read_bytes()
            for p in sorted(d.rglob("*"))}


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
    import threading

    def call(result):
        got, done = threading.Event(), threading.Event()

        def hold() -> None:
            with atomic.locked(target):
                got.set()
                done.wait(60)

        t = threading.Thread(target=hold)
        t.start()
        assert got.wait(60)
        try:
            result.write(target)
        finally:
            done.set()
            t.join()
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
    before = _wtree(writer_inputs)
    if callable(what):
        with pytest.raises(InputError) as info:
            what(a_result)
        message = str(info.value)
        assert "\n" not in message and len(message) < 500, message
        assert message.startswith(("out: got ", "frames: got ")), message
        assert needle in message, message
    else:
        try:
            rc = main(what)
        except SystemExit as exc:
            rc = exc.code
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert rc == 2, err
        assert len(lines) == 1 and lines[0].startswith("halfcar-mj: error:"), err
        assert "Traceback" not in err
        assert needle in lines[0], lines[0]
    assert _wtree(writer_inputs) == before  # the user's files byte for byte; nothing written, nothing left
