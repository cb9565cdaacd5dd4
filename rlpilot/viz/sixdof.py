"""The 6-DOF flight in Rerun (imports rerun): the two processes' per-frame hooks, the series'
styles and the layout (the 3-D views of :mod:`rlpilot.viz.attitude3d` beside the time series).

Duck-typed, as :mod:`rlpilot.viz.sinks`: viz imports neither the simulator nor the autopilot.

- The sitl's frame (``SixDofSimFrame``): ``t_s``, ``phi_rad``, ``theta_rad``, ``psi_rad``,
  ``p_rad_s``, ``q_rad_s``, ``r_rad_s``, ``airspeed_m_s``, ``alpha_rad``, ``beta_rad``,
  ``north_m``, ``east_m``, ``alt_m`` (above the start), the actuators' positions ``aileron``,
  ``throttle``, ``rudder`` (norms: −1…1, throttle 0…1) and the elevator ``elevator_rad``.
- The autopilot's frame: ``t_s``, ``mode``, ``armed``, ``latency_ms``, the attitude as
  received ``phi_rad``, ``theta_rad`` (ATTITUDE), ``airspeed_m_s`` (VFR_HUD),
  the goals ``phi_goal_rad``, ``theta_goal_rad``, ``airspeed_goal_m_s``, the commands after
  the limits ``aileron_cmd``, ``throttle_cmd``, ``rudder_cmd`` (norms) and ``elevator_cmd_rad``,
  ``policy_raw`` (the actor's four outputs) and ``obs``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import rerun.blueprint as rrb

from rlpilot import viz as _v
from rlpilot.viz import attitude3d as a3
from rlpilot.viz.blueprint import ARMED_VIEW, MODE_VIEW, columns_blueprint, series_view

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.viz.recorder import Recorder

_DEG = 180.0 / math.pi
CHANNELS = ("aileron", "elevator", "throttle", "rudder")

SIM_SERIES = (_v.SIM_PHI, _v.SIM_THETA, _v.SIM_PSI, _v.SIM_P, _v.SIM_Q, _v.SIM_R, _v.SIM_AIRSPEED,
              _v.SIM_ALPHA, _v.SIM_BETA, _v.SIM_ALT, _v.SIM_AILERON, _v.SIM_ELEVATOR,
              _v.SIM_THROTTLE, _v.SIM_RUDDER)
AP_SERIES = (_v.AP_PHI_GOAL, _v.AP_THETA_GOAL, _v.AP_AIRSPEED_GOAL, _v.AP_PHI_MEAS, _v.AP_THETA_MEAS,
             _v.AP_AIRSPEED_MEAS, _v.AP_ROLL_ERROR, _v.AP_TRACKING_ERROR, _v.AP_AILERON_CMD,
             _v.AP_ELEVATOR_CMD, _v.AP_THROTTLE_CMD, _v.AP_RUDDER_CMD)


def policy_raw_path(channel: str) -> str:
    """The actor's raw output of one command, e.g. ``autopilot/policy_raw/aileron``."""
    return f"{_v.AP_POLICY_RAW}/{channel}"


STYLE: dict[str, tuple[str, tuple[int, int, int], float]] = {
    _v.SIM_PHI: ("φ (truth)", (31, 119, 180), 2.0),
    _v.AP_PHI_MEAS: ("φ received", (174, 199, 232), 1.0),
    _v.AP_PHI_GOAL: ("φ goal", (214, 39, 40), 1.5),
    _v.AP_ROLL_ERROR: ("φ goal − φ received", (214, 39, 40), 1.5),
    _v.SIM_PSI: ("ψ (truth)", (127, 127, 127), 1.5),
    _v.SIM_P: ("p (truth)", (31, 119, 180), 1.5),
    _v.SIM_R: ("r (truth)", (148, 103, 189), 1.5),
    _v.SIM_AIRSPEED: ("airspeed (truth)", (31, 119, 180), 2.0),
    _v.AP_AIRSPEED_MEAS: ("airspeed received", (174, 199, 232), 1.0),
    _v.AP_AIRSPEED_GOAL: ("airspeed goal", (214, 39, 40), 1.5),
    _v.SIM_ALPHA: ("α (truth)", (31, 119, 180), 1.5),
    _v.SIM_BETA: ("β (truth)", (255, 127, 14), 1.5),
    _v.SIM_ALT: ("altitude above the start (m)", (44, 160, 44), 1.5),
    _v.SIM_AILERON: ("aileron servo", (31, 119, 180), 2.0),
    _v.AP_AILERON_CMD: ("aileron command", (174, 199, 232), 1.0),
    _v.SIM_RUDDER: ("rudder servo", (44, 160, 44), 2.0),
    _v.AP_RUDDER_CMD: ("rudder command", (152, 223, 138), 1.0),
    _v.SIM_THROTTLE: ("throttle (engine)", (148, 103, 189), 2.0),
    _v.AP_THROTTLE_CMD: ("throttle command", (197, 176, 213), 1.0),
    **{policy_raw_path(c): (f"policy raw: {c}", col, 1.0) for c, col in zip(
        CHANNELS, ((31, 119, 180), (214, 39, 40), (148, 103, 189), (44, 160, 44)))},
}


def _log_styles(rec: Recorder, paths: Iterable[str]) -> None:
    for p in paths:
        if p in STYLE:
            rec.log_style(p, *STYLE[p])


def _shape(span_m: float | None, chord_m: float | None) -> tuple[float, float]:
    return (a3.DEFAULT_SPAN_M if span_m is None else float(span_m),
            a3.DEFAULT_CHORD_M if chord_m is None else float(chord_m))


def sim_frame_sink(rec: Recorder, *, span_m: float | None = None, chord_m: float | None = None,
                   path_every: int = 5) -> Callable[[Any], None]:
    """A callable for the 6-DOF ``Simulator.frame_sinks``: the truth as series, the body's
    pose and the path (module docstring); the static frames and the body's shape at once."""
    rec.layout_defaults = {"attitude3d": True}  # the first flush's layout, where nobody sends one
    g = rec.series(*SIM_SERIES)
    pose = a3.Pose3D(path_every)
    rec.add_group(pose)
    a3.log_static_world(rec.stream)
    a3.log_body_shape(rec.stream, *_shape(span_m, chord_m))
    _log_styles(rec, SIM_SERIES)
    add = pose.add

    def sink(f: Any) -> None:
        t = float(f.t_s)
        w = time.time()
        g.times.append(t)
        g.walls.append(w)
        phi, theta, psi = float(f.phi_rad), float(f.theta_rad), float(f.psi_rad)
        v = g.values
        v[0].append(phi * _DEG)
        v[1].append(theta * _DEG)
        v[2].append(psi * _DEG)
        v[3].append(float(f.p_rad_s) * _DEG)
        v[4].append(float(f.q_rad_s) * _DEG)
        v[5].append(float(f.r_rad_s) * _DEG)
        v[6].append(float(f.airspeed_m_s))
        v[7].append(float(f.alpha_rad) * _DEG)
        v[8].append(float(f.beta_rad) * _DEG)
        v[9].append(float(f.alt_m))
        v[10].append(float(f.aileron))
        v[11].append(float(f.elevator_rad) * _DEG)
        v[12].append(float(f.throttle) * 100.0)
        v[13].append(float(f.rudder))
        add(t, w, phi, theta, psi, float(f.north_m), float(f.east_m), float(f.alt_m))
        rec.tick()
    return sink


def _wrap(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def autopilot_frame_sink(rec: Recorder, *, policy_modes: Iterable[str] | None = None,
                         mode_labels: Mapping[str, str] | None = None,
                         obs_names: Sequence[str] | None = None, span_m: float | None = None,
                         chord_m: float | None = None) -> Callable[[Any], None]:
    """A callable for the 6-DOF ``AutopilotService.frame_sinks``: goals, what was received,
    the commands, mode and arming, latency, the policy's inputs and raw outputs while it flies
    (``policy_modes``, as :func:`rlpilot.viz.sinks.autopilot_frame_sink`), and the ghost: the
    goal roll and pitch (in MANUAL, which has no attitude target, the attitude received)."""
    rec.layout_defaults = {"attitude3d": True}
    g = rec.series(*AP_SERIES)
    raw = rec.series(*(policy_raw_path(c) for c in CHANNELS))
    ghost = a3.Ghost3D()
    rec.add_group(ghost)
    a3.log_static_world(rec.stream)
    a3.log_ghost_shape(rec.stream, *_shape(span_m, chord_m))
    _log_styles(rec, (*AP_SERIES, *raw.paths))
    raw_modes = None if policy_modes is None else frozenset(policy_modes)
    labels = dict(mode_labels or {})
    if obs_names:
        rec.set_obs_names(list(obs_names))
    numbers = _v.MODE_NUMBERS

    def sink(f: Any) -> None:
        t = float(f.t_s)
        w = time.time()
        mode = f.mode
        armed = getattr(f, "armed", None)
        phi, theta = float(f.phi_rad), float(f.theta_rad)
        phi_g, theta_g = float(f.phi_goal_rad), float(f.theta_goal_rad)
        g.times.append(t)
        g.walls.append(w)
        v = g.values
        v[0].append(phi_g * _DEG)
        v[1].append(theta_g * _DEG)
        v[2].append(float(getattr(f, "airspeed_goal_m_s", math.nan)))
        v[3].append(phi * _DEG)
        v[4].append(theta * _DEG)
        v[5].append(float(getattr(f, "airspeed_m_s", math.nan)))
        v[6].append(_wrap(phi_g - phi) * _DEG)
        v[7].append((theta_g - theta) * _DEG)
        v[8].append(float(f.aileron_cmd))
        v[9].append(float(f.elevator_cmd_rad) * _DEG)
        v[10].append(float(f.throttle_cmd) * 100.0)
        v[11].append(float(f.rudder_cmd))
        if mode == "MANUAL":  # no attitude target: the ghost sits on the attitude received
            ghost.add(t, w, phi, theta)
        else:
            ghost.add(t, w, phi_g, theta_g)
        flying = (raw_modes is None or mode in raw_modes) and armed is not False
        pr = getattr(f, "policy_raw", None)
        if flying and pr is not None and not isinstance(pr, (float, int)):
            vals = list(pr)
            if len(vals) == len(CHANNELS):
                raw.times.append(t)
                raw.walls.append(w)
                for lst, x in zip(raw.values, vals):
                    lst.append(float(x))
        rec.log_frame_state(t, w, mode=labels.get(mode, mode), armed=armed, mode_number=numbers.get(mode),
                            latency_ms=getattr(f, "latency_ms", None),
                            obs=getattr(f, "obs", None) if flying else None)
    return sink


def blueprint(*, policy: bool = True, figures: bool = False) -> rrb.Blueprint:
    """The 6-DOF layout: the 3-D views (chase, track), the goals and actuals of roll, pitch
    and airspeed, the surfaces and the throttle, rates and air data; the pilot's panels, the
    policy's inputs and raw outputs with a policy, the demo's table with ``figures``."""
    mid = rrb.Vertical(
        series_view("Roll φ: truth, received, goal (deg)", _v.SIM_PHI, _v.AP_PHI_MEAS, _v.AP_PHI_GOAL),
        series_view("Pitch θ: truth, received, goal (deg)", _v.SIM_THETA, _v.AP_THETA_MEAS, _v.AP_THETA_GOAL),
        series_view("Airspeed: truth, received, goal (m/s)", _v.SIM_AIRSPEED, _v.AP_AIRSPEED_MEAS,
                    _v.AP_AIRSPEED_GOAL),
        series_view("Aileron, rudder: servo and command (norm, −1…1)", _v.SIM_AILERON, _v.AP_AILERON_CMD,
                    _v.SIM_RUDDER, _v.AP_RUDDER_CMD),
        series_view("Elevator: command vs servo (deg)", _v.AP_ELEVATOR_CMD, _v.SIM_ELEVATOR),
        series_view("Throttle: command vs engine (%)", _v.AP_THROTTLE_CMD, _v.SIM_THROTTLE),
        series_view("Rates p, q, r (deg/s)", _v.SIM_P, _v.SIM_Q, _v.SIM_R),
        series_view("α, β (deg)", _v.SIM_ALPHA, _v.SIM_BETA),
        row_shares=[2, 2, 2, 1.5, 1.5, 1.5, 1.5, 1.5])
    right: list = [rrb.Horizontal(
        series_view(MODE_VIEW, _v.AP_MODE_NUMBER, y_range=(-1.0, 16.0)),
        series_view(ARMED_VIEW, _v.AP_ARMED, y_range=(-0.1, 1.1)), column_shares=[3, 2]),
        series_view("Altitude above the start (m)", _v.SIM_ALT)]
    shares = [1, 1]
    if policy:
        right += [rrb.TimeSeriesView(name="Policy inputs (observation, GUIDED)", origin="/",
                                     contents=[f"/{_v.AP_POLICY_OBS}/**"]),
                  rrb.TimeSeriesView(name="Policy raw outputs (-1…1)", origin="/",
                                     contents=[f"/{_v.AP_POLICY_RAW}/**"])]
        shares += [2, 1]
    right += [series_view("Decision latency (ms)", _v.AP_LATENCY),
              rrb.TextLogView(name="Events and mode", origin="/",
                              contents=[f"/{_v.EVENTS}/**", f"/{_v.AP_MODE}"])]
    shares += [1, 2]
    if figures:
        right.append(rrb.TextDocumentView(name="Step response", origin="/", contents=[f"/{_v.FIGURES}/**"]))
        shares.append(2)
    return columns_blueprint(a3.views_3d(), mid, rrb.Vertical(*right, row_shares=shares), column_shares=(5, 4, 3))
