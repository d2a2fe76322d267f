"""Where the study's pieces run (validation.tasks): here when asked for, or on a client,
with the figures drawn there coming back byte for byte."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from validation import tasks


def test_a_piece_without_a_client_runs_once_when_its_result_is_first_asked_for():
    calls = []
    later = tasks.Work().submit(lambda a, *, b: calls.append((a, b)) or a + b, 1, b=2)
    assert calls == []
    assert later.result() == 3 and later.result() == 3
    assert calls == [(1, 2)]


class _Inline:
    """A stand-in client: runs a submitted function at once, in a fresh call (as a worker
    would, with the arguments it was handed), and records the keywords Dask receives."""

    def __init__(self) -> None:
        self.seen: list[dict] = []

    def scatter(self, data, hash=True):
        self.seen.append({"scattered": len(data)})

        class Done:
            def __init__(self, value):
                self.value = value

        return [Done(v) for v in data]

    def submit(self, fn, *args, pure=True, priority=0, **kwargs):
        args = tuple(a.value if hasattr(a, "value") else a for a in args)  # a future's data, as Dask resolves it
        self.seen.append({"pure": pure, "priority": priority})
        value = fn(*args, **kwargs)

        class Done:
            def result(self):
                return value

        return Done()


def _figure(label: str, *, path: Path, extra: str = "") -> str:
    """A 'figure': writes its label (and the path's own name, to show it got one) into path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"label": label, "extra": extra, "name": path.name}))
    return path.name


def test_a_figure_drawn_on_a_worker_is_written_where_the_serial_study_writes_it(tmp_path):
    here = tasks.Work().figure(_figure, tmp_path / "serial" / "f.png", "a", extra="x").result()
    client = _Inline()
    there = tasks.Work(client).figure(_figure, tmp_path / "remote" / "f.png", "a", extra="x")
    assert not (tmp_path / "remote").exists()  # written when its result is asked for
    assert there.result() == here == "f.png"
    assert (tmp_path / "remote" / "f.png").read_bytes() == (tmp_path / "serial" / "f.png").read_bytes()
    # the data scattered first; the task never cached by value, ahead of the runs
    assert client.seen == [{"scattered": 1}, {"pure": False, "priority": 1}]


def _figure_at(label: str, *, path: Path) -> str:
    """A 'figure' that writes where it was drawn (to check that place is gone afterwards)."""
    path.write_text(json.dumps({"label": label, "at": str(path)}))
    return path.name


def test_drawn_returns_the_value_and_the_bytes_and_leaves_nothing_behind():
    value, files = tasks.drawn(_figure_at, "g.png", "b")
    assert value == "g.png" and list(files) == ["g.png"]
    drawn_at = Path(json.loads(files["g.png"])["at"])
    assert json.loads(files["g.png"])["label"] == "b" and drawn_at.name == "g.png"
    assert drawn_at.is_absolute() and not drawn_at.parent.exists()  # its temporary directory removed


def test_a_failing_piece_fails_when_its_result_is_asked_for():
    later = tasks.Work().submit(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        later.result()


@pytest.mark.slow  # the tiny study twice (~1 min on 2 cores)
def test_the_study_on_a_local_cluster_writes_the_serial_study_byte_for_byte(tmp_path):
    pytest.importorskip("distributed")
    from validation import cluster, study

    study.run_study(tmp_path / "serial", "tiny")
    with cluster.local(2) as client:
        study.run_study(tmp_path / "remote", "tiny", client=client)
    a, b = (json.loads((tmp_path / d / "results.json").read_text()) for d in ("serial", "remote"))
    for r in (a, b):  # the times of the run, and of its phases
        r.pop("runtime_s"), r.pop("runtime_phases_s")
    assert a == b
    figs = sorted(p.name for p in (tmp_path / "serial" / "figures").iterdir())
    assert figs == sorted(p.name for p in (tmp_path / "remote" / "figures").iterdir()) and figs
    for name in figs:
        serial, remote = (tmp_path / d / "figures" / name for d in ("serial", "remote"))
        assert serial.read_bytes() == remote.read_bytes(), name
