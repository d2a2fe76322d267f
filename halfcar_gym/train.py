"""Train a policy on ``HalfCarSuspension-v0`` with stable-baselines3's PPO (optional extra ``[rl]``).

``python -m halfcar_gym.train --out runs/rl`` trains on mixed ISO class B and C roads
with a random seed per episode and writes into ``--out``:

* ``progress.csv``: stable-baselines3's log, one row per PPO update (``time/total_timesteps``,
  ``rollout/ep_rew_mean``, the losses, ...);
* ``checkpoints/``: the model every ``--checkpoint-every`` steps (``.zip``, torch);
* ``policy.json``: the best policy of the periodic evaluations (:func:`train`) as a
  design file of kind ``mlp-policy``, which the controller ``rl`` runs with numpy
  alone (``--controller runs/rl/policy.json``), with its provenance and learning curve;
* ``learning_curve.png``: mean episode reward against steps and wall time.

A progress bar shows the steps. ``--max-minutes`` stops the training after that much
wall time (the policy is evaluated once more and the best one written all the same), so a
budget is a budget.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_gym.env import DEFAULT_ROADS, HalfCarSuspensionEnv
from halfcar_gym.randomization import STUDY_RANDOMIZATION
from halfcar_mj.provenance import library_versions
from halfcar_mj.errors import InputError
from linear_design.policy import MLP, OBSERVATIONS
from validation import figures

__all__ = ["train", "export_policy", "main"]


def _dist_version(dist: str) -> str:
    """An installed distribution's version, ``"absent"`` when it is not installed."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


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


def _curve(progress: Path) -> dict[str, list[float]]:
    """The learning curve from stable-baselines3's CSV log (rows with an episode mean)."""
    rows = [r for r in csv.DictReader(progress.open()) if r.get("rollout/ep_rew_mean")]
    return {"steps": [int(float(r["time/total_timesteps"])) for r in rows],
            "ep_rew_mean": [round(float(r["rollout/ep_rew_mean"]), 3) for r in rows],
            "wall_s": [round(float(r["time/time_elapsed"]), 1) for r in rows]}


#: The fixed episodes the policy is evaluated on during training, (road, seed): the
#: training classes, seeds the study does not use (its runs take seeds 0 … 4).
EVAL_EPISODES: tuple[tuple[str, int], ...] = tuple((r, 1000 + i) for r in DEFAULT_ROADS for i in range(4))


def evaluate(design: dict[str, Any], *, observation: str, params: str, duration_s: float,
             episodes: tuple[tuple[str, int], ...] = EVAL_EPISODES) -> float:
    """Mean episode reward of an exported policy (numpy, deterministic) on fixed episodes."""
    mlp = MLP.from_design(design)
    env = HalfCarSuspensionEnv(observation=observation, params=params, duration_s=duration_s)
    total = 0.0
    for road, seed in episodes:
        obs, _ = env.reset(options={"road": road, "seed": seed})
        while True:
            obs, r, term, trunc, _ = env.step(mlp(obs))
            total += r
            if term or trunc:
                break
    return total / len(episodes)


def train(out: Path, *, timesteps: int, n_envs: int = 8, seed: int = 0, observation: str = "kalman",
          params: str = "thesis_code", duration_s: float = 10.0, max_minutes: float | None = None,
          checkpoint_every: int = 200_000, eval_every: int = 100_000, progress_bar: bool = True,
          randomize: bool = False) -> dict[str, Any]:
    """Train PPO and write the outputs of the module docstring into ``out``; returns a summary.

    PPO's rewards are normalised by their running standard deviation (``VecNormalize``,
    rewards only: the observation has its fixed scale, so the exported network needs no
    statistics), the learning rate falls linearly to zero (``randomize``: each episode's masses,
    speed and road from :data:`halfcar_gym.randomization.STUDY_RANDOMIZATION`), and every ``eval_every`` steps
    the exported numpy policy is scored on :data:`EVAL_EPISODES`; the best one is kept
    and written (its step and score are in the file).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)  # small networks: threads cost more than they give on 2 cores
    out.mkdir(parents=True, exist_ok=True)
    env = VecNormalize(make_vec_env(HalfCarSuspensionEnv, n_envs=n_envs, seed=seed,
                                    env_kwargs={"observation": observation, "params": params,
                                                "duration_s": duration_s,
                                                "randomize": STUDY_RANDOMIZATION if randomize else None}),
                       norm_obs=False, norm_reward=True, gamma=0.99)
    best: dict[str, Any] = {"reward": -np.inf}
    evals: dict[str, list] = {"steps": [], "reward": []}

    class Supervise(BaseCallback):
        """The wall-time budget, and the periodic evaluation of the exported policy."""

        def __init__(self, minutes: float | None) -> None:
            super().__init__()
            self.deadline = None if minutes is None else time.monotonic() + 60.0 * minutes
            self.next_eval = eval_every

        def _evaluate(self) -> None:
            design = export_policy(self.model, observation=observation, meta={})
            score = evaluate(design, observation=observation, params=params, duration_s=duration_s)
            evals["steps"].append(int(self.num_timesteps))
            evals["reward"].append(round(score, 3))
            self.logger.record("eval/mean_reward", score)
            if score > best["reward"]:
                best.update(reward=score, design=design, step=int(self.num_timesteps))

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += eval_every
                self._evaluate()
            return self.deadline is None or time.monotonic() < self.deadline

        def _on_training_end(self) -> None:
            if not evals["steps"] or evals["steps"][-1] != self.num_timesteps:
                self._evaluate()

    model = PPO("MlpPolicy", env, n_steps=1024, batch_size=512, n_epochs=10,
                learning_rate=lambda left: 3e-4 * left, gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.Tanh, "log_std_init": -2.0})
    model.set_logger(configure(str(out), ["csv"]))
    t0 = time.perf_counter()
    callbacks = CallbackList([CheckpointCallback(max(1, checkpoint_every // n_envs), str(out / "checkpoints")),
                              Supervise(max_minutes)])
    model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=progress_bar)
    wall = time.perf_counter() - t0
    meta = {"trained": {"algorithm": "PPO (stable-baselines3)", "env": "HalfCarSuspension-v0",
                        "roads": list(STUDY_RANDOMIZATION.roads if randomize else DEFAULT_ROADS), "params": params,
                        "episode_s": duration_s,
                        **({"randomization": {"mass_scales": list(STUDY_RANDOMIZATION.mass_scales),
                                              "speeds_kmh": list(STUDY_RANDOMIZATION.speeds_kmh),
                                              "reward": "scaled by iso:B at 40 km/h's road intensity over the "
                                                        "episode's (halfcar_gym.randomization)"}}
                           if randomize else {}),
                        "timesteps": int(model.num_timesteps), "n_envs": n_envs, "seed": seed,
                        "wall_s": round(wall, 1), "kept_step": best["step"],
                        "kept_eval_reward": round(best["reward"], 3),
                        "eval_episodes": [list(e) for e in EVAL_EPISODES]},
            # The libraries that trained it, torch and stable-baselines3 too (docs/versions.md).
            "versions": {**library_versions(), **{k: _dist_version(k) for k in ("torch", "stable-baselines3")}}}
    if (out / "progress.csv").exists():
        meta["trained"]["curve"] = {**_curve(out / "progress.csv"), "eval_steps": evals["steps"],
                                    "eval_reward": evals["reward"]}
        figures.learning_curve(out / "learning_curve.png", meta["trained"]["curve"])
    design = {**best["design"], **meta, "layers": best["design"]["layers"]}
    (out / "policy.json").write_text(json.dumps(design, indent=1) + "\n")
    model.save(out / "checkpoints" / "final")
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
    ap.add_argument("--eval-every", type=int, default=100_000, help="steps between evaluations")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--randomize", action="store_true",
                    help="draw each episode's masses, speed and road (halfcar_gym.randomization)")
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
                        eval_every=args.eval_every,
                        progress_bar=not args.no_progress, randomize=args.randomize)
    except InputError as exc:
        print(f"halfcar-mj: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/policy.json, progress.csv, learning_curve.png and checkpoints/ "
          f"({summary['timesteps']} steps in {summary['wall_s']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
