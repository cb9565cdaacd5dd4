"""The aircraft configuration: shipped defaults (incl. the servo calibration and the pitch
envelope), and every bad file or value a one-line ConfigError naming the key, what was
expected and what came. Also: the wheel carries the aircraft file and the policies."""

import dataclasses
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rlpilot.sim.aircraft import (Actuator, AircraftConfig, ConfigError, Envelope, Timing,
                                  config_from_dict, default_config, load_config)

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_file_equals_the_defaults_and_carries_calibration_and_envelope():
    cfg = load_config()
    assert cfg == AircraftConfig()
    a = cfg.actuator
    assert (a.pwm_min_us, a.pwm_trim_us, a.pwm_max_us, a.pwm_reversed) == (1100, 1500, 1900, False)
    assert all(type(v) is int for v in (a.pwm_min_us, a.pwm_trim_us, a.pwm_max_us))
    assert (a.limit_deg, a.rate_limit_deg_s, a.lag_s) == (15.0, 60.0, 0.0)
    assert cfg.envelope == Envelope(pitch_limit_deg=10.0)
    assert cfg.timing == Timing(dt_s=0.02, physics_substeps=2)
    assert type(cfg.timing.physics_substeps) is int


def test_every_section_field_has_a_docstring_with_its_unit():
    for cls, names in ((Actuator, ("pwm_min_us", "pwm_trim_us", "pwm_max_us", "pwm_reversed",
                                   "limit_deg", "rate_limit_deg_s", "lag_s")),
                       (Envelope, ("pitch_limit_deg",)), (Timing, ("dt_s", "physics_substeps"))):
        for name in names:
            assert f"``{name}``" in cls.__doc__, (cls.__name__, name)


def write(tmp_path, text: str | bytes) -> Path:
    f = tmp_path / "a.toml"
    (f.write_bytes if isinstance(text, bytes) else f.write_text)(text)
    return f


def error_of(path) -> str:
    with pytest.raises(ConfigError) as e:
        load_config(path)
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("text, expected", [
    # not text, not TOML
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "expected UTF-8 TOML text, got byte 0x89 at offset 0"),
    ("[aero]\ncm0 = 0.05\n".encode() + b"# \xff\xfe\n", "expected UTF-8 TOML text, got byte 0xff at offset 20"),
    (b"\x00\x01\x02\x03", "expected valid TOML, got a parse error"),
    # non-finite numbers
    ("[aero]\ncm0 = inf\n", "[aero] cm0: expected a finite number, got inf"),
    ("[aero]\ncm_alpha = nan\n", "[aero] cm_alpha: expected a finite number, got nan"),
    ("[airframe]\nmass_kg = -inf\n", "[airframe] mass_kg: expected a finite number, got -inf"),
    # wrong types
    ("[airframe]\nmass_kg = \"700\"\n", "[airframe] mass_kg: expected a number, got '700'"),
    ("[airframe]\nmass_kg = true\n", "[airframe] mass_kg: expected a number, got True"),
    ("[airframe]\nmass_kg = [700]\n", "[airframe] mass_kg: expected a number, got [700]"),
    ("[actuator]\npwm_reversed = 1\n", "[actuator] pwm_reversed: expected true or false, got 1"),
    ("[timing]\nphysics_substeps = \"2\"\n", "[timing] physics_substeps: expected an integer, got '2'"),
    # non-positive masses, inertias, areas
    ("[airframe]\nmass_kg = 0.0\n", "[airframe] mass_kg: expected a positive number, got 0.0"),
    ("[airframe]\niyy_kg_m2 = -907.0\n", "[airframe] iyy_kg_m2: expected a positive number, got -907.0"),
    ("[airframe]\nixx_kg_m2 = 0\n", "[airframe] ixx_kg_m2: expected a positive number, got 0"),
    ("[airframe]\nwing_area_m2 = -1.0\n", "[airframe] wing_area_m2: expected a positive number, got -1.0"),
    ("[airframe]\nmac_m = 0.0\n", "[airframe] mac_m: expected a positive number, got 0.0"),
    ("[aero]\ncm_de = 0.0\n", "[aero] cm_de: expected a number other than 0, got 0.0"),
    ("[flight_condition]\nair_density_kg_m3 = 0.0\n", "[flight_condition] air_density_kg_m3: expected a positive number"),
    # bounded timing (1e8 substeps would hang a flight)
    ("[timing]\nphysics_substeps = 1e8\n", "[timing] physics_substeps: expected an integer in 1..64, got 100000000.0"),
    ("[timing]\nphysics_substeps = 100000000\n", "[timing] physics_substeps: expected an integer in 1..64, got 100000000"),
    ("[timing]\nphysics_substeps = 0\n", "[timing] physics_substeps: expected an integer in 1..64, got 0"),
    ("[timing]\nphysics_substeps = 2.5\n", "[timing] physics_substeps: expected an integer in 1..64, got 2.5"),
    ("[timing]\ndt_s = 10.0\n", "[timing] dt_s: expected a number in [0.001, 0.1], got 10.0"),
    ("[timing]\ndt_s = 1e-9\n", "[timing] dt_s: expected a number in [0.001, 0.1], got 1e-09"),
    ("[timing]\ndt_s = 0\n", "[timing] dt_s: expected a number in [0.001, 0.1], got 0"),
    # servo limits and calibration
    ("[actuator]\nlimit_deg = 0.0\n", "[actuator] limit_deg: expected a number in (0, 45], got 0.0"),
    ("[actuator]\nlimit_deg = 90.0\n", "[actuator] limit_deg: expected a number in (0, 45], got 90.0"),
    ("[actuator]\nlag_s = -0.1\n", "[actuator] lag_s: expected a number in [0, 1], got -0.1"),
    ("[actuator]\npwm_min_us = 500\n", "[actuator] pwm_min_us: expected an integer in 800..2200, got 500"),
    ("[actuator]\npwm_max_us = 2500\n", "[actuator] pwm_max_us: expected an integer in 800..2200, got 2500"),
    ("[actuator]\npwm_trim_us = 1500.5\n", "[actuator] pwm_trim_us: expected an integer in 800..2200, got 1500.5"),
    ("[actuator]\npwm_trim_us = 1950\n", "expected min < trim < max, got 1100, 1950, 1900"),
    ("[actuator]\npwm_min_us = 1900\npwm_max_us = 1100\n", "expected min < trim < max, got 1900, 1500, 1100"),
    # the envelope
    ("[envelope]\npitch_limit_deg = 0.0\n", "[envelope] pitch_limit_deg: expected a number in (0, 30], got 0.0"),
    ("[envelope]\npitch_limit_deg = 1000.0\n", "[envelope] pitch_limit_deg: expected a number in (0, 30], got 1000.0"),
    ("[envelope]\npitch_limit_deg = nan\n", "[envelope] pitch_limit_deg: expected a finite number, got nan"),
    ("[envelope]\nroll_limit_deg = 30.0\n", "[envelope]: unknown key 'roll_limit_deg'; expected one of pitch_limit_deg"),
    ("envelope = 10.0\n", "[envelope]: expected a table, got 10.0"),
    ("pitch_damping = \"yes\"\n", "pitch_damping: expected true or false, got 'yes'"),
])
def test_bad_aircraft_files_are_one_line_errors(tmp_path, text, expected):
    assert expected in error_of(write(tmp_path, text))


def test_a_huge_or_special_file_is_refused_before_it_is_read(tmp_path):
    with open(tmp_path / "big.toml", "wb") as f:
        f.truncate(3 << 30)  # sparse
    assert "expected an aircraft file of at most 1024 KiB, got 3221225472 bytes; not read" \
        in error_of(tmp_path / "big.toml")
    assert "cannot read aircraft file" in error_of(tmp_path)  # a directory
    assert "not a regular file" in error_of(Path("/dev/zero"))


def test_partial_files_keep_every_other_default(tmp_path):
    cfg = load_config(write(tmp_path, "[actuator]\npwm_reversed = true\npwm_max_us = 2000\n"
                                      "[envelope]\npitch_limit_deg = 8\n"))
    assert cfg.actuator == dataclasses.replace(Actuator(), pwm_reversed=True, pwm_max_us=2000)
    assert cfg.envelope.pitch_limit_deg == 8.0 and type(cfg.envelope.pitch_limit_deg) is float
    assert cfg.airframe == default_config().airframe and cfg.timing == default_config().timing


def test_replace_checks_values_like_the_file():
    cfg = default_config()
    assert cfg.replace(envelope={"pitch_limit_deg": 5.0}).envelope.pitch_limit_deg == 5.0
    assert cfg.replace(timing=Timing(dt_s=0.01, physics_substeps=4)).timing.dt_s == 0.01
    for kwargs, expected in [
        ({"timing": {"physics_substeps": 10 ** 8}}, "[timing] physics_substeps: expected an integer in 1..64"),
        ({"actuator": {"pwm_trim_us": 2000}}, "expected min < trim < max, got 1100, 2000, 1900"),
        ({"envelope": {"pitch_limit_deg": float("inf")}}, "[envelope] pitch_limit_deg: expected a finite number, got inf"),
        ({"timing": Timing(dt_s=5.0)}, "[timing] dt_s: expected a number in [0.001, 0.1], got 5.0"),
        ({"timing": 3}, "[timing]: expected a table or a Timing, got int"),
        ({"wings": {}}, "expected a section in airframe, aero"),
        ({"pitch_damping": "false"}, "pitch_damping: expected true or false, got 'false'"),
    ]:
        with pytest.raises(ConfigError) as e:
            cfg.replace(**kwargs)
        assert expected in str(e.value) and "\n" not in str(e.value)


def test_config_from_dict_refuses_non_string_keys_with_one_line():
    with pytest.raises(ConfigError, match=r"unknown section 3"):
        config_from_dict({3: {}})


def test_the_wheel_carries_the_aircraft_file_and_the_shipped_policies(tmp_path):
    """Built from a copy of the sources (nothing written into the checkout); no install."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        (src / name).write_bytes((ROOT / name).read_bytes())
    subprocess.run(["cp", "-r", str(ROOT / "rlpilot"), str(src / "rlpilot")], check=True)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--no-index", "-q", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, text=True)
    (wheel,) = (tmp_path / "dist").glob("rlpilot-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for member in ("rlpilot/data/aircraft.toml", "rlpilot/data/policies/ddpg.safetensors", "rlpilot/data/policies/ddpg_seed.safetensors",
                   "rlpilot/data/policies/ddpg_longitudinal.safetensors", "rlpilot/autopilot/safetensors_file.py"):
        assert member in names, member
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    with zipfile.ZipFile(wheel) as z:
        assert z.read("rlpilot/data/policies/ddpg.safetensors") == (ROOT / "rlpilot/data/policies/ddpg.safetensors").read_bytes()


@pytest.mark.parametrize("text, expected", [
    ("[propulsion]\nmax_power_w = 0.0\n", "[propulsion] max_power_w: expected a positive number, got 0.0"),
    ("[propulsion]\nmax_power_w = \"90 kW\"\n", "[propulsion] max_power_w: expected a number, got '90 kW'"),
    ("[propulsion]\nmax_power_w = inf\n", "[propulsion] max_power_w: expected a finite number, got inf"),
    ("[propulsion]\npropeller_efficiency = 1.2\n", "[propulsion] propeller_efficiency: expected a number in (0, 1], got 1.2"),
    ("[propulsion]\npropeller_efficiency = 0\n", "[propulsion] propeller_efficiency: expected a number in (0, 1], got 0"),
    ("[propulsion]\nmin_speed_m_s = -1.0\n", "[propulsion] min_speed_m_s: expected a positive number, got -1.0"),
    ("[propulsion]\nthrust_n = 800\n", "[propulsion]: unknown key 'thrust_n'; expected one of max_power_w, propeller_efficiency, min_speed_m_s"),
    ("[throttle]\nrate_limit_per_s = 0\n", "[throttle] rate_limit_per_s: expected a positive number, got 0"),
    ("[throttle]\nlag_s = 6.0\n", "[throttle] lag_s: expected a number in [0, 5], got 6.0"),
    ("[throttle]\nlag_s = nan\n", "[throttle] lag_s: expected a finite number, got nan"),
    ("[throttle]\nlag_s = true\n", "[throttle] lag_s: expected a number, got True"),
    ("throttle = 0.5\n", "[throttle]: expected a table, got 0.5"),
    ("[envelope]\nairspeed_min_m_s = 0\n", "[envelope] airspeed_min_m_s: expected a number in (0, 150], got 0"),
    ("[envelope]\nairspeed_max_m_s = 400\n", "[envelope] airspeed_max_m_s: expected a number in (0, 150], got 400"),
    ("[envelope]\nairspeed_min_m_s = 70\n", "[envelope] airspeed_min_m_s, airspeed_max_m_s: expected min < max, got 70, 60"),
    ("[envelope]\nalpha_max_deg = 45\n", "[envelope] alpha_max_deg: expected a number in (0, 30], got 45"),
])
def test_bad_longitudinal_keys_are_one_line_errors(tmp_path, text, expected):
    assert expected in error_of(write(tmp_path, text))


def test_the_longitudinal_sections_ship_their_defaults_with_units_documented():
    from rlpilot.sim.aircraft import Propulsion, Throttle

    cfg = load_config()
    assert cfg.propulsion == Propulsion(max_power_w=90000.0, propeller_efficiency=0.8, min_speed_m_s=20.0)
    assert cfg.throttle == Throttle(rate_limit_per_s=0.5, lag_s=0.3)
    assert (cfg.envelope.airspeed_min_m_s, cfg.envelope.airspeed_max_m_s, cfg.envelope.alpha_max_deg) == (42.0, 60.0, 12.0)
    for cls, names in ((Propulsion, ("max_power_w", "propeller_efficiency", "min_speed_m_s")),
                       (Throttle, ("rate_limit_per_s", "lag_s")),
                       (Envelope, ("airspeed_min_m_s", "airspeed_max_m_s", "alpha_max_deg"))):
        for name in names:
            assert f"``{name}``" in cls.__doc__, (cls.__name__, name)
    assert cfg.replace(throttle={"lag_s": 0.0}).throttle.lag_s == 0.0
    with pytest.raises(ConfigError, match=r"\[propulsion\] max_power_w: expected a positive number"):
        cfg.replace(propulsion={"max_power_w": -1})
