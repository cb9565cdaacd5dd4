"""The simulator loop's 6-DOF frames: a JSBSim aircraft with ailerons, elevator, throttle and
rudder (``rlpilot sitl --model 6dof [--aircraft seed|jsbsim:NAME]``).

The same loops as :class:`~rlpilot.sitl.loop.Simulator` (lockstep, free-running, who may
answer, the echo check, the model announcement, and beside it the aircraft's: NAMED_VALUE_INT
``RLP_ACFT``, :func:`~rlpilot.sim.sixdof.fdm.aircraft_id`; an autopilot announcing another
aircraft is refused as another model is, in one error line); each frame sends, in one datagram:

- VFR_HUD: true airspeed, groundspeed, heading [deg], throttle [%], altitude above the start
  [m], climb [m/s];
- GLOBAL_POSITION_INT (#33): the stated origin (:data:`ORIGIN`, ArduPilot's SITL home at
  CMAC) plus the flown track (north/east integrated from JSBSim's NED velocity), altitude
  above sea level and above the start, NED velocity [cm/s], heading [cdeg];
- ATTITUDE (roll, pitch, yaw and their rates), which keys the frame; a resend repeats all three.

The reply's SERVO_OUTPUT_RAW carries servo1 aileron, servo2 elevator, servo3 throttle and
servo4 rudder (ArduPlane's channel functions); each surface's PWM map is its servo's in the
aircraft file (``[aileron]``, ``[actuator]``, ``[rudder]``: 1100..1900 µs = −1..+1 norm), with
positive aileron = right wing down and positive rudder = nose right on the wire (JSBSim's
rudder norm is positive nose left: the map flips it). Out-of-range PWM is clamped and counted.
Silent autopilot (free-running): the trim the plant started from.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rlpilot.link import messages as M
from rlpilot.link.messages import ServoOutputRaw
from rlpilot.link.pwm import SurfacePwm, ThrottlePwm
from rlpilot.sitl.loop import Simulator

if TYPE_CHECKING:  # pragma: no cover
    from rlpilot.sim.sixdof.plant import SixDofPlant

#: (lat, lon) [deg] of the track's origin: ArduPilot SITL's default home (CMAC, Canberra)
ORIGIN = (-35.363261, 149.165230)
EARTH_RADIUS_M = 6378137.0
log = logging.getLogger("rlpilot.sitl")
FT = 0.3048


@dataclass(slots=True)
class SixDofSimFrame:
    """One simulated 6-DOF frame: the truth at the frame's start and the commands flown.

    Angles [rad], rates [rad/s]; ``north_m``/``east_m`` the track from the origin, ``alt_m``
    above the start; ``aileron``, ``elevator``, ``rudder`` actuator positions in JSBSim norms
    (−1..1, signs JSBSim's: rudder positive nose left), ``throttle`` 0..1; ``*_cmd`` the
    commands flown during the frame. The fields the other models' sinks read (``elevator_rad``,
    ``theta_meas_rad`` ...) are kept too, so the generic trace columns work."""

    k: int
    t_s: float
    phi_rad: float
    theta_rad: float
    psi_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    airspeed_m_s: float
    alpha_rad: float
    beta_rad: float
    north_m: float
    east_m: float
    alt_m: float
    lat_deg: float
    lon_deg: float
    aileron: float
    elevator: float
    throttle: float
    rudder: float
    aileron_cmd: float
    elevator_cmd: float
    throttle_cmd: float
    rudder_cmd: float
    climb_m_s: float = 0.0
    elevator_rad: float = 0.0       # the elevator surface [rad] (positive trailing edge down)
    elevator_cmd_rad: float = 0.0
    alpha_gust_rad: float = 0.0     # no gust model here (JSBSim's turbulence is in the truth)
    theta_meas_rad: float = 0.0     # as sent (no sensor noise on this model)
    q_meas_rad_s: float = 0.0


class SixDofSimulator(Simulator):
    """:class:`Simulator` flying a :class:`~rlpilot.sim.sixdof.plant.SixDofPlant`: VFR_HUD,
    GLOBAL_POSITION_INT and ATTITUDE out, servos 1-4 in (module docstring)."""

    def __init__(self, plant: "SixDofPlant", endpoint, *, surfaces: tuple[SurfacePwm, SurfacePwm, SurfacePwm],
                 throttle_pwm: ThrottlePwm = ThrottlePwm(), origin: tuple[float, float] = ORIGIN, **kwargs):
        super().__init__(plant, endpoint, **kwargs)
        self.surfaces = surfaces  # aileron, elevator, rudder
        self.throttle_pwm = throttle_pwm
        self.origin = origin
        self.h0 = float(plant.altitude_m)
        self.north = self.east = 0.0
        self.throttle_clamped = 0
        from rlpilot.sim.sixdof.fdm import aircraft_id

        self.aircraft_id = aircraft_id(plant.aircraft)
        self.peer_aircraft: int | None = None
        self._aircraft_logged = -math.inf

    def _announcement(self, t_ms: int) -> bytes:
        return super()._announcement(t_ms) + self.enc.named_value_int(M.AIRCRAFT_VALUE_NAME, self.aircraft_id, t_ms)

    def _peer_aircraft(self, value: int) -> None:
        """Another aircraft than ours is refused (one error line, at most one per 5 s)."""
        if value == self.peer_aircraft:
            return
        self.peer_aircraft, ours = value, value == self.aircraft_id
        now = time.monotonic()
        if (not ours or self.stats.aircraft_refused) and now - self._aircraft_logged >= 5.0:
            from rlpilot.sim.sixdof.fdm import aircraft_named

            self._aircraft_logged = now
            log.log(logging.WARNING if ours else logging.ERROR, "sitl: the autopilot flies the aircraft %s, this "
                    "simulator %s: %s", aircraft_named(value), self.plant.aircraft,
                    "accepted" if ours else "refused (start both with the same --aircraft)")
        self.stats.aircraft_refused = not ours

    def lat_lon(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat0, lon0 = self.origin
        return (lat0 + math.degrees(north_m / EARTH_RADIUS_M),
                lon0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0)))))

    def _measure(self) -> tuple:
        """(φ, θ, ψ, p, q, r, V, h [m MSL], vn, ve, vd [m/s], throttle position, north, east)."""
        p = self.plant
        f = p.fdm
        return (*(p.read(k) for k in ("phi", "theta", "psi", "p", "q", "r", "airspeed_m_s", "altitude_m")),
                f["velocities/v-north-fps"] * FT, f["velocities/v-east-fps"] * FT, f["velocities/v-down-fps"] * FT,
                float(p.positions[2]), self.north, self.east)

    def _encode(self, t_ms: int, meas: tuple) -> bytes:
        phi, theta, psi, p, q, r, v, h, vn, ve, vd, thr, north, east = meas
        enc = self.enc
        lat, lon = self.lat_lon(north, east)
        heading = psi % (2.0 * math.pi)
        yaw = (psi + math.pi) % (2.0 * math.pi) - math.pi
        return (enc.vfr_hud(v, math.hypot(vn, ve), int(round(math.degrees(heading))) % 360, int(round(thr * 100)),
                            h - self.h0, -vd)
                + enc.global_position_int(t_ms, lat, lon, h, h - self.h0, vn, ve, vd, heading)
                + enc.attitude(t_ms, theta, q, phi, yaw, p, r))

    def _surface(self, i: int, pwm_us: int) -> float:
        norm, clamped = self.surfaces[i].to_norm(pwm_us)
        if clamped:
            self.stats.pwm_clamped += 1
        return norm

    def _command(self, reply: ServoOutputRaw):
        """(aileron, elevator, throttle, rudder) in JSBSim norms from servos 1-4."""
        thr, clamped = self.throttle_pwm.to_throttle(reply.servo3_raw)
        if clamped:
            self.throttle_clamped += 1
        return (self._surface(0, reply.servo1_raw), self._surface(1, reply.servo2_raw), thr,
                self._surface(2, reply.servo4_raw))

    def _hold_command(self):
        return tuple(float(x) for x in self.plant.trim.controls)

    def _fly(self, k: int, cmd, meas: tuple) -> None:
        p = self.plant
        if self.frame_sinks:
            phi, theta, psi, pr, q, r, v, h, vn, ve, vd, _thr, north, east = meas
            lat, lon = self.lat_lon(north, east)
            pos = p.positions
            f = SixDofSimFrame(k, k * self.dt, phi, theta, psi, pr, q, r, v, p.read("alpha"), p.read("beta"),
                               north, east, h - self.h0, lat, lon, *(float(x) for x in pos),
                               *(float(x) for x in cmd), climb_m_s=-vd,
                               elevator_rad=math.radians(p.surface_deg("elevator", pos[1])),
                               elevator_cmd_rad=math.radians(p.surface_deg("elevator", cmd[1])),
                               theta_meas_rad=theta, q_meas_rad_s=q)
            for sink in self.frame_sinks:
                sink(f)
        self.north += meas[8] * self.dt
        self.east += meas[9] * self.dt
        p.step(*cmd)
        self._count(k)

    def status_line(self, now: float | None = None) -> str:
        line = super().status_line(now)
        p = self.plant
        return (f"{line}  phi={math.degrees(p.read('phi')):+.2f} deg  V={p.read('airspeed_m_s'):.2f} m/s  "
                f"alt={p.read('altitude_m') - self.h0:+.1f} m")
