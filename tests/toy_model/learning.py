"""The toy's learning layer (``rlpilot/Toy-v0``): the pure-pitch task on the toy's servo."""

from rlpilot.models.pitch import learning as pitch

from toy_model import slow


def aircraft_for(task, aircraft=None):
    return slow(pitch.aircraft_for(task, aircraft))


def __getattr__(name):  # everything else is the pure-pitch model's (PEP 562)
    return getattr(pitch, name)
