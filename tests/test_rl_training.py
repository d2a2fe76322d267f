"""Training behind the optional ``[rl]`` extra (skipped where stable-baselines3 is not installed).

The training script writes its outputs, the exported numpy network computes the torch
policy's deterministic action, and the exported file runs as a controller.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from halfcar_gym.env import HalfCarSuspensionEnv  # noqa: E402
from halfcar_gym.train import export_policy, train  # noqa: E402
from linear_design.controllers import load_design  # noqa: E402
from linear_design.policy import MLP  # noqa: E402
from validation.experiment import RunConfig, simulate  # noqa: E402


def test_the_exported_network_is_the_policys_deterministic_action():
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", HalfCarSuspensionEnv(observation="kalman", duration_s=1.0), n_steps=64, seed=3,
                device="cpu")
    mlp = MLP.from_design(export_policy(model, observation="kalman", meta={}))
    obs = np.random.default_rng(0).standard_normal((32, 8)).astype(np.float32)
    a_torch, _ = model.predict(obs, deterministic=True)
    # SB3 clips the action to the box; the controller clips it the same way.
    assert np.allclose(np.clip(mlp(obs), -1, 1), a_torch, atol=1e-6)


def test_training_writes_its_outputs_and_a_policy_that_runs(tmp_path):
    summary = train(tmp_path, timesteps=4096, n_envs=2, duration_s=1.0, eval_every=2048, progress_bar=False)
    for name in ("policy.json", "progress.csv", "learning_curve.png", "checkpoints/final.zip"):
        assert (tmp_path / name).is_file(), name
    design = load_design(tmp_path / "policy.json")
    assert design["kind"] == "mlp-policy" and design["trained"]["timesteps"] >= 4096
    assert design["trained"]["kept_step"] in design["trained"]["curve"]["eval_steps"]
    assert summary["timesteps"] == design["trained"]["timesteps"]
    res = simulate(RunConfig(duration_s=1.0, seed=2), str(tmp_path / "policy.json"))
    assert np.isfinite(res.metrics.rms_sma)
    assert json.loads((tmp_path / "policy.json").read_text())["observation"] == "kalman"
