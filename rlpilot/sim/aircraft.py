"""Aircraft, flight condition, actuator and timing parameters.

The numbers live in ``rlpilot/data/aircraft.toml`` (the seed thesis' Tables 2.1 and 2.2
plus rlpilot's default flight condition). They load into frozen dataclasses whose field
names carry their units. Unknown or missing keys are an error that names the key.

Sign conventions (as MAVLink and MAVSDK): pitch ``theta`` and pitch rate ``q`` are
positive nose up; the elevator ``de`` is positive trailing edge down, which pitches the
nose down (``cm_de < 0``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "aircraft.toml"


class ConfigError(ValueError):
    """A parameter file or override that does not fit the expected schema."""


@dataclass(frozen=True)
class Airframe:
    """Mass, inertia and geometry (seed Table 2.1)."""

    mac_m: float = 1.211
    span_m: float = 15.47
    aspect_ratio: float = 19.9
    wing_area_m2: float = 12.47
    mass_kg: float = 700.0
    ixx_kg_m2: float = 1073.0
    iyy_kg_m2: float = 907.0
    izz_kg_m2: float = 1680.0
    ixz_kg_m2: float = 1144.0


@dataclass(frozen=True)
class Aero:
    """Aerodynamic coefficients (seed Table 2.2), per radian; ``cm_q`` per unit q*c/(2V)."""

    cd0: float = 0.036
    cd_alpha: float = 0.061
    oswald_e: float = 0.9
    cd_de: float = 0.026
    cl0: float = 0.365
    cl_alpha: float = 5.2
    cl_q: float = 17.3
    cl_de: float = 0.5
    cm0: float = 0.05
    cm_alpha: float = -0.529
    cm_q: float = -5.8
    cm_de: float = -1.28


@dataclass(frozen=True)
class FlightCondition:
    """Where the aircraft flies. The seed gives no airspeed; 50 m/s is rlpilot's default."""

    airspeed_m_s: float = 50.0
    air_density_kg_m3: float = 1.225
    gravity_m_s2: float = 9.80665

    @property
    def dynamic_pressure_pa(self) -> float:
        return 0.5 * self.air_density_kg_m3 * self.airspeed_m_s**2


@dataclass(frozen=True)
class Actuator:
    """Elevator servo: saturation, rate limit, optional first-order lag."""

    limit_deg: float = 15.0
    rate_limit_deg_s: float = 60.0
    lag_s: float = 0.0

    @property
    def limit_rad(self) -> float:
        return math.radians(self.limit_deg)

    @property
    def rate_limit_rad_s(self) -> float:
        return math.radians(self.rate_limit_deg_s)


@dataclass(frozen=True)
class Timing:
    """Control period and physics substeps (PyFlyt's physics/control ratio)."""

    dt_s: float = 0.02
    physics_substeps: int = 2


@dataclass(frozen=True)
class AircraftConfig:
    """Everything the simulator needs. ``pitch_damping`` False gives the thesis' exact model
    (eq. 2.10-2.12: no Cmq term)."""

    airframe: Airframe = field(default_factory=Airframe)
    aero: Aero = field(default_factory=Aero)
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    actuator: Actuator = field(default_factory=Actuator)
    timing: Timing = field(default_factory=Timing)
    pitch_damping: bool = True

    def replace(self, **sections: Any) -> "AircraftConfig":
        """Return a copy with whole sections or ``section={"field": value}`` dicts replaced."""
        updates: dict[str, Any] = {}
        for name, value in sections.items():
            current = getattr(self, name, None)
            if name == "pitch_damping":
                updates[name] = bool(value)
            elif isinstance(value, dict):
                if current is None or not dataclasses.is_dataclass(current):
                    raise ConfigError(f"expected a section in {_section_names()}, got {name!r}")
                updates[name] = _build(type(current), value, name, base=current)
            else:
                updates[name] = value
        return dataclasses.replace(self, **updates)


_SECTIONS = {
    "airframe": Airframe,
    "aero": Aero,
    "flight_condition": FlightCondition,
    "actuator": Actuator,
    "timing": Timing,
}


def _section_names() -> str:
    return ", ".join(list(_SECTIONS) + ["pitch_damping"])


def _build(cls: type, values: dict[str, Any], section: str, base: Any = None) -> Any:
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(
            f"[{section}]: unknown key {unknown[0]!r}; expected one of {', '.join(known)}"
        )
    kwargs = {}
    for name, value in values.items():
        expected = int if known[name].type in ("int", int) else float
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"[{section}] {name}: expected a number, got {value!r}")
        if expected is int and int(value) != value:
            raise ConfigError(f"[{section}] {name}: expected an integer, got {value!r}")
        kwargs[name] = expected(value)
    obj = dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    _validate(obj, section)
    return obj


def _validate(obj: Any, section: str) -> None:
    positive = {
        "airframe": ("mac_m", "wing_area_m2", "mass_kg", "iyy_kg_m2"),
        "flight_condition": ("airspeed_m_s", "air_density_kg_m3"),
        "actuator": ("limit_deg", "rate_limit_deg_s"),
        "timing": ("dt_s", "physics_substeps"),
    }.get(section, ())
    for name in positive:
        v = getattr(obj, name)
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"[{section}] {name}: expected a positive number, got {v!r}")
    if section == "actuator" and not (obj.lag_s >= 0):
        raise ConfigError(f"[actuator] lag_s: expected >= 0, got {obj.lag_s!r}")


def config_from_dict(data: dict[str, Any]) -> AircraftConfig:
    """Build an :class:`AircraftConfig` from a TOML-shaped dict (sections may be omitted)."""
    unknown = sorted(set(data) - set(_SECTIONS) - {"pitch_damping"})
    if unknown:
        raise ConfigError(f"unknown section {unknown[0]!r}; expected one of {_section_names()}")
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        if name in data:
            if not isinstance(data[name], dict):
                raise ConfigError(f"[{name}]: expected a table, got {data[name]!r}")
            kwargs[name] = _build(cls, data[name], name)
    if "pitch_damping" in data:
        if not isinstance(data["pitch_damping"], bool):
            raise ConfigError(f"pitch_damping: expected true or false, got {data['pitch_damping']!r}")
        kwargs["pitch_damping"] = data["pitch_damping"]
    return AircraftConfig(**kwargs)


def load_config(path: str | Path | None = None) -> AircraftConfig:
    """Load the aircraft file (default: the shipped seed aircraft)."""
    p = Path(path) if path is not None else DATA_FILE
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read aircraft file {str(p)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: expected valid TOML, got a parse error: {exc}") from None
    return config_from_dict(data)


_DEFAULT: AircraftConfig | None = None


def default_config() -> AircraftConfig:
    """The shipped aircraft at the default flight condition (cached)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_config()
    return _DEFAULT
