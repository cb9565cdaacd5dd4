"""tools/relayout_policy.py: a long_default longitudinal actor with the long_rel layout (the
ablation docs/training.md reports), its weights unchanged; other widths and pitch files
refused with one line."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy, shipped_policy

ROOT = Path(__file__).resolve().parent.parent
TOOL = ROOT / "tools" / "relayout_policy.py"
#: a long_default file (shipped until the preset became long_est)
SRC = ROOT / "docs" / "seeds" / "ddpg_longitudinal_v5_s2_395k.safetensors"


def run(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True)


def test_the_copy_feeds_the_same_weights_another_layout(tmp_path):
    src = SRC
    r = run(src, "--layout", "long_rel", "--out", tmp_path / "rel.safetensors")
    assert r.returncode == 0 and "wrote" in r.stdout, r.stderr
    a, b = load_long_policy(src), load_long_policy(tmp_path / "rel.safetensors")
    assert b.meta["observation"]["layout"] == "long_rel" and "bar" not in b.meta
    assert b.meta["relayout"] == {"from_sha256": a.sha256, "from_layout": "long_default"}
    for (wa, ba), (wb, bb) in zip(a.weights, b.weights):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)
    assert LongPolicyController(b).observer.moment is not None


def test_long_est_takes_the_estimators_time_constants(tmp_path):
    r = run(SRC, "--layout", "long_est", "--dist-tau-s", "0.08",
            "--out", tmp_path / "est.safetensors")
    assert r.returncode == 0, r.stderr
    ctl = LongPolicyController(load_long_policy(tmp_path / "est.safetensors"))
    spec = ctl.observer.spec
    assert spec.layout == "long_est" and spec.dist_tau_s == 0.08 and spec.thrust_tau_s == 0.5
    assert ctl.observer.thrust is not None and ctl.observer.moment is not None
    r = run(tmp_path / "est.safetensors", "--layout", "long_rel", "--out", tmp_path / "rel.safetensors")  # back: 0.08 kept
    rel = load_long_policy(tmp_path / "rel.safetensors").meta["observation"]
    assert r.returncode == 0 and rel["dist_tau_s"] == 0.08 and "thrust_tau_s" not in rel


def test_another_width_or_a_pitch_file_is_refused_with_one_line(tmp_path):
    r = run(SRC, "--layout", "long_raw", "--out", tmp_path / "raw.safetensors")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "expected a layout of 9 values like long_default, got long_raw (7)" in r.stderr
    r = run(shipped_policy("ddpg.safetensors"), "--layout", "long_rel", "--out", tmp_path / "p.safetensors")
    assert r.returncode == 2 and "expected a longitudinal policy, got a pitch policy" in r.stderr
    assert not (tmp_path / "raw.safetensors").exists() and not (tmp_path / "p.safetensors").exists()
