"""Failsafe logic of the autopilot process, free of I/O so it can be tested alone.

- :class:`LinkWatch`: GCS loss (once a GCS HEARTBEAT has been heard, ``gcs_timeout_s``
  without one) and attitude loss (``attitude_timeout_s`` without an ATTITUDE from the
  simulator, once a first frame was answered; VFR_HUD loss likewise: never before the
  simulator's first frame, whatever came before it). Each returns :class:`Event` objects when a failsafe is entered or left;
  the service acts on them (target back to 0°, STATUSTEXT, HEARTBEAT status).
- :class:`EventLimiter`: rate limit for the announcements of flapping events.
- :func:`check_target`: what to do with a requested pitch target (accept, clamp to the
  envelope, or refuse a malformed one).

Times are seconds of a monotonic clock passed in by the caller.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from rlpilot.link.messages import IGNORE_ATTITUDE, quaternion_pitch

log = logging.getLogger(__name__)

GCS_LOST = "gcs_lost"
GCS_REGAINED = "gcs_regained"
ATTITUDE_LOST = "attitude_lost"
ATTITUDE_REGAINED = "attitude_regained"
HUD_LOST = "hud_lost"
HUD_REGAINED = "hud_regained"


@dataclass(frozen=True)
class Event:
    """Something a pilot must know: ``kind`` (one of the constants above), the
    STATUSTEXT ``text`` (over 50 characters it goes in chunks, at most 199) and its
    ``severity`` name."""

    kind: str
    text: str
    severity: str = "info"


#: the shortest timeouts that make sense: attitude comes every 20 ms, a GCS HEARTBEAT every 1 s
MIN_ATTITUDE_TIMEOUT_S = 0.1
MIN_GCS_TIMEOUT_S = 1.0
MAX_TIMEOUT_S = 3600.0


def check_timeouts(gcs_timeout_s: float, attitude_timeout_s: float) -> None:
    """Raise ValueError (one line) unless both failsafe timeouts are sane numbers."""
    for name, v, lo in (("GCS timeout", gcs_timeout_s, MIN_GCS_TIMEOUT_S),
                        ("attitude timeout", attitude_timeout_s, MIN_ATTITUDE_TIMEOUT_S)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= MAX_TIMEOUT_S):
            raise ValueError(f"expected a {name} of {lo:g}..{MAX_TIMEOUT_S:g} s, got {v!r}")


class LinkWatch:
    """GCS-loss and attitude-loss failsafes."""

    def __init__(self, gcs_timeout_s: float = 5.0, attitude_timeout_s: float = 0.5):
        check_timeouts(gcs_timeout_s, attitude_timeout_s)
        self.gcs_timeout_s = gcs_timeout_s
        self.attitude_timeout_s = attitude_timeout_s
        self.last_gcs: float | None = None
        self.last_attitude: float | None = None
        self.pending: list[Event] = []
        self.gcs_lost = False
        self.attitude_lost = False
        #: longitudinal: VFR_HUD (airspeed) loss after the attitude timeout, once one was heard
        self.last_hud: float | None = None
        self.hud_lost = False

    @property
    def critical(self) -> bool:
        """True while any failsafe holds (HEARTBEAT says MAV_STATE_CRITICAL)."""
        return self.gcs_lost or self.attitude_lost or self.hud_lost

    def hud_seen(self, now: float) -> None:
        self.last_hud = now
        if self.hud_lost:
            self.hud_lost = False
            self.pending.append(Event(HUD_REGAINED, "VFR_HUD regained: airspeed back", "notice"))

    def gcs_heartbeat(self, now: float) -> list[Event]:
        self.last_gcs = now
        if self.gcs_lost:
            self.gcs_lost = False
            return [Event(GCS_REGAINED, "GCS regained: failsafe cleared", "notice")]
        return []

    def attitude(self, now: float) -> list[Event]:
        self.last_attitude = now
        if self.attitude_lost:
            self.attitude_lost = False
            return [Event(ATTITUDE_REGAINED, "attitude regained: failsafe cleared", "notice")]
        return []

    def update(self, now: float) -> list[Event]:
        events, self.pending = self.pending, []
        if (not self.hud_lost and self.last_hud is not None and self.last_attitude is not None
                and now - self.last_hud > self.attitude_timeout_s):
            self.hud_lost = True
            events.append(Event(HUD_LOST, f"VFR_HUD lost {self.attitude_timeout_s:g}s: throttle held",
                                "critical"))
        if (not self.gcs_lost and self.last_gcs is not None
                and now - self.last_gcs > self.gcs_timeout_s):
            self.gcs_lost = True
            events.append(Event(GCS_LOST, f"GCS lost {self.gcs_timeout_s:g}s: pitch target 0 deg",
                                "critical"))
        if (not self.attitude_lost and self.last_attitude is not None
                and now - self.last_attitude > self.attitude_timeout_s):
            self.attitude_lost = True
            events.append(Event(ATTITUDE_LOST, f"attitude lost {self.attitude_timeout_s:g}s: CRITICAL",
                                "critical"))
        return events


LIMIT_TOLERANCE_RAD = 1e-6


@dataclass(frozen=True)
class TargetDecision:
    """Outcome of a requested pitch target: ``accepted`` with the ``pitch_rad`` now
    active (``clamped`` if the envelope cut it), or refused with ``reason``."""

    accepted: bool
    pitch_rad: float = 0.0
    requested_rad: float = 0.0
    clamped: bool = False
    reason: str = ""


def check_target(q, type_mask: int, pitch_limit_rad: "float | tuple[float, float]",
                 attitude_ignore_bit: int = IGNORE_ATTITUDE, unit_tolerance: float = 0.01) -> TargetDecision:
    """Validate a SET_ATTITUDE_TARGET: refuse NaN/inf, |q| off unit by more than 1 %, or
    the attitude-ignore bit; clamp the Euler pitch of ``q`` to the envelope
    (±``pitch_limit_rad``, or a ``(low, high)`` range in rad)."""
    if type_mask & attitude_ignore_bit:
        return TargetDecision(False, reason=f"attitude ignored (type_mask 0x{type_mask:02X})")
    try:
        w, x, y, z = (float(v) for v in q)
    except (TypeError, ValueError):
        return TargetDecision(False, reason="q is not 4 numbers")
    if not all(math.isfinite(v) for v in (w, x, y, z)):
        return TargetDecision(False, reason="NaN/inf in q")
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if abs(norm - 1.0) > unit_tolerance:
        return TargetDecision(False, reason=f"|q|={norm:.3f}, expected 1")
    pitch = quaternion_pitch((w / norm, x / norm, y / norm, z / norm))
    lo, hi = ((-pitch_limit_rad, pitch_limit_rad) if isinstance(pitch_limit_rad, (int, float))
              else pitch_limit_rad)
    if pitch > hi or pitch < lo:
        bound = hi if pitch > hi else lo
        # a target *at* the limit may come back a hair beyond it (float32 quaternion): no warning
        beyond = abs(pitch - bound) > LIMIT_TOLERANCE_RAD
        return TargetDecision(True, bound, pitch, clamped=beyond)
    return TargetDecision(True, pitch, pitch)


class EventLimiter:
    """Rate limit for announcements (STATUSTEXT) per event kind: a token bucket of
    ``burst`` events refilled at ``per_s``; what it holds back is counted and reported
    with the next one let through, so a flapping failsafe or a flood of clamped targets
    cannot flood the ground station."""

    def __init__(self, burst: int = 5, per_s: float = 1.0):
        self.burst = burst
        self.per_s = per_s
        self._state: dict[str, list[float]] = {}  # kind -> [tokens, last time, suppressed]

    def allow(self, kind: str, now: float) -> tuple[bool, int]:
        """(let it through?, how many of this kind were held back since the last one)."""
        st = self._state.get(kind)
        if st is None:
            st = self._state[kind] = [float(self.burst), now, 0]
        tokens = min(float(self.burst), st[0] + (now - st[1]) * self.per_s)
        st[1] = now
        if tokens >= 1.0:
            st[0] = tokens - 1.0
            held, st[2] = int(st[2]), 0
            return True, held
        st[0] = tokens
        st[2] += 1
        return False, 0
