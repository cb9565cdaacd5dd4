"""Physics only: aircraft parameters, the pure-pitch and longitudinal dynamics (one kernel
each, one aircraft = a batch of one: :func:`rlpilot.sim.plant.step_physics`,
:func:`rlpilot.sim.longitudinal.kernel.step`) and their trim, the elevator and throttle
actuators, disturbances. The models' physics layers (``rlpilot/models/<name>/physics.py``)
are small functions over it.

Nothing in here imports the autopilot, the RL code, the link (pymavlink), viz (rerun) or a
command line: the simulator process is :mod:`rlpilot.sitl`, ``rlpilot trim`` is
:mod:`rlpilot.trim_cli` (tests/test_architecture.py checks it).
"""
