"""The per-frame hooks of the two processes, as Recorder calls (duck-typed: viz imports
neither the simulator nor the autopilot; no rerun import here)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from rlpilot import viz as _v

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.viz.recorder import Recorder


def sim_frame_sink(rec: Recorder, gusts: bool) -> Callable[[Any], None]:
    """A callable for ``Simulator.frame_sinks``: logs a frame object with ``t_s``,
    ``theta_rad``, ``q_rad_s``, ``elevator_rad`` (servo) and ``alpha_gust_rad``; the gust
    only when ``gusts`` is on."""
    log_sim = rec.log_sim

    if gusts:
        def sink(f: Any) -> None:
            log_sim(f.t_s, f.theta_rad, f.q_rad_s, f.elevator_rad, f.alpha_gust_rad)
    else:
        def sink(f: Any) -> None:
            log_sim(f.t_s, f.theta_rad, f.q_rad_s, f.elevator_rad)
    return sink


def autopilot_frame_sink(rec: Recorder, *, policy_modes: Iterable[str] | None = None,
                         mode_labels: Mapping[str, str] | None = None,
                         obs_names: Sequence[str] | None = None) -> Callable[[Any], None]:
    """A callable for ``AutopilotService.frame_sinks``: logs a frame object with ``t_s``,
    ``theta_goal_rad``, ``elevator_cmd_rad`` (after limits), ``policy_raw``, ``latency_ms``,
    ``mode`` and, where the frame has them, ``theta_rad``/``q_rad_s`` (as received),
    ``armed`` and ``obs`` (the policy's observation, None when no policy flies).

    ``policy_modes``: the modes in which ``policy_raw`` is the actor's output and is
    logged (e.g. ``{"GUIDED"}`` when a policy flies, ``()`` for PID/LQR, whose raw value
    is a command in rad); None logs it always. Disarmed, no policy flies: neither the raw
    output nor the observation is logged. ``mode_labels`` maps a mode to the text logged on
    ``autopilot/mode`` (e.g. ``{"GUIDED": "GUIDED: policy ddpg.safetensors"}``); its number goes to
    ``autopilot/mode_number`` (:data:`rlpilot.viz.MODE_NUMBERS`). ``obs_names`` names the
    observation's components (``ObservationSpec.names``).
    """
    log_ap = rec.log_autopilot
    raw_modes = None if policy_modes is None else frozenset(policy_modes)
    labels = dict(mode_labels or {})
    numbers = _v.MODE_NUMBERS
    if obs_names:
        rec.set_obs_names(list(obs_names))

    def sink(f: Any) -> None:
        mode = f.mode
        armed = getattr(f, "armed", None)
        flying = (raw_modes is None or mode in raw_modes) and armed is not False
        log_ap(f.t_s, f.theta_goal_rad, f.elevator_cmd_rad, f.policy_raw if flying else None,
               f.latency_ms, labels.get(mode, mode), theta_rad=getattr(f, "theta_rad", None),
               q_rad_s=getattr(f, "q_rad_s", None), armed=armed,
               obs=getattr(f, "obs", None) if flying else None, mode_number=numbers.get(mode))
    return sink


_DEG = 57.29577951308232


def airspeed_sim_frame_sink(rec: Recorder, gusts: bool) -> Callable[[Any], None]:
    """:func:`sim_frame_sink` plus the air-data truth (a model with a throttle): airspeed, altitude, climb, α,
    the engine's throttle (a frame with ``airspeed_m_s``, ``alt_m``, ``climb_m_s``,
    ``alpha_rad`` and ``throttle``)."""
    base = sim_frame_sink(rec, gusts)
    g = rec.series(_v.SIM_AIRSPEED, _v.SIM_ALT, _v.SIM_CLIMB, _v.SIM_ALPHA, _v.SIM_THROTTLE)

    def sink(f: Any) -> None:
        base(f)
        v, alt, climb, alpha, thr = g.values  # a flush replaces the lists
        g.times.append(float(f.t_s))
        g.walls.append(time.time())
        v.append(float(f.airspeed_m_s))
        alt.append(float(f.alt_m))
        climb.append(float(f.climb_m_s))
        alpha.append(float(f.alpha_rad) * _DEG)
        thr.append(float(f.throttle) * 100.0)
        rec.tick()
    return sink


def airspeed_autopilot_frame_sink(rec: Recorder, **kwargs: Any) -> Callable[[Any], None]:
    """:func:`autopilot_frame_sink` plus the airspeed goal, the airspeed as received and the
    throttle command (a frame with ``airspeed_goal_m_s``, ``airspeed_m_s``, ``throttle_cmd``)."""
    base = autopilot_frame_sink(rec, **kwargs)
    g = rec.series(_v.AP_AIRSPEED_GOAL, _v.AP_AIRSPEED_MEAS, _v.AP_THROTTLE_CMD)

    def sink(f: Any) -> None:
        base(f)
        goal, meas, thr = g.values  # a flush replaces the lists
        g.times.append(float(f.t_s))
        g.walls.append(time.time())
        goal.append(float(f.airspeed_goal_m_s))
        meas.append(float(f.airspeed_m_s))
        thr.append(float(f.throttle_cmd) * 100.0)
        rec.tick()
    return sink
