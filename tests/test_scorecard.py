"""The scorecard (``halfcar-mj score``), a user's controller class, the leaderboard, and
``halfcar-mj plot``."""

from __future__ import annotations

import json
import pickle
import textwrap
from pathlib import Path

import pytest

from cli_helpers import assert_one_line, run_cli, tree
from halfcar_mj.errors import InputError
from validation import realcar, scorecard
from validation.experiment import RunConfig, as_controller, simulate
from validation.usercode import UserClass, is_class_spec

#: A card of one scenario per group (the thesis car's and realistic car's ISO runs, one
#: event, one robustness case), short runs: what a test can afford.
TINY = scorecard.Card(name="tiny", classes=("C",), speeds_kmh=(40.0,), seeds=1, duration_s=2.0, events=("pothole",),
                      event_speeds_kmh=(40.0,), robustness=("latency 5 ms",), robust_seeds=1)

USER_CODE = '''
import numpy as np

BUILT = []


class RearSkyhook:
    """A sky-hook on the rear body point from the pitch rate and a leaky integral of the heave
    acceleration; records the car it was built for."""

    def __init__(self, params, dt, gain=1500.0):
        BUILT.append(params)
        self.b, self.dt, self.gain = params.b, dt, gain
        self.v = 0.0

    def reset(self):
        self.v = 0.0

    def tick(self, t, y, x_true):
        self.v = 0.98 * self.v + y[2] * self.dt
        return float(-self.gain * (self.v + self.b * y[1]))


class NoTick:
    pass
'''


@pytest.fixture
def user_file(tmp_path: Path) -> Path:
    """A controller file outside the repository."""
    p = tmp_path / "elsewhere" / "my_controller.py"
    p.parent.mkdir()
    p.write_text(textwrap.dedent(USER_CODE))
    return p


def test_class_specs_are_told_from_the_built_in_names():
    assert is_class_spec("mypkg.ctrl:Skyhook") and is_class_spec("dir/x.py:C")
    assert not any(is_class_spec(s) for s in ("oracle:lqr-ga", "matched:lqg", "lqr-ga", "designs/x.json", "x.py:1c"))


def test_a_user_class_from_a_file_runs_fresh_each_run_with_the_car_it_is_built_for(user_file):
    spec = as_controller(f"{user_file}:RearSkyhook")
    assert isinstance(spec, UserClass) and spec.source == f"python:{user_file}:RearSkyhook"
    config = RunConfig(params="realistic", road="iso:C", duration_s=1.0, seed=2)
    a, b = simulate(config, spec), simulate(config, spec)
    assert a.metrics == b.metrics and a.metrics.rms_force > 0
    module = __import__("sys").modules[type(spec.build(config.vehicle, speed_mps=1.0, dt=0.01).obj).__module__]
    # Two runs and the build above: three instances, each given the design car.
    assert len(module.BUILT) == 3 and all(p == config.vehicle for p in module.BUILT)
    # A worker rebuilds it from its name alone.
    again = pickle.loads(pickle.dumps(spec))
    assert again.name == spec.name and simulate(config, again).metrics == a.metrics


@pytest.mark.parametrize("text, needle", [
    ("no_such_module_xyz:Ctrl", "no module no_such_module_xyz"),
    ("/no/such/file.py:Ctrl", "no file /no/such/file.py"),
    ("{file}:Missing", "has no class Missing"),
    ("{file}:NoTick", "NoTick has no tick method"),
])
def test_a_bad_user_class_is_refused_in_one_line_before_anything_is_written(tmp_path, capsys, user_file, text,
                                                                             needle):
    out = tmp_path / "card"
    rc, _, err = run_cli(["score", text.format(file=user_file), "--quick", "--out", str(out)], capsys)
    assert_one_line(rc, err, needle)
    assert "controller" in err and not out.exists()


def test_the_card_of_a_user_class_compares_it_with_passive_on_every_scenario(user_file):
    rows = scorecard.gather(scorecard.submit_runs(scorecard.Work(), f"{user_file}:RearSkyhook", TINY))
    base = scorecard.gather(scorecard.submit_runs(scorecard.Work(), "passive", TINY))
    card = scorecard.card_from_rows(TINY, "mine", "python:mine", rows, base, versions={})
    assert card["runs"] == len(TINY.runs()) == 2 + 2 + 1
    groups = [s["group"] for s in card["scenarios"]]
    assert groups == ["iso", "iso", "event", "event", "robust"]
    for s, r, p in zip(card["scenarios"], rows, base):
        assert r["ok"] and p["ok"]
        # Every ratio is the controller's number over passive's, from the rows themselves.
        assert s["ratio"]["heave"] == pytest.approx(r["rms_sma"] / p["rms_sma"], rel=1e-12)
        assert s["ratio"]["travel"] == pytest.approx(r["max_travel"] / p["max_travel"], rel=1e-12)
        # (mean power is signed: a damping force takes energy out, on average)
        assert p["mean_actuator_power"] == 0.0 and s["power_w"] != 0.0
    s = card["summary"]
    iso = [x["ratio"]["heave"] for x in card["scenarios"] if x["group"] == "iso"]
    assert s["score"] == pytest.approx((iso[0] * iso[1]) ** 0.5, rel=1e-12)
    # Passive against itself: every ratio 1, never worse than itself.
    own = scorecard.card_from_rows(TINY, "passive", "passive", base, base, versions={})
    assert own["summary"]["score"] == 1.0 and own["summary"]["misses"] == 0


def test_a_quick_card_reproduces_the_committed_leaderboard(tmp_path, capsys):
    # Same seeds, same code: the card of a built-in controller is its leaderboard entry,
    # number for number (a change that moves a run, or a stale leaderboard, fails here).
    rc, out, err = run_cli(["score", "lqr-ga", "--quick", "--quiet", "--out", str(tmp_path / "c")], capsys)
    assert rc == 0, err
    card = json.loads((tmp_path / "c" / "card.json").read_text())
    board = scorecard.load_leaderboard()
    entry = next(e for e in board["cards"]["quick"]["entries"] if e["controller"] == "lqr-ga")
    assert card["fingerprint"] == board["cards"]["quick"]["fingerprint"] == scorecard.CARDS["quick"].fingerprint()
    assert card["summary"] == entry["summary"]
    keys = [scorecard.rank_key(e) for e in board["cards"]["quick"]["entries"]]
    assert card["rank"]["rank"] == 1 + sum(k < scorecard.rank_key(card) for k, e in
                                           zip(keys, board["cards"]["quick"]["entries"]) if e["controller"] != "lqr-ga")
    assert f"rank {card['rank']['rank']} of {len(board['cards']['quick']['entries'])}" in out
    files = tree(tmp_path / "c")
    assert sorted(files) == sorted(scorecard.CARD_FILES)
    assert files["card.png"][:8] == b"\x89PNG\r\n\x1a\n"
    html = files["card.html"].decode()
    assert '<img alt="lqr-ga: ratios to passive on every scenario" src="card.png"' in html and "<nav>" in html


def test_the_leaderboard_ranks_misses_before_comfort():
    board = scorecard.load_leaderboard()
    for name, c in board["cards"].items():
        assert c["fingerprint"] == scorecard.CARDS[name].fingerprint()
        keys = [scorecard.rank_key(e) for e in c["entries"]]
        assert keys == sorted(keys)
        assert {e["controller"] for e in c["entries"]} >= {"passive", "lqg-real", "rl-real", "thesis-lqr-ga"}
    full = board["cards"]["full"]["entries"]
    assert len({e["controller"] for e in full}) == len(full)
    md = (Path(__file__).parents[1] / "validation" / "results" / "leaderboard.md").read_text()
    top = next(e for e in full if e["controller"] != "passive")
    assert f"| 2 | `{top['controller']}` | {top['summary']['misses']} / {top['summary']['scenarios']} |" in md


def test_the_cards_scenarios_are_the_studys_roads_events_and_robustness_set():
    full = scorecard.CARDS["full"]
    sc = full.scenarios()
    assert {s.road for s in sc if s.group == "iso"} == {f"iso:{c}" for c in "ABCDEF"}
    assert {s.speed_kmh for s in sc if s.group == "iso"} == {40.0, 80.0}
    assert {s.engine for s in sc} == set(scorecard.CARD_ENGINES)
    assert {s.road for s in sc if s.group == "event"} == set(realcar.EVENT_ROADS.values())
    assert [s.case for s in sc if s.group == "robust"] == [c.label for c in realcar.ROBUSTNESS]
    assert len({s.id for s in sc}) == len(sc)
    assert full.fingerprint() != scorecard.CARDS["quick"].fingerprint()


def test_score_refuses_an_unknown_controller_and_a_foreign_directory(tmp_path, capsys):
    rc, _, err = run_cli(["score", "no-such-design", "--quick", "--out", str(tmp_path / "a")], capsys)
    assert_one_line(rc, err, "controller")
    foreign = tmp_path / "b"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    before = tree(foreign)
    rc, _, err = run_cli(["score", "passive", "--quick", "--out", str(foreign)], capsys)
    assert_one_line(rc, err, "out")
    assert tree(foreign) == before


def test_plot_draws_a_run_directory_and_refuses_what_is_not_one(tmp_path, capsys):
    run = tmp_path / "run"
    rc, _, err = run_cli(["simulate", "--controller", "lqg-real", "--params", "realistic", "--road", "iso:C",
                          "--duration", "1", "--out", str(run)], capsys)
    assert rc == 0, err
    rc, out, err = run_cli(["plot", str(run), "--out", str(tmp_path / "p")], capsys)
    assert rc == 0, err
    files = tree(tmp_path / "p")
    assert sorted(files) == ["plot.html", "plot.png"]
    import base64

    html = files["plot.html"].decode()
    assert base64.b64encode(files["plot.png"]).decode() in html and "lqg-real" in html
    rc, _, err = run_cli(["plot", str(tmp_path), "--out", str(tmp_path / "q")], capsys)
    assert_one_line(rc, err, "run_dir")
    assert not (tmp_path / "q").exists()


def test_a_user_class_that_cannot_be_built_is_one_line(tmp_path):
    p = tmp_path / "bad.py"
    p.write_text("class C:\n    def __init__(self, params):\n        raise ValueError('no car for me')\n"
                 "    def tick(self, t, y, x):\n        return 0.0\n")
    with pytest.raises(InputError, match="no car for me"):
        simulate(RunConfig(road="iso:C", duration_s=0.5), f"{p}:C")


def test_a_user_controller_that_raises_fails_its_runs_on_the_card_not_the_card(tmp_path):
    p = tmp_path / "raising.py"
    p.write_text("class Boom:\n    def tick(self, t, y, x):\n        if t > 0.5:\n            raise ZeroDivisionError('x/0')\n"
                 "        return 0.0\n")
    rows = scorecard.run_rows(f"{p}:Boom", TINY.runs()[:2])
    assert [r["ok"] for r in rows] == [False, False]
    assert rows[0]["error"] == "ZeroDivisionError raised by the controller: x/0"
    base = scorecard.gather(scorecard.submit_runs(scorecard.Work(), "passive", TINY))
    mine = scorecard.run_rows(f"{p}:Boom", TINY.runs())
    card = scorecard.card_from_rows(TINY, "boom", "python:boom", mine, base, versions={})
    assert card["summary"]["failed_runs"] == len(TINY.runs()) and card["summary"]["misses"] == card["summary"]["scenarios"]
