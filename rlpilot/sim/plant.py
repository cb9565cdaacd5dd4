"""The stateful aircraft: dynamics + servo + gusts, stepped one control period at a time.

One class serves one aircraft (``n=None``: Python floats, fast for a single env or the
SITL process) and a batch (``n=N``: numpy arrays, for vectorised training and the
benchmark). Both run the one kernel, :func:`step_physics`: the same operations, the same bits.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlpilot.sim.actuator import ServoParams, clip
from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.disturbance import GustConfig, GustProcess
from rlpilot.sim.dynamics import PlantParams, derivatives, trim_elevator

Number = Any


def step_physics(theta: Number, q: Number, elevator: Number, command: Number,
                 p: PlantParams, sp: ServoParams, alpha_gust: Number, h: float,
                 substeps: int) -> tuple[Number, Number, Number]:
    """Advance (theta, q, elevator position) by ``substeps`` RK4 steps of size ``h``: the one
    integrator of the pure-pitch model, on floats (one aircraft) or arrays (a batch).

    Each substep first moves the servo toward ``command`` (:func:`~rlpilot.sim.actuator.servo_step`
    unrolled), then integrates the rigid body with that elevator position held (zero-order
    hold within the substep). The moment is linear, ``q_dot = k*(c + ca*theta + cq*q)`` with
    ``c = cm0 + ca*alpha_gust + cm_de*de``, so the stages are written out with it.
    """
    k, ca, cq, cde = p.k_per_s2, p.cm_alpha, p.cm_q_eff, p.cm_de
    hh = 0.5 * h
    h6 = h / 6.0
    lim, step_max, gain = sp.limit_rad, sp.max_step_rad, sp.lag_gain
    target = clip(command, -lim, lim)  # servo saturation (the command is held over the period)
    cg = p.cm0 + ca * alpha_gust
    for _ in range(substeps):
        elevator = elevator + clip((target - elevator) * gain, -step_max, step_max)
        c = cg + cde * elevator
        k1q = k * (c + ca * theta + cq * q)
        t2 = theta + hh * q
        q2 = q + hh * k1q
        k2q = k * (c + ca * t2 + cq * q2)
        t3 = theta + hh * q2
        q3 = q + hh * k2q
        k3q = k * (c + ca * t3 + cq * q3)
        t4 = theta + h * q3
        q4 = q + h * k3q
        k4q = k * (c + ca * t4 + cq * q4)
        theta = theta + h6 * (q + 2.0 * q2 + 2.0 * q3 + q4)
        q = q + h6 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    return theta, q, elevator


class Plant:
    """One aircraft (``n=None``) or ``n`` aircraft in pure pitch.

    State (SI): ``theta`` [rad], ``q`` [rad/s], ``elevator`` [rad] (servo position),
    ``alpha_gust`` [rad]; ``steps`` counts control periods since reset, and
    ``time_s = steps * dt``.
    """

    def __init__(self, cfg: AircraftConfig | None = None, n: int | None = None,
                 aero_scale: Number = 1.0, lag_s: Number | None = None,
                 gust: GustConfig | None = None, rng: np.random.Generator | None = None):
        self.cfg = cfg or default_config()
        self.n = n
        self.dt = self.cfg.timing.dt_s
        self.substeps = self.cfg.timing.physics_substeps
        self.h = self.dt / self.substeps
        self.rng = rng if rng is not None else np.random.default_rng()
        self.configure(aero_scale=aero_scale, lag_s=lag_s, gust=gust)
        self.reset()

    def configure(self, aero_scale: Number = 1.0, lag_s: Number | None = None,
                  gust: GustConfig | None = None) -> None:
        """Set per-episode plant variations (aero scale, servo lag, gust process)."""
        if self.n is not None:  # per-aircraft variations, kept for reset_some()
            self.aero_scale = np.broadcast_to(np.asarray(aero_scale, dtype=float), (self.n, 4)).copy()
            lag = self.cfg.actuator.lag_s if lag_s is None else lag_s
            self.lag_s = np.broadcast_to(np.asarray(lag, dtype=float), (self.n,)).copy()
        self.params = PlantParams.from_config(self.cfg, aero_scale)
        self.servo = ServoParams.from_actuator(self.cfg.actuator, self.h, lag_s)
        self.gust_cfg = gust or GustConfig()
        self.gust = GustProcess(self.gust_cfg, self.cfg.flight_condition.airspeed_m_s,
                                self.dt, self.rng, self.n)

    def trim(self, theta: Number) -> Number:
        """Trim elevator [rad] for pitch ``theta`` [rad] on this plant."""
        return trim_elevator(theta, self.params)

    def reset(self, theta: Number = 0.0, q: Number = 0.0, elevator: Number | None = None) -> None:
        """Put the aircraft at ``theta``/``q`` with the servo at ``elevator`` (default: trim)."""
        if self.n is not None:
            theta = np.broadcast_to(np.asarray(theta, dtype=float), (self.n,)).copy()
            q = np.broadcast_to(np.asarray(q, dtype=float), (self.n,)).copy()
        else:
            theta, q = float(theta), float(q)
        if elevator is None:
            elevator = self.trim(theta)
        elif self.n is not None:
            elevator = np.broadcast_to(np.asarray(elevator, dtype=float), (self.n,)).copy()
        else:
            elevator = float(elevator)
        lim = self.servo.limit_rad
        if self.n is None:
            elevator = min(max(elevator, -lim), lim)
        else:
            elevator = np.clip(elevator, -lim, lim)
        self.theta, self.q, self.elevator = theta, q, elevator
        self.alpha_gust = self.gust.alpha()
        self.steps = 0

    def reset_some(self, idx: Any, theta: Any, q: Any, aero_scale: Any = 1.0, lag_s: Any = 0.0,
                   gust_sigma_m_s: Any = 0.0) -> None:
        """Batch only: start aircraft ``idx`` again, the others fly on.

        Aircraft ``idx`` get the pitch ``theta`` [rad], rate ``q`` [rad/s], moment
        coefficient scales ``aero_scale`` (4 per aircraft, as :meth:`configure`), servo lag
        ``lag_s`` [s] and gust intensity ``gust_sigma_m_s`` (a fresh gust history); their
        servo starts at their own trim of ``theta`` (saturated). ``steps`` is left as is.
        """
        if self.n is None:
            raise ValueError("expected a batched plant (n aircraft) for reset_some(); use reset()")
        idx = np.asarray(idx)
        self.aero_scale[idx] = aero_scale
        self.lag_s[idx] = lag_s
        self.params = PlantParams.from_config(self.cfg, self.aero_scale)
        self.servo = ServoParams.from_actuator(self.cfg.actuator, self.h, self.lag_s)
        self.gust.reset(idx, gust_sigma_m_s)
        self.theta[idx] = theta
        self.q[idx] = q
        trim = self.trim(self.theta)
        self.elevator[idx] = np.clip(trim[idx], -self.servo.limit_rad, self.servo.limit_rad)
        self.alpha_gust = self.gust.alpha()

    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    def step(self, command: Number) -> None:
        """Fly one control period with elevator ``command`` [rad] (saturated by the servo)."""
        self.theta, self.q, self.elevator = step_physics(
            self.theta, self.q, self.elevator, command, self.params, self.servo,
            self.alpha_gust, self.h, self.substeps)
        self.alpha_gust = self.gust.advance()
        self.steps += 1

    def q_dot(self) -> Number:
        """Current pitch acceleration [rad/s^2]."""
        return derivatives(self.theta, self.q, self.elevator, self.params, self.alpha_gust)[1]
