"""Command line: contracts, one-line errors with exit 2 and no output, determinism."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from validation.cli import main
from halfcar_mj.runio import TIMESERIES_COLUMNS


def test_poles_json_passive_matches_table_7_3(capsys):
    rc, out, _ = run_cli(["poles", "--params", "thesis_code", "--coupling", "thesis", "--controller", "passive", "--json"], capsys)
    assert rc == 0
    data = json.loads(out)
    assert data["stable"] is True and len(data["poles"]) == 8
    assert data["max_abs_deviation_from_table_7_3"] < 5e-5  # Table 7.3, 4 decimals


def test_poles_json_k1(capsys):
    rc, out, _ = run_cli(["poles", "--coupling", "thesis", "--controller", "thesis-hinf-k1", "--json"], capsys)
    data = json.loads(out)
    assert rc == 0 and data["stable"] is True
    assert data["max_abs_deviation_from_table_7_3"] < 5e-4  # Table 7.3, 3 decimals


def test_simulate_linear_passive_writes_contract_files(tmp_path, capsys):
    out = tmp_path / "run"
    rc, _, err = run_cli(["simulate", "--engine", "linear", "--controller", "passive", "--road", "iso:C",
                          "--duration", "5", "--out", str(out)], capsys)
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    for key in ["rms_sma", "rms_sma_wk", "rms_pitch_rate", "max_pitch_rate", "max_susp_defl_front",
                "max_susp_defl_rear", "max_wheel_travel_front", "max_wheel_travel_rear", "rms_force",
                "max_force", "saturated_fraction", "liftoff_fraction_front", "liftoff_fraction_rear",
                "engine", "params", "controller", "road", "speed_kmh", "duration_s", "seed", "tire",
                "coupling", "versions"]:
        assert key in s, key
    assert s["engine"] == "linear" and s["rms_force"] == 0.0 and s["rms_sma"] > 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[: len(TIMESERIES_COLUMNS)] == list(TIMESERIES_COLUMNS)
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (501, len(header))  # 5 s at 10 ms, both ends
    assert np.allclose(np.diff(data[:, 0]), 0.01)
    # summary is computed from the same series
    assert s["rms_sma"] == pytest.approx(np.sqrt(np.mean(data[:, header.index("sma")] ** 2)), rel=1e-12)
    assert s["max_susp_defl_rear"] == pytest.approx(np.max(np.abs(data[:, header.index("x4")])), rel=1e-12)


def test_same_seed_same_bytes_other_seed_differs(tmp_path, capsys):
    outs = []
    for i, seed in enumerate([3, 3, 4]):
        out = tmp_path / f"r{i}"
        rc, _, err = run_cli(["simulate", "--engine", "linear", "--duration", "2", "--seed", str(seed),
                              "--out", str(out)], capsys)
        assert rc == 0, err
        outs.append((out / "timeseries.csv").read_bytes())
    assert outs[0] == outs[1]
    assert outs[0] != outs[2]


def _toml(tmp_path: Path, text: str) -> str:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return str(p)


BAD = [
    (["--road", "iso:Z"], "road"),
    (["--road", "bump:height=abc,length=0.3"], "height"),
    (["--road", "sine:amplitude=0.01"], "wavelength"),
    (["--road", "file:/nonexistent/road.csv"], "road"),
    (["--speed", "0"], "speed"),
    (["--speed", "-10"], "speed"),
    (["--duration", "0"], "duration"),
    (["--duration", "nan"], "duration"),
    (["--controller", "pid-magic"], "controller"),
    (["--coupling", "sideways"], "coupling"),
    (["--engine", "warp"], "engine"),
    (["--tire", "square"], "tire"),
    (["--seed", "-1"], "seed"),
    (["--params", "thesis_paper"], "params"),
    (["--params", "TOML:negative"], "sprung_mass"),
    (["--params", "TOML:nan"], "k_t"),
    (["--params", "TOML:unknown"], "wheel_count"),
    (["--speed", "fast"], "speed"),
]


@pytest.mark.parametrize("extra,needle", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_input_one_line_exit_2_no_output(tmp_path, capsys, extra, needle):
    tomls = {
        "TOML:negative": 'base = "thesis_code"\nsprung_mass = -1316.0\n',
        "TOML:nan": 'base = "thesis_code"\nk_t = nan\n',
        "TOML:unknown": 'base = "thesis_code"\nwheel_count = 4\n',
    }
    extra = [_toml(tmp_path, tomls[a]) if a in tomls else a for a in extra]
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["simulate", "--engine", "linear", "--duration", "1", "--out", str(out), *extra], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert not out.exists()
    assert not any(p.name.startswith(".out.partial") for p in tmp_path.iterdir())


def test_console_entry_point_runs_as_module(tmp_path):
    # The same main() is behind the `halfcar-mj` script; check it works out of process.
    r = subprocess.run([sys.executable, "-m", "validation", "poles", "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["stable"] is True
    r = subprocess.run([sys.executable, "-m", "validation", "poles", "--speed", "0"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_simulate_mujoco_is_deterministic_and_like_the_linear_engine(tmp_path, capsys):
    out = {}
    for name, extra in (("a", []), ("b", []), ("lin", ["--engine", "linear"])):
        d = tmp_path / name
        rc, _, err = run_cli(["simulate", "--road", "iso:B", "--duration", "4", "--seed", "2", "--out", str(d), *extra], capsys)
        assert rc == 0, err
        out[name] = d
    assert (out["a"] / "timeseries.csv").read_bytes() == (out["b"] / "timeseries.csv").read_bytes()
    assert (out["a"] / "summary.json").read_bytes() == (out["b"] / "summary.json").read_bytes()
    s_mj = json.loads((out["a"] / "summary.json").read_text())
    s_lin = json.loads((out["lin"] / "summary.json").read_text())
    assert s_mj["engine"] == "mujoco" and s_mj["tire"] == "contact"
    assert s_mj["rms_sma"] == pytest.approx(s_lin["rms_sma"], rel=0.03)


def test_bump_lifts_a_wheel_on_the_command_line(tmp_path, capsys):
    d = tmp_path / "bump"
    rc, _, err = run_cli(["simulate", "--road", "bump:height=0.15,length=0.3", "--speed", "60", "--duration", "3",
                          "--out", str(d)], capsys)
    assert rc == 0, err
    s = json.loads((d / "summary.json").read_text())
    assert s["liftoff_fraction_front"] > 0 and s["liftoff_fraction_rear"] > 0


@pytest.mark.parametrize("extra,needle", [(["--road", "iso:Q"], "road"), (["--tire", "soft"], "tire"),
                                          (["--duration", "-1"], "duration")])
def test_bad_input_on_mujoco_engine(tmp_path, capsys, extra, needle):
    out = tmp_path / "out"
    rc, _, err = run_cli(["simulate", "--out", str(out), *extra], capsys)
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_diverging_physics_stops_with_one_line_and_no_output(tmp_path, capsys):
    p = tmp_path / "stiff.toml"
    p.write_text('base = "thesis_code"\nk_t = 5e8\n')  # 1 ms step unstable for this tire
    out = tmp_path / "out"
    rc, _, err = run_cli(["simulate", "--params", str(p), "--tire", "linear", "--duration", "1", "--out", str(out)], capsys)
    assert rc == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "step" in lines[0] and "t = " in lines[0]
    assert not out.exists()


# ---------------------------------------------------- help, README and behaviour agree
ROOT = Path(__file__).resolve().parents[1]


def _subparsers() -> dict[str, "argparse.ArgumentParser"]:
    import argparse

    from validation.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _help_of(command: str, option: str) -> str:
    """An option's help as ``COMMAND --help`` prints it, on one line."""
    action = next(a for a in _subparsers()[command]._actions if option in a.option_strings)
    return " ".join(str(action.help).split())


def _synopsis(command: str) -> str:
    """The README's synopsis lines of ``halfcar-mj COMMAND``, joined (continuation lines included)."""
    block = (ROOT / "README.md").read_text().split("## Command line", 1)[1].split("```", 2)[1]
    lines, out = block.splitlines(), []
    for i, line in enumerate(lines):
        if line.startswith(f"halfcar-mj {command} "):
            out.append(line)
            out += [c for c in _continuations(lines[i + 1:])]
    assert out, command
    return " ".join(out)


def _continuations(lines: list[str]):
    for line in lines:
        if not line.startswith(" "):
            return
        yield line.strip()


def _engines_accepted(command: str) -> list[str]:
    """The engines ``COMMAND`` accepts, found by trying each of the run API's."""
    from halfcar_mj.errors import InputError
    from validation import cli
    from validation.experiment import ENGINES

    ok = []
    for engine in ENGINES:
        argv = [command, "--engine", engine, "--duration", "1"] + (["--out", "x"] if command == "simulate" else [])
        args = cli.build_parser().parse_args(argv)
        try:
            cli._run_config(args)
        except InputError as exc:
            assert exc.parameter == "engine", exc
            continue
        ok.append(engine)
    return ok


@pytest.mark.parametrize("command", ["simulate", "kalman", "render"])
def test_engines_in_help_readme_and_behaviour_agree(command):
    accepted = set(_engines_accepted(command))
    helped = [e.replace("(default)", "").strip() for e in _help_of(command, "--engine").split(";")[0].split("|")]
    assert set(helped) == accepted, (helped, accepted)
    default = next(a.default for a in _subparsers()[command]._actions if "--engine" in a.option_strings)
    assert helped[0] == default  # the help names the default first, as the README does
    if command == "render":
        assert "--engine mujoco only" in _synopsis("render") and accepted == {"mujoco"}
    else:
        listed = re.search(r"\[--engine ([a-z|]+)\]", _synopsis(command)).group(1).split("|")
        assert listed == helped, (listed, helped)


@pytest.mark.parametrize("argv,allowed", [
    (["simulate", "--out", "o", "--engine", "Linear"], "allowed: one of ['mujoco', 'linear'] ("),
    (["simulate", "--out", "o", "--engine", "continuous"], "allowed: one of ['mujoco', 'linear'] ("),
    (["kalman", "--engine", "continuous"], "allowed: one of ['linear', 'mujoco'] ("),
    (["render", "--out", "c.mp4", "--engine", "linear"], "allowed: 'mujoco' (the video draws the MuJoCo car"),
])
def test_a_refused_engine_lists_what_this_command_accepts(tmp_path, monkeypatch, capsys, argv, allowed):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith("halfcar-mj: error: engine: got ") and allowed in lines[0], lines[0]
    assert not any(tmp_path.iterdir())


def test_controller_names_in_registry_help_and_readme_agree(capsys):
    from linear_design.controllers import controller_names, resolve

    names = set(controller_names())
    assert {"passive", "rl", "hinf-switch", "thesis-hinf-switch", "mpc-preview"} <= names
    for n in names:  # every registered name resolves (the registry lists nothing resolve refuses)
        resolve(n)
    # README: the simulate synopsis' --controller alternatives.
    listed = re.search(r"\[--controller (.*?)\]", _synopsis("simulate")).group(1)
    readme = {t.strip() for t in listed.split("|")} - {"FILE.json"}
    assert readme == names, (readme ^ names)
    # simulate --help as printed (argparse wraps lines; a name must not be split).
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    part = text.split("options:", 1)[1].split("--controller CONTROLLER", 1)[1].split("; prefix oracle:", 1)[0]
    helped = {re.sub(r"\(.*?\)", "", t).strip() for t in part.split("|")} - {"FILE.json"}
    assert helped == names, (helped ^ names)


def test_render_takes_every_simulate_option():
    parsers = _subparsers()
    opts = {c: {o for a in p._actions for o in a.option_strings} for c, p in parsers.items()}
    assert opts["simulate"] <= opts["render"], opts["simulate"] - opts["render"]


def test_every_option_of_every_command_has_help():
    import argparse

    from validation.cli import build_parser

    missing = []
    parsers = {"halfcar-mj": build_parser(), **_subparsers()}
    for name, p in parsers.items():
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                continue
            if not a.help or a.help == argparse.SUPPRESS or not str(a.help).strip():
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, missing
    assert len(parsers) == 12  # halfcar-mj and its eleven commands


@pytest.mark.parametrize("argv,parameter,path", [
    (["simulate", "--out", "o", "--controller", "nope/design.json"], "controller", "nope/design.json"),
    (["simulate", "--out", "o", "--controller", "oracle:gone.json"], "controller", "gone.json"),
    (["render", "--out", "c.mp4", "--compare", "gone.json"], "controller", "gone.json"),
    (["kalman", "--controller", "gone.json"], "controller", "gone.json"),
    (["poles", "--controller", "gone.json"], "controller", "gone.json"),
    (["simulate", "--out", "o", "--road", "file:gone.csv"], "road file", "gone.csv"),
])
def test_a_missing_file_is_named_as_missing(tmp_path, monkeypatch, capsys, argv, parameter, path):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"halfcar-mj: error: {parameter}: got '{path}'; allowed: "), lines[0]
    assert lines[0].endswith(f"({os.strerror(errno.ENOENT)})"), lines[0]  # "No such file or directory"
    assert "thesis-lqr-ga" not in lines[0]  # not the list of names: the user meant a file
    assert not any(tmp_path.iterdir())


def test_a_small_ga_budget_that_finds_nothing_is_blamed_not_the_road(tmp_path, capsys):
    # Seed 1 with 10 × 3 finds no weighting on iso:B, where the committed lqr-ga (200 × 500) and
    # tests/test_lqr_tuning.py's 24 × 12 find one: the budget is the cause.
    out = tmp_path / "d.json"
    rc, _, err = run_cli(["design", "lqr-ga", "--population", "10", "--generations", "3", "--seed", "1",
                          "--road", "iso:B", "--out", str(out), "--quiet"], capsys)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith("halfcar-mj: error: population × generations: got '10 × 3'; allowed: "), lines[0]
    assert "raise --population/--generations" in lines[0] and "on iso:B" in lines[0], lines[0]
    assert not out.exists()


def test_the_command_line_makes_the_numbers_of_one_blas_thread(tmp_path):
    # OpenBLAS's last bits depend on its thread count (lqg-real's 21-state filter design);
    # the command line runs one thread whatever the environment asks, as the tests, the
    # study's workers and the committed results do, so a serial study makes their bytes.
    import json
    import os
    import subprocess
    import sys

    from validation.experiment import RunConfig, simulate

    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2"}
    r = subprocess.run([sys.executable, "-m", "validation", "simulate", "--controller", "lqg-real", "--road", "iso:B",
                        "--duration", "3", "--out", str(tmp_path / "run")], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads((tmp_path / "run" / "summary.json").read_text())["rms_sma"]
    assert got == simulate(RunConfig(road="iso:B", duration_s=3.0), "lqg-real").metrics.rms_sma
