"""Same failure, same status: a diverging state and a controller's bad return.

* A state beyond the divergence bound (``halfcar_mj.limits.DIVERGENCE_BOUND_M``) stops
  the run with one ``SimulationError`` line naming the tick and time, on both engines and
  both loops (compiled and Python); the command line exits 3 with that line; the study
  records the same error. A run merely outside the model's validity completes.
* A controller that returns anything but a real number stops the run with one line
  naming the controller, the tick and what it returned, on both engines and both loops.
"""

from __future__ import annotations

import functools
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from halfcar_mj import compiled, sim
from halfcar_mj.errors import InputError, SimulationError
from halfcar_mj.limits import DIVERGENCE_BOUND_M
from halfcar_mj.runio import MemorySink
from linear_design.engine import run_continuous, run_sampled_blocks
from validation import study
from validation.experiment import RunConfig, prepare, simulate

ENGINES = ("mujoco", "linear")
#: A diverging run: groundhook on the linear engine with the thesis coupling diverges
#: (the committed study records all five of its seeds as diverged).
DIVERGING = dict(engine="linear", coupling="thesis", road="iso:B", seed=1, duration_s=20.0)
_DIVERGED = re.compile(r"state diverged at tick (\d+), t = (\d+\.\d{4}) s: (\w+) \((x\d)\) = (-?\d+\.\d+) m, "
                       r"beyond the divergence bound 0\.5 m")


@functools.cache
def _diverging_line() -> str:
    """The run's one line, checked against the run itself: its tick and time agree, the
    state named is past the bound, and the same run stopped one tick earlier completes
    with every deflection within it (the failure is reported where it begins)."""
    with pytest.raises(SimulationError) as err:
        simulate(RunConfig(**DIVERGING), "groundhook")
    line = _one_line(str(err.value))
    m = _DIVERGED.fullmatch(line)
    assert m, line
    tick, t, value = int(m.group(1)), float(m.group(2)), float(m.group(5))
    assert t == pytest.approx(tick * 0.01, abs=5e-5) and abs(value) > 0.5
    before = simulate(RunConfig(**{**DIVERGING, "duration_s": tick * 0.01 - 0.01}), "groundhook")
    assert before.series.x[:, :4].size and abs(before.series.x[:, :4]).max() <= 0.5
    return line


@pytest.fixture(params=[True, False], ids=["compiled", "python"])
def loop(request, monkeypatch):
    """Each test once through the compiled kernels and once through the Python loop."""
    if not request.param:
        monkeypatch.setattr(compiled, "_KERNEL", [None])
    elif not compiled.available():
        pytest.skip("Numba or MuJoCo's shared library missing")
    return request.param


def _one_line(text: str) -> str:
    lines = text.strip().splitlines()
    assert len(lines) == 1, text
    return lines[0]


# ------------------------------------------------------------------------- divergence
def test_a_diverging_linear_run_raises_where_it_passes_the_bound(loop):
    # Each loop's own line, checked against its own run (the cache holds the default
    # path's line for the other tests).
    _diverging_line.__wrapped__()


def test_the_study_records_that_run_with_the_same_error():
    r = study.run_one("groundhook", "linear-thesis", "iso:B", 1, 20.0).summary
    assert r["ok"] is False and r["error"] == f"SimulationError: {_diverging_line()}"
    # and a run the study counts as ok is still ok (the same controller, physical coupling)
    assert study.run_one("groundhook", "linear-physical", "iso:B", 1, 20.0).summary["ok"]


def test_the_command_line_exits_3_with_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "x"
    cmd = [sys.executable, "-m", "validation", "simulate", "--out", str(out), "--engine", "linear", "--coupling",
           "thesis", "--controller", "groundhook", "--road", "iso:B", "--seed", "1", "--duration", "20"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stderr
    assert _one_line(proc.stderr) == f"halfcar-mj: simulation stopped: {_diverging_line()}"
    assert proc.stdout == "" and not out.exists()


def _linear(config: RunConfig, controller: str, bound: float, *, compiled_loop: bool):
    p = prepare(config, controller)
    prm = config.vehicle
    sink = MemorySink()
    run_sampled_blocks(p.plant, p._wheel_inputs, p.runtime, n_steps=p.n_steps, dt=config.timing.physics_dt_s,
                       rng=np.random.default_rng(config.seed), noise=config.sensors,
                       force_limit_per_motor=prm.motor_force_max, tire_static=prm.static_axle_load(), sink=sink,
                       compiled_loop=compiled_loop, divergence_bound_m=bound)
    return sink.result()[0]


def _mujoco(config: RunConfig, controller: str, bound: float, *, compiled_loop: bool, rollout: bool = True):
    p = prepare(config, controller)
    return sim.run(p.car, p.runtime, duration_s=config.duration_s, rng=np.random.default_rng(config.seed),
                   compiled_loop=compiled_loop, open_loop_rollout=rollout, divergence_bound_m=bound).series


@pytest.mark.parametrize("engine, controller", [("linear", "lqr-ga"), ("linear", "smc"), ("linear", "skyhook"),
                                                ("mujoco", "lqr-ga"), ("mujoco", "skyhook"), ("mujoco", "passive")])
def test_the_bound_is_exact_and_both_loops_say_the_same(engine, controller):
    """A bound equal to the run's largest tested deflection lets it complete; the next
    float below stops it at the tick of that largest deflection, with one message from
    the compiled and the Python loop (and, for the passive MuJoCo car, the open-loop rollout)."""
    config = RunConfig(road="iso:C", duration_s=12.0, seed=2, engine=engine)  # 12 s: two blocks of ticks
    run = _linear if engine == "linear" else _mujoco
    cols = slice(0, 4) if engine == "linear" else slice(2, 4)  # a wheel off the road is no divergence
    x = run(config, controller, DIVERGENCE_BOUND_M, compiled_loop=True).x[:, cols]
    peak = float(np.max(np.abs(x)))
    assert 0.005 < peak < DIVERGENCE_BOUND_M
    k, i = np.unravel_index(int(np.argmax(np.abs(x))), x.shape)
    assert np.array_equal(run(config, controller, peak, compiled_loop=True).x[:, cols], x)
    below = float(np.nextafter(peak, 0.0))
    # the first tick beyond `below` is the (first) tick of the peak
    k = int(np.argmax(np.any(np.abs(x) > below, axis=1)))
    i = int(np.argmax(np.abs(x[k]) > below))
    state = ("wheel_travel_front", "wheel_travel_rear", "susp_defl_front", "susp_defl_rear")[i + cols.start]
    expected = (f"state diverged at tick {k}, t = {k * 0.01:.4f} s: {state} (x{i + cols.start + 1}) = {x[k, i]:.4g} m, "
                f"beyond the divergence bound {below:.4g} m")
    variants = [dict(compiled_loop=True), dict(compiled_loop=False)]
    if engine == "mujoco" and controller == "passive":
        variants.append(dict(compiled_loop=False, rollout=False))
    for kw in variants:
        with pytest.raises(SimulationError) as err:
            run(config, controller, below, **kw)
        assert _one_line(str(err.value)) == expected, kw


def test_the_continuous_engine_stops_at_the_first_step_beyond_the_bound():
    config = RunConfig(road="iso:C", duration_s=2.0, engine="continuous")
    p = prepare(config, "lqr-ga")
    z0f, z0r = p._wheel_inputs(0, p.n_steps + 1)
    t = np.arange(p.n_steps + 1) * config.timing.physics_dt_s
    kw = dict(tire_static=config.vehicle.static_axle_load(), sample_every=10)
    ok = run_continuous(p.plant, t, z0f, z0r, p.spec.K, **kw)
    assert np.array_equal(simulate(config, "lqr-ga").series.x, ok.x)  # the run API's run, which completes
    with pytest.raises(SimulationError, match=r"^state diverged at step \d+, t = \d+\.\d{4} s: .* beyond the "
                                              r"divergence bound 0\.001 m$"):
        run_continuous(p.plant, t, z0f, z0r, p.spec.K, divergence_bound_m=0.001, **kw)
    with pytest.raises(Exception, match="divergence_bound_m"):
        run_continuous(p.plant, t, z0f, z0r, p.spec.K, divergence_bound_m=float("nan"), **kw)


def test_outside_the_models_validity_but_bounded_a_run_completes_with_a_note():
    # 0.26 m of strut travel on a 0.3 m bump: far beyond the 0.08 m stops, well within the bound
    r = simulate(RunConfig(engine="linear", road="bump:height=0.3,length=0.5,start=3", duration_s=3.0), "passive")
    assert 0.2 < r.metrics.max_susp_defl_front < DIVERGENCE_BOUND_M
    assert any("beyond the 0.08 m bump-stop clearance" in note for note in r.validity)
    # the bound is on the amplitude: a bump that drives the linear car beyond 0.5 m stops it
    with pytest.raises(SimulationError, match=r"^state diverged at tick \d+, t = "):
        simulate(RunConfig(engine="linear", road="bump:height=0.7,length=0.5,start=3", duration_s=3.0), "passive")


# ------------------------------------------------------------------- bad commands
class Returns:
    """Returns 0 N until tick 3, then ``value``."""

    def __init__(self, value):
        self.value = value
        self.k = 0

    def reset(self):
        self.k = 0

    def tick(self, t, y, x_true):
        self.k += 1
        return 0.0 if self.k <= 3 else self.value


BAD = {"None": None, "list": [100.0], "tuple": (100.0,), "str": "100", "array (1,)": np.array([100.0]),
       "array (2,)": np.array([100.0, 0.0]), "complex": 100 + 0j, "bool": True, "numpy bool": np.bool_(True),
       "object": object()}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kind", list(BAD))
def test_a_bad_return_is_one_line_naming_the_controller_the_tick_and_the_value(engine, kind, loop):
    value = BAD[kind]
    # A broken protocol is the user's input (InputError), raised at the tick it appears.
    with pytest.raises(InputError) as err:
        simulate(RunConfig(road="iso:B", duration_s=0.1, engine=engine), Returns(value))
    line = _one_line(str(err.value))
    assert line.startswith(f"controller 'Returns' output at tick 3, t = 0.0300 s: got {value!r}; "
                           "allowed: a real number, the total rear force [N]"), line
    assert line.endswith(f"(got a {type(value).__name__})"), line


@pytest.mark.parametrize("controller", ["mpc-preview", "hinf-switch"])
def test_a_law_of_the_estimate_that_returns_none_is_named_alike_by_both_loops(controller):
    """A subclass whose law of the estimate (``_command``) returns None from its fourth
    call: the compiled loop runs the filter and calls that law back, the Python
    loop calls the whole tick; both stop with the same line naming the controller."""
    config = RunConfig(road="iso:C", duration_s=0.5, seed=5)
    messages = []
    for compiled_loop in (True, False):
        p = prepare(config, controller)
        base = type(p.runtime)._command
        calls = []

        def _command(self, *a, _f=base):
            calls.append(1)
            return None if len(calls) > 3 else _f(self, *a)

        sub = object.__new__(type("Sub", (type(p.runtime),), {"_command": _command}))
        sub.__dict__.update(p.runtime.__dict__)
        with pytest.raises(InputError) as err:
            sim.run(p.car, sub, duration_s=0.5, rng=np.random.default_rng(0), compiled_loop=compiled_loop)
        messages.append(_one_line(str(err.value)))
    assert messages[0] == messages[1]
    assert messages[0].startswith(f"controller {controller!r} output at tick 3, t = 0.0300 s: got None"), messages


@pytest.mark.parametrize("engine", ENGINES)
def test_real_numbers_of_every_kind_are_taken_as_float_takes_them(engine, loop):
    config = RunConfig(road="iso:B", duration_s=0.5, engine=engine)
    ref = simulate(config, Returns(100.0)).metrics
    assert ref.rms_force > 0
    for value in (100, np.float32(100.0), np.int64(100), np.float64(100.0), np.array(100.0), np.array(100, np.int32)):
        assert simulate(config, Returns(value)).metrics == ref, repr(value)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_nan_command_keeps_its_message(engine, loop):
    with pytest.raises(SimulationError) as err:
        simulate(RunConfig(road="iso:B", duration_s=0.1, engine=engine), Returns(float("nan")))
    assert _one_line(str(err.value)) == "controller returned nan at tick 3, t = 0.0300 s"


def test_the_command_line_says_it_in_one_line_and_exits_2(tmp_path):
    """A user's controller class through the command line (``--controller FILE.py:Class``),
    in a process of its own."""
    out = tmp_path / "run"
    user = tmp_path / "bad_controller.py"
    user.write_text(textwrap.dedent("""
        class Bad:
            name = "bad"

            def tick(self, t, y, x_true):
                return None
    """))
    for engine in ENGINES:
        proc = subprocess.run([sys.executable, "-m", "validation", "simulate", "--out", str(out), "--engine", engine,
                               "--controller", f"{user}:Bad", "--road", "iso:B", "--duration", "0.5"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr
        assert _one_line(proc.stderr).startswith(
            "halfcar-mj: error: controller 'bad' output at tick 0, t = 0.0000 s: got None; "
            "allowed: a real number"), proc.stderr
        assert not out.exists()
