"""The package works from an installed wheel, outside the source tree.

The wheel is built from this checkout, installed (without its dependencies) into a fresh
virtual environment whose only way to the dependencies is this environment's
site-packages, and run from an empty temporary directory: a MuJoCo ``simulate`` with a
committed design (on the Python loop), ``poles`` through ``python -m validation`` and bad
input; with ``-m slow`` also the compiled loop compiled and run from the install, the environment and policy, and a short
``render``.
Nothing of the source tree is importable there, so a file the wheel lacks fails here.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from halfcar_mj import render
from validation import pins

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env, timeout=300):
    return subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    # Built from a copy of what a release holds, so no build/ folder of an earlier build
    # (with files since removed) can slip into the wheel, and the checkout stays clean.
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("halfcar_mj", "linear_design", "validation", "halfcar_gym", "mjcf", "designs"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    dist = base / "dist"
    r = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", dist, src],
             cwd=base, env=os.environ)
    assert r.returncode == 0, r.stderr
    (wheel,) = dist.glob("halfcar_mj-*.whl")
    venv = base / "venv"
    r = _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=base, env=os.environ)
    assert r.returncode == 0, r.stderr
    py = venv / "bin" / "python"
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], base, os.environ).stdout.strip()
    # The dependencies (mujoco, numpy, ...) from this environment; .pth files there are
    # not processed, so this environment's editable install of the project is not seen.
    Path(purelib, "test-deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    r = _run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", "-q", wheel],
             cwd=base, env=os.environ)
    assert r.returncode == 0, r.stderr
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    work = base / "work"
    work.mkdir()
    return {"wheel": wheel, "py": py, "bin": venv / "bin", "env": env, "work": work, "purelib": Path(purelib)}


def test_wheel_carries_the_model_the_designs_and_the_licence(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    for n in ("halfcar_mj/mjcf/halfcar.xml", "halfcar_mj/mjcf/scene.xml", "linear_design/designs/lqr-ga.json",
              "linear_design/designs/hinf-k1.json", "linear_design/designs/rl.json", "validation/cli.py",
              "halfcar_gym/env.py", "validation/constraints.txt"):
        assert n in names, n
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names), names


def test_the_wheel_knows_the_pinned_versions(installed):
    # validate's engine note reads the constraints the wheel carries (validation/pins.py).
    r = _run([installed["py"], "-c", "from validation import pins; print(pins.pinned_versions()['mujoco'])"],
             installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == pins.pinned_versions()["mujoco"]


def test_installed_package_is_imported_from_the_venv_not_the_source_tree(installed):
    r = _run([installed["py"], "-c", "import halfcar_mj, linear_design, validation; "
              "print(halfcar_mj.__file__); print(linear_design.__file__); print(validation.__file__)"],
             installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    for line in r.stdout.split():
        assert Path(line).is_relative_to(installed["purelib"]), line


def test_simulate_with_a_committed_design_from_the_wheel(installed):
    # The Python loop (same numbers): a fresh install would otherwise spend 20-30 s of the
    # default suite compiling the kernel, which the slow test below does.
    out = installed["work"] / "run"
    r = _run([installed["bin"] / "halfcar-mj", "simulate", "--out", out, "--controller", "lqr-ga", "--road", "iso:B",
              "--duration", "1"], installed["work"], dict(installed["env"], NUMBA_DISABLE_JIT="1"))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["engine"] == "mujoco" and s["controller_source"] == "designs/lqr-ga.json" and s["rms_sma"] > 0
    assert (out / "run.mcap").stat().st_size > 0
    (note,) = r.stderr.splitlines()  # the one note line the CLI makes of the libraries' warnings
    assert note.startswith("halfcar-mj: note: ") and "the compiled loop is unavailable (NUMBA_DISABLE_JIT is set)" in note


@pytest.mark.slow  # 20-30 s: Numba compiles the kernel into the fresh install's cache
def test_the_compiled_loop_runs_from_the_wheel(installed):
    # The kernel compiles and caches in the installed package, and an LQR run takes it.
    code = ("from halfcar_mj import compiled, sim; import validation.experiment as e; calls = []; "
            "k = sim.car_kernel(); rb = k.block; k.block = lambda *a: calls.append(1) or rb(*a); "
            "e.simulate(e.RunConfig(road='iso:B', duration_s=0.5), 'lqr-ga'); "
            "print(compiled.available(), len(calls) > 0, compiled.__file__.startswith(r'%s'))" % installed["purelib"])
    r = _run([installed["py"], "-c", code], installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True", "True"], r.stdout + r.stderr


@pytest.mark.slow  # 5 s; the default suite runs simulate, poles and bad input from the wheel
def test_the_environment_and_the_learned_policy_from_the_wheel(installed):
    # The Gymnasium environment registers on import; the committed policy runs with numpy.
    code = ("import gymnasium, numpy as np, halfcar_gym; env = gymnasium.make('HalfCarSuspension-v0', duration_s=0.1); "
            "o, _ = env.reset(seed=0); o, r, *_ = env.step(np.zeros(1, np.float32)); print(o.shape, r < 0); "
            "v = halfcar_gym.HalfCarSuspensionVectorEnv(2, duration_s=0.1); v.reset(seed=0); "
            "o, r, *_ = v.step(np.zeros((2, 1), np.float32)); print(o.shape, env.unwrapped.stepper.compiled)")
    r = _run([installed["py"], "-c", code], installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["(3,)", "True", "(2,", "3)", "True"]  # the compiled tick, from the wheel
    out = installed["work"] / "rl-run"
    r = _run([installed["bin"] / "halfcar-mj", "simulate", "--out", out, "--controller", "rl", "--duration", "1"],
             installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["controller_source"] == "designs/rl.json" and s["rms_sma"] > 0


def test_poles_through_python_m_validation(installed):
    r = _run([installed["py"], "-m", "validation", "poles", "--controller", "hinf-k1", "--json"], installed["work"],
             installed["env"])
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["stable"] is True and len(data["poles"]) == 8


def test_bad_input_from_the_wheel_is_one_line_exit_2(installed):
    r = _run([installed["bin"] / "halfcar-mj", "simulate", "--out", "x", "--controller", "nope"], installed["work"],
             installed["env"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (installed["work"] / "x").exists()


@pytest.mark.slow  # 3 s; rendering itself is tested in the tree (tests/test_render.py)
@pytest.mark.skipif(render.gl_unavailable() is not None, reason=f"no OpenGL context: {render.gl_unavailable()}")
def test_render_from_the_wheel(installed):
    clip = installed["work"] / "clip.mp4"
    r = _run([installed["bin"] / "halfcar-mj", "render", "--out", clip, "--duration", "0.5", "--width", "320",
              "--height", "240"], installed["work"], installed["env"])
    assert r.returncode == 0, r.stderr
    assert clip.stat().st_size > 1000
