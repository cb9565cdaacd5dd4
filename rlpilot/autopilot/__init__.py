"""The flight computer: observations, elevator limits, controllers, policy files, the service.

Shared with training by construction: the Gymnasium env builds its observations with
:mod:`rlpilot.autopilot.observation` and applies elevator limits with
:mod:`rlpilot.autopilot.limits`, exactly as the autopilot process does. Never imports
stable-baselines3.
"""
