"""The compiled closed loop (halfcar_mj.compiled) against the Python loop it replaces.

Same runs through both loops (``sim.run(..., compiled_loop=False)`` forces the Python
one): every logged column, the readings, the estimates and the controller's state
after the run agree to 1e-12 of each column's scale (bit for bit where Numba's BLAS and
NumPy's round the filter's products alike, as on the machines measured: the project's
recorded runs are unchanged). Failures stop both loops with the same message.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from halfcar_mj import compiled, laws, sim
from halfcar_mj.errors import SimulationError
from halfcar_mj.sensors import RIDE_HEIGHT
from halfcar_mj.params import ELEMENTS, named
from linear_design.controllers import StateFeedback
from linear_design.kalman import KalmanEstimator
from validation.experiment import RunConfig, prepare, simulate
from validation.experiment import road_profile as experiment_road

pytestmark = pytest.mark.skipif(not compiled.available(), reason="Numba or MuJoCo's shared library missing")


def _run(config: RunConfig, controller: str, *, compiled_loop: bool, runtime=None):
    p = prepare(config, controller)
    rt = p.runtime if runtime is None else runtime
    res = sim.run(p.car, rt, duration_s=config.duration_s, coupling=config.coupling,
                  rng=np.random.default_rng(config.seed), noise=config.sensors, compiled_loop=compiled_loop)
    return res, rt


def _close(a: np.ndarray, b: np.ndarray, what: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    scale = max(float(np.max(np.abs(a))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= 1e-12 * scale, what


def _same_run(ra, rb) -> None:
    sa, sb = ra.series, rb.series
    for name in ("t", "z0f", "z0r", "x", "sma", "u_cmd", "u", "tire_force_front", "tire_force_rear"):
        _close(getattr(sa, name), getattr(sb, name), name)
    for name in sa.extra:
        _close(sa.extra[name], sb.extra[name], name)
    _close(ra.y_meas, rb.y_meas, "y_meas")
    assert ra.steps == rb.steps


_PHYSICAL_ONLY_SENSORS = dataclasses.replace(named("realistic"), **{f: 0.0 for f in ELEMENTS["sensors"]})

CASES = {
    # 12 s: two blocks of ticks (the noise, the road feed and the gains cross a block)
    "lqr-ga, contact tire, 12 s": (RunConfig(road="iso:C", duration_s=12.0, seed=3), "lqr-ga"),
    "thesis coupling": (RunConfig(road="iso:B", duration_s=4.0, coupling="thesis"), "thesis-lqr-ga"),
    "true states (oracle)": (RunConfig(road="bump:height=0.05,length=0.5", speed_kmh=60, duration_s=3.0),
                             "oracle:lqr-ga"),
    "linear tire, H-infinity gain": (RunConfig(road="iso:D", duration_s=4.0, tire="linear", seed=5), "hinf-k2"),
    # the realistic car's motor lag and force-velocity envelope (its ctrl takes the pair's command)
    "realistic actuator, ideal sensors": (RunConfig(params=_PHYSICAL_ONLY_SENSORS, road="iso:B", duration_s=4.0),
                                          "lqr-ga"),
    "matched filter": (RunConfig(road="iso:C", duration_s=4.0, seed=2), "matched:lqr-gd"),
    # the sliding-mode law (boundary layer), with its filter, true states, and on the realistic car
    "sliding mode": (RunConfig(road="iso:B", duration_s=12.0, seed=3), "smc"),
    "sliding mode, true states": (RunConfig(road="iso:C", duration_s=3.0), "oracle:smc"),
    "sliding mode, realistic car": (RunConfig(params="realistic", road="iso:B", duration_s=3.0), "smc"),
    "sliding mode, thesis coupling": (RunConfig(road="iso:B", duration_s=3.0, coupling="thesis"), "smc"),
    # the imperfect sensor chain: biases and their walk, 40 Hz filter, 1 ms latency, quantisation
    "realistic car, 12 s": (RunConfig(params="realistic", road="iso:B", duration_s=12.0, seed=1), "lqr-ga"),
    "realistic car, passive": (RunConfig(params="realistic", road="iso:C", duration_s=3.0), "passive"),
    "thesis coupling, passive": (RunConfig(road="iso:B", duration_s=3.0, coupling="thesis"), "passive"),
    # a latency longer than a controller period (15 steps > 10 per tick), no filter
    "long latency": (RunConfig(params=dataclasses.replace(named("thesis_code"), sensor_latency=0.015),
                               road="iso:C", duration_s=3.0), "hinf-k1"),
    # filter and bias walk without latency or quantisation
    "filter and walk": (RunConfig(params=dataclasses.replace(named("thesis_code"), sensor_filter_cutoff=23.0,
                                                             sensor_acc_bias_walk=0.01, sensor_gyro_bias=0.01),
                                  road="iso:C", duration_s=3.0, seed=6), "lqr-gd"),
    # controllers the kernel calls back in Python: gain switching (its spectrum and
    # dwell), MPC (its QP solve) and a learned policy with their filter in the kernel (their law
    # of the estimate in Python), skyhook and groundhook (their own tick)
    "gain switching, 12 s": (RunConfig(road="iso:C", duration_s=12.0, seed=3), "hinf-switch"),
    "printed switching, thesis coupling": (RunConfig(road="iso:B", duration_s=4.0, coupling="thesis"),
                                           "thesis-hinf-switch"),
    "MPC with preview": (RunConfig(road="iso:C", duration_s=2.0, seed=2), "mpc-preview"),
    "learned policy, realistic car": (RunConfig(params="realistic", road="iso:B", duration_s=3.0), "rl"),
    "MPC, true states": (RunConfig(road="bump:height=0.05,length=0.5", speed_kmh=60, duration_s=2.0),
                         "oracle:mpc-preview"),
    "gain switching, realistic car, true states": (RunConfig(params="realistic", road="iso:D", duration_s=3.0),
                                                   "oracle:hinf-switch"),
    "MPC, realistic car": (RunConfig(params="realistic", road="iso:C", duration_s=2.0, seed=4), "mpc-preview"),
    "skyhook": (RunConfig(road="bump:height=0.05,length=0.5", speed_kmh=60, duration_s=2.0), "skyhook"),
    "groundhook, realistic car": (RunConfig(params="realistic", road="iso:C", duration_s=2.0), "groundhook"),
    # the ride-height preset's six readings (front hub accelerometer, x3, x4): a fixed
    # gain, gain switching and MPC with their six-channel filter, and true states
    "ride height, lqr-gd, 12 s": (RunConfig(road="iso:C", duration_s=12.0, seed=2, sensors=RIDE_HEIGHT), "lqr-gd"),
    "ride height, gain switching": (RunConfig(road="iso:D", duration_s=3.0, sensors=RIDE_HEIGHT), "hinf-switch"),
    "ride height, MPC, thesis coupling": (RunConfig(road="iso:C", duration_s=2.0, sensors=RIDE_HEIGHT,
                                                    coupling="thesis"), "mpc-preview"),
    "ride height, skyhook": (RunConfig(road="iso:C", duration_s=2.0, sensors=RIDE_HEIGHT), "skyhook"),
    # the bias alone (no step samples needed) and quantisation
    "bias and quantisation": (RunConfig(params=dataclasses.replace(named("thesis_code"), sensor_acc_bias=0.02,
                                                                   sensor_acc_lsb=0.01, sensor_gyro_lsb=1e-4),
                                        road="iso:C", duration_s=3.0, seed=7), "lqr-ga"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_loop_equals_the_python_loop(case):
    config, controller = CASES[case]
    (ra, ca), (rb, cb) = (_run(config, controller, compiled_loop=c) for c in (False, True))
    _same_run(ra, rb)
    same_controller(ca, cb, ra.series.x.shape[0])


def same_controller(ca, cb, n: int) -> None:
    """The controller is left as the Python loop leaves it: its logs, estimate, force, events."""
    if not ca.active:
        return
    if getattr(ca, "x_hat_log", None) is not None:
        assert len(ca.x_hat_log) == len(cb.x_hat_log) == n
        _close(np.array(ca.x_hat_log), np.array(cb.x_hat_log), "x_hat_log")
    if hasattr(ca, "_u_applied"):
        assert ca._u_applied == pytest.approx(cb._u_applied, rel=1e-12, abs=1e-9)
    if hasattr(ca, "observer"):  # a policy remembers the applied force in its observer
        assert ca.observer.u_applied == pytest.approx(cb.observer.u_applied, rel=1e-12, abs=1e-9)
    if hasattr(ca, "s_log"):
        assert len(ca.s_log) == len(cb.s_log) == len(ca.x_hat_log)
        _close(np.array(ca.s_log), np.array(cb.s_log), "s_log")
    for name in ("gain_log", "events"):  # gain switching's, MPC's, the policy's
        if hasattr(ca, name):
            assert getattr(ca, name) == getattr(cb, name), name
    if hasattr(ca, "dominant_log"):
        np.testing.assert_array_equal(ca.dominant_log, cb.dominant_log)
        # gain switching's analyser and decision state, as the Python ticks leave them
        sa, sb = ca._spec, cb._spec
        assert sa.n_samples == sb.n_samples and sa.dominant_hz == sb.dominant_hz
        np.testing.assert_array_equal(sa._buf, sb._buf)
        np.testing.assert_array_equal(sa.magnitude, sb.magnitude)
        assert (ca._which, ca._t_switch, ca.active_gain, ca._t_prev) == (cb._which, cb._t_switch, cb.active_gain,
                                                                         cb._t_prev)
    if hasattr(ca, "solve_s"):
        assert len(ca.solve_s) == len(cb.solve_s) == n
        # the MPC's front road history and last x1, as the Python ticks leave them
        np.testing.assert_array_equal(ca._front, cb._front)
        assert ca._x1_prev == cb._x1_prev
    if getattr(ca, "estimator", None) is not None:
        assert ca.estimator.k == cb.estimator.k
        _close(ca.estimator.x_hat, cb.estimator.x_hat, "x_hat")
        assert cb.estimator.x_hat.flags.writeable == ca.estimator.x_hat.flags.writeable
        if getattr(cb.estimator, "backend", None) == "numpy":  # the estimator's own array: read-only
            assert not cb.estimator.x_hat.flags.writeable


def test_the_compiled_loop_runs_where_it_applies_and_only_there(monkeypatch):
    calls = []
    kernel = sim.car_kernel()
    real = kernel.block

    def counting(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(kernel, "block", counting)
    _run(RunConfig(road="iso:B", duration_s=0.5), "lqr-ga", compiled_loop=True)
    assert calls, "a Kalman LQR run takes the compiled loop"
    calls.clear()
    _run(RunConfig(road="iso:B", duration_s=0.5, params="realistic"), "lqr-ga", compiled_loop=True)
    assert calls, "so does one through the sensor chain"
    calls.clear()
    _run(RunConfig(road="iso:B", duration_s=0.5), "hinf-switch", compiled_loop=True)
    assert calls, "and one whose tick is Python's (gain switching)"
    calls.clear()
    _run(RunConfig(road="iso:B", duration_s=0.5, tire="linear", sensors=RIDE_HEIGHT), "lqr-gd", compiled_loop=True)
    assert calls, "and one with the ride-height preset's six readings"
    calls.clear()
    _run(RunConfig(road="iso:B", duration_s=0.5), "passive", compiled_loop=True)
    assert not calls, "a passive car's open loop is mujoco.rollout's"
    # a filterpy filter has no compiled law: its tick is called from the kernel
    p = prepare(RunConfig(road="iso:B", duration_s=0.5), "lqr-ga")
    est = KalmanEstimator(p.runtime.estimator.design, backend="filterpy")
    fb_ctrl = StateFeedback(K=p.runtime.K, estimator=est, force_limit_per_motor=2150.0)
    assert fb_ctrl.compiled_law() is None
    _run(RunConfig(road="iso:B", duration_s=0.5), "lqr-ga", compiled_loop=True, runtime=fb_ctrl)
    assert calls
    assert not compiled._TICKS, "a run's Python tick is forgotten when the run ends"


def test_without_numba_runs_take_the_python_loop_with_the_same_numbers(monkeypatch):
    config = RunConfig(road="iso:C", duration_s=2.0, seed=4)
    ref, _ = _run(config, "lqr-ga", compiled_loop=True)
    monkeypatch.setattr(compiled, "_KERNEL", [None])
    assert not compiled.available()
    res, _ = _run(config, "lqr-ga", compiled_loop=True)
    _same_run(ref, res)


@pytest.mark.parametrize("gear", [1e9, 1e13])
def test_a_failure_stops_both_loops_with_the_same_message(gear):
    """Motors geared up until MuJoCo's accelerations blow up (a warning, or a non-finite
    state): the same step, time and message from both loops."""
    config = RunConfig(road="iso:C", duration_s=3.0)
    messages = []
    for c in (False, True):
        p = prepare(config, "lqr-ga")
        m, ix = p.car.model, p.car.index
        m.actuator_gear[ix.act_l, 0] = m.actuator_gear[ix.act_r, 0] = gear
        with pytest.raises(SimulationError) as err:
            sim.run(p.car, p.runtime, duration_s=config.duration_s, rng=np.random.default_rng(0), compiled_loop=c)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "at step" in messages[0] or "at tick" in messages[0], messages[0]


def test_an_error_in_a_python_tick_leaves_the_kernel_as_it_leaves_the_python_loop():
    """Gain switching counts samples at its analyser's rate: ticked every 20 ms it stops at
    its second tick with its own one-line error, from either loop; the tick is forgotten."""
    from halfcar_mj.errors import InputError

    messages = []
    for c in (False, True):
        p = prepare(RunConfig(road="iso:B", duration_s=1.0), "hinf-switch")
        with pytest.raises(InputError) as err:
            sim.run(p.car, p.runtime, duration_s=1.0, rng=np.random.default_rng(0), control_dt=0.02, compiled_loop=c)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "control_dt" in messages[0]
    assert not compiled._TICKS


@pytest.mark.parametrize("kind", ["tick", "command"])
def test_a_python_law_called_back_from_the_kernel_gets_fresh_arrays_and_its_exceptions_propagate(kind):
    """The kernel calls a Python law through a C callback, which cannot raise: what the
    law raises (any exception, KeyboardInterrupt too) is kept and raised again, as it
    was, when the kernel stops at that tick; the law is handed fresh arrays of the
    reading and the state (a tick) or the estimate (a law of the estimate)."""
    config = RunConfig(road="iso:C", duration_s=1.0)
    p = prepare(config, "lqg")
    rt = p.runtime
    law = rt.compiled_law()
    K = np.array(law.K)
    seen: list[tuple[float, np.ndarray, np.ndarray]] = []
    raising = {}  # the exception to raise, by the call that raises it

    def python_law(t, y, x):
        seen.append((t, y, x))
        if len(seen) in raising:
            raise raising[len(seen)]
        return -float(K.dot(x))

    fb = (laws.FeedbackLaw.python(python_law) if kind == "tick"
          else dataclasses.replace(law, command=python_law))
    rt.compiled_law = lambda: fb
    for expected, message in ((KeyboardInterrupt, "tick 6"), (ZeroDivisionError, "tick 8")):
        seen.clear()
        raising.clear()
        raising[int(message[5:]) + 1] = expected(message)
        raised = None
        try:  # not pytest.raises: it lets a KeyboardInterrupt through to the session
            sim.run(p.car, rt, duration_s=1.0, rng=np.random.default_rng(0), compiled_loop=True)
        except BaseException as exc:  # noqa: BLE001 - what the run raised, whatever it is
            raised = exc
        assert type(raised) is expected and str(raised) == message, repr(raised)
        assert not compiled._TICKS and not compiled._RAISED
    # a run without raising: the law saw the readings and the true state or the kernel's
    # estimates, each in an array of its own
    seen.clear()
    raising.clear()
    res = sim.run(p.car, rt, duration_s=1.0, rng=np.random.default_rng(0), compiled_loop=True)
    assert len(seen) == 101 and [t for t, _, _ in seen] == [k * 0.01 for k in range(101)]
    np.testing.assert_array_equal(np.array([y for _, y, _ in seen]), res.y_meas)
    xs = np.array([x for _, _, x in seen])
    if kind == "command":
        np.testing.assert_array_equal(xs, np.array(rt.x_hat_log))
    else:
        _close(xs, res.series.x, "true state")
    assert len({id(a) for _, y, x in seen for a in (y, x)}) == 2 * len(seen)
    assert all(y.shape == (3,) and x.shape == (8,) and y.flags.owndata and x.flags.owndata for _, y, x in seen)


def test_a_kernel_that_cannot_load_says_so_once_and_runs_take_the_python_loop(monkeypatch):
    import sys

    monkeypatch.setattr(compiled, "_KERNEL", [])
    monkeypatch.setattr(sim, "_CAR_KERNEL", [])
    monkeypatch.setitem(sys.modules, "halfcar_mj.tick_kernel", None)  # its import fails
    with pytest.warns(RuntimeWarning, match="compiled loop is unavailable"):
        assert not compiled.available()
    assert not compiled.available()  # decided once
    config = RunConfig(road="iso:C", duration_s=1.0)
    res, _ = _run(config, "lqr-ga", compiled_loop=True)
    assert res.steps == 1000


@pytest.mark.parametrize("controller", ["lqr-ga", "mpc-preview"])  # the loop's kernel; the MPC's QP vectors too
def test_a_missing_numba_is_one_warning_line_and_the_same_numbers(tmp_path, controller):
    # A process where `import numba` fails: the command line says so in one note line,
    # exits 0, and the run's numbers are the compiled loop's (this process's).
    (tmp_path / "sitecustomize.py").write_text("import sys\nsys.modules['numba'] = None  # import numba fails\n")
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(Path(__file__).resolve().parents[1])])}
    r = subprocess.run([sys.executable, "-m", "validation.cli", "simulate", "--out", str(out), "--controller", controller,
                        "--road", "iso:C", "--duration", "1"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "compiled loop is unavailable (Numba cannot be imported" in lines[0], r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert compiled.available()
    assert summary["rms_sma"] == simulate(RunConfig(road="iso:C", duration_s=1.0), controller).metrics.rms_sma


@pytest.mark.parametrize("params, control_dt, integrator", [
    ("realistic", 0.001, None),  # one physics step a tick: no steps between ticks
    ("realistic", 0.02, None),  # 20 steps a tick, a latency inside it
    ("thesis_code", 0.01, "RK4"),  # mj_step redoes the forward pass
    ("thesis_code", 0.01, "Euler"),
])
def test_other_periods_and_integrators_equal_the_python_loop(params, control_dt, integrator):
    from halfcar_mj import model

    config = RunConfig(params=params, road="iso:C", duration_s=1.5, seed=2)
    p = prepare(config, "lqr-ga")
    car = p.car
    if integrator is not None:
        x, h = experiment_road(config)
        car = model.build(config.vehicle, x, h, speed_mps=config.speed_mps, active=True,
                          options=model.ModelOptions(tire="contact", integrator=integrator))
    ra, rb = (sim.run(car, p.runtime, duration_s=1.5, rng=np.random.default_rng(2), control_dt=control_dt,
                      compiled_loop=c) for c in (False, True))
    _same_run(ra, rb)


def test_gain_switching_with_its_own_settings_equals_the_python_loop():
    """The kernel's gain switching (:class:`halfcar_mj.laws.SwitchingLaw`) with other
    settings than the study's: a shorter window, another hop, hysteresis and a dwell
    that holds back switches (made later, at ticks that complete no window), over two
    blocks of ticks; and at another tick rate than its analyser's the kernel leaves the
    law to Python, whose check stops both loops alike."""
    from linear_design.switching import GainSwitching, StftConfig

    config = RunConfig(road="iso:D", duration_s=12.0, seed=4)
    base = prepare(config, "hinf-switch").runtime

    def make():
        return GainSwitching(base.K1, base.K2, KalmanEstimator(base.estimator.design), force_limit_per_motor=2150.0,
                             threshold_hz=4.0, hysteresis_hz=1.0, dwell_s=0.37,
                             stft=StftConfig(window_len=50, hop=7, nfft=128, f_max_hz=30.0))

    (ra, ca), (rb, cb) = (_run(config, "hinf-switch", compiled_loop=c, runtime=make()) for c in (False, True))
    law = compiled.LawState(make().compiled_law(), period_s=0.01)
    try:
        assert law.kind == "switching"  # run in the kernel
    finally:
        law.release()
    _same_run(ra, rb)
    same_controller(ca, cb, ra.series.x.shape[0])
    ticks = [round(e["t"] / 0.01) for e in cb.events]
    assert len(ticks) >= 4, cb.events
    assert any((k + 1 - 50) % 7 for k in ticks), ticks  # a switch the dwell held back
    assert any(k >= 1000 for k in ticks), ticks  # in the second block


def test_sliding_mode_without_a_boundary_layer_equals_the_python_loop():
    """ψ = sign(S): the chattering law (the committed design has a boundary layer)."""
    import dataclasses as dc

    config = RunConfig(road="iso:B", duration_s=2.0, seed=1)
    p = prepare(config, "smc")
    assert p.runtime.boundary_layer is not None
    runtime = dc.replace(p.runtime, boundary_layer=None)
    (ra, ca), (rb, cb) = (_run(config, "smc", compiled_loop=c, runtime=runtime) for c in (False, True))
    _same_run(ra, rb)
    assert np.array_equal(np.array(ca.s_log), np.array(cb.s_log))


@pytest.mark.parametrize("controller", ["hinf-switch", "thesis-hinf-switch", "mpc-preview", "rl", "oracle:mpc-preview"])
def test_a_python_law_of_the_estimate_has_its_filter_run_in_the_kernel(controller):
    """Gain switching, MPC and the policy describe their filter (``FeedbackLaw.command``):
    the kernel runs it and calls only their law; with a filterpy filter, or as a subclass
    with a tick of its own, they keep their tick (the kernel calls it whole)."""
    rt = prepare(RunConfig(road="iso:B", duration_s=0.5), controller).runtime
    fb = rt.compiled_law()
    assert fb is not None and fb.command is not None and fb.tick is None
    assert (fb.filter is None) == controller.startswith("oracle:")
    law = compiled.LawState(fb, period_s=0.01)
    try:
        # gain switching and the MPC: their own kinds, the spectrum or the solve called
        # back; the tanh policy its own kind too, nothing called back
        assert law.kind == ("switching" if "switch" in controller else "preview_qp" if "mpc" in controller
                            else "policy")
        assert law.has_filter == (fb.filter is not None)
    finally:
        law.release()
    assert not compiled._TICKS
    # a subclass with a tick of its own (the same state, another class)
    Sub = type("Sub", (type(rt),), {"tick": lambda self, t, y, x: type(rt).tick(self, t, y, x)})
    sub = object.__new__(Sub)
    sub.__dict__.update(rt.__dict__)
    assert sub.compiled_law() is None
    est = getattr(rt, "estimator", None)
    if est is not None:
        rt.estimator = KalmanEstimator(est.design, backend="filterpy")
        if hasattr(rt, "observer"):
            rt.observer.estimator = rt.estimator
        assert rt.compiled_law() is None


@pytest.mark.parametrize("controller", ["lqr-ga", "hinf-switch", "mpc-preview", "rl", "smc"])
def test_a_controller_designed_for_another_motor_limit_runs_its_own_tick(controller):
    """A sweep's perturbed car under the nominal design: the motors clip at 1000 N, the
    controller's filter assumes 2150 N. The kernel's filter would be fed the run's
    clipped force, so the run takes the controller's own tick (its filter fed what its
    own limit gives), and equals the Python loop."""
    car = dataclasses.replace(named("thesis_code"), motor_force_max=1000.0)
    config = RunConfig(params=car, design_params="thesis_code", road="iso:D", duration_s=2.0, seed=1)
    p = prepare(config, controller)
    assert p.runtime.force_limit_per_motor == 2150.0
    fast, fb = compiled.plan(p.runtime, sim.NoiseStream(np.random.default_rng(0), config.sensors), 1000.0)
    assert fb.tick is not None, "its own tick"
    _, fb_same = compiled.plan(p.runtime, sim.NoiseStream(np.random.default_rng(0), config.sensors), 2150.0)
    assert fb_same.tick is None, "with the limit it assumes, the kernel's law"
    (ra, ca), (rb, cb) = (_run(config, controller, compiled_loop=c) for c in (False, True))
    _same_run(ra, rb)
    same_controller(ca, cb, ra.series.x.shape[0])
    assert np.max(np.abs(ra.series.u)) <= 2 * 1000.0 + 1e-9


def test_a_subclass_that_estimates_otherwise_keeps_its_own_tick():
    """The kernel runs the mixin's filter: a subclass with its own ``_estimate`` (or
    applied force) is called whole, for state feedback, gain switching and MPC alike."""
    for name in ("lqr-ga", "hinf-switch", "mpc-preview"):
        rt = prepare(RunConfig(road="iso:B", duration_s=0.5), name).runtime
        assert rt.compiled_law() is not None
        for method in ("_estimate", "applied"):
            base = getattr(type(rt), method)
            Sub = type("Sub", (type(rt),), {method: lambda self, *a, _f=base: _f(self, *a)})
            sub = object.__new__(Sub)
            sub.__dict__.update(rt.__dict__)
            assert sub.compiled_law() is None, (name, method)


@pytest.mark.parametrize("controller, method", [("hinf-switch", "_decide"), ("hinf-switch", "_command"),
                                                ("mpc-preview", "_solve"), ("mpc-preview", "_command")])
def test_a_subclass_with_its_own_law_keeps_its_law_in_python(controller, method):
    """Gain switching and MPC run their law in the kernel only as the
    classes define it: a subclass that decides, commands or solves otherwise
    has its filter in the kernel and its whole law called back, with the
    Python loop's numbers."""
    config = RunConfig(road="iso:C", duration_s=2.0, seed=5)

    def subclassed():
        rt = prepare(config, controller).runtime
        base = getattr(type(rt), method)
        Sub = type("Sub", (type(rt),), {method: lambda self, *a, _f=base: _f(self, *a)})
        sub = object.__new__(Sub)
        sub.__dict__.update(rt.__dict__)
        return sub

    fb = subclassed().compiled_law()
    assert fb is not None and fb.command is not None and fb.switching is None and fb.preview_qp is None
    law = compiled.LawState(fb, period_s=0.01)
    try:
        assert law.kind == "python" and law.rec["of_estimate"] == 1
    finally:
        law.release()
    (ra, ca), (rb, cb) = (_run(config, controller, compiled_loop=c, runtime=subclassed()) for c in (False, True))
    _same_run(ra, rb)
    same_controller(ca, cb, ra.series.x.shape[0])


def test_a_tanh_policy_of_the_estimate_runs_in_the_kernel_bit_for_bit():
    """The learned policy (a tanh network of the Kalman estimate) is evaluated in the
    kernel (its ``policy`` kind), on the MuJoCo car and the linear engine, with the layer function
    the controller's own tick calls (``laws.mlp_layer``): its runs equal the Python
    loop's bit for bit."""
    config = RunConfig(road="iso:C", duration_s=3.0, seed=2)
    law = compiled.LawState(prepare(config, "rl").runtime.compiled_law(), period_s=config.control_dt_s)
    assert law.kind == "policy"
    (ra, ca), (rb, cb) = (_run(config, "rl", compiled_loop=c) for c in (False, True))
    for name in ("x", "sma", "u_cmd", "u"):
        np.testing.assert_array_equal(getattr(ra.series, name), getattr(rb.series, name), name)
    np.testing.assert_array_equal(np.array(ca.x_hat_log), np.array(cb.x_hat_log))
    assert ca.observer.u_applied == cb.observer.u_applied
    linear = dataclasses.replace(config, engine="linear")
    a, b = (prepare(linear, "rl") for _ in range(2))
    a.runtime.compiled_law = lambda: None  # the linear engine's Python loop
    np.testing.assert_array_equal(a.run().series.u_cmd, b.run().series.u_cmd)


def test_a_policy_the_kernel_does_not_evaluate_stays_in_python():
    """A tanh network of the estimate is the kernel's; one of another shape (two outputs)
    keeps the law in Python (a law of the estimate), and so does a ReLU network."""
    config = RunConfig(road="iso:C", duration_s=1.0, seed=2)
    fb = prepare(config, "rl").runtime.compiled_law()
    assert compiled.LawState(fb, period_s=0.01).kind == "policy"
    wide = dataclasses.replace(fb.policy, weights=(*fb.policy.weights[:-1], np.vstack([fb.policy.weights[-1]] * 2)),
                               biases=(*fb.policy.biases[:-1], np.concatenate([fb.policy.biases[-1]] * 2)))
    assert compiled.LawState(dataclasses.replace(fb, policy=wide), period_s=0.01).kind == "python"
    ctl = prepare(config, "rl").runtime
    ctl.mlp = dataclasses.replace(ctl.mlp, activation="relu")
    assert ctl.compiled_law().policy is None


def test_a_compile_is_announced_by_one_line_and_a_loaded_kernel_by_none(monkeypatch, capsys):
    """Numba compiling inside the context prints one line to stderr (a pipe too: it is what
    pytest captures), once a process for each ``what``; a function already compiled, or
    code that compiles nothing, prints none."""
    import numba

    from halfcar_mj import jit

    monkeypatch.setattr(jit.announce_compiling, "_said", set())
    assert jit.available()

    @numba.njit(cache=False)
    def twice(x):
        return 2.0 * x

    line = "halfcar_mj: compiling the closed loop for this machine (once; cached for later runs) ..."
    with jit.announce_compiling("the closed loop"):
        assert twice(1.5) == 3.0  # a compile, with the callees' own compiles: one line
    assert capsys.readouterr().err.splitlines() == [line]
    with jit.announce_compiling("the linear engine's closed loop"):
        twice(2.0)  # compiled already: nothing
    assert capsys.readouterr().err == ""
    with jit.announce_compiling("the closed loop"):
        assert twice(np.int64(2)) == 4.0  # a new signature, a compile, but this what has been said
    assert capsys.readouterr().err == ""
    twice(np.float32(1.0))  # outside the context: nothing
    assert capsys.readouterr().err == ""

    # jit.first_call: the context for a dispatcher this process has not run, else none
    @numba.njit(cache=False)
    def thrice(x):
        return 3.0 * x

    assert isinstance(jit.first_call("the stepped loop", thrice), jit.announce_compiling)
    thrice(1.0)
    assert not isinstance(jit.first_call("the stepped loop", thrice), jit.announce_compiling)

    # a stderr that cannot be written (a closed pipe) does not fail the compile it announces
    class Broken:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    @numba.njit(cache=False)
    def half(x):
        return 0.5 * x

    monkeypatch.setattr(sys, "stderr", Broken())
    with jit.announce_compiling("the batched loop"):
        assert half(3.0) == 1.5


def test_a_process_without_numba_loaded_runs_the_same_steps_as_python_with_the_same_bits():
    """``jit.fast``: where Numba is not loaded, the exact steps (the state map, the sensor
    chain, the Kalman update) run as the Python they are, with the compiled loop's bits: a
    Python-loop run of the realistic car (its sensor chain, its filter) in a process that
    never imports Numba equals the compiled loop's run here."""
    import hashlib

    from cli_helpers import fresh_python

    code = ("import hashlib, sys, numpy as np\n"
            "from halfcar_mj import sim\n"
            "from validation.experiment import RunConfig, prepare\n"
            "p = prepare(RunConfig(road='iso:B', duration_s=1.0, params='realistic'), 'lqg')\n"
            "r = sim.run(p.car, p.runtime, duration_s=1.0, rng=np.random.default_rng(3), compiled_loop=False)\n"
            "print('numba' in sys.modules, hashlib.sha256(r.series.x.tobytes() + r.y_meas.tobytes()).hexdigest())\n")
    (line,) = fresh_python(code)
    p = prepare(RunConfig(road="iso:B", duration_s=1.0, params="realistic"), "lqg")
    r = sim.run(p.car, p.runtime, duration_s=1.0, rng=np.random.default_rng(3), compiled_loop=True)
    assert line.split() == ["False", hashlib.sha256(r.series.x.tobytes() + r.y_meas.tobytes()).hexdigest()]
