"""Six degrees of freedom on JSBSim: the seed aircraft (aircraft.toml) or any aircraft the
``jsbsim`` wheel ships (``jsbsim:c172p``). Goals roll, pitch and airspeed; commands the aileron
on servo 1, the elevator on 2, the throttle on 3 and the rudder on 4 (JSBSim norms). Layers:
physics, learning (``rlpilot/Attitude-v0``), evaluation and flight (rlpilot/models/__init__.py):
``rlpilot trim``, the Gymnasium env, ``rlpilot eval``, ``rlpilot sitl`` and ``rlpilot autopilot``
offer it (flight.py: the MAVLink frames, the four-channel modes)."""

from rlpilot.models import Channel, Model, Quantity

MODEL = Model(
    name="6dof",
    model_id=3,
    title="the 6-DOF aircraft on JSBSim with aileron, elevator, throttle and rudder",
    env_id="rlpilot/Attitude-v0",
    states=(Quantity("u", "m/s", "body x speed"), Quantity("v", "m/s", "body y speed"),
            Quantity("w", "m/s", "body z speed"), Quantity("p", "rad/s", "roll rate"),
            Quantity("q", "rad/s", "pitch rate"), Quantity("r", "rad/s", "yaw rate"),
            Quantity("phi", "rad", "roll"), Quantity("theta", "rad", "pitch"),
            Quantity("psi", "rad", "heading"), Quantity("h", "m", "altitude")),
    goals=(Quantity("phi", "rad", "roll"), Quantity("theta", "rad", "pitch"),
           Quantity("airspeed", "m/s", "airspeed")),
    commands=(Channel("aileron", "1", 1), Channel("elevator", "1", 2), Channel("throttle", "1", 3),
              Channel("rudder", "1", 4)),
    package=__name__,
)
