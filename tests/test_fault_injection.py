"""Outputs appear whole or not at all, whatever stage a write is killed at.

A driver process imports the project once and then, for every filesystem event of a
run in turn (each directory made, file opened, write, rename, exchange, removal), forks
a child that runs ``halfcar-mj simulate`` over an existing complete output and kills
itself with ``os._exit`` at exactly that event: no cleanup runs, as after SIGKILL. After
each kill the output must be the old run's, byte for byte, or the new one's, never a
mix; after a normal rerun it must be the new one, with no temporary leftovers. The same
is checked for a design file and for a sweep's robustness report. Deterministic: the
kill points are counted events, not timing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

DRIVER = textwrap.dedent(r'''
    import builtins, json, os, pathlib, shutil, sys, tempfile
    from validation.cli import main
    import halfcar_mj.atomic as atomic

    work, argv_old, argv_new, target = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[4]
    os.chdir(work)
    count = [0]
    kill_at = [0]
    quiet = [False]

    def hit():
        if quiet[0]:
            return
        count[0] += 1
        if count[0] == kill_at[0]:
            os._exit(137)

    # Cleaning up after earlier kills is not counted (so the kill points of every run
    # are the same events); that it happens is checked after the last one.
    orig_remove = atomic.remove_leftovers
    def remove_leftovers(path):
        quiet[0] = True
        try:
            return orig_remove(path)
        finally:
            quiet[0] = False
    atomic.remove_leftovers = remove_leftovers

    def wrap(mod, name):
        f = getattr(mod, name)
        def g(*a, **k):
            hit()
            r = f(*a, **k)
            hit()
            return r
        setattr(mod, name, g)

    for mod, name in ((os, "rename"), (os, "replace"), (os, "mkdir"), (os, "rmdir"), (os, "unlink"),
                      (os, "chmod"), (shutil, "rmtree"), (tempfile, "mkdtemp"), (tempfile, "mkstemp"),
                      (atomic, "_exchange")):
        wrap(mod, name)

    class File:
        def __init__(self, fh): self.fh = fh
        def write(self, b): hit(); n = self.fh.write(b); hit(); return n
        def __getattr__(self, k): return getattr(self.fh, k)
        def __enter__(self): return self
        def __exit__(self, *e): hit(); self.fh.close(); hit()

    orig_open = pathlib.Path.open
    def popen(self, mode="r", *a, **k):
        fh = orig_open(self, mode, *a, **k)
        return File(fh) if "w" in mode or "a" in mode else fh
    pathlib.Path.open = popen
    orig_wb = pathlib.Path.write_bytes
    def wb(self, data):
        hit(); r = orig_wb(self, data); hit(); return r
    pathlib.Path.write_bytes = wb

    def snapshot(path):
        p = pathlib.Path(path)
        if not p.exists():
            return None
        if p.is_file():
            return {"": p.read_bytes()}
        return {str(q.relative_to(p)): q.read_bytes() for q in sorted(p.rglob("*")) if q.is_file()}

    def leftovers():
        return sorted(q.name for q in pathlib.Path(".").iterdir() if q.name.startswith(".") and ".partial-" in q.name
                      or ".old-" in q.name)

    # The two complete outputs the invariant allows, made once each (no kill).
    assert main(argv_new) == 0
    new = snapshot(target)
    assert main(argv_old) == 0
    old = snapshot(target)
    assert old != new
    # Count the events of one run over the old output.
    count[0] = 0
    kill_at[0] = 0
    assert main(argv_new) == 0
    n_events = count[0]
    assert main(argv_old) == 0
    outcomes = {"old": 0, "new": 0}
    for k in range(1, n_events + 1):
        pid = os.fork()
        if pid == 0:
            count[0] = 0
            kill_at[0] = k
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                os.dup2(null.fileno(), 2)
            main(argv_new)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        got = snapshot(target)
        if got == old:
            outcomes["old"] += 1
        elif got == new:
            outcomes["new"] += 1
            assert main(argv_old) == 0  # back to the old output for the next kill point
        else:
            print(json.dumps({"bad_kill_point": k, "of": n_events, "files": sorted((got or {}).keys())}))
            sys.exit(1)
    # A normal run after all those kills: the new output, and no leftovers of the dead.
    assert main(argv_new) == 0
    assert snapshot(target) == new
    print(json.dumps({"events": n_events, **outcomes, "leftovers_after_rerun": leftovers()}))
''')


def _drive(tmp_path: Path, argv_old: list[str], argv_new: list[str], target: str) -> dict:
    work = tmp_path / "work"
    work.mkdir()
    r = subprocess.run([sys.executable, "-c", DRIVER, str(work), json.dumps(argv_old), json.dumps(argv_new), target],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_killed_simulate_leaves_the_old_run_or_the_new_one(tmp_path):
    common = ["simulate", "--out", "run", "--engine", "linear", "--duration", "0.5", "--controller", "lqr-ga"]
    res = _drive(tmp_path, common + ["--seed", "1"], common + ["--seed", "2"], "run")
    assert res["events"] >= 20  # every stage of the write was a kill point
    assert res["old"] > 0 and res["new"] > 0  # before and after the exchange
    assert res["leftovers_after_rerun"] == []


def test_a_killed_design_write_leaves_the_old_file_or_the_new_one(tmp_path):
    common = ["design", "smc", "--out", "smc.json", "--road"]
    res = _drive(tmp_path, common + ["iso:B"], common + ["iso:C"], "smc.json")
    assert res["events"] >= 4 and res["old"] > 0 and res["new"] > 0
    assert res["leftovers_after_rerun"] == []


# ------------------------------------------------- concurrent writers and signals
# Out of process, as a user would: the console script's main via ``python -m validation``.
CLI = [sys.executable, "-m", "validation"]
RUN = ["simulate", "--engine", "linear", "--controller", "lqr-ga"]


def _staging(d: Path) -> list[str]:
    """Staging entries and lock files in ``d`` (none may outlive a writer)."""
    return sorted(p.name for p in d.iterdir() if ".partial-" in p.name or ".old-" in p.name
                  or p.name.endswith(".lock"))


def _run_files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def _one_line_refusal(r: subprocess.CompletedProcess | tuple[int, str], needle: str) -> None:
    rc, err = (r.returncode, r.stderr) if isinstance(r, subprocess.CompletedProcess) else r
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("halfcar-mj: error: out: got "), err
    assert needle in lines[0] and "Traceback" not in err, err


def _whole_run(out: Path) -> None:
    """A run directory as one writer left it: the three files, a valid summary."""
    assert sorted(p.name for p in out.iterdir()) == ["run.mcap", "summary.json", "timeseries.csv"]
    summary = json.loads((out / "summary.json").read_text())
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) == round(summary["duration_s"] * 100) + 2  # header + one row per 10 ms tick, t = 0 included


@pytest.mark.slow  # 3 CLI runs, 10-14 s; the default suite refuses a locked output in the racing test and the study's
def test_a_run_into_an_output_another_process_is_writing_is_refused_with_one_line(tmp_path):
    # Deterministic: this process holds the lock, as a running writer does.
    from halfcar_mj import atomic

    out = tmp_path / "run"
    assert subprocess.run(CLI + RUN + ["--duration", "1", "--out", str(out)], capture_output=True,
                          timeout=300).returncode == 0
    before = _run_files(out)
    with atomic.locked(out):
        r = subprocess.run(CLI + RUN + ["--duration", "1", "--seed", "5", "--out", str(out)], capture_output=True,
                           text=True, timeout=300)
        _one_line_refusal(r, f"process {os.getpid()} is writing it now")
        assert _run_files(out) == before
    r = subprocess.run(CLI + RUN + ["--duration", "1", "--seed", "5", "--out", str(out)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert _run_files(out) != before
    _whole_run(out)
    assert _staging(tmp_path) == []


def _race(commands: list[list[str]]) -> list[tuple[int, str]]:
    """Start the commands together; each ends with 0 or the one-line refusal of a locked
    output, at least one wins. Returns (status, stderr) of each."""
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    results = [(p.wait(timeout=600), p.communicate()[1]) for p in procs]
    for rc, err in results:
        assert "Traceback" not in err, err
        if rc != 0:
            _one_line_refusal((rc, err), "is writing it now")
    assert any(rc == 0 for rc, _ in results)
    return results


def test_two_simulates_racing_for_one_out_end_with_one_whole_run(tmp_path):
    # Started together; whichever way the race goes, every process ends with 0 or with the
    # one-line refusal, and the output is one whole run of one of them.
    out = tmp_path / "run"
    results = _race([CLI + RUN + ["--duration", "60", "--seed", str(s), "--out", str(out)] for s in (1, 2)])
    _whole_run(out)
    seed = json.loads((out / "summary.json").read_text())["seed"]
    assert seed in [s for s, (rc, _) in zip((1, 2), results) if rc == 0]
    assert _staging(tmp_path) == []


SWEEP = '[sweep]\ncontrollers = ["passive"]\nengine = "linear"\nduration_s = {d}\nseeds = [0, 1, 2]\n'


def _sweep_rows(out: Path) -> list[str]:
    import csv

    with (out / "results.csv").open(newline="") as fh:
        return [r["run_id"] for r in csv.DictReader(fh)]


def test_a_sweep_into_one_another_is_appending_to_is_refused_as_busy(tmp_path):
    """While a sweep holds its directory, a second one is refused as busy, whatever the
    first has half-written: a row it is appending is not a row of another spec."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP.format(d=1))
    out = tmp_path / "sw"
    from halfcar_mj import atomic
    from validation.sweep import run_sweep

    run_sweep(spec, out, progress=False)
    before = _run_files(out)

    with atomic.locked(out):  # the first sweep, resumed, appending its next row
        with (out / "results.csv").open("a") as fh:
            fh.write("partial_ro")
        r = subprocess.run(CLI + ["sweep", "--spec", str(spec), "--out", str(out), "--quiet"], capture_output=True,
                           text=True, timeout=300)
        _one_line_refusal(r, "is writing it now")
    assert (out / "results.csv").read_bytes() == before["results.csv"] + b"partial_ro"


@pytest.mark.slow  # 7 s; the default suite races two simulates for one output
def test_two_sweeps_into_one_out_write_each_run_once(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP.format(d=20))
    out = tmp_path / "sw"
    from halfcar_mj import atomic

    with atomic.locked(out):  # deterministic: a sweep is running (this process holds its lock)
        r = subprocess.run(CLI + ["sweep", "--spec", str(spec), "--out", str(out), "--quiet"], capture_output=True,
                           text=True, timeout=300)
        _one_line_refusal(r, "is writing it now")
        assert not out.exists()
    # Two at once: whichever way it goes, three rows, each run once.
    _race([CLI + ["sweep", "--spec", str(spec), "--out", str(out), "--quiet"]] * 2)
    rows = _sweep_rows(out)
    assert len(rows) == 3 and len(set(rows)) == 3, rows
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "robustness.md", "sweep.json"]
    assert _staging(tmp_path) == [] and _staging(out) == []


def _wait_for(pred, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    import time

    t0 = time.monotonic()
    while not pred():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the writer never started writing"
        time.sleep(0.01)


@pytest.mark.parametrize("signame,status,line", [
    ("SIGTERM", 143, "halfcar-mj: terminated (SIGTERM)"),
    # 7 s each; SIGTERM is raised as Ctrl-C is (validation.cli), the default suite sends SIGTERM
    pytest.param("SIGINT", 130, "halfcar-mj: interrupted", marks=pytest.mark.slow)])
def test_a_signal_mid_run_exits_with_one_line_and_the_previous_output_whole(tmp_path, signame, status, line):
    # SIGTERM behaves as Ctrl-C (SIGINT): the staging entry removed, the lock released.
    import signal

    out = tmp_path / "run"
    assert subprocess.run(CLI + RUN + ["--duration", "1", "--out", str(out)], capture_output=True,
                          timeout=300).returncode == 0
    before = _run_files(out)
    p = subprocess.Popen(CLI + RUN + ["--duration", "1000", "--seed", "9", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Once it has started writing: its marked staging entry holds a timeseries with rows.
    staged = lambda: [q for q in tmp_path.glob(".run.partial-*/new/timeseries.csv")  # noqa: E731
                      if q.stat().st_size > 0]
    _wait_for(lambda: bool(staged()), p)
    p.send_signal(getattr(signal, signame))
    rc = p.wait(timeout=120)
    err = p.communicate()[1]
    assert rc == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line), err
    assert "Traceback" not in err
    assert _run_files(out) == before  # the previous output, whole
    assert _staging(tmp_path) == []  # the staging entry and the lock are gone


@pytest.mark.slow  # 6 s; the default suite resumes a killed sweep (tests/test_sweep.py)
def test_sigterm_mid_sweep_keeps_the_finished_rows_and_resumes(tmp_path):
    import signal

    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP.format(d=600))
    out = tmp_path / "sw"
    p = subprocess.Popen(CLI + ["sweep", "--spec", str(spec), "--out", str(out), "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: (out / "results.csv").exists() and len(_sweep_rows(out)) >= 1, p)
    p.send_signal(signal.SIGTERM)
    rc = p.wait(timeout=120)
    err = p.communicate()[1]
    assert rc == 143, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("halfcar-mj: terminated (SIGTERM)") and "Traceback" not in err
    done = _sweep_rows(out)
    assert 1 <= len(done) < 3 and len(set(done)) == len(done)
    assert (out / "results.csv").read_bytes().endswith(b"\n")  # whole rows only
    assert _staging(tmp_path) == [] and _staging(out) == []


def test_a_study_into_an_output_another_process_is_writing_is_refused_before_any_work(tmp_path):
    # A study takes minutes: racing two is too slow for a test, so this process holds the
    # lock as a running study would. The refusal comes before any work, before a
    # cluster starts too (--workers 2).
    import time

    from halfcar_mj import atomic

    out = tmp_path / "study"
    with atomic.locked(out):
        for extra in ([], ["--workers", "2"]):
            t0 = time.monotonic()
            r = subprocess.run(CLI + ["validate", "--quick", "--out", str(out), *extra], capture_output=True,
                               text=True, timeout=300)
            _one_line_refusal(r, f"process {os.getpid()} is writing it now")
            assert time.monotonic() - t0 < 120
        assert not out.exists()
    assert _staging(tmp_path) == []
