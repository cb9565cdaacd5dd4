"""``rlpilot eval``'s recording: the controllers overlaid on one plot (imports rerun).

Each controller's flights are ``eval/<controller>/theta_deg``, ``.../tracking_error_deg``
and ``.../elevator_deg``; the goal is logged once, ``eval/theta_goal_deg``. The cases of a
scenario lie one after another on ``sim_time`` and every controller flies them on the same
times, so one plot shows them side by side.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from rlpilot import viz as _v
from rlpilot.viz.blueprint import PALETTE, eval_blueprint

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.viz.recorder import Recorder

_RAD2DEG = 180.0 / math.pi


def entity_name(controller: str) -> str:
    """A controller's label as one entity-path part (``policies/x.safetensors`` → ``x.safetensors`` is the
    caller's; here anything but letters, digits, ``_``, ``-`` and ``.`` becomes ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", str(controller)) or "_"


class EvalOverlay:
    """Logs whole flights per controller on shared case times; sends eval's layout."""

    def __init__(self, rec: Recorder, controllers: Sequence[str]):
        self.rec = rec
        self.names = {c: entity_name(c) for c in controllers}
        self._goal_logged: set[int] = set()
        rec.send_blueprint(eval_blueprint(list(self.names.values())))
        rec.log_style(_v.EVAL_THETA_GOAL, "θ goal", (0, 0, 0), 1.5)
        for i, (c, n) in enumerate(self.names.items()):
            color = PALETTE[i % len(PALETTE)]
            rec.log_style(_v.eval_path(n, "theta_deg"), f"{c}: θ", color, 2.0)
            rec.log_style(_v.eval_path(n, "tracking_error_deg"), f"{c}: θ goal − θ", color, 1.5)
            rec.log_style(_v.eval_path(n, "elevator_deg"), f"{c}: elevator command", color, 1.5)

    def figures_path(self, controller: str) -> str:
        """Where ``controller``'s step-response table goes: ``figures/step_response/<name>``."""
        return f"{_v.FIGURES}/{self.names.get(controller) or entity_name(controller)}"

    def log_case(self, controller: str, t_s: Any, theta_rad: Any, theta_goal_rad: float,
                 t_cmd_s: Any, elevator_cmd_rad: Any) -> None:
        """One flight of ``controller``: θ at ``t_s``, its command at ``t_cmd_s`` (sim_time
        seconds, already placed at the case's start); the goal the first time a case's
        start is seen."""
        n = self.names.get(controller) or entity_name(controller)
        t = np.asarray(t_s, dtype=np.float64).ravel()
        th = np.asarray(theta_rad, dtype=np.float64).ravel() * _RAD2DEG
        goal_deg = float(theta_goal_rad) * _RAD2DEG
        self._send(_v.eval_path(n, "theta_deg"), t, th)
        self._send(_v.eval_path(n, "tracking_error_deg"), t, goal_deg - th)
        self._send(_v.eval_path(n, "elevator_deg"), np.asarray(t_cmd_s, dtype=np.float64).ravel(),
                   np.asarray(elevator_cmd_rad, dtype=np.float64).ravel() * _RAD2DEG)
        key = int(round(float(t[0]) * 1e6)) if t.size else 0
        if key not in self._goal_logged:
            self._goal_logged.add(key)
            self._send(_v.EVAL_THETA_GOAL, t, np.full(t.size, goal_deg))

    def _send(self, path: str, t: np.ndarray, values: np.ndarray) -> None:
        if t.size != values.size:
            raise ValueError(f"expected one value per time for {path}, got {values.size} "
                             f"for {t.size}")
        ns = np.rint(t * 1e9).astype(np.int64).view("m8[ns]")
        self.rec.stream.send_columns(path, indexes=[rr.TimeColumn(_v.TIMELINE, duration=ns)],
                                     columns=rr.Scalars.columns(scalars=values))
