"""The autopilot's simulator link: its socket, codec, who may speak on it, and the model
the simulator announced.

Who may speak (:class:`SimPort`): MAVLink 2 frames from system 1 with a component other
than 1, from one pinned address (the ``udpout`` target, or with ``udpin`` the first
address that sent such a frame, re-pinned only after ``REPIN_AFTER_S`` of silence from
it). Unsigned, that is all the link checks: any local process that can send from the
pinned address (a raw socket) is believed. Signed (``--signing-key`` on both processes),
a frame without a valid signature is dropped before it is decoded
(rlpilot/link/README.md, "What the simulator link trusts").

The model: both processes announce theirs (NAMED_VALUE_INT ``RLP_MODEL``), and a model
whose frames name an aircraft (6-DOF: ``frames.aircraft``) its aircraft too (``RLP_ACFT``).
While the simulator's model or aircraft is not ours, its frames are refused (not answered),
with one CRITICAL line.
"""

from __future__ import annotations

import logging
import math
import time

from rlpilot import models
from rlpilot.autopilot.failsafe import Event
from rlpilot.models import Model
from rlpilot.link import messages as M
from rlpilot.link.codec import Decoder, Encoder
from rlpilot.link.endpoint import UdpEndpoint
from rlpilot.link.signing import Signing

log = logging.getLogger("rlpilot.autopilot")

REPIN_AFTER_S = 2.0
MODEL_LOG_EVERY_S = 5.0


class SimPort:
    """The simulator link: its socket, codec and who may speak on it."""

    def __init__(self, endpoint: UdpEndpoint, signing: Signing | None):
        self.ep = endpoint
        self.enc = Encoder(M.AUTOPILOT_SYSTEM, M.AUTOPILOT_COMPONENT, signing, 0)
        # the most a simulator datagram holds: the 6-DOF frame (VFR_HUD, GLOBAL_POSITION_INT,
        # ATTITUDE) behind the model's and the aircraft's announcements
        self.dec = Decoder(signing, v1=False, own=(M.AUTOPILOT_SYSTEM, M.AUTOPILOT_COMPONENT), max_frames=5)
        self.pinned = endpoint.target          # udpout: fixed for good
        self.fixed = endpoint.target is not None
        self.last_heard = -math.inf
        self.foreign = 0      # datagrams from an address other than the pinned simulator
        self.not_sim = 0      # valid frames from a system/component that is no simulator
        self.repins = 0
        self.sim_model: int | None = None   # the announced model id
        self.model_refused = False
        self.sim_aircraft: int | None = None  # the announced aircraft id (6-DOF)
        self.aircraft_refused = False
        self._logged = -math.inf

    @property
    def refused(self) -> bool:
        return self.model_refused or self.aircraft_refused

    def announcement(self, model: Model, frames, t_ms: int = 0) -> bytes:
        """Our model (and the frames' aircraft, where they name one) as announced on this link."""
        out = self.enc.model(model.model_id, t_ms)
        if getattr(frames, "aircraft", None) is None:
            return out
        return out + self.enc.named_value_int(M.AIRCRAFT_VALUE_NAME, frames.aircraft_id, t_ms)

    def announced_aircraft(self, value: int, frames) -> Event | None:
        """The simulator announced aircraft id ``value``: refuse its frames while it is not the
        one ``frames`` fly (``frames.aircraft``); the event to tell, on a change."""
        if value == self.sim_aircraft or getattr(frames, "aircraft", None) is None:
            return None
        self.sim_aircraft = value
        same = value == frames.aircraft_id
        return self._judge("aircraft_refused", same, "aircraft_mismatch", "" if same else frames.aircraft_named(value),
                           frames.aircraft, "the simulator flies the aircraft %s, this autopilot %s: its frames are "
                                            "refused (start both with the same --aircraft)")

    def _judge(self, flag: str, same: bool, kind: str, theirs: str, ours: str, line: str) -> Event | None:
        """Refuse the simulator's frames (``flag``) while its announcement is not ours, in one
        error line (``line`` of theirs and ours); the event to tell, on a change."""
        if not same:
            setattr(self, flag, True)
            now = time.monotonic()
            if now - self._logged >= MODEL_LOG_EVERY_S:  # announcements flipping cost one line per 5 s
                self._logged = now
                log.error(line, theirs, ours)
            return Event(kind, f"sim flies {theirs}, autopilot {ours}: frames refused", "critical")
        if getattr(self, flag):
            setattr(self, flag, False)
            return Event(kind, f"sim flies {ours}: frames accepted", "notice")
        return None

    def admits(self, addr, now: float) -> bool:
        """May a datagram from ``addr`` be decoded at all?"""
        if addr == self.pinned:
            return True
        if self.fixed or (self.pinned is not None and now - self.last_heard <= REPIN_AFTER_S):
            self.foreign += 1
            return False
        return True

    def heard(self, addr, now: float) -> None:
        """A valid simulator frame came from ``addr``: (re)pin it."""
        if addr != self.pinned:
            if self.pinned is not None:
                self.repins += 1
            self.pinned = addr
        self.last_heard = now

    def announced(self, value: int, model: Model) -> Event | None:
        """The simulator announced model id ``value``: refuse its frames while it is not
        ``ours``; the event to tell, on a change."""
        if value == self.sim_model:
            return None
        self.sim_model = value
        known = models.by_id(value)
        theirs = f"unknown ({value})" if known is None else known.name
        return self._judge("model_refused", value == model.model_id, "model_mismatch", theirs, model.name,
                           "the simulator flies the %s model, this autopilot the %s model: its frames are refused "
                           "(start both with the same --model)")
