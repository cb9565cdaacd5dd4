"""Physics only: aircraft parameters, pure-pitch dynamics, the elevator servo, disturbances.

Nothing in here imports the autopilot, the RL code, pymavlink or rerun.
"""
