"""Live traces and recordings in Rerun (the only package that imports ``rerun``).

Importing this package is cheap: ``rerun`` is imported only inside :func:`open_recording`
(and the reader/merge helpers), so a process started without a ``--rerun-*`` flag neither
loads the SDK nor logs anything.

Typical use in a process (see docs/viz.md for the recommended call sites)::

    from rlpilot import viz

    viz.add_rerun_arguments(parser)            # --rerun-spawn/--rerun-connect/--rerun-save/...
    ...
    rec = viz.open_recording(args, role="sitl")  # None without a rerun flag
    ...
    if rec is not None:
        rec.log_sim(t_s, theta_rad, q_rad_s, elevator_rad, alpha_gust_rad)
    ...
    if rec is not None:
        rec.close()

Units: every argument is SI (rad, rad/s, s); the recorder converts to degrees, which is what
the entity names say (``sim/theta_deg``).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import uuid
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.viz.recorder import Recorder

log = logging.getLogger(__name__)

APPLICATION_ID = "rlpilot"
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
"""The local viewer's gRPC proxy (what ``rerun`` listens on by default)."""
DEFAULT_VIEWER_PORT = 9876
TIMELINE = "sim_time"
"""The main timeline: simulated seconds, from the frame's time (a duration)."""
WALL_TIMELINE = "wall_time"
"""Beside it: the wall clock (a timestamp) at which the sitl/autopilot logged each frame."""

ROLES = ("sitl", "autopilot", "eval", "demo")

# --- entity paths: the one place they are spelled ------------------------------------------
SIM_THETA = "sim/theta_deg"
SIM_Q = "sim/q_deg_s"
SIM_ELEVATOR = "sim/elevator_deg"  # the servo's actual position
SIM_GUST = "sim/gust_deg"  # gust angle of attack, only when gusts are on
AP_THETA_GOAL = "autopilot/theta_goal_deg"
AP_ELEVATOR_CMD = "autopilot/elevator_cmd_deg"  # the command after ElevatorLimits
AP_THETA_MEAS = "autopilot/theta_meas_deg"  # θ as received in ATTITUDE (noise included)
AP_Q_MEAS = "autopilot/q_meas_deg_s"  # q as received in ATTITUDE (noise included)
AP_TRACKING_ERROR = "autopilot/tracking_error_deg"  # θ_goal − θ received
AP_POLICY_RAW = "autopilot/policy_raw"  # the actor's raw output in [-1, 1]
AP_POLICY_OBS = "autopilot/policy_obs"  # + "/<name>": the observation, one series a component
AP_LATENCY = "autopilot/decision_latency_ms"
AP_MODE = "autopilot/mode"  # TextLog, logged when the mode or the arming state changes
AP_MODE_NUMBER = "autopilot/mode_number"  # 0 MANUAL, 5 FBWA, 15 GUIDED (ArduPlane's numbers)
AP_ARMED = "autopilot/armed"  # 1 armed, 0 disarmed
# the longitudinal model (--model longitudinal) adds:
SIM_AIRSPEED = "sim/airspeed_m_s"
SIM_ALT = "sim/alt_m"  # above the start
SIM_CLIMB = "sim/climb_m_s"
SIM_ALPHA = "sim/alpha_deg"
SIM_THROTTLE = "sim/throttle_pct"  # the engine's actual throttle
AP_AIRSPEED_GOAL = "autopilot/airspeed_goal_m_s"
AP_AIRSPEED_MEAS = "autopilot/airspeed_meas_m_s"  # as received in VFR_HUD
AP_THROTTLE_CMD = "autopilot/throttle_cmd_pct"  # the command after ThrottleLimits
# the 6-DOF model (--model 6dof) adds (aileron, rudder in JSBSim's norms, -1..1; the elevator in
# degrees on sim/elevator_deg, autopilot/elevator_cmd_deg; rlpilot.viz.sixdof):
SIM_PHI = "sim/phi_deg"
SIM_PSI = "sim/psi_deg"
SIM_P = "sim/p_deg_s"
SIM_R = "sim/r_deg_s"
SIM_BETA = "sim/beta_deg"
SIM_AILERON = "sim/aileron_norm"  # the servos' actual positions
SIM_RUDDER = "sim/rudder_norm"
AP_PHI_GOAL = "autopilot/phi_goal_deg"
AP_PHI_MEAS = "autopilot/phi_meas_deg"  # φ as received in ATTITUDE
AP_ROLL_ERROR = "autopilot/roll_error_deg"  # φ goal − φ received (wrapped)
AP_AILERON_CMD = "autopilot/aileron_cmd_norm"  # the commands after the limits
AP_RUDDER_CMD = "autopilot/rudder_cmd_norm"
# and the 3-D view (rlpilot.viz.attitude3d): world (NED), world/aircraft, world/aircraft/body,
# world/aircraft/ghost, world/path
EVENTS = "events"  # TextLog: failsafes, STATUSTEXT, starts/stops
FIGURES = "figures/step_response"  # TextDocument (markdown table); eval: + "/<controller>"
EVAL = "eval"  # eval's overlay: eval/theta_goal_deg and eval/<controller>/<series>
EVAL_THETA_GOAL = "eval/theta_goal_deg"
EVAL_SERIES = ("theta_deg", "tracking_error_deg", "elevator_deg")  # per controller

MODE_NUMBERS = {"MANUAL": 0, "FBWA": 5, "GUIDED": 15}
"""The autopilot's modes as numbers (``autopilot/mode_number``; rlpilot.autopilot.modes)."""


def policy_obs_path(name: str) -> str:
    """The entity of one observation component, e.g. ``autopilot/policy_obs/err_scaled``."""
    return f"{AP_POLICY_OBS}/{name}"


def eval_path(controller: str, series: str) -> str:
    """eval's entity of one controller's series, e.g. ``eval/lqr/theta_deg``."""
    return f"{EVAL}/{controller}/{series}"


SIM_ENTITIES = (SIM_THETA, SIM_Q, SIM_ELEVATOR, SIM_GUST)
AUTOPILOT_ENTITIES = (AP_THETA_GOAL, AP_ELEVATOR_CMD, AP_THETA_MEAS, AP_Q_MEAS, AP_TRACKING_ERROR,
                      AP_POLICY_RAW, AP_LATENCY, AP_MODE, AP_MODE_NUMBER, AP_ARMED)

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_CONNECT_URL",
    "TIMELINE",
    "WALL_TIMELINE",
    "Recorder",
    "add_rerun_arguments",
    "open_recording",
    "rerun_requested",
    "new_recording_id",
    "read_recording",
    "merge_recordings",
    "rerun_args_for_child",
    "RecordingError",
    "check_save_path",
]


def add_rerun_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the Rerun flags to a verb's parser (sitl, autopilot, eval, demo).

    Without any of ``--rerun-spawn``, ``--rerun-connect``, ``--rerun-save`` nothing is logged.
    The sinks combine: e.g. ``--rerun-spawn --rerun-save flight.rrd`` streams live and saves.
    """
    g = parser.add_argument_group("Rerun (live traces and recordings)")
    g.add_argument(
        "--rerun-spawn", action="store_true",
        help="start a Rerun viewer and stream to it (a warning, and logging goes on to the "
             "other sinks, where no viewer can start)")
    g.add_argument(
        "--rerun-connect", nargs="?", const=DEFAULT_CONNECT_URL, default=None, metavar="URL",
        help=f"stream to a running Rerun viewer (default {DEFAULT_CONNECT_URL})")
    g.add_argument(
        "--rerun-save", default=None, metavar="PATH.rrd",
        help="save the recording to this .rrd file (open it with `rerun PATH.rrd`)")
    g.add_argument(
        "--recording-id", default=None, metavar="ID",
        help="Rerun recording id shared by the processes of one flight (demo passes one to "
             "both); default: a new random id")
    g.add_argument(
        "--application-id", default=APPLICATION_ID, metavar="NAME",
        help=f"Rerun application id (default {APPLICATION_ID!r})")
    g.add_argument(
        "--rerun-no-blueprint", action="store_true",
        help="send no layout with the recording (the process that started this one sends it, "
             "knowing both sides: demo does)")


def rerun_requested(args: argparse.Namespace) -> bool:
    """True when any Rerun sink flag was given."""
    return bool(getattr(args, "rerun_spawn", False) or getattr(args, "rerun_connect", None)
                or getattr(args, "rerun_save", None))


def new_recording_id() -> str:
    """A fresh recording id (what ``demo`` passes to both of its processes)."""
    return str(uuid.uuid4())


def rerun_args_for_child(args: argparse.Namespace, *, save_path: str | None = None,
                         recording_id: str | None = None, spawn: bool = False,
                         viewer_urls: Sequence[str] | None = None,
                         blueprint: bool = True) -> list[str]:
    """Command-line flags that make a child process log into the same recording.

    ``demo`` uses it: the child connects to the viewer the parent asked for (``spawn`` is
    turned into a connect to the local viewer unless ``spawn=True``), saves to ``save_path``
    if given, and shares ``recording_id`` (default ``args.recording_id``).
    ``viewer_urls`` (the parent's ``Recorder.viewer_urls``, the viewers it really streams
    to) replaces what the flags say: the child connects to the first of them, and to none
    when it is empty (e.g. the parent's ``--rerun-spawn`` found no display).
    ``blueprint=False`` adds ``--rerun-no-blueprint`` (the parent sends the layout).
    """
    out: list[str] = []
    if viewer_urls is not None:
        if viewer_urls:
            out += ["--rerun-connect", str(viewer_urls[0])]
    elif spawn and getattr(args, "rerun_spawn", False):
        out.append("--rerun-spawn")
    elif getattr(args, "rerun_spawn", False):
        out += ["--rerun-connect", DEFAULT_CONNECT_URL]
    if viewer_urls is None and getattr(args, "rerun_connect", None):
        if "--rerun-connect" not in out:
            out += ["--rerun-connect", args.rerun_connect]
    if save_path is not None:
        out += ["--rerun-save", str(save_path)]
    rid = recording_id if recording_id is not None else getattr(args, "recording_id", None)
    if rid:
        out += ["--recording-id", str(rid)]
    app = getattr(args, "application_id", None)
    if app and app != APPLICATION_ID:
        out += ["--application-id", app]
    if not blueprint and out:
        out.append("--rerun-no-blueprint")
    return out


def viewer_unavailable_reason(executable: str | None = None) -> str | None:
    """Why a viewer window cannot start here, or None if it may (checked before spawning)."""
    exe = executable or rerun_executable()
    if not exe:
        return "the `rerun` viewer executable is not on PATH"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY/WAYLAND_DISPLAY unset)"
    return None


def rerun_executable() -> str | None:
    """The Rerun CLI/viewer binary: the one shipped with rerun-sdk (``rerun_cli``, same
    version as the SDK, run directly rather than through its Python wrapper), else ``rerun``
    on PATH, else next to this interpreter (a venv's bin/)."""
    import importlib.util
    import shutil

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin and sys.platform != "darwin":
        suffix = ".exe" if sys.platform.startswith("win") else ""
        cand = os.path.join(os.path.dirname(spec.origin), "rerun" + suffix)
        if os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    exe = shutil.which("rerun")
    if exe:
        return exe
    cand = os.path.join(os.path.dirname(sys.executable), "rerun")
    return cand if os.path.isfile(cand) and os.access(cand, os.X_OK) else None


def open_recording(args: argparse.Namespace, role: str, *,
                   send_blueprint: bool = True) -> "Recorder | None":
    """Open the Recorder the flags ask for, or return None when no Rerun flag is given.

    ``role`` names the process ("sitl", "autopilot", "eval", "demo"); processes of one flight
    pass the same ``--recording-id`` (and application id) and end up in one recording.
    ``--rerun-spawn`` where no viewer can start logs ONE warning line and logging goes on to
    the other sinks; if there is none, None is returned.
    """
    if not rerun_requested(args):
        return None
    save = getattr(args, "rerun_save", None)
    if save:
        check_save_path(save)
    from rlpilot.viz.recorder import Recorder  # imports rerun

    try:
        return Recorder.open(
            role=role,
            application_id=getattr(args, "application_id", None) or APPLICATION_ID,
            recording_id=getattr(args, "recording_id", None),
            spawn=bool(getattr(args, "rerun_spawn", False)),
            connect_url=getattr(args, "rerun_connect", None),
            save_path=save,
            send_blueprint=send_blueprint and not getattr(args, "rerun_no_blueprint", False),
        )
    except RuntimeError as exc:  # rerun's own errors (a sink that cannot open): one line
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RecordingError(f"rerun: cannot open the recording ({first})") from None


class RecordingError(ValueError):
    """A Rerun flag that cannot be honoured (bad --rerun-save path, a sink rerun refuses)."""


def check_save_path(path: str | os.PathLike[str]) -> str:
    """``--rerun-save``'s path: ends in .rrd, in a directory that exists (else RecordingError)."""
    p = os.fspath(path)
    if not p.lower().endswith(".rrd"):
        raise RecordingError(f"expected --rerun-save PATH.rrd, got {p!r}")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise RecordingError(f"expected --rerun-save in an existing directory, got {p!r} "
                             f"({parent} does not exist)")
    if os.path.isdir(p):
        raise RecordingError(f"expected --rerun-save to name a file, got the directory {p!r}")
    return p


def read_recording(path: str | os.PathLike[str], **kwargs: Any) -> dict[str, Any]:
    """Read a saved .rrd back with rerun's own reader: ``{entity_path: (times_s, values)}``.

    Scalar entities give float arrays, text logs lists of str; times are ``sim_time`` in
    seconds (static data gets time NaN; ``timeline=WALL_TIMELINE``: seconds since the
    epoch). See :func:`rlpilot.viz.reader.read_recording`.
    """
    from rlpilot.viz.reader import read_recording as _read

    return _read(path, **kwargs)


def merge_recordings(paths: list[str | os.PathLike[str]], out_path: str | os.PathLike[str]) -> None:
    """Merge several .rrd files (e.g. sitl's and autopilot's) into one with ``rerun rrd merge``.

    Files with the same application and recording id become ONE recording in the output.
    """
    from rlpilot.viz.reader import merge_recordings as _merge

    _merge(paths, out_path)


def __getattr__(name: str) -> Any:  # lazy `from rlpilot.viz import Recorder`
    if name == "Recorder":
        from rlpilot.viz.recorder import Recorder

        return Recorder
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
