"""Train a policy on ``HalfCarSuspension-v0`` with stable-baselines3's PPO (optional extra ``[rl]``).

``python -m halfcar_gym.train --out runs/rl`` trains on mixed ISO class B and C roads
with a random seed per episode and writes into ``--out``:

* ``progress.csv``: stable-baselines3's log, one row per PPO update (``time/total_timesteps``,
  ``rollout/ep_rew_mean``, the losses, ...);
* ``checkpoints/``: the model every ``--checkpoint-every`` steps (``.zip``, torch);
* ``policy.json``: the final policy as a design file of kind ``mlp-policy``, which the
  controller ``rl`` runs with numpy alone (``--controller runs/rl/policy.json``);
* ``learning_curve.png``: mean episode reward against steps and wall time.

A progress bar shows the steps. ``--max-minutes`` stops the training after that much
wall time (the last policy is exported all the same), so a budget is a budget.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.env import DEFAULT_ROADS, HalfCarSuspensionEnv
from halfcar_mj.errors import InputError
from linear_design.policy import OBSERVATIONS

__all__ = ["train", "export_policy", "main"]


def export_policy(model: Any, *, observation: str, meta: dict[str, Any]) -> dict[str, Any]:
    """The PPO policy's deterministic action (the Gaussian's mean) as an ``mlp-policy`` design.

    The layers are the policy branch of the actor (``mlp_extractor.policy_net``: Linear
    and activation pairs) and its ``action_net``; the value branch is not needed.
    """
    import torch.nn as nn  # [rl] extra

    layers, activation = [], None
    for mod in list(model.policy.mlp_extractor.policy_net) + [model.policy.action_net]:
        if isinstance(mod, nn.Linear):
            layers.append({"W": mod.weight.detach().cpu().double().numpy().tolist(),
                           "b": mod.bias.detach().cpu().double().numpy().tolist()})
        elif isinstance(mod, nn.Tanh):
            activation = "tanh"
        elif isinstance(mod, nn.ReLU):
            activation = "relu"
        else:
            raise InputError("policy", type(mod).__name__, "Linear, Tanh or ReLU layers")
    return {"controller": "rl", "kind": "mlp-policy", "observation": observation, "activation": activation or "tanh",
            "action": "u = clip(a, -1, 1) * 2 * motor_force_max [N], a = the last layer's output",
            **meta, "layers": layers}


def _learning_curve(progress: Path, out_png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(progress.open()))
    rows = [r for r in rows if r.get("rollout/ep_rew_mean")]
    steps = np.array([float(r["time/total_timesteps"]) for r in rows])
    rew = np.array([float(r["rollout/ep_rew_mean"]) for r in rows])
    wall = np.array([float(r["time/time_elapsed"]) for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 3.6), constrained_layout=True)
    ax.plot(steps / 1e6, rew, lw=1.5)
    ax.set_xlabel("environment steps [million] (10 ms ticks)")
    ax.set_ylabel("mean episode reward (10 s episodes)")
    ax.set_title("PPO on HalfCarSuspension-v0, iso:B/C roads")
    ax.grid(alpha=0.3)
    if wall.size:
        top = ax.secondary_xaxis("top", functions=(lambda s: np.interp(s, steps / 1e6, wall / 60.0),
                                                   lambda m: np.interp(m, wall / 60.0, steps / 1e6)))
        top.set_xlabel("wall time [min]")
    fig.savefig(out_png, dpi=120)
    plt.close(fig)


def train(out: Path, *, timesteps: int, n_envs: int = 8, seed: int = 0, observation: str = "kalman",
          params: str = "thesis_code", duration_s: float = 10.0, max_minutes: float | None = None,
          checkpoint_every: int = 200_000, progress_bar: bool = True) -> dict[str, Any]:
    """Train PPO and write the outputs of the module docstring into ``out``; returns a summary."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure

    torch.set_num_threads(1)  # small networks: threads cost more than they give on 2 cores
    out.mkdir(parents=True, exist_ok=True)
    env = make_vec_env(HalfCarSuspensionEnv, n_envs=n_envs, seed=seed,
                       env_kwargs={"observation": observation, "params": params, "duration_s": duration_s})

    class MaxMinutes(BaseCallback):
        def __init__(self, minutes: float | None) -> None:
            super().__init__()
            self.deadline = None if minutes is None else time.monotonic() + 60.0 * minutes

        def _on_step(self) -> bool:
            return self.deadline is None or time.monotonic() < self.deadline

    model = PPO("MlpPolicy", env, n_steps=512, batch_size=256, n_epochs=5, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.Tanh, "log_std_init": -2.0})
    model.set_logger(configure(str(out), ["csv"]))
    t0 = time.perf_counter()
    callbacks = CallbackList([CheckpointCallback(max(1, checkpoint_every // n_envs), str(out / "checkpoints")),
                              MaxMinutes(max_minutes)])
    model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=progress_bar)
    wall = time.perf_counter() - t0
    meta = {"trained": {"algorithm": "PPO (stable-baselines3)", "env": "HalfCarSuspension-v0",
                        "roads": list(DEFAULT_ROADS), "params": params, "episode_s": duration_s,
                        "timesteps": int(model.num_timesteps), "n_envs": n_envs, "seed": seed,
                        "wall_s": round(wall, 1)}}
    design = export_policy(model, observation=observation, meta=meta)
    (out / "policy.json").write_text(json.dumps(design, indent=1) + "\n")
    model.save(out / "checkpoints" / "final")
    if (out / "progress.csv").exists():
        _learning_curve(out / "progress.csv", out / "learning_curve.png")
    return meta["trained"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m halfcar_gym.train", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--timesteps", type=int, default=3_000_000, help="environment steps (10 ms ticks)")
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--observation", choices=OBSERVATIONS, default="kalman")
    ap.add_argument("--params", default="thesis_code")
    ap.add_argument("--duration", type=float, default=10.0, help="episode length [s]")
    ap.add_argument("--max-minutes", type=float, default=None, help="stop after this much wall time")
    ap.add_argument("--checkpoint-every", type=int, default=200_000, help="steps between checkpoints")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("halfcar-mj: error: training needs the [rl] extra: pip install -e '.[rl]'", file=sys.stderr)
        return 2
    if args.timesteps < 1 or args.n_envs < 1:
        print(f"halfcar-mj: error: timesteps, n-envs: got {args.timesteps}, {args.n_envs}; allowed: >= 1",
              file=sys.stderr)
        return 2
    try:
        summary = train(args.out, timesteps=args.timesteps, n_envs=args.n_envs, seed=args.seed,
                        observation=args.observation, params=args.params, duration_s=args.duration,
                        max_minutes=args.max_minutes, checkpoint_every=args.checkpoint_every,
                        progress_bar=not args.no_progress)
    except InputError as exc:
        print(f"halfcar-mj: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/policy.json, progress.csv, learning_curve.png and checkpoints/ "
          f"({summary['timesteps']} steps in {summary['wall_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
