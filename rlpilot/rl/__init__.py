"""The learning task: the Gymnasium env, rewards, task presets, training, export.

Importing this package registers the Gymnasium environments ``rlpilot/Pitch-v0`` and
``rlpilot/Longitudinal-v0`` (only the registry entries: the env modules themselves are
imported by ``gymnasium.make``)::

    import gymnasium as gym
    import rlpilot.rl                           # registers rlpilot/Pitch-v0
    env = gym.make("rlpilot/Pitch-v0", task="default")
    env = gym.make("rlpilot:rlpilot/Pitch-v0")      # the same, without the import

The flight computer (``rlpilot autopilot``) and the simulator (``rlpilot sitl``) never
import this package, so they never pay for gymnasium or stable-baselines3.
"""

from __future__ import annotations

ENV_ID = "rlpilot/Pitch-v0"
LONG_ENV_ID = "rlpilot/Longitudinal-v0"


def register_envs() -> None:
    """Register ``rlpilot/Pitch-v0`` and ``rlpilot/Longitudinal-v0`` with Gymnasium (idempotent)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="rlpilot.rl.env:PitchEnv", max_episode_steps=None)
    if LONG_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=LONG_ENV_ID, entry_point="rlpilot.rl.long_env:LongitudinalEnv",
                           max_episode_steps=None)


register_envs()
