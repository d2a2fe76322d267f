"""Closed-loop throughput of the MuJoCo half car, as ratios measured in one process.

``python benchmarks/sim_throughput.py --json`` prints::

    {"passive_realtime_factor": .., "passive_vs_bare_step_ratio": .., "lqr_kf_realtime_factor": ..,
     "lqr_kf_vs_bare_step_ratio": .., ...}

* passive_realtime_factor: simulated seconds per wall second of a 20 s passive run
  (``validation.experiment.prepare(...).run()``, contact tires, iso:C at 40 km/h),
  road and model build excluded, metrics included.
* passive_vs_bare_step_ratio: that run's physics steps per second over a bare Python
  ``mj_step`` loop on the same compiled model in the same process (best of 3 each).
* lqr_kf_realtime_factor, lqr_kf_vs_bare_step_ratio: the same with the committed
  ``lqr-ga`` controller and its Kalman filter (the compiled loop where Numba is).
* lqr_kf_python_loop_vs_bare_step_ratio: the same run through the Python tick loop;
  python_floor_us and python_loop_bound_ratio: the per-tick cost of what no loop driven
  from Python avoids (the bare steps, the road feed, a Kalman step, the gain, the forward
  pass of the new force) and the ratio they bound such a loop to.
* hinf-switch_wall_s, mpc-preview_wall_s, rl_wall_s (and ``*_vs_bare_step_ratio``):
  the same run with gain switching, the preview MPC and the learned policy.
* python_law_call_us, python_law_vs_bare_step_ratio: what a law of the estimate in
  Python costs the compiled loop per tick: the LQR run with u = −K x̂ as a Python
  ``command`` (:attr:`halfcar_mj.laws.FeedbackLaw.command`) against the kernel's own.
"""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np

from halfcar_mj import sim
from validation.experiment import RunConfig, prepare

import _cli  # benchmarks/_cli.py: run as a script, its folder is on sys.path

DURATION = 20.0


def _best(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure() -> dict[str, float | None]:
    config = RunConfig(road="iso:C", duration_s=DURATION, tire="contact")
    passive = prepare(config, "passive")
    lqr_kf = prepare(config, "lqr-ga")
    car = passive.car
    m = car.model
    n_steps = int(round(DURATION / m.opt.timestep))

    def bare() -> None:
        d = mujoco.MjData(m)
        sim.initial_state(car, d)
        for _ in range(n_steps):
            mujoco.mj_step(m, d)

    t_bare = _best(bare)
    t_passive = _best(passive.run)
    t_lqr = _best(lqr_kf.run)

    def python_loop() -> None:
        sim.run(lqr_kf.car, lqr_kf.runtime, duration_s=DURATION, rng=np.random.default_rng(0), compiled_loop=False)

    t_python = _best(python_loop)
    t_law = _python_law(lqr_kf)
    floor = _python_floor(lqr_kf, n_steps)
    # The laws with Python parts (gain switching's spectrum, the MPC's QP solve) and the
    # learned policy, each in the compiled loop: their wall time and step rate.
    laws = {name: _best(prepare(config, name).run) for name in ("hinf-switch", "mpc-preview", "rl")}
    return {
        **{f"{name}_wall_s": t for name, t in laws.items()},
        **{f"{name}_vs_bare_step_ratio": t_bare / t for name, t in laws.items()},
        "passive_realtime_factor": DURATION / t_passive,
        "passive_vs_bare_step_ratio": (n_steps / t_passive) / (n_steps / t_bare),
        "lqr_kf_realtime_factor": DURATION / t_lqr,
        "lqr_kf_vs_bare_step_ratio": (n_steps / t_lqr) / (n_steps / t_bare),
        "lqr_kf_python_loop_vs_bare_step_ratio": t_bare / t_python,
        "bare_steps_per_s": n_steps / t_bare,
        "passive_steps_per_s": n_steps / t_passive,
        "python_floor_us": floor,
        "python_law_call_us": 1e6 * (t_law - t_lqr) / (n_steps // int(round(0.01 / m.opt.timestep))),
        "python_law_vs_bare_step_ratio": t_bare / t_law,
        "python_loop_bound_ratio": floor["bare_tick"] / (floor["bare_tick"] + floor["road_feed"] + floor["kalman_step"]
                                                         + floor["gain"] + floor["forward_new_force"]),
    }


def _python_law(prepared) -> float:
    """Best time of the prepared LQR + Kalman run with its gain as a Python law of the estimate."""
    controller = prepared.runtime
    law = controller.compiled_law()
    K = np.array(law.K)
    # An instance attribute, for this measurement only: the same law, called back.
    controller.compiled_law = lambda: dataclasses.replace(law, command=lambda t, y, x: -float(K.dot(x)))
    try:
        return _best(prepared.run)
    finally:
        del controller.compiled_law


def _python_floor(prepared, n_steps: int) -> dict[str, float]:
    """µs per tick of a closed loop's unavoidable parts (see the module docstring)."""
    car, runtime = prepared.car, prepared.runtime
    m, ix = car.model, car.index
    n_sub = int(round(0.01 / m.opt.timestep))
    ticks = n_steps // n_sub
    d = mujoco.MjData(m)
    sim.initial_state(car, d)
    ctrl, i_f, i_r, step = d.ctrl, ix.tire_f, ix.tire_r, mujoco.mj_step
    zf, zr = float(ctrl[i_f]), float(ctrl[i_r])

    def bare() -> None:
        for _ in range(n_steps):
            step(m, d)

    def fed() -> None:
        for _ in range(n_steps):
            ctrl[i_f] = zf
            ctrl[i_r] = zr
            step(m, d)

    est, K = runtime.estimator, runtime.K
    y, x = np.zeros(3), np.zeros(8)

    def kalman() -> None:
        est.reset()
        for _ in range(ticks):
            est.step(y, 0.0)

    def gain() -> None:
        for _ in range(ticks):
            float(K.dot(x))

    stage = int(mujoco.mjtStage.mjSTAGE_VEL)

    def forward() -> None:
        for _ in range(ticks):
            mujoco.mj_forwardSkip(m, d, stage, 0)

    t_bare, t_fed = _best(bare), _best(fed)
    return {"bare_tick": 1e6 * t_bare / ticks, "road_feed": 1e6 * max(t_fed - t_bare, 0.0) / ticks,
            "kalman_step": 1e6 * _best(kalman) / ticks, "gain": 1e6 * _best(gain) / ticks,
            "forward_new_force": 1e6 * _best(forward) / ticks}


def main() -> None:
    _cli.main(measure, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
