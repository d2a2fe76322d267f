"""Sweeps: Dask LocalCluster equals serial; a SIGKILLed sweep resumes with every run once."""

from __future__ import annotations

import csv
import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from halfcar_mj.errors import InputError
from validation import sweep

SPEC = """
[sweep]
mode = "grid"
controllers = ["passive", "lqr-ga"]
roads = ["iso:B"]
speeds_kmh = [40]
seeds = [0, 1]
engine = "{engine}"
duration_s = {duration}
[perturbation]
sprung_mass = [0.8, 1.2]
"""


def _spec(tmp_path: Path, engine: str = "mujoco", duration: float = 1.0) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(SPEC.format(engine=engine, duration=duration))
    return p


def _rows(table: Path) -> dict[str, dict]:
    with table.open(newline="") as fh:
        return {r["run_id"]: r for r in csv.DictReader(fh)}


@pytest.mark.slow  # 10 s; validate --workers runs a local cluster equal to serial in the default suite
def test_dask_local_cluster_table_equals_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = _spec(tmp_path)
    assert len(sweep.expand(sweep.load_spec(spec))) == 8
    serial = sweep.run_sweep(spec, tmp_path / "serial", progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        dask_table = sweep.run_sweep(spec, tmp_path / "dask", progress=False, client=client)
    a, b = _rows(serial), _rows(dask_table)
    assert len(a) == len(b) == 8 and a.keys() == b.keys()
    for rid in a:  # deterministic runs: identical values, whatever the worker and order
        assert a[rid] == b[rid]
    assert all(r["ok"] == "True" for r in a.values())


def test_killed_sweep_resumes_with_every_run_exactly_once(tmp_path):
    spec = _spec(tmp_path, duration=3.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "validation", "sweep", "--spec", str(spec), "--out", str(out), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    table = out / "results.csv"
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until a few rows are on disk, then kill midway
        if table.exists() and len(table.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_before = len(_rows(table))
    assert 1 <= n_before < 8, n_before
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    with table.open(newline="") as fh:
        ids = [r["run_id"] for r in csv.DictReader(fh)]
    assert len(ids) == 8 and len(set(ids)) == 8  # each run exactly once
    assert (out / "robustness.md").read_text().count("| `") == 2


@pytest.mark.parametrize("text,needle", [
    ('[sweep]\nmode = "zigzag"\n', "mode"),
    ('[sweep]\ncontrollers = ["pid-magic"]\n', "controller"),
    ('[sweep]\n[perturbation]\nwheel_count = [1.0]\n', "perturbation.wheel_count"),
    ('[sweep]\nmode = "monte_carlo"\nn_samples = 4\n[perturbation]\nk_t = [1.2]\n', "perturbation.k_t"),
    ('[sweep]\nseeds = [-1]\n', "seeds"),
    # each run once: a Monte Carlo sweep with nothing to draw would run one run n times
    ('[sweep]\nmode = "monte_carlo"\nn_samples = 3\n', "spec table 'perturbation': got 'absent'"),
    ('[sweep]\nmode = "monte_carlo"\nn_samples = 3\n[perturbation]\nk_t = [1.1, 1.1]\n', "low < high"),
])
def test_bad_spec_is_one_line_error(tmp_path, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        sweep.load_spec(p)
    assert needle in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("body,needle", [
    ('controllers = ["passive"]\nroads = ["file:gone.csv"]',
     "spec key 'sweep.roads': got 'gone.csv'; allowed: a readable CSV file of at most 256 MiB "
     f"({os.strerror(errno.ENOENT)})"),
    ('controllers = ["passive"]\nroads = ["iso:B", "file:short.csv"]',
     "spec key 'sweep.roads', road file short.csv: got 'x from 0 to 1 m'; allowed: x covering [0, "),
    ('controllers = ["passive"]\nroads = ["file:bad.csv"]',
     "spec key 'sweep.roads', road file bad.csv line 3: got '1,zz'"),
    ('controllers = ["passive", "gone.json"]',
     "spec key 'sweep.controllers': got 'gone.json'; allowed: a readable design JSON file of at most 4 MiB "
     f"({os.strerror(errno.ENOENT)})"),
    ('controllers = ["oracle:gone.json"]', "spec key 'sweep.controllers': got 'gone.json'"),
    ('controllers = ["notjson.json"]', "spec key 'sweep.controllers', design file notjson.json line 1: got"),
])
def test_a_missing_or_bad_file_in_the_spec_refuses_it_before_any_run(tmp_path, monkeypatch, capsys, body, needle):
    """A road or design file the spec names is read up front: exit 2, one line, nothing written.

    (A road file used to be read by each run: every run failed, the sweep wrote its
    table of failures and exited 3.)
    """
    from validation.cli import main

    monkeypatch.chdir(tmp_path)
    Path("short.csv").write_text("x,h\n0,0\n1,0\n")
    Path("bad.csv").write_text("x,h\n0,0\n1,zz\n")
    Path("notjson.json").write_text("{nope")
    Path("sweep.toml").write_text(f'[sweep]\n{body}\nengine = "linear"\nduration_s = 1\n')
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main(["sweep", "--spec", "sweep.toml", "--out", "out", "--quiet"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith("halfcar-mj: error: ") and needle in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no out/, no partial entries


def test_a_good_road_file_in_the_spec_runs(tmp_path):
    road = tmp_path / "road.csv"
    road.write_text("x,h\n0,0\n" + "".join(f"{x},{0.01 * (x % 2)}\n" for x in range(1, 60)))
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'[sweep]\ncontrollers = ["passive"]\nroads = ["file:{road}"]\nengine = "linear"\n'
                    'duration_s = 1\nspeeds_kmh = [40, 80]\n')
    rows = _rows(sweep.run_sweep(spec, tmp_path / "out", progress=False))
    assert len(rows) == 2 and all(r["ok"] == "True" for r in rows.values())


def test_a_monte_carlo_sweep_draws_distinct_runs_or_one(tmp_path):
    # One sample needs no range; with a range every sample is its own run.
    p = tmp_path / "mc.toml"
    p.write_text('[sweep]\nmode = "monte_carlo"\nn_samples = 1\nengine = "linear"\n')
    assert len(sweep.expand(sweep.load_spec(p))) == 1
    p.write_text('[sweep]\nmode = "monte_carlo"\nn_samples = 3\nengine = "linear"\n[perturbation]\nk_t = [0.9, 1.1]\n')
    runs = sweep.expand(sweep.load_spec(p))
    assert len(runs) == 3 and len({r.run_id for r in runs}) == 3
