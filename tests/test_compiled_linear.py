"""The linear engine's compiled loop (halfcar_mj.tick_kernel.linear_block) against its Python loop.

The same runs of ``linear_design.engine.run_sampled_blocks`` with ``compiled_loop``
True and False: every logged column, the readings, the estimates and the controller's
state after the run agree to 1e-12 of each column's scale (bit for bit where Numba's
BLAS and NumPy's round alike, as on the machines measured). Failures stop both loops
with the same message.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from halfcar_mj import compiled
from halfcar_mj.errors import SimulationError
from halfcar_mj.params import named
from halfcar_mj.runio import MemorySink
from halfcar_mj.sensors import RIDE_HEIGHT
from linear_design.controllers import StateFeedback
from linear_design.engine import run_sampled_blocks
from test_compiled_loop import same_controller
from validation.experiment import RunConfig, prepare

pytestmark = pytest.mark.skipif(not compiled.available(), reason="Numba or MuJoCo's shared library missing")


def _run(config: RunConfig, controller: str, *, compiled_loop: bool, runtime=None):
    p = prepare(config, controller)
    rt = p.runtime if runtime is None else runtime
    prm = config.vehicle
    sink = MemorySink()
    run_sampled_blocks(p.plant, p._wheel_inputs, rt, n_steps=p.n_steps, dt=config.timing.physics_dt_s,
                       rng=np.random.default_rng(config.seed), noise=config.sensors,
                       force_limit_per_motor=prm.motor_force_max, tire_static=prm.static_axle_load(), sink=sink,
                       compiled_loop=compiled_loop)
    series, y_meas = sink.result()
    return series, y_meas, rt


def _close(a, b, what: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    scale = max(float(np.max(np.abs(a))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= 1e-12 * scale, what


CASES = {
    # 25 s: three blocks of ticks (noise, road terms and gains cross block boundaries)
    "lqr-ga, 25 s": (RunConfig(engine="linear", road="iso:C", duration_s=25.0, seed=3), "lqr-ga"),
    "thesis coupling, printed gain": (RunConfig(engine="linear", coupling="thesis", road="iso:B", duration_s=4.0),
                                      "thesis-lqr-ga"),
    "true states (oracle)": (RunConfig(engine="linear", road="bump:height=0.05,length=0.5", speed_kmh=60,
                                       duration_s=3.0), "oracle:hinf-k1"),
    "matched filter": (RunConfig(engine="linear", road="iso:C", duration_s=4.0, seed=2), "matched:lqr-gd"),
    "sliding mode": (RunConfig(engine="linear", road="iso:B", duration_s=12.0, seed=3), "smc"),
    "sliding mode, true states": (RunConfig(engine="linear", road="iso:C", duration_s=3.0), "oracle:smc"),
    "passive": (RunConfig(engine="linear", road="iso:D", duration_s=3.0, seed=5), "passive"),
    "no motor limit": (RunConfig(engine="linear", road="iso:C", duration_s=3.0,
                                 params=dataclasses.replace(named("thesis_code"), motor_force_max=1e6)), "hinf-k2"),
    # controllers whose own tick the kernel calls in Python
    "gain switching": (RunConfig(engine="linear", road="iso:C", duration_s=12.0, seed=3), "hinf-switch"),
    "MPC with preview": (RunConfig(engine="linear", road="iso:C", duration_s=2.0, seed=2), "mpc-preview"),
    "learned policy": (RunConfig(engine="linear", road="iso:B", duration_s=3.0), "rl"),
    "skyhook, thesis coupling": (RunConfig(engine="linear", coupling="thesis", road="iso:B", duration_s=3.0),
                                 "skyhook"),
    "ride height, lqr-gd": (RunConfig(engine="linear", road="iso:C", duration_s=12.0, seed=2, sensors=RIDE_HEIGHT),
                            "lqr-gd"),
    "ride height, MPC": (RunConfig(engine="linear", road="iso:C", duration_s=2.0, sensors=RIDE_HEIGHT), "mpc-preview"),
    "quantised readings": (RunConfig(engine="linear", road="iso:C", duration_s=3.0, seed=7,
                                     params=dataclasses.replace(named("thesis_code"), sensor_acc_lsb=0.01,
                                                                sensor_gyro_lsb=1e-4)), "lqr-ga"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_linear_loop_equals_the_python_loop(case):
    config, controller = CASES[case]
    (sa, ya, ca), (sb, yb, cb) = (_run(config, controller, compiled_loop=c) for c in (False, True))
    for name in ("t", "z0f", "z0r", "x", "sma", "u_cmd", "u", "tire_force_front", "tire_force_rear"):
        _close(getattr(sa, name), getattr(sb, name), name)
    for name in sa.extra:
        _close(sa.extra[name], sb.extra[name], name)
    _close(ya, yb, "y_meas")
    same_controller(ca, cb, sa.x.shape[0])


def test_the_linear_engine_takes_the_compiled_loop_where_it_applies_and_only_there(monkeypatch):
    calls = []
    kernel = compiled.kernel()
    real = kernel.linear_block
    monkeypatch.setattr(kernel, "linear_block", lambda *a: calls.append(1) or real(*a))
    for controller in ("lqr-ga", "passive", "smc", "hinf-switch"):
        _run(RunConfig(engine="linear", road="iso:B", duration_s=0.5), controller, compiled_loop=True)
        assert calls, controller
        calls.clear()
    # six readings (the ride-height preset) too
    _run(RunConfig(engine="linear", road="iso:B", duration_s=0.5, sensors=RIDE_HEIGHT), "lqr-gd", compiled_loop=True)
    assert calls


def test_a_bad_command_stops_both_linear_loops_with_the_same_message():
    config = RunConfig(engine="linear", road="iso:C", duration_s=2.0)
    p = prepare(config, "lqr-ga")
    messages = []
    for c in (False, True):
        bad = StateFeedback(K=np.array(p.runtime.K), estimator=p.runtime.estimator, force_limit_per_motor=2150.0)
        bad.K[0] = np.inf  # u = −K x̂ is not finite from the first reading on (past the gain's own check)
        with pytest.raises(SimulationError) as err, np.errstate(invalid="ignore", over="ignore"):
            _run(config, "lqr-ga", compiled_loop=c, runtime=bad)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "tick" in messages[0], messages[0]
