"""The Recorder: one explicit rerun ``RecordingStream`` per process (imports rerun).

Per-frame calls (``log_sim``, ``log_autopilot``) only append floats to Python lists
(:class:`~rlpilot.viz.series.SeriesGroup`); the buffered frames go to rerun as columns
(``send_columns``) every ``batch_calls`` calls or ``batch_wall_s`` wall seconds, whichever
comes first, and rerun's own batcher encodes and writes them on its background thread. A
per-frame call therefore costs a microsecond or two and never waits on a sink (see
tools/bench_viz.py). Text (mode changes, events, figures) is rare and logged directly.
Every per-frame call and every text carries the wall clock (``wall_time``) beside ``sim_time``.
The layout (:mod:`rlpilot.viz.blueprint`) is sent by :meth:`Recorder.set_layout` (else at the first flush).
"""

from __future__ import annotations

import atexit
import logging
import math
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr

from rlpilot import viz as _v
from rlpilot.tables import to_markdown
from rlpilot.viz import sinks as _sinks
from rlpilot.viz.blueprint import STYLE, default_blueprint, obs_style
from rlpilot.viz.series import SeriesGroup, as_array
from rlpilot.viz.viewer import viewer_targets

log = logging.getLogger(__name__)

_RAD2DEG = 180.0 / math.pi

# our levels and MAVLink STATUSTEXT severities -> rerun TextLogLevel
_LEVELS = {
    "trace": "TRACE", "debug": "DEBUG", "info": "INFO", "notice": "INFO", "warn": "WARN",
    "warning": "WARN", "error": "ERROR", "critical": "CRITICAL", "alert": "CRITICAL",
    "emergency": "CRITICAL",
}


class Recorder:
    """Logs one process's part of a flight into a rerun recording.

    Arguments are SI; entity values are degrees (``*_deg``), ms, or raw. Every method is
    safe to call at the control rate. Build it with :func:`rlpilot.viz.open_recording`.
    """

    def __init__(self, stream: rr.RecordingStream, *, role: str, sinks: Sequence[str] = (),
                 batch_calls: int = 1024, batch_wall_s: float = 0.1) -> None:
        self.stream = stream
        self.role = role
        self.sinks = tuple(sinks)
        self.viewer_urls: tuple[str, ...] = ()  # the live viewers streamed to (children connect)
        self.batch_calls = int(batch_calls)
        self.batch_wall_s = float(batch_wall_s)
        self._sim = SeriesGroup(_v.SIM_THETA, _v.SIM_Q, _v.SIM_ELEVATOR)
        self._gust = SeriesGroup(_v.SIM_GUST)
        self._ap = SeriesGroup(_v.AP_THETA_GOAL, _v.AP_ELEVATOR_CMD)
        self._meas = SeriesGroup(_v.AP_THETA_MEAS, _v.AP_Q_MEAS, _v.AP_TRACKING_ERROR)
        self._state = SeriesGroup(_v.AP_MODE_NUMBER, _v.AP_ARMED)
        self._raw = SeriesGroup(_v.AP_POLICY_RAW)
        self._lat = SeriesGroup(_v.AP_LATENCY)
        self._obs: SeriesGroup | None = None  # the policy's inputs, named by set_obs_names
        self._groups: list[SeriesGroup] = [self._sim, self._gust, self._ap, self._meas,
                                           self._state, self._raw, self._lat]
        self._pending = 0
        self._last_flush = time.monotonic()
        self._mode: str | None = None
        self._closed = False
        self.send_blueprints = True  # False: another process sends the layout
        self._blueprint_sent = False
        self.layout_defaults: dict[str, bool] = {}  # set_layout's at the first flush (6-DOF sinks: 3-D)
        self._log_styling()
        atexit.register(self.close)

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def open(cls, *, role: str, application_id: str = _v.APPLICATION_ID,
             recording_id: str | None = None, spawn: bool = False,
             connect_url: str | None = None, save_path: str | None = None,
             send_blueprint: bool = True, port: int = _v.DEFAULT_VIEWER_PORT) -> Recorder | None:
        """Create the stream and its sinks; None if no sink is left (spawn failed alone)."""
        rid = str(recording_id) if recording_id else str(uuid.uuid4())
        stream = rr.RecordingStream(application_id, recording_id=rid)
        stream.set_log_time_enabled(False)  # one timeline: sim_time
        stream.set_log_tick_enabled(False)
        sinks: list[Any] = []
        urls, names = viewer_targets(spawn, connect_url, save_path, port)
        for url in urls:
            sinks.append(rr.GrpcSink(url))
        if save_path:
            sinks.append(rr.FileSink(str(save_path)))
            names.append(f"file {save_path}")
        if not sinks:
            stream.disconnect()
            return None
        stream.set_sinks(*sinks)  # the layout follows: set_layout, else the first flush
        # live: hand frames over every 0.1 s; file only: every 1 s (each hand-over wakes
        # rerun's threads, which a busy small machine shows as decision-latency outliers)
        rec = cls(stream, role=role, sinks=names, batch_wall_s=0.1 if urls else 1.0)
        rec.viewer_urls = tuple(urls)
        rec.send_blueprints = bool(send_blueprint)
        log.info("rerun: %s logging recording %s (%s) to %s", role, rid, application_id,
                 ", ".join(names))
        return rec

    @property
    def recording_id(self) -> str:
        return str(self.stream.get_recording_id())

    def _log_styling(self) -> None:
        for path, (name, color, width) in STYLE.items():
            self.log_style(path, name, color, width)

    def log_style(self, path: str, name: str, color: tuple[int, int, int], width: float) -> None:
        """A series' legend name, colour and width (static)."""
        self.stream.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)

    # -- layout ------------------------------------------------------------------------------
    def set_layout(self, *, gusts: bool = False, policy: bool = True, figures: bool = False,
                   airspeed: bool = False, longitudinal: bool = False, attitude3d: bool = False) -> None:
        """Send the default layout with the panels this flight has (no empty ones): gusts,
        the policy's inputs and output, the step-response table, the air-data panels
        (``airspeed``; ``longitudinal`` its old name); ``attitude3d``: the 6-DOF layout
        (:func:`rlpilot.viz.sixdof.blueprint`). A process knows its own side and assumes the
        other's default (the sitl flies no gusts, the autopilot a policy). Nothing is sent
        where another process sends the layout (--rerun-no-blueprint)."""
        if attitude3d:
            from rlpilot.viz.sixdof import blueprint

            return self.send_blueprint(blueprint(policy=policy, figures=figures))
        self.send_blueprint(default_blueprint(gusts=gusts, policy=policy, figures=figures,
                                              airspeed=airspeed or longitudinal))

    def send_blueprint(self, blueprint: Any) -> None:
        """Send ``blueprint`` as the active and default layout (unless blueprints are off)."""
        self._blueprint_sent = True
        if self.send_blueprints:
            self.stream.send_blueprint(blueprint, make_active=True, make_default=True)

    def series(self, *paths: str) -> SeriesGroup:
        """A new group of buffered scalar series, flushed with the others."""
        g = SeriesGroup(*paths)
        self._groups.append(g)
        return g

    def add_group(self, group: Any) -> None:  # an object with send(stream): the 3-D poses
        self._groups.append(group)

    def set_obs_names(self, names: Sequence[str]) -> None:
        """Name the policy's inputs: one series ``autopilot/policy_obs/<name>`` each."""
        if self._obs is not None and self._obs.paths == tuple(_v.policy_obs_path(n) for n in names):
            return
        if self._obs is not None:
            self._obs.send(self.stream)
            self._groups.remove(self._obs)
        self._obs = SeriesGroup(*(_v.policy_obs_path(n) for n in names))
        self._groups.append(self._obs)
        for i, n in enumerate(names):
            self.log_style(_v.policy_obs_path(n), *obs_style(n, i))

    # -- per frame ---------------------------------------------------------------------------
    def log_sim(self, t_s: float, theta_rad: float, q_rad_s: float, elevator_rad: float,
                alpha_gust_rad: float | None = None) -> None:
        """The simulator's truth at frame time ``t_s``: pitch, pitch rate, servo position, gust."""
        t = float(t_s)
        w = time.time()
        g = self._sim
        g.times.append(t)
        g.walls.append(w)
        th, qq, el = g.values
        th.append(float(theta_rad) * _RAD2DEG)
        qq.append(float(q_rad_s) * _RAD2DEG)
        el.append(float(elevator_rad) * _RAD2DEG)
        if alpha_gust_rad is not None:
            g = self._gust
            g.times.append(t)
            g.walls.append(w)
            g.values[0].append(float(alpha_gust_rad) * _RAD2DEG)
        self.tick()

    def log_autopilot(self, t_s: float, theta_goal_rad: float, elevator_cmd_rad: float,
                      policy_raw: float | Sequence[float] | None, latency_ms: float | None,
                      mode: str | None, *, theta_rad: float | None = None,
                      q_rad_s: float | None = None, armed: bool | None = None,
                      obs: Any = None, mode_number: float | None = None) -> None:
        """One decision: goal, command after limits, raw policy output, latency, mode; and,
        where given, the θ/q received (with the tracking error θ_goal − θ), the arming
        state, the policy's observation and the mode's number.

        ``policy_raw`` None (a classical controller), ``latency_ms`` None and ``obs`` None
        (no policy flies) are skipped; ``mode`` (with ", disarmed" when ``armed`` is False)
        is logged as text when it changes. ``mode_number`` defaults to
        :data:`rlpilot.viz.MODE_NUMBERS` of ``mode``.
        """
        t = float(t_s)
        w = time.time()
        g = self._ap
        g.times.append(t)
        g.walls.append(w)
        goal = float(theta_goal_rad)
        g.values[0].append(goal * _RAD2DEG)
        g.values[1].append(float(elevator_cmd_rad) * _RAD2DEG)
        if theta_rad is not None:
            g = self._meas
            g.times.append(t)
            g.walls.append(w)
            th = float(theta_rad)
            a, b, c = g.values
            a.append(th * _RAD2DEG)
            b.append(float(q_rad_s) * _RAD2DEG if q_rad_s is not None else math.nan)
            c.append((goal - th) * _RAD2DEG)
        if mode_number is None and mode is not None:
            mode_number = _v.MODE_NUMBERS.get(mode)
        if policy_raw is not None:
            if not isinstance(policy_raw, (float, int)):
                policy_raw = _first(policy_raw)
            g = self._raw
            g.times.append(t)
            g.walls.append(w)
            g.values[0].append(float(policy_raw))
        self.log_frame_state(t, w, mode=mode, armed=armed, mode_number=mode_number, latency_ms=latency_ms, obs=obs)

    def log_frame_state(self, t_s: float, wall_s: float, *, mode: str | None, armed: bool | None,
                        mode_number: float | None, latency_ms: float | None = None, obs: Any = None) -> None:
        """What every model's decision logs (:meth:`log_autopilot`, the 6-DOF sink): mode number,
        arming, latency, the policy's observation (None: none flies), the mode's text when it
        changes; then :meth:`tick`."""
        t = float(t_s)
        if mode_number is not None or armed is not None:
            g = self._state
            g.times.append(t)
            g.walls.append(wall_s)
            g.values[0].append(math.nan if mode_number is None else float(mode_number))
            g.values[1].append(math.nan if armed is None else float(bool(armed)))
        if obs is not None:
            vals = obs.tolist() if hasattr(obs, "tolist") else list(obs)
            g = self._obs
            if g is None or len(g.paths) != len(vals):
                self.set_obs_names([f"obs{i}" for i in range(len(vals))])
                g = self._obs
            g.times.append(t)
            g.walls.append(wall_s)
            for lst, x in zip(g.values, vals):
                lst.append(x)
        if latency_ms is not None:
            g = self._lat
            g.times.append(t)
            g.walls.append(wall_s)
            g.values[0].append(float(latency_ms))
        if mode is not None:
            label = mode if armed is None or armed else f"{mode}, disarmed"
            if label != self._mode:
                self._mode = label
                self._set_times(t, wall_s)
                self.stream.log(_v.AP_MODE, rr.TextLog(str(label), level="INFO"))
        self.tick()

    def _set_times(self, t_s: float, wall_s: float | None = None) -> None:
        self.stream.set_time(_v.TIMELINE, duration=float(t_s))
        self.stream.set_time(_v.WALL_TIMELINE, timestamp=time.time() if wall_s is None else wall_s)

    # -- whole traces at once (eval, demo: the flight is already in arrays) ---------------
    def log_sim_trace(self, t_s: Any, theta_rad: Any, q_rad_s: Any, elevator_rad: Any,
                      alpha_gust_rad: Any = None) -> None:
        """``log_sim`` for whole arrays (same length, or scalars); sent at once."""
        t = np.asarray(t_s, dtype=np.float64).ravel()
        cols = [as_array(x, len(t)) * _RAD2DEG for x in (theta_rad, q_rad_s, elevator_rad)]
        gust = None if alpha_gust_rad is None else as_array(alpha_gust_rad, len(t)) * _RAD2DEG
        self._sim.extend(t, cols)
        if gust is not None:
            self._gust.extend(t, [gust])
        self.flush_buffers()

    def log_autopilot_trace(self, t_s: Any, theta_goal_rad: Any, elevator_cmd_rad: Any,
                            policy_raw: Any = None, latency_ms: Any = None) -> None:
        """``log_autopilot`` for whole arrays (no mode: use ``log_event``); sent at once."""
        t = np.asarray(t_s, dtype=np.float64).ravel()
        cols = [as_array(x, len(t)) * _RAD2DEG for x in (theta_goal_rad, elevator_cmd_rad)]
        raw = None if policy_raw is None else as_array(policy_raw, len(t))
        lat = None if latency_ms is None else as_array(latency_ms, len(t))
        self._ap.extend(t, cols)
        if raw is not None:
            self._raw.extend(t, [raw])
        if lat is not None:
            self._lat.extend(t, [lat])
        self.flush_buffers()

    # -- adapters for the processes' per-frame hooks (duck-typed: viz imports neither) ------
    def sim_frame_sink(self, gusts: bool, airspeed: bool = False, *, attitude3d: bool = False,
                       **shape: Any) -> Callable[[Any], None]:
        """A callable for ``Simulator.frame_sinks`` (:mod:`rlpilot.viz.sinks`; ``attitude3d``:
        the 6-DOF frame's, :func:`rlpilot.viz.sixdof.sim_frame_sink` with ``shape``)."""
        if attitude3d:
            from rlpilot.viz import sixdof
            return sixdof.sim_frame_sink(self, **shape)
        return (_sinks.airspeed_sim_frame_sink if airspeed else _sinks.sim_frame_sink)(self, gusts)

    def autopilot_frame_sink(self, *, policy_modes: Iterable[str] | None = None,
                             mode_labels: Mapping[str, str] | None = None,
                             obs_names: Sequence[str] | None = None, airspeed: bool = False,
                             attitude3d: bool = False, **shape: Any) -> Callable[[Any], None]:
        """A callable for ``AutopilotService.frame_sinks`` (:mod:`rlpilot.viz.sinks`; ``attitude3d``:
        the 6-DOF frame's, :func:`rlpilot.viz.sixdof.autopilot_frame_sink` with ``shape``)."""
        make = _sinks.airspeed_autopilot_frame_sink if airspeed else _sinks.autopilot_frame_sink
        if attitude3d:
            from rlpilot.viz import sixdof
            make = sixdof.autopilot_frame_sink
        return make(self, policy_modes=policy_modes, mode_labels=mode_labels, obs_names=obs_names, **shape)

    def eval_overlay(self, controllers: Sequence[str]) -> Any:
        """eval's overlay (:class:`rlpilot.viz.overlay.EvalOverlay`): sends its layout."""
        from rlpilot.viz.overlay import EvalOverlay

        return EvalOverlay(self, controllers)

    def event_sink(self) -> Callable[[float, str, str], None]:
        """A callable ``(t_s, text, severity)`` for event hooks (failsafes, STATUSTEXT);
        unknown severities are logged as INFO rather than raising in a flight."""
        def sink(t_s: float, text: str, severity: str = "info") -> None:
            lvl = str(severity).lower()
            self.log_event(t_s, text, lvl if lvl in _LEVELS else "info")
        return sink

    def tick(self) -> None:
        self._pending += 1
        if self._pending >= self.batch_calls:
            self.flush_buffers()
        elif self._pending & 7 == 0 and time.monotonic() - self._last_flush >= self.batch_wall_s:
            self.flush_buffers()

    # -- rare --------------------------------------------------------------------------------
    def log_event(self, t_s: float, text: str, level: str = "info") -> None:
        """A failsafe, STATUSTEXT or start/stop event on ``events/<role>``."""
        lvl = _LEVELS.get(str(level).lower())
        if lvl is None:
            raise ValueError(f"expected level in {sorted(_LEVELS)}, got {level!r}")
        self._set_times(t_s)
        self.stream.log(f"{_v.EVENTS}/{self.role}", rr.TextLog(str(text), level=lvl))

    def log_figures(self, table: Mapping[str, Any] | Iterable[Mapping[str, Any]], *,
                    title: str = "Step response", t_s: float | None = None,
                    path: str = _v.FIGURES) -> None:
        """The step-response figures of eval/demo as a markdown table (``figures/step_response``).

        ``table``: rows (an iterable of dicts with the same keys), a dict of columns
        (``{"overshoot_pct": [..], ...}``), or a dict of rows (``{"0→3°": {...}, ...}``).
        Static unless ``t_s`` is given; ``path`` e.g. ``figures/step_response/<controller>``.
        """
        md = f"# {title}\n\n" + to_markdown(table)
        if t_s is None:
            self.stream.log(path, rr.TextDocument(md, media_type="text/markdown"), static=True)
        else:
            self._set_times(t_s)
            self.stream.log(path, rr.TextDocument(md, media_type="text/markdown"))

    def flush_buffers(self) -> None:
        """Hand the buffered frames to rerun (non-blocking: rerun encodes in the background)."""
        self._pending = 0
        self._last_flush = time.monotonic()
        if not self._blueprint_sent:
            self.set_layout(**self.layout_defaults)
        for g in self._groups:
            g.send(self.stream)

    def close(self, timeout_s: float = 2.0) -> None:
        """Send what is buffered, flush every sink and finish the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            atexit.unregister(self.close)
        except Exception:  # noqa: BLE001
            pass
        try:
            self.flush_buffers()
            self.stream.flush(timeout_sec=timeout_s)
        except Exception as exc:  # noqa: BLE001 - e.g. a viewer that went away; the file is fine
            first = (str(exc).strip().splitlines() or [""])[0]
            log.warning("rerun: %s could not flush every sink (%s)", self.role, first)
        finally:
            self.stream.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _first(x: Any) -> float:
    try:
        a = np.asarray(x, dtype=float).ravel()
        return float(a[0]) if a.size else math.nan
    except Exception:  # noqa: BLE001
        return math.nan
