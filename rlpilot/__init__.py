"""rlpilot: a reinforcement-learning pitch autopilot you can fly in the loop.

``import rlpilot`` imports nothing heavy: the flight computer and the simulator start
without gymnasium or stable-baselines3. The Gymnasium environment ``rlpilot/Pitch-v0`` is
registered by ``import rlpilot.rl`` (or ``gymnasium.make("rlpilot.rl:rlpilot/Pitch-v0")``);
a process that has already imported gymnasium gets it registered by ``import rlpilot`` too.
"""

import sys as _sys

__version__ = "0.1.0"

if "gymnasium" in _sys.modules:  # a gymnasium user: register the env as before (costs nothing more)
    import rlpilot.rl  # noqa: F401
