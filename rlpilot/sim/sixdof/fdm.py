"""JSBSim's settings for the 6-DOF model: which aircraft, step, integrators, earth, atmosphere
and turbulence. ``jsbsim`` (the extra) is imported here, inside the functions that need it.

- **Aircraft**: ``seed`` (written from ``aircraft.toml`` by :mod:`.seed_xml` into a temporary
  JSBSim root) or ``jsbsim:NAME``, any aircraft the installed ``jsbsim`` wheel ships, loaded
  from the wheel's own root (``jsbsim.get_default_root_dir()``) at run time.
- **Step**: 1/300 s (:data:`JSB_DT_S`): 6 JSBSim steps per 0.02 s control period; it divides
  0.02 s for every aircraft (c172p's own file asks 1/120 s, which does not).
- **Integrators**: Adams-Bashforth 3 (JSBSim's ``simulation/integrator/*`` = 4) for the
  rotational and translational rates and positions.
- **Earth** (``planet``): ``still`` (default), the WGS84 ellipsoid and gravity (GM, J2;
  ``simulation/gravity-model`` 1) with its rotation set to 0; ``flat``: the longitudinal check's
  non-rotating planet of radius 10^5 km, no J2, g = the config's gravity.
- **Atmosphere**: ``standard`` (default), JSBSim's 1976 US standard atmosphere at the altitude;
  ``constant``: the density overridden with the config's ρ (``atmosphere/override/density``),
  the longitudinal check's.
- **Turbulence** (:data:`TURBULENCE`): JSBSim's Milspec Dryden model (``atmosphere/turb-type``
  3), MIL-F-8785C with W20 = 25, 50, 75 ft/s (``atmosphere/turbulence/milspec/
  windspeed_at_20ft_AGL-fps``) and the matching probability of exceedance (``.../severity``
  3, 4, 6: 10^-2, 10^-3, 10^-5) for light, moderate and severe, as Bøhn et al. and FW-JSBGym.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from rlpilot.sim.aircraft import AircraftConfig
from rlpilot.sim.sixdof.seed_xml import FT, SLUG, aircraft_xml, flat_planet_xml

SEED = "seed"
PREFIX = "jsbsim:"
JSB_DT_S = 1.0 / 300.0
AB3 = 4  # JSBSim's integrator code for Adams-Bashforth 3
INTEGRATORS = ("rate/rotational", "rate/translational", "position/rotational", "position/translational")
DEFAULT_ALTITUDE_M = 4000 * FT  # 1219.2 m
#: level -> (W20 [ft/s], Milspec severity)
TURBULENCE = {"none": (0.0, 0), "light": (25.0, 3), "moderate": (50.0, 4), "severe": (75.0, 6)}
PLANETS = ("still", "flat")
ATMOSPHERES = ("standard", "constant")
STILL_EARTH_XML = """<?xml version="1.0"?>
<planet name="WGS84, not rotating">
  <semimajor_axis unit="M">6378137.0</semimajor_axis>
  <semiminor_axis unit="M">6356752.314245</semiminor_axis>
  <rotation_rate unit="RAD/SEC">0.0</rotation_rate>
  <GM unit="M3/SEC2">3.986004418e14</GM>
  <J2>0.0010826266835531513</J2>
</planet>
"""


@dataclass(frozen=True)
class Settings:
    """How JSBSim flies (module docstring): ``altitude_m`` is the start altitude [m] above sea
    level, ``turbulence`` a key of :data:`TURBULENCE`, ``seed`` JSBSim's random seed."""

    jsb_dt_s: float = JSB_DT_S
    planet: str = "still"
    atmosphere: str = "standard"
    altitude_m: float = DEFAULT_ALTITUDE_M
    turbulence: str = "none"
    seed: int = 0

    def check(self, dt_s: float) -> int:
        """JSBSim steps per control period ``dt_s``; ValueError for a setting out of range."""
        n = round(dt_s / self.jsb_dt_s)
        if n < 1 or abs(n * self.jsb_dt_s - dt_s) > 1e-9 * dt_s:
            raise ValueError(f"expected a JSBSim step that divides the control period {dt_s:g} s, "
                             f"got {self.jsb_dt_s:g} s")
        for name, value, allowed in (("planet", self.planet, PLANETS), ("atmosphere", self.atmosphere, ATMOSPHERES),
                                     ("turbulence", self.turbulence, tuple(TURBULENCE))):
            if value not in allowed:
                raise ValueError(f"expected {name} in {', '.join(allowed)}, got {value!r:.40}")
        if not (math.isfinite(self.altitude_m) and 0.0 <= self.altitude_m <= 15000.0):
            raise ValueError(f"expected altitude_m in 0..15000, got {self.altitude_m!r}")
        return n


#: The longitudinal check's settings: constant density, the flat planet, 1000 m.
COMPARABLE = Settings(planet="flat", atmosphere="constant", altitude_m=1000.0)


def jsbsim_module() -> Any:
    """The ``jsbsim`` package; without it, ModuleNotFoundError naming the extra."""
    try:
        import jsbsim
    except ModuleNotFoundError as exc:
        if exc.name != "jsbsim":
            raise
        raise ModuleNotFoundError("No module named 'jsbsim': the 6-DOF model needs rlpilot[jsbsim] "
                                  "(pip install -e '.[jsbsim]')", name="jsbsim") from None
    return jsbsim


def is_jsbsim(aircraft: str) -> bool:
    return aircraft.startswith(PREFIX)


def aircraft_id(aircraft: str) -> int:
    """The aircraft's id on the simulator link (RLP_ACFT): CRC-32 of its name, as a signed int32."""
    v = zlib.crc32(aircraft.encode("utf-8"))
    return v - (1 << 32) if v >= 1 << 31 else v


def aircraft_named(value: int) -> str:
    """The aircraft announced with ``value`` (``seed`` or ``jsbsim:NAME`` of the installed
    wheel), else ``unknown (value)``."""
    for name in (SEED, *(PREFIX + n for n in shipped_aircraft())):
        if aircraft_id(name) == value:
            return name
    return f"unknown ({value})"


def shipped_aircraft() -> list[str]:
    """The aircraft folders of the installed ``jsbsim`` wheel that hold ``NAME/NAME.xml``."""
    jsbsim = jsbsim_module()
    root = Path(jsbsim.get_default_root_dir()) / "aircraft"
    return sorted(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """JSBSim's C++ writes to stdout (trim reports, banners): send file descriptor 1 to
    /dev/null meanwhile."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        _flush_c_stdout()  # what C++ buffered goes to /dev/null, not into the stdout restored
        os.dup2(saved, 1)
        os.close(saved)


def _flush_c_stdout() -> None:
    """``fflush(NULL)``: std::cout shares C's stdout buffer (``sync_with_stdio``), so this empties
    what JSBSim has written but not yet flushed (a pipe or file is block-buffered)."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


def new_fdm(aircraft: str, cfg: AircraftConfig, settings: Settings) -> Any:
    """A loaded ``jsbsim.FGFDMExec`` for ``aircraft`` with ``settings`` applied (no initial
    condition yet). ValueError for an aircraft that is neither ``seed`` nor a shipped one."""
    settings.check(cfg.timing.dt_s)
    with quiet():
        jsbsim = jsbsim_module()
        with tempfile.TemporaryDirectory() as root:
            planet = Path(root) / "planet.xml"
            planet.write_text(STILL_EARTH_XML if settings.planet == "still"
                              else '<?xml version="1.0"?>\n' + flat_planet_xml(cfg))
            if aircraft == SEED:
                (Path(root) / "aircraft" / SEED).mkdir(parents=True)
                (Path(root) / "aircraft" / SEED / f"{SEED}.xml").write_text(aircraft_xml(cfg, six_dof=True, planet=None))
                fdm = jsbsim.FGFDMExec(root, None)
                name = SEED
            elif is_jsbsim(aircraft):
                name = aircraft[len(PREFIX):]
                if name not in shipped_aircraft():
                    raise ValueError(f"expected an aircraft the jsbsim wheel ships (jsbsim:NAME), got {aircraft!r:.60}")
                fdm = jsbsim.FGFDMExec(None)
            else:
                raise ValueError(f"expected 'seed' or 'jsbsim:NAME', got {aircraft!r:.60}")
            fdm.set_debug_level(0)
            if not fdm.load_planet(str(planet), False):
                raise RuntimeError(f"JSBSim could not load the planet {settings.planet!r}")
            if not fdm.load_model(name):
                raise RuntimeError(f"JSBSim could not load the aircraft {aircraft!r}")
    fdm.set_dt(settings.jsb_dt_s)
    for name in INTEGRATORS:
        fdm[f"simulation/integrator/{name}"] = AB3
    fdm["simulation/gravity-model"] = 1 if settings.planet == "still" else 0
    if settings.atmosphere == "constant":
        fdm["atmosphere/override/density"] = cfg.flight_condition.air_density_kg_m3 / SLUG * FT**3
    set_turbulence(fdm, settings.turbulence, settings.seed)
    return fdm


def set_turbulence(fdm: Any, level: str, seed: int = 0) -> None:
    """JSBSim's Milspec Dryden turbulence at ``level`` (none, light, moderate, severe)."""
    if level not in TURBULENCE:
        raise ValueError(f"expected a turbulence level in {', '.join(TURBULENCE)}, got {level!r:.40}")
    w20, severity = TURBULENCE[level]
    fdm["simulation/randomseed"] = int(seed)
    fdm["atmosphere/randomseed"] = int(seed)
    fdm["atmosphere/turb-type"] = 3 if severity else 0
    fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20
    fdm["atmosphere/turbulence/milspec/severity"] = severity
