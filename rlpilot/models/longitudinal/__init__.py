"""Longitudinal flight: the 3-DOF aircraft (u, w, q, θ, x, h) with elevator and throttle.
Goals θ and airspeed; commands the elevator on servo 2 and the throttle on servo 3.
Layers: physics, learning, evaluation, flight (rlpilot/models/__init__.py)."""

from rlpilot.models import Channel, Model, Quantity

MODEL = Model(
    name="longitudinal",
    model_id=2,
    title="the 3-DOF aircraft with elevator and throttle",
    env_id="rlpilot/Longitudinal-v0",
    states=(Quantity("u", "m/s", "body x speed"), Quantity("w", "m/s", "body z speed"),
            Quantity("q", "rad/s", "pitch rate"), Quantity("theta", "rad", "pitch"),
            Quantity("x", "m", "distance"), Quantity("h", "m", "height")),
    goals=(Quantity("theta", "rad", "pitch"), Quantity("airspeed", "m/s", "airspeed")),
    commands=(Channel("elevator", "rad", 2), Channel("throttle", "1", 3)),
    package=__name__,
)
