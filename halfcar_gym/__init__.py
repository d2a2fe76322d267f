"""Gymnasium environments of the validated half car; importing this package registers them.

``gymnasium.make("HalfCarSuspension-v0")`` (after ``import halfcar_gym``, or as
``gymnasium.make("halfcar_gym:HalfCarSuspension-v0")``) gives
:class:`~halfcar_gym.env.HalfCarSuspensionEnv`; ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` gives the batched
:class:`~halfcar_gym.vector.HalfCarSuspensionVectorEnv`. Training (stable-baselines3)
is the optional extra ``[rl]``: :mod:`halfcar_gym.train`.

A package of its own, beside ``validation``: Gymnasium is slow to import, which
the command-line tool should not pay.
"""

from __future__ import annotations

import gymnasium

from halfcar_gym.env import HalfCarSuspensionEnv
from halfcar_gym.randomization import DomainRandomization
from halfcar_gym.reward import ComfortReward
from halfcar_gym.vector import HalfCarSuspensionVectorEnv

__all__ = ["ENV_ID", "HalfCarSuspensionEnv", "HalfCarSuspensionVectorEnv", "ComfortReward", "DomainRandomization"]

ENV_ID = "HalfCarSuspension-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="halfcar_gym.env:HalfCarSuspensionEnv",
                       vector_entry_point="halfcar_gym.vector:HalfCarSuspensionVectorEnv")
