"""Aircraft, flight condition, actuator, envelope, timing, propulsion and throttle parameters.

The numbers live in ``rlpilot/data/aircraft.toml`` (the seed thesis' Tables 2.1 and 2.2
plus rlpilot's default flight condition, the elevator servo's calibration and the pitch
envelope). They load into frozen dataclasses whose field names carry their units. This file
is the single source of truth for limits and calibration: both processes and every
consumer read them from an :class:`AircraftConfig`, never from a copy.

Every value is checked when it is loaded (from the file or through
:meth:`AircraftConfig.replace`): its type, that it is finite, and its range (the
``Rule`` next to each field). A bad value is a one-line :class:`ConfigError` naming the
section, the key, what was expected and what came; unknown keys are errors too.

Sign conventions (as MAVLink and MAVSDK): pitch ``theta`` and pitch rate ``q`` are
positive nose up; the elevator ``de`` is positive trailing edge down, which pitches the
nose down (``cm_de < 0``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import stat
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from rlpilot.sim.rules import FINITE, POSITIVE, PWM_US, ConfigError, Rule, rule_of
from rlpilot.sim.rules import ruled as _f

__all__ = ["ConfigError", "Rule", "rule_of", "FINITE", "POSITIVE", "PWM_US", "AircraftConfig",
           "Airframe", "Aero", "Lateral", "FlightCondition", "Actuator", "Envelope", "Timing",
           "Propulsion", "Throttle", "config_from_dict", "load_config", "default_config", "DATA_FILE"]

DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "aircraft.toml"
#: Largest aircraft file read (the shipped one is 2 KB).
MAX_FILE_BYTES = 1 << 20


@dataclass(frozen=True)
class Airframe:
    """Mass, inertia and geometry (seed Table 2.1). Everything but ``ixz`` is > 0. ``ixz_kg_m2``
    is the product of inertia ∫xz dm in body axes (Etkin's and Nelson's sign: the inertia
    tensor holds −Ixz off the diagonal); the 6-DOF model flies it, the 3-DOF ones need none."""

    mac_m: float = _f(1.211, POSITIVE)
    span_m: float = _f(15.47, POSITIVE)
    aspect_ratio: float = _f(19.9, POSITIVE)
    wing_area_m2: float = _f(12.47, POSITIVE)
    mass_kg: float = _f(700.0, POSITIVE)
    ixx_kg_m2: float = _f(1073.0, POSITIVE)
    iyy_kg_m2: float = _f(907.0, POSITIVE)
    izz_kg_m2: float = _f(1680.0, POSITIVE)
    ixz_kg_m2: float = _f(1144.0)  # a product of inertia: any sign


@dataclass(frozen=True)
class Aero:
    """Aerodynamic coefficients (seed Table 2.2), per radian; ``cm_q`` per unit q*c/(2V).
    All finite; ``cm_de`` (the elevator's effectiveness) must not be 0."""

    cd0: float = _f(0.036)
    cd_alpha: float = _f(0.061)
    oswald_e: float = _f(0.9, POSITIVE)
    cd_de: float = _f(0.026)
    cl0: float = _f(0.365)
    cl_alpha: float = _f(5.2)
    cl_q: float = _f(17.3)
    cl_de: float = _f(0.5)
    cm0: float = _f(0.05)
    cm_alpha: float = _f(-0.529)
    cm_q: float = _f(-5.8)
    cm_de: float = _f(-1.28, Rule(nonzero=True))


@dataclass(frozen=True)
class Lateral:
    """Lateral-directional aerodynamics (the 6-DOF model; the thesis gives none: the source of
    each value is written beside it in aircraft.toml). Per radian of sideslip β (positive: wind
    from the right), aileron δa (positive rolls right: right aileron up) and rudder δr (positive:
    trailing edge left, nose left), as JSBSim's FCS; ``cl_p``, ``cl_r``, ``cn_p``, ``cn_r`` per
    unit p·b/(2V) and r·b/(2V). The ranges keep the stabilising signs: ``cy_beta`` in [-2, 0],
    ``cl_beta`` in [-0.5, 0.5], ``cl_p`` in [-2, 0) (roll damping), ``cl_r``, ``cn_p`` in [-1, 1],
    ``cn_beta`` in [0, 1] (weathercock stability), ``cn_r`` in [-2, 0) (yaw damping), ``cl_da``
    in (0, 1], ``cn_dr`` in [-1, 0) (the controls' signs), ``cy_dr``, ``cl_dr``, ``cn_da`` in
    [-1, 1]."""

    cy_beta: float = _f(-0.564, Rule(lo=-2.0, hi=0.0))
    cy_dr: float = _f(0.157, Rule(lo=-1.0, hi=1.0))
    cl_beta: float = _f(-0.074, Rule(lo=-0.5, hi=0.5))
    cl_p: float = _f(-0.41, Rule(lo=-2.0, hi=0.0, nonzero=True))
    cl_r: float = _f(0.107, Rule(lo=-1.0, hi=1.0))
    cl_da: float = _f(0.134, Rule(lo=0.0, hi=1.0, lo_open=True))
    cl_dr: float = _f(0.107, Rule(lo=-1.0, hi=1.0))
    cn_beta: float = _f(0.071, Rule(lo=0.0, hi=1.0))
    cn_p: float = _f(-0.0575, Rule(lo=-1.0, hi=1.0))
    cn_r: float = _f(-0.125, Rule(lo=-2.0, hi=0.0, nonzero=True))
    cn_da: float = _f(0.0035, Rule(lo=-1.0, hi=1.0))
    cn_dr: float = _f(-0.072, Rule(lo=-1.0, hi=0.0, nonzero=True))


@dataclass(frozen=True)
class FlightCondition:
    """Where the aircraft flies. The seed gives no airspeed; 50 m/s is rlpilot's default."""

    airspeed_m_s: float = _f(50.0, POSITIVE)
    air_density_kg_m3: float = _f(1.225, POSITIVE)
    gravity_m_s2: float = _f(9.80665, POSITIVE)

    @property
    def dynamic_pressure_pa(self) -> float:
        return 0.5 * self.air_density_kg_m3 * self.airspeed_m_s**2


@dataclass(frozen=True)
class Actuator:
    """The elevator servo: saturation, rate limit, optional lag, and its PWM calibration.

    - ``limit_deg`` [deg]: mechanical saturation, ± (0 < limit ≤ 45).
    - ``rate_limit_deg_s`` [deg/s]: slew-rate limit (> 0).
    - ``lag_s`` [s]: first-order lag time constant, 0 = none (0..1).
    - ``pwm_min_us``, ``pwm_trim_us``, ``pwm_max_us`` [µs]: the servo's PWM calibration
      (integers in 800..2200, min < trim < max). ``pwm_trim_us`` is δe = 0;
      ``pwm_max_us`` is δe = +``limit_deg`` (trailing edge down) and ``pwm_min_us`` is
      δe = −``limit_deg``, linear on each side of trim:
      δe = (pwm − trim) / (max − trim) × limit above trim, (pwm − trim) / (trim − min) ×
      limit below. Defaults 1100/1500/1900: δe [deg] = (pwm − 1500) / 400 × 15.
    - ``pwm_reversed``: True swaps the two ends (``pwm_max_us`` is then −``limit_deg``).

    The map is the servo's calibration: an authority limit below ``limit_deg`` limits the
    command, it never rescales the map. Both processes read it from here."""

    limit_deg: float = _f(15.0, Rule(lo=0.0, hi=45.0, lo_open=True))
    rate_limit_deg_s: float = _f(60.0, POSITIVE)
    lag_s: float = _f(0.0, Rule(lo=0.0, hi=1.0))
    pwm_min_us: int = _f(1100, PWM_US)
    pwm_trim_us: int = _f(1500, PWM_US)
    pwm_max_us: int = _f(1900, PWM_US)
    pwm_reversed: bool = _f(False, Rule("bool"))

    @property
    def limit_rad(self) -> float:
        return math.radians(self.limit_deg)

    @property
    def rate_limit_rad_s(self) -> float:
        return math.radians(self.rate_limit_deg_s)


@dataclass(frozen=True)
class Propulsion:
    """The engine and propeller (not in the thesis: rlpilot's assumption, longitudinal model).

    Thrust acts along the body x axis through the centre of gravity (no pitching moment):
    ``T = throttle * max_power_w * propeller_efficiency / max(V, min_speed_m_s)`` (constant
    power, constant propeller efficiency; below ``min_speed_m_s`` the thrust is held at its
    value there, the static-thrust cap). Throttle 0 (idle) gives no thrust.

    - ``max_power_w`` [W]: shaft power at full throttle (> 0; default 90 kW, a Rotax 914 class
      engine: level flight at 50 m/s needs about 52 % throttle).
    - ``propeller_efficiency``: shaft to thrust power, in (0, 1].
    - ``min_speed_m_s`` [m/s]: the airspeed below which thrust stops growing (> 0)."""

    max_power_w: float = _f(90000.0, POSITIVE)
    propeller_efficiency: float = _f(0.8, Rule(lo=0.0, hi=1.0, lo_open=True))
    min_speed_m_s: float = _f(20.0, POSITIVE)


@dataclass(frozen=True)
class Throttle:
    """The throttle actuator (longitudinal model): saturation 0..1, rate limit, lag.

    - ``rate_limit_per_s`` [1/s]: the fastest throttle travel, full range per second
      (> 0; default 0.5: idle to full in 2 s).
    - ``lag_s`` [s]: first-order lag time constant of the engine's response, 0 = none
      (0..5; default 0.3 s)."""

    rate_limit_per_s: float = _f(0.5, POSITIVE)
    lag_s: float = _f(0.3, Rule(lo=0.0, hi=5.0))


@dataclass(frozen=True)
class Envelope:
    """What the autopilot may be asked to fly on this aircraft.

    - ``pitch_limit_deg`` [deg]: the largest pitch target magnitude the autopilot accepts
      (targets are clamped to ±this; 0 < limit ≤ 30). Positive is nose up.
    - ``airspeed_min_m_s``, ``airspeed_max_m_s`` [m/s]: the airspeed targets the
      longitudinal autopilot accepts (0 < min < max ≤ 150; default 42..60).
    - ``alpha_max_deg`` [deg]: the largest angle of attack magnitude the linear aerodynamic
      model is trusted to (a stall beyond it; 0 < x ≤ 30; default 12)."""

    pitch_limit_deg: float = _f(10.0, Rule(lo=0.0, hi=30.0, lo_open=True))
    airspeed_min_m_s: float = _f(42.0, Rule(lo=0.0, hi=150.0, lo_open=True))
    airspeed_max_m_s: float = _f(60.0, Rule(lo=0.0, hi=150.0, lo_open=True))
    alpha_max_deg: float = _f(12.0, Rule(lo=0.0, hi=30.0, lo_open=True))

    @property
    def pitch_limit_rad(self) -> float:
        return math.radians(self.pitch_limit_deg)


@dataclass(frozen=True)
class Timing:
    """Control period and physics substeps (PyFlyt's physics/control ratio).

    - ``dt_s`` [s]: control period (0.001..0.1; the seed's 0.02 = 50 Hz).
    - ``physics_substeps``: RK4 steps per control period (an integer in 1..64)."""

    dt_s: float = _f(0.02, Rule(lo=0.001, hi=0.1))
    physics_substeps: int = _f(2, Rule("int", 1, 64))


@dataclass(frozen=True)
class AircraftConfig:
    """Everything the simulator and the flight computer need. ``pitch_damping`` False
    gives the thesis' exact model (eq. 2.10-2.12: no Cmq term). ``lateral``, ``aileron`` and
    ``rudder`` (:class:`Actuator` tables: travel, rate, lag, PWM) are the 6-DOF model's."""

    airframe: Airframe = field(default_factory=Airframe)
    aero: Aero = field(default_factory=Aero)
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    actuator: Actuator = field(default_factory=Actuator)
    envelope: Envelope = field(default_factory=Envelope)
    timing: Timing = field(default_factory=Timing)
    propulsion: Propulsion = field(default_factory=Propulsion)
    throttle: Throttle = field(default_factory=Throttle)
    lateral: Lateral = field(default_factory=Lateral)
    aileron: Actuator = field(default_factory=lambda: Actuator(limit_deg=20.0))
    rudder: Actuator = field(default_factory=lambda: Actuator(limit_deg=25.0))
    pitch_damping: bool = True

    def replace(self, **sections: Any) -> "AircraftConfig":
        """Return a copy with whole sections or ``section={"field": value}`` dicts replaced
        (every value checked as if it came from the file)."""
        updates: dict[str, Any] = {}
        for name, value in sections.items():
            if name == "pitch_damping":
                updates[name] = Rule("bool").check(value, "pitch_damping")
                continue
            cls = _SECTIONS.get(name)
            if cls is None:
                raise ConfigError(f"expected a section in {_section_names()}, got {name!r}")
            if isinstance(value, dict):
                updates[name] = _build(cls, value, name, base=getattr(self, name))
            elif isinstance(value, cls):
                updates[name] = _build(cls, dataclasses.asdict(value), name)
            else:
                raise ConfigError(f"[{name}]: expected a table or a {cls.__name__}, "
                                  f"got {type(value).__name__}")
        return dataclasses.replace(self, **updates)


_SECTIONS: dict[str, type] = {
    "airframe": Airframe,
    "aero": Aero,
    "flight_condition": FlightCondition,
    "actuator": Actuator,
    "envelope": Envelope,
    "timing": Timing,
    "propulsion": Propulsion,
    "throttle": Throttle,
    "lateral": Lateral,
    "aileron": Actuator,
    "rudder": Actuator,
}


def _section_names() -> str:
    return ", ".join(list(_SECTIONS) + ["pitch_damping"])


def _build(cls: type, values: dict[str, Any], section: str, base: Any = None) -> Any:
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known), key=str)
    if unknown:
        raise ConfigError(
            f"[{section}]: unknown key {unknown[0]!r}; expected one of {', '.join(known)}"
        )
    kwargs = {name: rule_of(cls, name).check(value, f"[{section}] {name}")
              for name, value in values.items()}
    obj = dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    _cross_check(obj, section)
    return obj


def _cross_check(obj: Any, section: str) -> None:
    """Checks that involve more than one field of a section."""
    if section in ("actuator", "aileron", "rudder") and not obj.pwm_min_us < obj.pwm_trim_us < obj.pwm_max_us:
        raise ConfigError(f"[{section}] pwm_min_us, pwm_trim_us, pwm_max_us: expected "
                          f"min < trim < max, got {obj.pwm_min_us}, {obj.pwm_trim_us}, "
                          f"{obj.pwm_max_us}")
    if section == "envelope" and not obj.airspeed_min_m_s < obj.airspeed_max_m_s:
        raise ConfigError(f"[envelope] airspeed_min_m_s, airspeed_max_m_s: expected min < max, "
                          f"got {obj.airspeed_min_m_s:g}, {obj.airspeed_max_m_s:g}")


_BASE = AircraftConfig()  # each section's defaults (aileron and rudder differ from Actuator's)


def config_from_dict(data: dict[str, Any]) -> AircraftConfig:
    """Build an :class:`AircraftConfig` from a TOML-shaped dict (sections may be omitted)."""
    unknown = sorted(set(data) - set(_SECTIONS) - {"pitch_damping"}, key=str)
    if unknown:
        raise ConfigError(f"unknown section {unknown[0]!r}; expected one of {_section_names()}")
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        if name in data:
            if not isinstance(data[name], dict):
                raise ConfigError(f"[{name}]: expected a table, got {data[name]!r:.60}")
            kwargs[name] = _build(cls, data[name], name, base=getattr(_BASE, name))
    if "pitch_damping" in data:
        kwargs["pitch_damping"] = Rule("bool").check(data["pitch_damping"], "pitch_damping")
    return AircraftConfig(**kwargs)


def load_config(path: str | Path | None = None) -> AircraftConfig:
    """Load the aircraft file (default: the shipped seed aircraft)."""
    p = Path(path) if path is not None else DATA_FILE
    try:
        if not stat.S_ISREG(os.stat(p).st_mode):  # a pipe or a device would block or never end
            raise ConfigError(f"cannot read aircraft file {str(p)!r}: not a regular file")
        with open(p, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise ConfigError(f"{p}: expected an aircraft file of at most "
                                  f"{MAX_FILE_BYTES >> 10} KiB, got {size} bytes; not read")
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read aircraft file {str(p)!r}: {exc.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:  # not a regular file (a pipe, a device): stop at the cap
        raise ConfigError(f"{p}: expected an aircraft file of at most {MAX_FILE_BYTES >> 10} KiB, "
                          "got more; not read")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: expected UTF-8 TOML text, got byte 0x{raw[exc.start]:02x} at "
                          f"offset {exc.start} that is not UTF-8 (a binary file?)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "TOMLDecodeError"
        raise ConfigError(f"{p}: expected valid TOML, got a parse error: {first}") from None
    except RecursionError:
        raise ConfigError(f"{p}: expected valid TOML, got nesting too deep") from None
    try:
        return config_from_dict(data)
    except ConfigError as exc:  # name the file too
        raise ConfigError(f"{p}: {exc}") from None


_DEFAULT: AircraftConfig | None = None


def default_config() -> AircraftConfig:
    """The shipped aircraft at the default flight condition (cached)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_config()
    return _DEFAULT
