"""rlpilot: a reinforcement-learning autopilot for pure-pitch and longitudinal flight
(pitch and airspeed) you can fly in the loop.

``import rlpilot`` imports nothing heavy: the flight computer and the simulator start
without gymnasium or stable-baselines3. The Gymnasium environments ``rlpilot/Pitch-v0`` and
``rlpilot/Longitudinal-v0`` are registered by ``import rlpilot.rl`` (or
``gymnasium.make("rlpilot.rl:rlpilot/Pitch-v0")``); a process that has already imported
gymnasium gets them registered by ``import rlpilot`` too.
"""

import sys as _sys

__version__ = "0.1.0"

if "gymnasium" in _sys.modules:  # a gymnasium user: register the env as before (costs nothing more)
    import rlpilot.rl  # noqa: F401
