"""The committed numbers name the library versions that made them (docs/versions.md)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from halfcar_mj import provenance
from linear_design.controllers import DESIGNS_DIR
from validation import pins

ROOT = Path(__file__).resolve().parents[1]


def test_the_constraints_pin_every_library_that_moves_a_number():
    pinned = pins.pinned_versions()
    for name, dist in provenance.NUMERIC_LIBRARIES.items():
        assert re.fullmatch(r"[0-9][0-9A-Za-z.+\-]*", pinned[dist]), name


def test_the_readme_commands_and_ci_install_through_the_constraints():
    readme = (ROOT / "README.md").read_text()
    commands = [line for line in readme.splitlines() if line.startswith("python3 -m venv .venv &&")]
    assert len(commands) == 2
    assert all("pip install -q -c validation/constraints.txt -e " in c for c in commands)
    assert "-c validation/constraints.txt" in (ROOT / ".ci" / "run").read_text()


def test_the_committed_study_names_its_versions_and_they_are_the_pins():
    res = json.loads((ROOT / "validation" / "results" / "results.json").read_text())
    pinned = pins.pinned_versions()
    for name, dist in provenance.NUMERIC_LIBRARIES.items():
        assert res["versions"][name] == pinned[dist], name
    report = (ROOT / "validation" / "results" / "report.md").read_text()
    assert f"mujoco {pinned['mujoco']}" in report.split("## ")[0]


@pytest.mark.parametrize("path", sorted(p.name for p in DESIGNS_DIR.glob("*.json") if p.name != "rl.json"))
def test_every_committed_design_names_its_versions_and_they_are_the_pins(path):
    # rl.json was trained (halfcar_gym.train records versions from now on) before this
    # key existed, on library versions nobody recorded.
    d = json.loads((DESIGNS_DIR / path).read_text())
    pinned = pins.pinned_versions()
    for name, dist in provenance.NUMERIC_LIBRARIES.items():
        assert d["versions"][name] == pinned[dist], (path, name)


def test_library_versions_reads_the_installed_distributions():
    v = provenance.library_versions()
    import mujoco
    import numpy

    assert v["mujoco"] == mujoco.__version__ and v["numpy"] == numpy.__version__
    assert set(provenance.NUMERIC_LIBRARIES) <= set(v)


def _mujoco(monkeypatch, version: str) -> None:
    """The installed MuJoCo as pins sees it: ``version``, every other library as installed."""
    monkeypatch.setattr(pins, "library_versions", lambda: {**provenance.library_versions(), "mujoco": version})


def test_validate_notes_an_engine_other_than_the_pinned_one(monkeypatch):
    _mujoco(monkeypatch, pins.pinned_versions()["mujoco"])
    assert pins.engine_note() is None
    monkeypatch.setattr(pins, "library_versions", lambda: {**provenance.library_versions(), "mujoco": "9.9.9"})
    note = pins.engine_note()
    assert note.startswith("note: MuJoCo 9.9.9 is installed") and pins.pinned_versions()["mujoco"] in note
    assert "\n" not in note


def test_validate_prints_the_note_once_on_stderr(monkeypatch, capsys, tmp_path):
    # The study itself stubbed: what is checked is the command's one note line.
    from validation import cli, study

    monkeypatch.setattr(pins, "library_versions", lambda: {**provenance.library_versions(), "mujoco": "9.9.9"})
    monkeypatch.setattr(study, "run_study", lambda out, mode, client=None: {"runtime_s": 0.0})
    assert cli.main(["validate", "--quick", "--out", str(tmp_path / "s")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if "note:" in line] == [f"halfcar-mj: {pins.engine_note()}"]
    _mujoco(monkeypatch, pins.pinned_versions()["mujoco"])  # the pinned MuJoCo: no note
    assert cli.main(["validate", "--quick", "--out", str(tmp_path / "t")]) == 0
    assert "note:" not in capsys.readouterr().err
