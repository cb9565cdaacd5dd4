"""The 6-DOF model on JSBSim (rlpilot.sim.sixdof): the seed aircraft in 6-DOF flies the 3-DOF
model's doublets alike, trims hold, the modes are those of the linearised JSBSim model (against
a simulated response and JSBSim's own linearisation), the actuators keep their limits, the
turbulence levels are ordered and seeded. Each test imports jsbsim itself (needs_extra)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.sim.aircraft import ConfigError, default_config, load_config


def plant_of(aircraft: str, **settings):
    import jsbsim  # noqa: F401  (the extra; tests/needs_extra.py names it when missing)

    from rlpilot.sim.sixdof.fdm import Settings
    from rlpilot.sim.sixdof.plant import SixDofPlant

    return SixDofPlant(aircraft, default_config(), Settings(**settings))


def test_the_seed_in_6dof_flies_the_3dof_doublets_alike():
    """Wings level, 20 s of elevator (±1°, 1-3 s) and throttle (±0.2, 6-12 s) doublets about
    trim: θ within 0.05°, airspeed within 0.05 m/s, with the longitudinal check's settings."""
    import jsbsim  # noqa: F401

    from rlpilot.sim.longitudinal import LongPlant, trim
    from rlpilot.sim.sixdof.fdm import COMPARABLE
    from rlpilot.sim.sixdof.plant import SixDofPlant

    cfg = default_config()
    six, three = SixDofPlant("seed", cfg, COMPARABLE), LongPlant(cfg)
    t0 = trim(cfg, 50.0)
    assert six.trim.controls[1] == pytest.approx(t0.elevator_rad / cfg.actuator.limit_rad, abs=1e-7)
    assert six.trim.controls[2] == pytest.approx(t0.throttle, abs=1e-7)
    t = np.arange(1000) * 0.02
    de = t0.elevator_rad + math.radians(1.0) * (((t >= 1) & (t < 2)) * 1.0 - ((t >= 2) & (t < 3)))
    thr = t0.throttle + 0.2 * (((t >= 6) & (t < 9)) * 1.0 - ((t >= 9) & (t < 12)))
    th6, th3, v6, v3 = [six.theta], [three.theta], [six.airspeed_m_s], [three.airspeed_m_s]
    for k in range(len(t)):
        six.step(0.0, float(de[k]) / cfg.actuator.limit_rad, float(thr[k]), 0.0)
        three.step(float(de[k]), float(thr[k]))
        th6.append(six.theta), th3.append(three.theta), v6.append(six.airspeed_m_s), v3.append(three.airspeed_m_s)
    assert np.max(np.abs(np.degrees(np.subtract(th6, th3)))) <= 0.05
    assert np.max(np.abs(np.subtract(v6, v3))) <= 0.05
    assert np.ptp(np.degrees(th3)) > 1.0 and np.ptp(v3) > 2.0  # the doublets move it
    assert abs(six.phi) < 1e-9 and abs(six.beta) < 1e-9 and six.time_s == pytest.approx(20.0)


@pytest.mark.parametrize("aircraft, airspeed", [("seed", 50.0), ("jsbsim:c172p", 50.0), ("jsbsim:J3Cub", 30.0)])
@pytest.mark.parametrize("bank_deg", [0.0, 30.0])
def test_a_trim_holds_for_five_seconds(aircraft, airspeed, bank_deg):
    plant = plant_of(aircraft)
    t = plant.reset(airspeed, math.radians(bank_deg))
    assert t.method == ("rlpilot" if aircraft == "seed" else "jsbsim")
    for _ in range(250):
        plant.step(*t.controls)
    assert plant.airspeed_m_s == pytest.approx(airspeed, abs=0.1)
    assert math.degrees(plant.phi) == pytest.approx(bank_deg, abs=0.2)
    assert math.degrees(plant.theta - t.theta_rad) == pytest.approx(0.0, abs=0.1)
    assert abs(plant.altitude_m - plant.settings.altitude_m) < 1.0
    assert math.degrees(plant.r) == pytest.approx(math.degrees(t.turn_rate_rad_s * math.cos(t.bank_rad) * math.cos(t.theta_rad)), abs=0.05)


def _linear_response(a: np.ndarray, dx: np.ndarray, t: float) -> np.ndarray:
    lam, vec = np.linalg.eig(a)
    return (vec @ np.diag(np.exp(lam * t)) @ np.linalg.solve(vec, dx)).real


@pytest.mark.parametrize("aircraft, airspeed", [("seed", 50.0), ("jsbsim:c172p", 50.0)])
def test_the_linear_model_predicts_jsbsims_response(aircraft, airspeed):
    """A small perturbation from trim (sideslip, roll rate, pitch rate), controls held:
    JSBSim's nonlinear flight and exp(A t) of the linearisation agree over 2 s."""
    from rlpilot.sim.sixdof.modes import derivatives, linearize, trim_state

    plant = plant_of(aircraft)
    tr = plant.reset(airspeed)
    a, b = linearize(plant.fdm, tr, plant.settings.altitude_m)
    assert a.shape == (8, 8) and b.shape == (8, 4)
    x0 = trim_state(tr)
    dx = np.array([0.0, 0.3, 0.0, 0.02, 0.01, 0.0, 0.0, 0.0])
    derivatives(plant.fdm, plant.settings.altitude_m, x0 + dx, np.array(tr.controls))
    worst = 0.0
    for k in range(1, 101):
        plant.step(*tr.controls)
        x = np.array([plant.u, plant.v, plant.w, plant.p, plant.q, plant.r, plant.phi, plant.theta])
        lin = _linear_response(a, dx, k * 0.02)
        scale = np.array([0.3, 0.3, 0.3, 0.02, 0.02, 0.02, 0.02, 0.02])
        worst = max(worst, float(np.max(np.abs(x - x0 - lin) / scale)))
    assert worst < 0.1, worst


def test_the_modes_of_c172p_are_jsbsims_own_linearisation():
    """JSBSim's FGLinearization (it carries the engine's rpm and the altitude, which a mode's
    time scale does not see) has the same short period, roll subsidence and Dutch roll."""
    import jsbsim

    from rlpilot.sim.sixdof.modes import linearize, modes

    plant = plant_of("jsbsim:c172p")
    tr = plant.reset(50.0)
    m = modes(linearize(plant.fdm, tr, plant.settings.altitude_m)[0])
    plant.reset(50.0)
    lam = np.linalg.eigvals(np.array(jsbsim.FGLinearization(plant.fdm).system_matrix))

    def near(x: complex) -> complex:
        return lam[int(np.argmin(np.abs(lam - x)))]

    sp = complex(-m.short_period_zeta * m.short_period_wn,
                 m.short_period_wn * math.sqrt(1 - m.short_period_zeta**2))
    dr = complex(-m.dutch_roll_zeta * m.dutch_roll_wn, m.dutch_roll_wn * math.sqrt(1 - m.dutch_roll_zeta**2))
    for ours in (sp, dr, complex(-1 / m.roll_tau_s, 0)):
        assert abs(near(ours) - ours) < 0.01 * abs(ours), (ours, near(ours))
    assert 4 < m.short_period_wn < 9 and 0.4 < m.short_period_zeta < 0.8   # a light aircraft's
    assert 15 < m.phugoid_period_s < 40 and 1.5 < m.dutch_roll_wn < 3


def test_the_modes_table_covers_three_airspeeds_level_and_turning():
    from rlpilot.models.sixdof.physics import make_plant, table_rows

    assert make_plant(aircraft="seed").trim.airspeed_m_s == 50.0  # (and the extra is there)
    headers, rows = table_rows("seed")
    assert len(headers) == 7 and "60 m/s, φ 30°" in headers
    names = [r[0] for r in rows]
    for mode in ("short period ωn", "phugoid ζ", "roll subsidence τ", "spiral τ", "Dutch roll ζ"):
        assert any(n.startswith(mode) for n in names), mode


def test_the_physics_layer_offers_the_plant_trim_linear_model_and_rows():
    import jsbsim  # noqa: F401

    from rlpilot.models.sixdof import MODEL, physics

    assert [c.servo for c in MODEL.commands] == [1, 2, 3, 4] and MODEL.model_id == 3
    with pytest.raises(ValueError, match="one aircraft per FGFDMExec"):
        physics.make_plant(n=4)
    plant = physics.make_plant(aircraft="jsbsim:c172p")
    assert isinstance(plant, physics.Plant) and physics.VARIATIONS == ()
    t = physics.trim(plant, 45.0, math.radians(30.0))
    a, b = physics.linearise(plant, t)
    assert physics.modes(a).dutch_roll_wn > 1.0 and b.shape == (8, 4)
    assert math.degrees(plant.phi) == pytest.approx(30.0, abs=1e-6)  # left at the trim
    rows = dict(physics.trim_rows(default_config(), 50.0))
    assert float(rows["throttle"]) == pytest.approx(0.4726, abs=1e-3)  # the seed, level at 50 m/s
    with pytest.raises(ValueError, match="level flight"):
        physics.trim_rows(default_config(), 50.0, 0.05)


def test_the_actuators_keep_their_limits_and_feed_the_fcs():
    plant = plant_of("jsbsim:c172p")
    tr = plant.reset()
    lo, mid, hi = plant.surfaces["elevator"]
    assert (round(lo), mid, round(hi)) == (-28, 0.0, 23)  # c172p's own FCS: -28..+23 deg
    assert plant.surface_deg("elevator", -0.5) == pytest.approx(lo / 2)
    specs = {s.name: s for s in plant.specs}
    assert [s.servo for s in plant.specs] == [1, 2, 3, 4]
    assert specs["elevator"].rate_limit_per_s == pytest.approx(60.0 / 28.0, rel=1e-3)
    prev = plant.positions
    h = plant.dt / plant.substeps
    for k in range(100):
        plant.step(*(2.0 if k < 30 else -2.0 for _ in range(4)))
        pos = plant.positions
        for i, s in enumerate(plant.specs):
            assert (0.0 if s.name == "throttle" else -1.0) <= pos[i] <= 1.0
            assert abs(pos[i] - prev[i]) <= s.rate_limit_per_s * h * plant.substeps * (1 + 1e-12)
            assert plant.fdm[s.fcs_input] == pos[i]
        prev = pos
    assert plant.positions[2] < tr.controls[2]  # the throttle went back down
    assert plant.positions[0] == -1.0 and plant.positions[1] == -1.0  # saturated


def test_turbulence_is_ordered_and_seeded():
    """JSBSim's Milspec Dryden turbulence: severe > moderate > light; a fresh plant with the
    same seed flies the same gusts, another seed others. (A reset re-seeds, but JSBSim keeps the
    Dryden filters' state across run_ic(): a reset's gusts start where the last flight left them.)"""
    def gusts(level: str, seed: int) -> np.ndarray:
        plant = plant_of("jsbsim:c172p", turbulence=level, seed=seed)
        out = []
        for _ in range(250):
            plant.step(*plant.trim.controls)
            out.append(plant.fdm["atmosphere/turb-north-fps"] * 0.3048)
        return np.array(out)

    sig = {k: gusts(*k) for k in (("light", 1), ("moderate", 1), ("severe", 1), ("severe", 2))}
    s = {k: float(np.std(v)) for k, v in sig.items()}
    assert s[("light", 1)] < s[("moderate", 1)] < s[("severe", 1)]
    assert np.array_equal(gusts("severe", 1), sig[("severe", 1)])
    assert not np.array_equal(sig[("severe", 2)], sig[("severe", 1)])


def test_the_6dof_seed_xml_carries_the_lateral_table():
    from rlpilot.sim.sixdof.seed_xml import SLUG_FT2, aircraft_xml

    cfg = default_config().replace(lateral={"cn_beta": 0.09}, airframe={"ixz_kg_m2": 100.0})
    xml = aircraft_xml(cfg, six_dof=True, planet=None)
    assert "<value>0.09</value>" in xml and 'negated_crossproduct_inertia="false"' in xml
    assert repr(100.0 / SLUG_FT2) in xml and "<planet" not in xml
    assert "fcs/aileron-cmd-norm" in xml and "fcs/throttle-cmd-norm" in xml
    assert aircraft_xml(cfg).count("SIDE") == 0  # the longitudinal check's aircraft stays as it was


def test_the_lateral_section_is_checked(tmp_path):
    assert default_config().lateral.cl_p == -0.41 and default_config().aileron.limit_deg == 20.0
    for text, expected in (("[lateral]\ncn_beta = -0.1\n", "[lateral] cn_beta: expected a number in [0, 1]"),
                           ("[lateral]\ncl_da = 0\n", "[lateral] cl_da: expected a number in (0, 1]"),
                           ("[lateral]\ncl_q = 1\n", "[lateral]: unknown key 'cl_q'"),
                           ("[rudder]\npwm_min_us = 1600\n", "[rudder] pwm_min_us, pwm_trim_us, pwm_max_us")):
        f = tmp_path / "a.toml"
        f.write_text(text)
        with pytest.raises(ConfigError) as e:
            load_config(f)
        assert expected in str(e.value), str(e.value)
    f.write_text("[rudder]\nrate_limit_deg_s = 90\n")
    assert load_config(f).rudder.limit_deg == 25.0  # the section's defaults, not the elevator's


def test_the_earth_does_not_rotate():
    """Inertial and earth-relative body rates are the same (JSBSim's default earth rotates:
    they differ by Ω sin(latitude), 5.2e-5 rad/s at 45°)."""
    plant = plant_of("jsbsim:c172p")
    plant.fdm["ic/lat-geod-deg"] = 45.0
    plant.fdm.run_ic()
    for axis in "pqr":
        assert plant.fdm[f"velocities/{axis}i-rad_sec"] == plant.fdm[f"velocities/{axis}-rad_sec"]
    assert plant.fdm["simulation/gravity-model"] == 1


def test_an_unknown_aircraft_is_a_one_line_error():
    import jsbsim  # noqa: F401

    from rlpilot.sim.sixdof.fdm import Settings, new_fdm, shipped_aircraft

    assert {"c172p", "J3Cub"} <= set(shipped_aircraft())
    for name in ("jsbsim:nope", "c172p"):
        with pytest.raises(ValueError, match="jsbsim:NAME"):
            new_fdm(name, default_config(), Settings())
    with pytest.raises(ValueError, match="divides the control period"):
        Settings(jsb_dt_s=1 / 120).check(0.02)


@pytest.mark.parametrize("aircraft", ["seed", "jsbsim:c172p", "jsbsim:J3Cub"])
def test_the_four_commands_have_jsbsims_signs_on_every_aircraft(aircraft):
    """+0.1 norm for 0.5 s about trim: aileron rolls right, elevator pitches down, throttle
    speeds up, rudder yaws left (sideslip from the right)."""
    plant = plant_of(aircraft)
    moved = []
    for ch in range(4):
        t = plant.reset()
        c = list(t.controls)
        c[ch] += 0.1
        for _ in range(25):
            plant.step(*c)
        moved.append((plant.phi, plant.theta - t.theta_rad, plant.airspeed_m_s - t.airspeed_m_s, plant.r, plant.beta))
    assert moved[0][0] > math.radians(1.0)
    assert moved[1][1] < -math.radians(0.5)
    assert moved[2][2] > 0.0
    assert moved[3][3] < -math.radians(1.0) and moved[3][4] > math.radians(0.5)


@pytest.mark.slow
def test_the_turbulence_sigmas_are_the_documented_ones():
    """tools/sixdof_table.py's σ_u, σ_v, σ_w (c172p, 4,000 ft, 50 m/s), 300 s per level: within
    25 % of docs/sixdof.md's table (the same seed gives the same figures)."""
    import importlib.util
    from pathlib import Path

    plant_of("seed")  # the extra
    path = Path(__file__).resolve().parent.parent / "tools" / "sixdof_table.py"
    spec = importlib.util.spec_from_file_location("sixdof_table", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    sig = tool.sigmas(300.0)
    documented = {"light": (2.02, 2.39, 2.49), "moderate": (2.88, 3.39, 3.54), "severe": (5.43, 6.09, 6.34)}
    assert sig["none"] == (0.0, 0.0, 0.0)
    for level, want in documented.items():
        assert np.allclose(sig[level], want, rtol=0.25), (level, sig[level])


def test_rlpilot_trim_prints_the_6dof_trims_and_modes_and_refuses_a_climb(capsys):
    from rlpilot.cli import main

    assert main(["trim", "--model", "6dof", "--airspeed", "50"]) == 0
    out = capsys.readouterr().out
    assert "50 m/s, φ 0°" in out and "50 m/s, φ 30°" in out
    for mode in ("short period ωn", "phugoid ζ", "roll subsidence τ", "spiral τ", "Dutch roll ζ"):
        assert mode in out, mode
    assert main(["trim", "--model", "6dof", "--aircraft", "jsbsim:c172p", "--airspeed", "50"]) == 0
    assert "jsbsim:c172p" in capsys.readouterr().out
    assert main(["trim", "--model", "6dof", "--gamma-deg", "2"]) == 2
    err = capsys.readouterr().err
    assert "expected level flight (--gamma-deg 0) with --model 6dof, got 2" in err and err.count("\n") == 1
