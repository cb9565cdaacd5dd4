"""Evaluation: metrics on synthetic signals with known answers, scenarios, the runner
(any Controller, a policy included), reports, and ``rlpilot eval`` end to end."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlpilot import evaluate
from rlpilot.autopilot.limits import ActionSpec
from rlpilot.autopilot.observation import ObservationSpec
from rlpilot.autopilot.policy_file import Policy, PolicyController
from rlpilot.evaluate import metrics, report, step_report
from rlpilot.models.pitch.scenarios import NOMINAL_GOALS_DEG, PERTURBATIONS, SEED_GOALS_DEG

DEG = math.pi / 180.0
RLPILOT = Path(sys.executable).with_name("rlpilot")


# -- metrics on signals with known answers ------------------------------------------------

def first_order(step_deg, tau, dt=0.001, T=6.0):
    t = np.arange(0, T + dt / 2, dt)
    return t, step_deg * DEG * (1 - np.exp(-t / tau))


def test_first_order_rise_and_settling_times():
    tau = 0.3
    t, th = first_order(10.0, tau)  # 10 deg: band = 2 % = 0.2 deg
    assert metrics.rise_time(t, th, 10 * DEG) == pytest.approx(tau * math.log(9), abs=1e-5)
    assert metrics.settling_time(t, th, 10 * DEG) == pytest.approx(tau * math.log(50), abs=1e-5)
    assert metrics.overshoot_pct(th, 10 * DEG) == 0.0


def test_small_steps_use_the_0p1_degree_band():
    tau = 0.2
    t, th = first_order(1.0, tau)  # 2 % of 1 deg < 0.1 deg: the band is 0.1 deg = 10 %
    assert metrics.settle_band_rad(1.0 * DEG) == pytest.approx(0.1 * DEG)
    assert metrics.settling_time(t, th, 1 * DEG) == pytest.approx(tau * math.log(10), abs=1e-5)


def test_second_order_overshoot_matches_closed_form():
    zeta, wn = 0.3, 4.0
    t = np.arange(0, 6.0, 0.0005)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    goal = -4.0 * DEG  # a negative step: overshoot is measured past the goal downwards
    th = goal * y
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert metrics.overshoot_pct(th, goal) == pytest.approx(expected, rel=1e-4)


def test_steady_state_error_is_mean_abs_error_over_last_second():
    t = np.arange(0, 6.0 + 1e-9, 0.02)
    th = np.where(t < 5.0, 0.0, 2.0 * DEG + 0.05 * DEG * np.sin(40 * t))
    assert metrics.steady_state_error_deg(t, np.full_like(t, 2.03 * DEG), 2.0 * DEG) == pytest.approx(0.03)
    sse = metrics.steady_state_error_deg(t, th, 2.0 * DEG)
    assert sse == pytest.approx(np.mean(np.abs(0.05 * np.sin(40 * t[t > 5.0 + 1e-9]))), rel=1e-9)


def test_never_settling_and_zero_step_are_reported_gracefully():
    t = np.arange(0, 6.0 + 1e-9, 0.02)
    osc = 1.0 * DEG * np.sin(3 * t)  # keeps oscillating around a 0 deg goal
    assert metrics.settling_time(t, osc, 0.0) is None
    m = metrics.step_metrics(t, osc, 0.0, np.zeros_like(t))
    assert m.step_deg == 0.0 and m.rise_time_s is None and m.overshoot_pct is None
    assert m.settling_time_s is None
    still = metrics.step_metrics(t, np.zeros_like(t), 0.0, np.zeros_like(t))
    assert still.settling_time_s == 0.0 and still.sse_deg == 0.0
    never = metrics.rise_time(t, 0.5 * DEG * (1 - np.exp(-t)), 1.0 * DEG)  # reaches 50 % only
    assert never is None


def test_elevator_total_variation():
    t = np.linspace(0, 6.0, 301)
    tri = np.interp(t, [0, 1, 2, 6], [0, 3, -1, -1]) * DEG  # travels 3 + 4 = 7 deg
    assert metrics.total_variation_deg_s(tri, 6.0) == pytest.approx(7.0 / 6.0)
    with pytest.raises(ValueError, match="expected a duration > 0"):
        metrics.total_variation_deg_s(tri, 0.0)


def test_caps_smoothness_of_known_signals():
    fs, n = 50.0, 300
    t = np.arange(n) / fs
    assert metrics.caps_smoothness(np.full(n, 3.0), fs) == pytest.approx(0.0, abs=1e-12)
    k = 30  # bin-aligned sine: f = k*fs/n = 5 Hz, amplitude 2
    f = k * fs / n
    sm = metrics.caps_smoothness(2.0 * np.sin(2 * np.pi * f * t), fs)
    bins = n // 2 + 1
    assert sm == pytest.approx(2.0 * 2.0 * f / (bins * fs), rel=1e-9)
    # same amplitude, higher frequency: less smooth
    assert metrics.caps_smoothness(2.0 * np.sin(2 * np.pi * 4 * f * t), fs) == pytest.approx(4 * sm, rel=1e-9)


def test_step_metrics_rejects_mismatched_arrays():
    with pytest.raises(ValueError, match="expected t, theta, elevator of one equal 1-D shape"):
        metrics.step_metrics(np.arange(10.0), np.zeros(9), 0.0, np.zeros(10))


# -- scenarios and the runner -------------------------------------------------------------

def test_scenarios_have_the_seed_goals_and_their_variations():
    nom = evaluate.get_scenario("nominal")
    level = [c.goal_deg for c in nom.cases if c.theta0_deg == 0.0]
    assert level == sorted(list(SEED_GOALS_DEG) + [5.0, 8.0, -10.0, -9.0, 9.0, 10.0])
    steps = {(c.theta0_deg, c.goal_deg) for c in nom.cases if c.theta0_deg != 0.0}
    assert {(-10.0, 10.0), (10.0, -10.0), (10.0, 0.0), (-10.0, 0.0), (9.0, 10.0)} <= steps
    assert all(abs(c.goal_deg) <= 10.0 and abs(c.theta0_deg) <= 10.0 for c in nom.cases)
    assert len(nom.cases) == 33
    assert nom.duration_s == 6.0
    per = evaluate.get_scenario("perturbed")
    assert len(per.cases) == len(PERTURBATIONS) * len(NOMINAL_GOALS_DEG)
    assert all(c.lag_s == 0.05 for c in per.cases)
    assert all(all(0.8 <= s <= 1.2 for s in c.aero_scale) for c in per.cases)
    gus = evaluate.get_scenario("gusty")
    assert len({c.seed for c in gus.cases}) == len(gus.cases)
    assert all(c.gust.sigma_m_s > 0 and c.noise.enabled for c in gus.cases)
    tur = evaluate.get_scenario("turbulent")  # the same cases and seeds, twice the gusts
    assert [(c.goal_deg, c.seed, c.noise) for c in tur.cases] == \
        [(c.goal_deg, c.seed, c.noise) for c in gus.cases]
    assert all(t.gust.sigma_m_s == 1.5 and g.gust.sigma_m_s == 0.77
               for t, g in zip(tur.cases, gus.cases))
    with pytest.raises(ValueError, match="expected a scenario in nominal, gusty, perturbed"):
        evaluate.get_scenario("windy")


def test_runner_traces_respect_the_limits_and_start_in_trim():
    res = evaluate.run_scenario("lqr", "nominal")
    assert len(res) == 33
    for r in res:
        tr = r.trace
        assert tr.t_s[0] == 0.0 and tr.t_s[-1] == pytest.approx(6.0)
        assert len(tr.command_rad) == len(tr.t_s) - 1
        assert tr.theta_rad[0] == pytest.approx(r.case.theta0_deg * DEG) and tr.q_rad_s[0] == 0.0
        if r.case.theta0_deg == 0.0:
            assert tr.elevator_rad[0] == pytest.approx(-0.05 / -1.28)  # trim at alpha = 0
        else:  # trimmed at the first goal: it stays there until the step
            assert tr.elevator_rad[0] != pytest.approx(-0.05 / -1.28)
        assert np.all(np.abs(tr.command_rad) <= 15 * DEG + 1e-15)
        assert np.all(np.abs(np.diff(np.r_[tr.elevator_rad[0], tr.command_rad])) <= 1.2 * DEG + 1e-12)
        assert np.all(np.abs(tr.elevator_rad) <= 15 * DEG + 1e-15)


def test_gusty_runs_are_reproducible_and_differ_from_nominal():
    a = evaluate.run_scenario("pid", "gusty")
    b = evaluate.run_scenario("pid", "gusty")
    for x, y in zip(a, b):
        assert np.array_equal(x.trace.theta_rad, y.trace.theta_rad)
    n = evaluate.run_scenario("pid", "nominal")
    assert not np.array_equal(a[3].trace.theta_rad, n[3].trace.theta_rad)
    # the same gust sequence, scaled: moderate turbulence moves the aircraft more
    t = evaluate.run_scenario("pid", "turbulent")
    dev = [np.std(r.trace.theta_rad[150:] - r.case.goal_rad) for r in (a[3], t[3])]
    assert dev[1] > 1.5 * dev[0]


def linear_policy() -> Policy:
    """A hand-made rate-mode actor (no torch): elevator rate from error and pitch rate."""
    spec = ObservationSpec()
    w = np.zeros((1, spec.size), dtype=np.float32)
    w[0, 0], w[0, 1] = -1.5, 1.0  # e > 0 -> elevator down-rate (nose up); q damps
    meta = {"algo": "hand", "preset": "test", "observation": spec.to_dict(),
            "action": {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02}}
    return Policy([(w, np.zeros(1, dtype=np.float32))], ["none"], "tanh", meta, "0" * 64)


def test_runner_flies_a_policy_controller():
    pol = linear_policy()
    assert ActionSpec("rate") == pol.action_spec
    res = evaluate.run_scenario(PolicyController(pol), "nominal")
    assert len(res) == 33 and res[0].controller == "policy:hand/test"
    for r in res:
        assert np.all(np.abs(r.trace.raw) <= 1.0)  # raw = the action
        assert np.all(np.abs(r.trace.command_rad) <= 15 * DEG + 1e-15)
    s = evaluate.summarise(res)
    assert s["cases"] == 33 and s["worst"]["max_elevator_rate_deg_s"] <= 60.0 + 1e-9


def test_runner_rejects_non_controllers():
    with pytest.raises(TypeError, match="expected a Controller"):
        evaluate.run_scenario(object(), "nominal")


def test_summarise_worst_case_and_per_goal():
    res = evaluate.run_scenario("pid_seed", "nominal", keep_traces=False)
    s = evaluate.summarise(res)
    assert s["cases"] == 33 and len(s["per_goal"]) == 33  # one row per (start, goal)
    assert [(r["from_deg"], r["goal_deg"]) for r in s["per_goal"]][:2] == [(0.0, -10.0), (0.0, -9.0)]
    assert (-10.0, 10.0) in {(r["from_deg"], r["goal_deg"]) for r in s["per_goal"]}
    settles = [r.metrics.settling_time_s for r in res]
    if any(v is None for v in settles):
        assert s["worst"]["settling_time_s"] == math.inf
        assert s["unsettled"] == sum(v is None for v in settles)
    assert s["worst"]["sse_deg"] == max(r.metrics.sse_deg for r in res)
    assert s["worst"]["overshoot_pct"] == max(r.metrics.overshoot_pct or 0 for r in res)
    only = evaluate.summarise([r for r in res if r.case.theta0_deg == 0.0], goals_deg=[5.0, -8.0, 8.0])
    assert only["cases"] == 3
    js = json.loads(json.dumps(evaluate.jsonable(s), allow_nan=False))
    assert js["worst"]["settling_time_s"] is None or math.isfinite(js["worst"]["settling_time_s"])
    with pytest.raises(ValueError, match="expected at least one step result"):
        evaluate.summarise([])


def test_report_tables_and_png(tmp_path):
    lqr = evaluate.run_scenario("lqr", "nominal")
    pid = evaluate.run_scenario("pid", "nominal")
    text = step_report.format_results(lqr)
    assert text.splitlines()[0].startswith("lqr - nominal (33 cases")
    assert "-10 -> 10" in text  # the steps between two goals have their own rows
    assert any(line.lstrip().startswith("worst") for line in text.splitlines())
    assert "     -" in text  # the 0 deg step has no rise time
    cmp = step_report.format_compare([evaluate.summarise(pid), evaluate.summarise(lqr)])
    assert "pid settle s" in cmp and "lqr SSE deg" in cmp
    png = step_report.plot_results(lqr, tmp_path / "lqr.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    both = step_report.plot_compare({"pid": pid, "lqr": lqr}, tmp_path / "cmp.png")
    assert both.stat().st_size > 10_000


def test_evaluate_imports_without_matplotlib():
    code = ("import sys, rlpilot.evaluate as e; e.summarise(e.run_scenario('lqr', keep_traces=False)); "
            "import rlpilot.evaluate.report; print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# -- rlpilot eval ---------------------------------------------------------------------------

def run_cli(*args, cwd=None):
    return subprocess.run([str(RLPILOT), "eval", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "MPLBACKEND": "Agg"}, timeout=120)


def test_cli_lqr_prints_table_and_writes_png(tmp_path):
    out = run_cli("--controller", "lqr", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "lqr - nominal (33 cases, 0 unsettled)" in out.stdout
    assert "worst" in out.stdout
    # across the whole envelope the LQR overshoots the large steps (14.5 % of -10 -> +10)
    assert "quality bar (nominal): not met: overshoot_pct 14.5 > 5" in out.stdout
    png = tmp_path / "lqr_nominal.png"
    assert f"wrote {png}" in out.stdout and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_compare_and_json(tmp_path):
    out = run_cli("--compare", "pid", "lqr", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "comparison - nominal" in out.stdout and "pid settle s" in out.stdout
    for name in ("pid_nominal.png", "lqr_nominal.png", "compare_nominal.png"):
        assert (tmp_path / name).is_file()
    js = run_cli("--controller", "pid_seed", "--scenario", "perturbed", "--json", "--no-plot")
    assert js.returncode == 0, js.stderr
    obj = json.loads(js.stdout.strip().splitlines()[-1])
    s = obj["scenarios"]["perturbed"]["pid_seed"]
    assert s["cases"] == 76 and len(s["steps"]) == 76 and obj["plots"] == []


def test_cli_flies_a_policy_file(tmp_path, capsys):
    from rlpilot.autopilot.policy_file import save_policy
    from rlpilot.cli import main

    pol = linear_policy()
    path = tmp_path / "hand.safetensors"
    save_policy(path, pol.weights, pol.activations, pol.output, pol.meta)
    assert main(["eval", "--controller", str(path), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "policy:hand/test - nominal" in out and (tmp_path / "hand_nominal.png").is_file()
    # a policy is held to the quality bar of issue 3: a line per scenario, and in the JSON
    assert "quality bar (nominal): " in out
    assert main(["eval", "-c", str(path), "--scenario", "perturbed", "--json", "--no-plot"]) == 0
    obj = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    bar = obj["bar"]["perturbed"]["hand"]
    steps = obj["scenarios"]["perturbed"]["hand"]["steps"]
    missing = sum(1 for st in steps if not (st["settling_time_s"] is not None
                                            and st["settling_time_s"] <= 1.5 and st["sse_deg"] <= 0.15))
    assert bar["cases"] == 76 and bar["failing"] == missing and bar["ok"] == (missing == 0)
    assert bar["text"].startswith("off-nominal bar")


@pytest.mark.parametrize("args, expected", [
    (["--controller", "mpc"], "expected a controller in pid, pid_seed, lqr or a policy file path, got 'mpc'"),
    (["--controller", "nowhere/best.safetensors"], "expected a policy file, got no file at 'nowhere/best.safetensors'"),
    (["--compare", "pid", "fuzzy"], "got 'fuzzy'"),
    (["--scenario", "windy"], "invalid choice: 'windy'"),
])
def test_cli_bad_input_is_one_line_exit_2(args, expected, capsys, tmp_path):
    from rlpilot.cli import main

    try:
        rc = main(["eval", *args, "--out", str(tmp_path)])
    except SystemExit as exc:  # argparse's own errors (also one line, exit 2)
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    assert expected in err and err.count("\n") == 1


def test_cli_bad_aircraft_file_and_garbage_policy(tmp_path, capsys):
    from rlpilot.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[aero]\ncm_zz = 1\n")
    assert main(["eval", "--aircraft", str(bad), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'cm_zz'; expected one of" in err and err.count("\n") == 1
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a policy")
    assert main(["eval", "--controller", str(junk), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "expected an rlpilot policy file" in err and err.count("\n") == 1


def test_cli_bad_input_via_subprocess(tmp_path):
    out = run_cli("--controller", "mpc", "--out", str(tmp_path))
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().count("\n") == 0 and "expected a controller in" in out.stderr


def test_cli_logs_the_flights_to_a_rerun_recording(tmp_path, capsys):
    from rlpilot import viz
    from rlpilot.cli import main

    rrd = tmp_path / "eval.rrd"
    assert main(["eval", "-c", "pid", "--no-plot", "--rerun-save", str(rrd)]) == 0
    capsys.readouterr()
    data = viz.read_recording(rrd)
    t, theta = data["eval/pid/theta_deg"]
    assert len(t) == 33 * 301  # every case's 301 samples, one case after the other
    assert t[-1] == pytest.approx(32 * 7.0 + 6.0) and theta[-1] == pytest.approx(-10.0, abs=0.01)
    assert len(data["events/eval"][0]) == 33 and "figures/step_response/pid" in data
