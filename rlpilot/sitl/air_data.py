"""The simulator loop's air-data frames: an aircraft with airspeed and a throttle (the
longitudinal model, ``rlpilot sitl --model longitudinal``).

The same loops as :class:`~rlpilot.sitl.loop.Simulator` (lockstep, free-running, who
may answer, the echo check); each frame sends VFR_HUD (true airspeed, groundspeed,
heading 0, throttle [%], altitude above the start [m], climb [m/s]) and then ATTITUDE,
which keys the frame, in one datagram; a resend repeats both. The reply's servo2 is the
elevator and servo3 the throttle (1100 µs = 0 % … 1900 µs = 100 %). Silent autopilot
(free-running): the plant's own trim for its airspeed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rlpilot.link.messages import ServoOutputRaw
from rlpilot.link.pwm import ThrottlePwm
from rlpilot.sitl.loop import Simulator

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.sim.longitudinal import LongPlant


@dataclass(slots=True)
class AirDataSimFrame:
    """One simulated frame of an aircraft with air data: truth, what was sent, the command."""

    k: int
    t_s: float
    theta_rad: float
    q_rad_s: float
    elevator_rad: float
    elevator_cmd_rad: float
    alpha_gust_rad: float
    theta_meas_rad: float
    q_meas_rad_s: float
    airspeed_m_s: float
    alpha_rad: float
    alt_m: float
    climb_m_s: float
    throttle: float
    throttle_cmd: float


class AirDataSimulator(Simulator):
    """:class:`Simulator` flying a plant with airspeed and a throttle (a
    :class:`~rlpilot.sim.longitudinal.LongPlant`): VFR_HUD + ATTITUDE out, servos 2 and 3 in."""

    def __init__(self, plant: LongPlant, endpoint, *, throttle_pwm: ThrottlePwm = ThrottlePwm(), **kwargs):
        super().__init__(plant, endpoint, **kwargs)
        self.throttle_pwm = throttle_pwm
        self.h0 = float(plant.h)
        self.throttle_clamped = 0

    def _measure(self) -> tuple:
        p = self.plant  # (θ, q) as measured, then the air data (truth)
        return (*super()._measure(), float(p.airspeed_m_s), float(p.h) - self.h0, float(p.climb_m_s),
                float(p.throttle))

    def _encode(self, t_ms: int, meas: tuple) -> bytes:
        theta, q, v, alt, climb, thr = meas
        ground = math.sqrt(max(v * v - climb * climb, 0.0))
        enc = self.enc
        return (enc.vfr_hud(v, ground, 0, int(round(thr * 100)), alt, climb)
                + enc.attitude(t_ms, theta, q))

    def _command(self, reply: ServoOutputRaw):
        thr, clamped = self.throttle_pwm.to_throttle(reply.servo3_raw)
        if clamped:
            self.throttle_clamped += 1
        return self._elevator(reply.servo2_raw), thr

    def _hold_command(self):
        p = self.plant
        return tuple(float(v) for v in p.trim_command(float(p.airspeed_m_s)))

    def _fly(self, k: int, cmd, meas: tuple) -> None:
        p = self.plant
        de, thr = cmd
        if self.frame_sinks:
            f = AirDataSimFrame(k, k * self.dt, p.theta, p.q, p.elevator, de, p.alpha_gust, meas[0], meas[1],
                             float(p.airspeed_m_s), float(p.alpha_rad), float(p.h) - self.h0,
                             float(p.climb_m_s), float(p.throttle), thr)
            for sink in self.frame_sinks:
                sink(f)
        p.step(de, thr)
        self._count(k)

    def status_line(self, now: float | None = None) -> str:
        line = super().status_line(now)
        return f"{line}  V={float(self.plant.airspeed_m_s):.2f} m/s  alt={float(self.plant.h) - self.h0:+.1f} m"
