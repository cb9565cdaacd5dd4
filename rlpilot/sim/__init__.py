"""Physics only: aircraft parameters, the pure-pitch and longitudinal dynamics and their
trim, the elevator and throttle actuators, disturbances.

Nothing in here imports the autopilot, the RL code, the link (pymavlink), viz (rerun) or a
command line: the simulator process is :mod:`rlpilot.sitl`, ``rlpilot trim`` is
:mod:`rlpilot.trim_cli` (tests/test_architecture.py checks it).
"""
