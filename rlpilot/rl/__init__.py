"""The learning task: the Gymnasium env, rewards, task presets, training, export.

Importing this package registers every model's Gymnasium environment (``Model.env_id`` of
the registry, rlpilot/models/: ``rlpilot/Pitch-v0``, ``rlpilot/Longitudinal-v0``), all with
the entry point :class:`rlpilot.rl.env.AircraftEnv` and the model as its ``model`` kwarg
(only the registry entries: the env module itself is imported by ``gymnasium.make``)::

    import gymnasium as gym
    import rlpilot.rl                           # registers rlpilot/Pitch-v0, ...
    env = gym.make("rlpilot/Pitch-v0", task="default")
    env = gym.make("rlpilot:rlpilot/Pitch-v0")      # the same, without the import

The flight computer (``rlpilot autopilot``) and the simulator (``rlpilot sitl``) never
import this package, so they never pay for gymnasium or stable-baselines3.
"""

from __future__ import annotations

from rlpilot import models

ENTRY_POINT = "rlpilot.rl.env:AircraftEnv"


def register_envs() -> None:
    """Register each model's env id with Gymnasium (idempotent)."""
    import gymnasium

    for model in models.all_models("learning"):
        if model.env_id not in gymnasium.registry:
            gymnasium.register(id=model.env_id, entry_point=ENTRY_POINT, kwargs={"model": model.name},
                               max_episode_steps=None)


register_envs()
