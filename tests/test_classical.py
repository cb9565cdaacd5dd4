"""PID and LQR baselines: signs, feed-forward, anti-windup, design, and their figures on
the nominal and perturbed scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlpilot.autopilot import classical
from rlpilot.autopilot.classical import LQR, PID, integrate_now, lqr_gain, resolve_design
from rlpilot.autopilot.controllers import FlightComputer, Measurement
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.make import make_controller
from rlpilot.evaluate import run_scenario, summarise
from rlpilot.models.pitch.scenarios import NOMINAL_GOALS_DEG, nominal as nominal_scenario

#: The baselines' own bars are on the seed's goals (and +5°, +8°) from level flight; the
#: whole-envelope nominal scenario adds steps of up to 20° (test_lqr_across_the_envelope).
SEED_LEVEL = nominal_scenario(NOMINAL_GOALS_DEG, ())
from rlpilot.sim.aircraft import default_config
from rlpilot.sim.dynamics import PlantParams, trim_elevator

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def nominal():
    return {name: summarise(run_scenario(name, SEED_LEVEL, keep_traces=False))
            for name in ("pid_seed", "pid", "lqr")}


def test_make_controller_builds_the_presets():
    assert isinstance(make_controller("pid"), PID) and make_controller("pid").name == "pid"
    seed = make_controller("pid_seed")
    assert (seed.kp, seed.ki, seed.kd) == (0.9059, 0.2738, 0.4407) and seed.name == "pid_seed"
    assert isinstance(make_controller("lqr"), LQR)
    with pytest.raises(ValueError, match="expected a controller in"):
        make_controller("mpc")


@pytest.mark.parametrize("ctl", [PID.seed(), PID.tuned(), LQR.design()], ids=lambda c: c.name)
def test_signs_and_trim_feedforward(ctl):
    p = PlantParams.from_config()
    goal = 3.0 * DEG
    ctl.reset()
    # at the goal, at rest: exactly the trim elevator of the goal
    assert ctl.command(Measurement(goal, 0.0, goal), 0.0) == pytest.approx(trim_elevator(goal, p), abs=1e-12)
    ctl.reset()
    # below the goal (e > 0): nose up needed -> elevator below trim (trailing edge up)
    assert ctl.command(Measurement(0.0, 0.0, goal), 0.0) < trim_elevator(goal, p)
    ctl.reset()
    # pitching up at the goal: damping asks for nose-down elevator (above trim)
    assert ctl.command(Measurement(goal, 0.1, goal), 0.0) > trim_elevator(goal, p)


def test_pid_formula_matches_the_documented_law():
    d = resolve_design()
    pid = PID(0.9, 0.3, 0.4, d, anti_windup="none")
    goal, theta, q = 2.0 * DEG, 1.0 * DEG, 0.05
    e = goal - theta
    c1 = pid.command(Measurement(theta, q, goal), 0.0)
    assert c1 == pytest.approx(trim_elevator(goal, d.params) - 0.9 * e + 0.4 * q, abs=1e-15)
    c2 = pid.command(Measurement(theta, q, goal), 0.0)  # one frame of integral since
    assert c2 == pytest.approx(c1 - 0.3 * e * d.dt_s, abs=1e-15)


def test_integrate_now_gate():
    band = 1.0 * DEG
    assert integrate_now(0.5 * DEG, 0.0, band, 1.0)           # near the goal, at rest
    assert not integrate_now(2.0 * DEG, 0.0, band, 1.0)       # outside the band
    assert not integrate_now(0.5 * DEG, 5.0 * DEG, band, 1.0)  # closing at 5 deg/s: 0.1 s to go
    assert integrate_now(0.5 * DEG, -5.0 * DEG, band, 1.0)     # moving away: integrate
    assert integrate_now(0.5 * DEG, 5.0 * DEG, band, 0.0)      # no closing condition


@pytest.mark.parametrize("anti_windup", ["clamp", "back_calculation"])
def test_pid_integrator_does_not_wind_up_against_the_limits(anti_windup):
    """Hold a large error that drives the command into its limit: without anti-windup the
    integral grows without bound; with it, it stops (clamp) or settles (back-calculation)
    near the value that just saturates the command."""
    lim = ElevatorLimits()

    def run(aw):
        pid = PID(0.9, 0.5, 0.4, resolve_design(limits=lim), anti_windup=aw)
        fc = FlightComputer(pid, lim, -lim.limit_rad)
        history = []
        for _ in range(500):  # 10 s, 8 deg below the goal: the command saturates nose up
            fc.step(Measurement(0.0, 0.0, 8.0 * DEG))
            history.append(pid.integral)
        return np.array(history), pid

    none, _ = run("none")
    got, pid = run(anti_windup)
    assert none[-1] == pytest.approx(8.0 * DEG * 10.0, rel=1e-6)
    assert abs(got[-1] - got[250]) < 1e-2 * abs(got[-1])  # stopped growing after 5 s
    # the integral needed to reach the limit from the proportional command
    p = PlantParams.from_config()
    needed = (trim_elevator(8.0 * DEG, p) - 0.9 * 8.0 * DEG + lim.limit_rad) / 0.5
    if anti_windup == "clamp":  # stops within one frame of saturating
        assert needed <= got[-1] <= needed + 8.0 * DEG * pid.design.dt_s + 1e-12
    else:  # equilibrium e + (u - u_lim)/(Ki*Tt) = 0: e*Tt beyond saturation
        assert got[-1] == pytest.approx(needed + 8.0 * DEG * pid.tracking_time_s, rel=1e-3)
    assert got[-1] < 0.3 * none[-1]


def test_lqr_gain_stabilises_the_discrete_loop_and_has_the_expected_signs():
    lqr = LQR.design()
    assert np.all(np.abs(lqr.closed_loop_poles()) < 1.0)
    # de = trim - K x: theta above goal -> more nose-down elevator (K_theta < 0 since cm_de < 0
    # makes the elevator-to-pitch gain negative); same for q and the integral
    assert lqr.k_theta < 0 and lqr.k_q < 0 and lqr.k_int < 0
    # the continuous-time design stabilises the continuous loop, with the same signs
    from rlpilot.sim.dynamics import linearised

    a, b, _ = linearised(PlantParams.from_config())
    kc = lqr_gain(PlantParams.from_config(), 0.02, discrete=False)
    aa = np.zeros((3, 3))
    aa[:2, :2], aa[2, 0] = a, 1.0
    ba = np.vstack([b, [[0.0]]])
    assert np.all(np.linalg.eigvals(aa - ba @ kc[None, :]).real < 0) and np.all(kc < 0)


def test_lqr_design_for_the_seed_exact_model_is_stable():
    cfg = default_config().replace(pitch_damping=False)
    lqr = LQR.design(cfg=cfg)
    assert np.all(np.abs(lqr.closed_loop_poles()) < 1.0)
    s = summarise(run_scenario(lqr, SEED_LEVEL, cfg, keep_traces=False))
    assert s["unsettled"] == 0 and s["worst"]["settling_time_s"] < 1.5


def test_lqr_integrator_stays_off_far_from_the_goal():
    lqr = LQR.design()
    for _ in range(50):
        lqr.command(Measurement(0.0, 0.0, 5.0 * DEG), 0.0)
    assert lqr.integral == 0.0
    for _ in range(50):  # at rest 0.5 deg from the goal: integrates
        lqr.command(Measurement(4.5 * DEG, 0.0, 5.0 * DEG), 0.0)
    assert lqr.integral < 0.0


@pytest.mark.parametrize("bad", [dict(kp=-1.0), dict(ki=math.nan), dict(anti_windup="magic"),
                                 dict(integral_band_deg=0.0), dict(closing_time_s=-1.0)])
def test_pid_rejects_bad_parameters(bad):
    args = dict(kp=1.0, ki=1.0, kd=0.3)
    args.update(bad)
    kp, ki, kd = args.pop("kp"), args.pop("ki"), args.pop("kd")
    with pytest.raises(ValueError, match="expected"):
        PID(kp, ki, kd, **args)


def test_lqr_rejects_bad_weights_and_gains():
    with pytest.raises(ValueError, match="expected 3 weights"):
        LQR.design(q_weights=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="expected 3 finite LQR gains"):
        LQR([1.0, 2.0])


def test_lqr_meets_its_bar_on_nominal(nominal):
    w = nominal["lqr"]["worst"]
    assert nominal["lqr"]["unsettled"] == 0
    assert w["settling_time_s"] < 0.8
    assert w["overshoot_pct"] < 2.0
    assert w["sse_deg"] < 0.02
    assert w["max_elevator_deg"] <= 15.0 and w["max_elevator_rate_deg_s"] <= 60.0 + 1e-9


def test_lqr_across_the_envelope_overshoots_the_largest_steps():
    """What docs/evaluation.md reports: the LQR settles every step of the whole-envelope
    nominal scenario within 1.2 s, but saturating the servo on the 20° steps (−10° ↔ +10°)
    it overshoots by 14.5 % (the policy bar asks for 5 %)."""
    s = summarise(run_scenario("lqr", "nominal", keep_traces=False))
    assert s["unsettled"] == 0 and s["worst"]["settling_time_s"] < 1.2
    assert s["worst_case"]["overshoot_pct"] in ("-10 -> 10 deg", "10 -> -10 deg")
    assert 14.0 < s["worst"]["overshoot_pct"] < 15.0
    small = [r for r in s["per_goal"] if abs(r["goal_deg"] - r["from_deg"]) <= 10.0]
    assert max(r["overshoot_pct"] or 0.0 for r in small) < 2.0


def test_tuned_pid_meets_its_bar_and_beats_the_seed_gains(nominal):
    w, ws = nominal["pid"]["worst"], nominal["pid_seed"]["worst"]
    assert nominal["pid"]["unsettled"] == 0
    assert w["settling_time_s"] < 1.0 and w["overshoot_pct"] < 2.0 and w["sse_deg"] < 0.02
    # the thesis' gains integrate through the transient: slower, more error
    assert ws["sse_deg"] > w["sse_deg"] and ws["settling_time_s"] > w["settling_time_s"]
    assert ws["overshoot_pct"] < 10.0  # but well behaved


@pytest.mark.parametrize("name", ["pid", "lqr"])
def test_baselines_stay_stable_and_settle_on_perturbed_plants(name):
    s = summarise(run_scenario(name, "perturbed", keep_traces=False))
    assert s["unsettled"] == 0
    assert s["worst"]["settling_time_s"] < 4.0
    assert s["worst"]["sse_deg"] < 0.05
    assert s["worst"]["elevator_tv_deg_s"] < 15.0  # no limit cycle


def test_presets_are_the_documented_constants():
    pid = PID.tuned()
    assert (pid.kp, pid.ki, pid.kd) == classical.TUNED_GAINS
    assert pid.integral_band_rad == pytest.approx(classical.TUNED_BAND_DEG * DEG)
    lqr = LQR.design()
    assert lqr.weights == (classical.LQR_Q, classical.LQR_R)


# -- ZOH and the discrete LQR against scipy's own ----------------------------------------------

@pytest.mark.parametrize("damping", [True, False])
def test_zoh_is_scipy_cont2discrete_and_the_lqr_gain_solves_the_riccati_equation(damping):
    from scipy.linalg import solve_discrete_are
    from scipy.signal import cont2discrete

    from rlpilot.sim.dynamics import linearised

    p = PlantParams.from_config(default_config().replace(pitch_damping=damping))
    a, b, _ = linearised(p)
    ad, bd = classical.discretise(a, b, 0.02)
    ref_a, ref_b, *_ = cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), 0.02, method="zoh")
    assert np.allclose(ad, ref_a, rtol=0, atol=1e-12) and np.allclose(bd, ref_b, rtol=0, atol=1e-12)
    # the gain is the textbook one of the augmented discrete model (dlqr), to 1e-9
    aa, ba = classical.with_integrator(ref_a, ref_b, 0.02)
    q, r = np.diag(classical.LQR_Q), np.array([[classical.LQR_R]])
    pm = solve_discrete_are(aa, ba, q, r)
    k_ref = np.linalg.inv(r + ba.T @ pm @ ba) @ (ba.T @ pm @ aa)
    assert np.allclose(lqr_gain(p, 0.02), k_ref.ravel(), rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(LQR.design(params=p, dt_s=0.02).closed_loop_poles()) < 1.0)
