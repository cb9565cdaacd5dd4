"""The simulator process (``rlpilot sitl``): the loop that steps :mod:`rlpilot.sim`'s
physics and talks MAVLink to the autopilot (:mod:`~rlpilot.sitl.loop`, the frames of a
model with air data in :mod:`~rlpilot.sitl.air_data`; the model's flight layer picks), what a run counts
(:mod:`~rlpilot.sitl.stats`) and its command line (:mod:`~rlpilot.sitl.cli`).

It sits beside :mod:`rlpilot.autopilot`, never importing it (the two processes meet only
over the wire), and shares their start and end with it through :mod:`rlpilot.process`.
"""
