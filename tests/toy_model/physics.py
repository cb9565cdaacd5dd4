"""The toy's physics layer: the pure-pitch plant behind the toy's servo."""

from rlpilot.models.pitch import physics as pitch

from toy_model import slow


def make_plant(cfg=None, n=None, rng=None, **variations):
    return pitch.make_plant(slow(cfg), n, rng, **variations)


def __getattr__(name):  # everything else is the pure-pitch model's (PEP 562)
    return getattr(pitch, name)
