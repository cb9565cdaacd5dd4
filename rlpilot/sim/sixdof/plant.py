"""The 6-DOF plant: one JSBSim aircraft behind rlpilot's four actuators, stepped per control
period (0.02 s: ``cfg.timing.physics_substeps`` actuator substeps of 0.01 s, each held over
3 JSBSim steps of 1/300 s).

Each substep, rlpilot's actuators move first and their positions go into the FCS inputs;
then JSBSim steps with them held. JSBSim's ``run()`` integrates first and computes the forces
after, so a position acts from the second JSBSim step of its substep on (1/300 s late):
against the exact timing (positions set one JSBSim step ahead) that moved the 6-DOF/3-DOF
consistency by 0.0001°, against a difference that halves with JSBSim's step (0.017° at
1/300 s, 0.008° at 1/600 s, 0.004° at 1/1200 s). Units out: SI and radians; body axes, x forward, y right, z down.
"""

from __future__ import annotations

from typing import Any

from rlpilot.sim.aircraft import AircraftConfig, default_config
from rlpilot.sim.sixdof.actuators import FCS_INPUT, NAMES, Actuators, channel_specs, surface_map
from rlpilot.sim.sixdof.fdm import FT, SEED, Settings, new_fdm, set_turbulence
from rlpilot.sim.sixdof.trim import Trim, trim

#: readouts: name -> (JSBSim property, factor to SI)
READ = {"phi": ("attitude/phi-rad", 1.0), "theta": ("attitude/theta-rad", 1.0),
        "psi": ("attitude/psi-rad", 1.0), "p": ("velocities/p-rad_sec", 1.0),
        "q": ("velocities/q-rad_sec", 1.0), "r": ("velocities/r-rad_sec", 1.0),
        "alpha": ("aero/alpha-rad", 1.0), "beta": ("aero/beta-rad", 1.0),
        "airspeed_m_s": ("velocities/vt-fps", FT), "altitude_m": ("position/h-sl-ft", FT),
        "ug": ("velocities/u-fps", FT), "vg": ("velocities/v-fps", FT), "wg": ("velocities/w-fps", FT),
        "u": ("velocities/u-aero-fps", FT), "v": ("velocities/v-aero-fps", FT), "w": ("velocities/w-aero-fps", FT)}


def default_airspeed(aircraft: str, cfg: AircraftConfig) -> float:
    """Where the aircraft starts and cruises: the seed's flight condition airspeed; 50 m/s on a
    JSBSim aircraft (J3Cub: 30)."""
    if aircraft == SEED:
        return cfg.flight_condition.airspeed_m_s
    return 30.0 if aircraft == "jsbsim:J3Cub" else 50.0


class SixDofPlant:
    """One 6-DOF aircraft: ``aircraft`` is ``seed`` (aircraft.toml) or ``jsbsim:NAME``.

    :meth:`reset` trims it (level, or a coordinated turn at ``bank_rad``) and starts there;
    :meth:`step` flies one control period with the commands (aileron, elevator, throttle,
    rudder) in JSBSim norms (:mod:`rlpilot.sim.sixdof.actuators`). The state is read from
    JSBSim (:data:`READ`: ``plant.theta``, ``plant.airspeed_m_s`` ...); ``fdm`` is the
    ``jsbsim.FGFDMExec`` itself."""

    def __init__(self, aircraft: str = SEED, cfg: AircraftConfig | None = None,
                 settings: Settings | None = None):
        self.aircraft = aircraft
        self.cfg = cfg or default_config()
        self.settings = settings or Settings()
        self.dt = self.cfg.timing.dt_s
        self.substeps = self.cfg.timing.physics_substeps
        per_period = self.settings.check(self.dt)
        if per_period % self.substeps:
            raise ValueError(f"expected the {per_period} JSBSim steps of a period to split into "
                             f"{self.substeps} substeps")
        self.jsb_per_substep = per_period // self.substeps
        self.fdm = new_fdm(aircraft, self.cfg, self.settings)
        self.trim: Trim = trim(self.fdm, aircraft, self.cfg, self.settings, self.default_airspeed())
        self.surfaces = surface_map(self.fdm)
        self.specs = channel_specs(self.cfg, self.surfaces, aircraft == SEED)
        self.actuators = Actuators(self.specs, self.dt / self.substeps)
        self.reset()

    def default_airspeed(self) -> float:
        return default_airspeed(self.aircraft, self.cfg)

    def reset(self, airspeed_m_s: float | None = None, bank_rad: float = 0.0,
              turbulence: str | None = None, seed: int | None = None) -> Trim:
        """Trim at ``airspeed_m_s`` (default :meth:`default_airspeed`) and bank and start there,
        time 0; ``turbulence`` and ``seed`` replace the settings' (ValueError if it cannot trim)."""
        v = self.default_airspeed() if airspeed_m_s is None else float(airspeed_m_s)
        self.trim = trim(self.fdm, self.aircraft, self.cfg, self.settings, v, bank_rad)
        set_turbulence(self.fdm, self.settings.turbulence if turbulence is None else turbulence,
                       self.settings.seed if seed is None else seed)
        self.actuators.reset(self.trim.controls)
        self._set_inputs(self.trim.controls)
        self.steps = 0
        return self.trim

    def _set_inputs(self, pos: list[float] | tuple[float, ...]) -> None:
        fdm = self.fdm
        for name, x in zip(NAMES, pos):
            fdm[FCS_INPUT[name]] = x

    def step(self, aileron: float, elevator: float, throttle: float, rudder: float) -> None:
        """Fly one control period with these commands (norms; module docstring for the timing)."""
        cmds = (aileron, elevator, throttle, rudder)
        run = self.fdm.run
        for _ in range(self.substeps):
            self._set_inputs(self.actuators.step(cmds))
            for _ in range(self.jsb_per_substep):
                run()
        self.steps += 1

    @property
    def positions(self) -> list[float]:
        """The actuator positions (aileron, elevator, throttle, rudder), norms."""
        return list(self.actuators.positions)

    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    def read(self, name: str) -> float:
        """One readout of :data:`READ` in SI units."""
        prop, k = READ[name]
        return self.fdm[prop] * k

    def __getattr__(self, name: str) -> Any:
        if name in READ:
            return self.read(name)
        raise AttributeError(name)

    def surface_deg(self, channel: str, norm: float) -> float:
        """The angle [deg] ``norm`` gives on ``channel``'s surface (linear on each side of 0)."""
        lo, mid, hi = self.surfaces[channel]
        return mid + (hi - mid) * norm if norm >= 0 else mid - (lo - mid) * norm

