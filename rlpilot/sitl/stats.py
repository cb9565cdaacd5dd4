"""What a simulator run counts (``rlpilot sitl --stats FILE`` writes :meth:`SitlStats.as_dict`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SitlStats:
    frames: int = 0
    resent: int = 0
    missed: int = 0             # free-running: frames stepped without their own reply
    stale: int = 0              # replies for another frame than the one awaited (or already used)
    foreign: int = 0            # datagrams from an address other than the autopilot's
    pwm_clamped: int = 0
    trim_holds: int = 0         # free-running: times the elevator went to trim
    model_refused: bool = False  # the autopilot announced another model: its replies are not flown
    aircraft_refused: bool = False  # 6-DOF: the autopilot announced another aircraft: the same
    wall_s: float = 0.0
    sim_s: float = 0.0
    jitter_ms: list[float] = field(default_factory=list)  # free-running: send time - schedule

    def speedup(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict:
        j = np.asarray(self.jitter_ms) if self.jitter_ms else None
        return {
            "frames": self.frames, "resent": self.resent, "missed": self.missed, "stale": self.stale,
            "foreign": self.foreign, "model_refused": self.model_refused,
            "aircraft_refused": self.aircraft_refused,
            "pwm_clamped": self.pwm_clamped, "trim_holds": self.trim_holds, "wall_s": self.wall_s,
            "sim_s": self.sim_s, "speedup": self.speedup(),
            "jitter_p50_ms": None if j is None else float(np.percentile(j, 50)),
            "jitter_p99_ms": None if j is None else float(np.percentile(j, 99)),
            "jitter_max_ms": None if j is None else float(j.max()),
        }
