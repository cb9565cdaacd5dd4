"""The toy's flight layer: the pure-pitch flight computer, and the simulator's plant
behind the toy's servo."""

from rlpilot.models.pitch import flight as pitch

from toy_model import slow


def sim_plant(args, cfg, options):
    return pitch.sim_plant(args, slow(cfg), options)


def limits_text(params):
    return "toy servo 30 deg/s, " + pitch.limits_text(params)


def __getattr__(name):  # everything else is the pure-pitch model's (PEP 562)
    return getattr(pitch, name)
