"""What a model's flight layer gives the autopilot: one vehicle loop, many frame types.

As ArduPilot flies every frame type with one vehicle loop, ``rlpilot autopilot`` is one
service (:mod:`rlpilot.autopilot.service`, :mod:`rlpilot.autopilot.loop`) and a model
plugs its pieces in through its flight layer, ``rlpilot/models/<name>/flight.py``
(reached as ``rlpilot.models.get(name).flight``; the pure-pitch one is the example):
``AIR_DATA`` (the frames take VFR_HUD in: an airspeed goal, the throttle on servo 3,
DO_CHANGE_SPEED, the throttle stick, the airspeed panels), ``TRACE_COLUMNS`` / ``SIM_TRACE_COLUMNS`` (the trace columns it
adds: frame fields), ``param_specs(cfg, args)`` and ``PARAM_RULES`` (the parameters it adds),
``limits_text(params)`` (the start line's part), ``limits(name, params, current, aircraft,
cfg)`` (the limits once a parameter is set; ValueError: refused), ``default_policy()``,
``flyable_policy(path, cfg)``, ``fly(...)`` (the :class:`Flight`), ``sim_plant(args, cfg,
options)`` and ``simulator(cfg)`` (the simulator's plant and loop).

Optional, where a model needs them (the 6-DOF one, ``rlpilot/models/sixdof/flight.py``):
``LIMIT_PARAMS`` (its own parameters that change the limits, beyond ELEV_*/THR_*),
``JSBSIM_AIRCRAFT`` (``--aircraft`` may name ``jsbsim:NAME``), ``cruise_airspeed_m_s(args, cfg)``
(the airspeed goal a flight starts with, if not the aircraft file's flight condition), ``TURBULENCE`` (``rlpilot sitl
--turbulence``), ``ATTITUDE_3D`` with ``viz_shape(args, cfg, plant=None)`` (the sitl and the
autopilot log Rerun's 3-D view, :mod:`rlpilot.viz.attitude3d`, with the aircraft's span and
chord). Its frames object may add ``position`` (GLOBAL_POSITION_INT in, the whole
ATTITUDE and the position relayed to the ground stations), ``throttle_index`` (the throttle's
place in the command, for VFR_HUD) and ``attitude_target(svc, msg, pitch_rad)`` (it sets the
target from SET_ATTITUDE_TARGET itself, roll included, and returns the events to announce);
its ``pwm(cmd)`` returns servo_output_raw's (servo2, servo3[, servo1, servo4]). The mode
manager takes pilot input through ``rc_override(channels, now, air_data)`` and
``manual_control(msg, now, air_data)``, which a model's subclass may widen to more channels.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlpilot.autopilot.modes import ModeManager
from rlpilot.errors import CliError


@dataclass
class Flight:
    """What flies: the mode manager over the computers, the frames, and how to name them."""

    modes: ModeManager
    frames: Any            # rlpilot.autopilot.frames: AttitudeFrames, AirDataFrames
    what: str              # what flies, one line
    fbwa: str              # the classical controller's name
    primary: Any           # the controller GUIDED flies (a policy's: its goal range), or the classical one
    obs_names: tuple[str, ...] = ()  # the policy's observation components (none without a policy)


def policy_model(path: Path):
    """The model a policy file flies (the default model for files from before there were two)."""
    from rlpilot import models
    from rlpilot.autopilot.policy_file import PolicyFileError, load_policy
    from rlpilot.autopilot.policy_meta import model_of

    try:
        model = models.get(model_of(load_policy(path).meta))
    except PolicyFileError as exc:
        raise CliError(str(exc)) from None
    if "flight" not in model.layers:
        raise CliError(f"expected a policy file of a model the autopilot flies ({', '.join(models.names('flight'))}), "
                       f"got a {model.name} policy at {path} (its flight layer is not built yet: rlpilot eval "
                       f"--model {model.name} flies it)")
    return model
