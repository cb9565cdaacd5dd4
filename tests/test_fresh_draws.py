"""tools/fresh_draws.py: the off-nominal bar on plants and gusts the scenarios never drew,
deterministic per seed; bad arguments are one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOOL = ROOT / "tools" / "fresh_draws.py"


def run(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True)


def test_fresh_plants_and_gusts_are_flown_and_counted_deterministically():
    sys.path.insert(0, str(ROOT / "tools"))
    from fresh_draws import fresh_scenarios

    a, b = fresh_scenarios(3, 2, 1), fresh_scenarios(3, 2, 1)
    assert a == b and len(a[0].cases) == 10 and len(a[1].cases) == 5
    assert {c.mass_scale for c in a[0].cases} != {1.0} and all(c.lag_s == 0.05 for c in a[0].cases)
    assert fresh_scenarios(4, 2, 1)[0].cases[0].mass_scale != a[0].cases[0].mass_scale
    assert all(c.gust.sigma_m_s > 0 and c.seed == 3000 for c in a[1].cases)
    r = run("lqr", "--seed", "3", "--plants", "1", "--gusts", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])["results"]["lqr"]
    assert out["perturbed-fresh"]["cases"] == 5 and out["gusty-fresh"]["cases"] == 5
    assert 0 <= out["perturbed-fresh"]["within"] <= 5 and "perturbed within" in r.stdout


def test_bad_arguments_are_one_line_errors(tmp_path):
    r = run("nosuch.safetensors")
    assert r.returncode == 2 and "expected pid, lqr or a policy file, got 'nosuch.safetensors'" in r.stderr
    r = run("lqr", "--plants", "0")
    assert r.returncode == 2 and "expected --plants and --gusts >= 1, got 0 and 4" in r.stderr
    from rlpilot.autopilot.policy_file import shipped_policy

    r = run(shipped_policy("ddpg.safetensors"), "--plants", "1", "--gusts", "1")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "expected a longitudinal policy" in r.stderr
