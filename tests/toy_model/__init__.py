"""A toy third model, to show what adding a model takes (docs/design.md, "Adding a model"):
pure pitch behind a slower elevator servo (30°/s, 40 ms lag), with its own quality bar
and its own simulator-side frames. Each layer reuses the pure-pitch model's and changes
only what differs. Registered at run time by tests/test_toy_model.py with
``rlpilot.models.register("toy", "toy_model")``."""

from rlpilot.models import Channel, Model, Quantity

MODEL = Model(
    name="toy",
    model_id=9,
    title="pure pitch behind a slow servo (a toy model)",
    env_id="rlpilot/Toy-v0",
    states=(Quantity("q", "rad/s", "pitch rate"), Quantity("theta", "rad", "pitch")),
    goals=(Quantity("theta", "rad", "pitch"),),
    commands=(Channel("elevator", "rad", 2),),
    package=__name__,
)

#: the toy's servo: half the seed aircraft's rate limit, and a lag
SERVO = {"rate_limit_deg_s": 30.0, "lag_s": 0.04}


def slow(cfg):
    """``cfg`` with the toy's servo."""
    from rlpilot.sim.aircraft import default_config

    return (cfg or default_config()).replace(actuator=SERVO)
