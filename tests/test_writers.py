"""Every writer of the API refuses what the command line refuses, and cleans up only its own.

``RunResult.write``, ``simulate_to``, the sweep, the study and the design writer
(``atomic.write_text``) check their target with the command line's rules before any
work: a user's file in the target, or a file where a directory is meant, is refused
with one line and stays as it was, byte for byte. A previous output of the same kind is
replaced whole. The clean-up of killed writers' staging entries removes only entries
this program marked; a sibling merely named like one stays. A lock on the target keeps
a second writer out with one line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from halfcar_mj import atomic
from cli_helpers import tree as _tree
from lock_helpers import held_by_another_writer
from halfcar_mj.errors import InputError
from halfcar_mj.runio import RUN_FILES
from validation import study, sweep
from validation.cli import main
from validation.experiment import RunConfig, simulate, simulate_to

CONFIG = RunConfig(engine="linear", duration_s=0.5)
USER_BYTES = b"\\documentclass{article} a user's thesis\n"


@pytest.fixture(scope="module")
def result():
    return simulate(CONFIG, "passive")


def _home(tmp_path: Path) -> Path:
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_bytes(USER_BYTES)
    return home


def _refused(call, needle: str) -> str:
    with pytest.raises(InputError) as info:
        call()
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("out: got "), msg
    assert needle in msg, msg
    return msg


# ----------------------------------------------------------- a user's file in the target
def test_write_into_a_directory_with_a_users_file_is_refused_and_the_file_stays(tmp_path, result):
    home = _home(tmp_path)
    before = _tree(tmp_path)
    _refused(lambda: result.write(home), "it holds 'thesis.tex'")
    assert (home / "thesis.tex").read_bytes() == USER_BYTES
    assert _tree(tmp_path) == before  # nothing written, no staging entry, no lock file


def test_simulate_to_a_directory_with_a_users_file_is_refused_and_the_file_stays(tmp_path):
    home = _home(tmp_path)
    before = _tree(tmp_path)
    _refused(lambda: simulate_to(CONFIG, "passive", home), "it holds 'thesis.tex'")
    assert (home / "thesis.tex").read_bytes() == USER_BYTES
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("writer", ["write", "simulate_to"])
def test_a_run_onto_an_existing_file_is_refused_and_the_file_is_unchanged(tmp_path, result, writer):
    target = tmp_path / "thesis.tex"
    target.write_bytes(USER_BYTES)
    before = _tree(tmp_path)
    call = (lambda: result.write(target)) if writer == "write" else (lambda: simulate_to(CONFIG, "passive", target))
    _refused(call, "it is a file")
    assert target.is_file() and target.read_bytes() == USER_BYTES
    assert _tree(tmp_path) == before


def test_a_run_directory_holding_a_users_file_besides_a_run_is_refused(tmp_path, result):
    run = tmp_path / "run"
    result.write(run)
    (run / "notes.txt").write_bytes(USER_BYTES)
    before = _tree(tmp_path)
    _refused(lambda: result.write(run), "it holds 'notes.txt'")
    assert _tree(tmp_path) == before


def test_the_design_writer_refuses_a_directory_and_keeps_its_files(tmp_path):
    home = _home(tmp_path)
    before = _tree(tmp_path)
    with pytest.raises(InputError, match="not an existing directory"):
        atomic.write_text(home, json.dumps({"controller": "smc"}))
    assert _tree(tmp_path) == before
    # The command line's design writer: the same rule, one line, exit 2.
    target = tmp_path / "d.json"
    target.mkdir()
    (target / "thesis.tex").write_bytes(USER_BYTES)
    before = _tree(tmp_path)
    assert main(["design", "smc", "--out", str(target)]) == 2
    assert _tree(tmp_path) == before


def test_the_sweep_and_the_study_refuse_a_directory_with_a_users_file(tmp_path):
    home = _home(tmp_path)
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\ncontrollers = ["passive"]\nengine = "linear"\nduration_s = 1\n')
    before = _tree(tmp_path)
    _refused(lambda: sweep.run_sweep(spec, home, progress=False), "it holds 'thesis.tex'")
    _refused(lambda: study.run_study(home, "quick"), "it holds 'thesis.tex'")
    assert _tree(tmp_path) == before
    (tmp_path / "a_file").write_bytes(USER_BYTES)
    before = _tree(tmp_path)
    _refused(lambda: sweep.run_sweep(spec, tmp_path / "a_file", progress=False), "it is a file")
    _refused(lambda: study.run_study(tmp_path / "a_file", "quick"), "it is a file")
    assert _tree(tmp_path) == before


# ------------------------------------------------------- a previous output is replaced
def test_rewriting_a_previous_run_directory_still_works(tmp_path, result):
    run = tmp_path / "run"
    result.write(run)
    first = _tree(run)
    other = simulate(RunConfig(engine="linear", duration_s=0.5, seed=3), "passive")
    other.write(run)
    assert sorted(p.name for p in run.iterdir()) == sorted(RUN_FILES)
    assert _tree(run) != first
    simulate_to(CONFIG, "passive", run)  # streamed over it: the first run's bytes again
    assert _tree(run) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging entry, no lock file left


# ------------------------------------------------------------------------- clean-up
def _dead_pid() -> int:
    """A process id that is not running (a child that has exited and been reaped)."""
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return pid


def test_clean_up_removes_only_marked_staging_entries(tmp_path, result):
    dead = _dead_pid()
    # Someone else's entries named like staging entries of "run": no marker, so they stay.
    theirs_dir = tmp_path / f".run.partial-{dead}-theirs"
    theirs_dir.mkdir()
    (theirs_dir / "data.bin").write_bytes(USER_BYTES)
    theirs_file = tmp_path / f".run.partial-{dead}-file"
    theirs_file.write_bytes(USER_BYTES)
    theirs_old = tmp_path / f".run.old-{dead}-backup"
    theirs_old.mkdir()
    (theirs_old / "summary.json").write_bytes(USER_BYTES)
    # Ours, left by a killed writer: marked, or empty (killed before the marker).
    ours = tmp_path / f".run.partial-{dead}-ours"
    ours.mkdir()
    (ours / atomic.MARKER).write_text("halfcar-mj staging entry\n")
    (ours / "new").mkdir()
    (ours / "new" / "timeseries.csv").write_text("t\n0\n")
    empty = tmp_path / f".run.partial-{dead}-empty"
    empty.mkdir()
    result.write(tmp_path / "run")
    assert not ours.exists() and not empty.exists()
    assert (theirs_dir / "data.bin").read_bytes() == USER_BYTES
    assert theirs_file.read_bytes() == USER_BYTES
    assert (theirs_old / "summary.json").read_bytes() == USER_BYTES
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == sorted(RUN_FILES)


def test_a_live_writers_staging_entry_is_left_alone(tmp_path, result):
    live = tmp_path / f".run.partial-{os.getppid()}-live"
    live.mkdir()
    (live / atomic.MARKER).write_text("")
    result.write(tmp_path / "run")
    assert live.is_dir()


# ----------------------------------------------------------------------------- lock
def test_a_locked_target_is_refused_with_the_holders_pid_and_free_after(tmp_path, result):
    run = tmp_path / "run"
    with held_by_another_writer(run):
        assert (tmp_path / ".run.lock").read_text().strip() == str(os.getpid())
        msg = _refused(lambda: result.write(run), "is writing it now")
        assert f"process {os.getpid()}" in msg
        _refused(lambda: simulate_to(CONFIG, "passive", run), "is writing it now")
        assert not run.exists()
    assert not (tmp_path / ".run.lock").exists()
    result.write(run)
    assert sorted(p.name for p in run.iterdir()) == sorted(RUN_FILES)


def test_the_thread_holding_a_lock_may_take_it_again(tmp_path, result):
    run = tmp_path / "run"
    with atomic.locked(run):  # as validate does before its study's own lock
        result.write(run)
        assert (tmp_path / ".run.lock").exists()  # still held: the inner release kept it
    assert not (tmp_path / ".run.lock").exists()
    assert sorted(p.name for p in run.iterdir()) == sorted(RUN_FILES)


def test_a_lock_file_left_by_a_dead_writer_does_not_lock(tmp_path, result):
    (tmp_path / ".run.lock").write_text("999999\n")  # a killed writer's; its flock died with it
    result.write(tmp_path / "run")
    assert not (tmp_path / ".run.lock").exists()


def test_a_name_longer_than_the_file_system_allows_is_one_line(tmp_path, result):
    for name in ("x" * 300, "x" * 240, "d" * 300 + "/run"):
        _refused(lambda: result.write(tmp_path / name), "bytes")
    _refused(lambda: atomic.write_text(tmp_path / ("x" * 300 + ".json"), "{}"), "bytes")
    assert list(tmp_path.iterdir()) == []
