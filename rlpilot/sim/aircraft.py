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

DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "aircraft.toml"
#: Largest aircraft file read (the shipped one is 2 KB).
MAX_FILE_BYTES = 1 << 20


class ConfigError(ValueError):
    """A parameter file or override that does not fit the expected schema."""


@dataclass(frozen=True)
class Rule:
    """The accepted values of one field: its kind and an optional range.

    ``lo``/``hi`` are inclusive bounds unless ``lo_open`` (then ``v > lo``); ``nonzero``
    refuses 0. Non-finite numbers are always refused."""

    kind: str = "float"  # float | int | bool
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    nonzero: bool = False

    def expected(self) -> str:
        if self.kind == "bool":
            return "true or false"
        noun = "an integer" if self.kind == "int" else "a number"
        if self.lo is not None and self.hi is not None:
            if self.kind == "int":
                return f"{noun} in {self.lo:g}..{self.hi:g}"
            return f"{noun} in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        if self.lo == 0 and self.lo_open:
            return "a positive number" if self.kind == "float" else "a positive integer"
        if self.lo is not None:
            return f"{noun} >= {self.lo:g}"
        if self.nonzero:
            return f"{noun} other than 0"
        return "a finite number"

    def check(self, value: Any, where: str) -> Any:
        """``value`` converted to the field's type, or a :class:`ConfigError`."""
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: expected true or false, got {value!r:.60}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected {'an integer' if self.kind == 'int' else 'a number'}"
                              f", got {value!r:.60}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        came = value
        if self.kind == "int":
            if int(value) != value:
                raise ConfigError(f"{where}: expected {self.expected()}, got {came!r}")
            value = int(value)
        else:
            value = float(value)
        ok = ((self.lo is None or (value > self.lo if self.lo_open else value >= self.lo))
              and (self.hi is None or value <= self.hi) and not (self.nonzero and value == 0))
        if not ok:
            raise ConfigError(f"{where}: expected {self.expected()}, got {came!r}")
        return value


FINITE = Rule()
POSITIVE = Rule(lo=0.0, lo_open=True)
PWM_US = Rule("int", 800, 2200)


def _f(default: Any, rule: Rule = FINITE) -> Any:
    return field(default=default, metadata={"rule": rule})


def rule_of(cls: type, name: str) -> Rule:
    """The :class:`Rule` of field ``name`` of section class ``cls`` (for other checkers)."""
    return {f.name: f for f in fields(cls)}[name].metadata.get("rule", FINITE)


@dataclass(frozen=True)
class Airframe:
    """Mass, inertia and geometry (seed Table 2.1). Everything but ``ixz`` is > 0."""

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
    gives the thesis' exact model (eq. 2.10-2.12: no Cmq term)."""

    airframe: Airframe = field(default_factory=Airframe)
    aero: Aero = field(default_factory=Aero)
    flight_condition: FlightCondition = field(default_factory=FlightCondition)
    actuator: Actuator = field(default_factory=Actuator)
    envelope: Envelope = field(default_factory=Envelope)
    timing: Timing = field(default_factory=Timing)
    propulsion: Propulsion = field(default_factory=Propulsion)
    throttle: Throttle = field(default_factory=Throttle)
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
    if section == "actuator" and not obj.pwm_min_us < obj.pwm_trim_us < obj.pwm_max_us:
        raise ConfigError(f"[actuator] pwm_min_us, pwm_trim_us, pwm_max_us: expected "
                          f"min < trim < max, got {obj.pwm_min_us}, {obj.pwm_trim_us}, "
                          f"{obj.pwm_max_us}")
    if section == "envelope" and not obj.airspeed_min_m_s < obj.airspeed_max_m_s:
        raise ConfigError(f"[envelope] airspeed_min_m_s, airspeed_max_m_s: expected min < max, "
                          f"got {obj.airspeed_min_m_s:g}, {obj.airspeed_max_m_s:g}")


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
            kwargs[name] = _build(cls, data[name], name)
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
