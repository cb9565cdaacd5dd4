"""rlpilot: a reinforcement-learning pitch autopilot you can fly in the loop.

Importing the package registers the Gymnasium environment ``rlpilot/Pitch-v0``.
"""

__version__ = "0.1.0"


def _register() -> None:
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a hard dependency
        return
    if "rlpilot/Pitch-v0" not in gymnasium.registry:
        gymnasium.register(
            id="rlpilot/Pitch-v0",
            entry_point="rlpilot.rl.env:PitchEnv",
            max_episode_steps=None,
        )


_register()
