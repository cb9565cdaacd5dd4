"""Pure pitch: the thesis' model. State (q, θ), goal θ, one command: the elevator on
servo 2. Layers: physics, learning, evaluation, flight (rlpilot/models/__init__.py)."""

from rlpilot.models import Channel, Model, Quantity

MODEL = Model(
    name="pitch",
    model_id=1,
    title="the pure-pitch thesis model (elevator)",
    env_id="rlpilot/Pitch-v0",
    states=(Quantity("q", "rad/s", "pitch rate"), Quantity("theta", "rad", "pitch")),
    goals=(Quantity("theta", "rad", "pitch"),),
    commands=(Channel("elevator", "rad", 2),),
    package=__name__,
)
