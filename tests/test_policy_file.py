"""Policy files: round trip, verification, and refusal of corrupt or mismatched files."""

from pathlib import Path

import numpy as np
import pytest
import torch

from rlpilot.autopilot.observation import ObservationSpec
from rlpilot.autopilot.policy_file import PolicyFileError, load_policy, save_policy

META = {"algo": "ddpg", "preset": "default", "observation": ObservationSpec().to_dict(),
        "action": {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02}}


def random_policy(path, in_dim=5, hidden=16, seed=0):
    rng = np.random.default_rng(seed)
    w = [(rng.normal(size=(hidden, in_dim)), rng.normal(size=hidden)),
         (rng.normal(size=(1, hidden)), rng.normal(size=1))]
    return save_policy(path, w, ["relu", "none"], "tanh", META), w


def test_round_trip_and_forward_pass(tmp_path):
    digest, w = random_policy(tmp_path / "p.pt")
    pol = load_policy(tmp_path / "p.pt")
    assert pol.sha256 == digest and pol.meta["algo"] == "ddpg"
    x = np.random.default_rng(1).normal(size=(8, 5)).astype(np.float32)
    ref = np.tanh(np.maximum(x @ w[0][0].T + w[0][1], 0) @ w[1][0].T + w[1][1])
    np.testing.assert_allclose(pol.act(x), ref, atol=1e-5)


def test_truncated_file_is_refused_with_one_line(tmp_path):
    random_policy(tmp_path / "p.pt")
    data = (tmp_path / "p.pt").read_bytes()
    (tmp_path / "t.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyFileError) as e:
        load_policy(tmp_path / "t.pt")
    assert "\n" not in str(e.value) and "expected an rlpilot policy file" in str(e.value)


def test_garbage_file_is_refused(tmp_path):
    (tmp_path / "g.pt").write_bytes(b"not a policy at all")
    with pytest.raises(PolicyFileError, match="expected an rlpilot policy file"):
        load_policy(tmp_path / "g.pt")


def test_tampered_weights_fail_the_hash(tmp_path):
    random_policy(tmp_path / "p.pt")
    blob = torch.load(tmp_path / "p.pt", weights_only=True)
    blob["tensors"]["0.weight"][0, 0] += 1.0
    torch.save(blob, tmp_path / "x.pt")
    with pytest.raises(PolicyFileError, match="content hash mismatch"):
        load_policy(tmp_path / "x.pt")


def test_file_with_code_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    torch.save({"format": "rlpilot-policy", "x": Evil()}, tmp_path / "evil.pt")
    with pytest.raises(PolicyFileError):
        load_policy(tmp_path / "evil.pt")
    assert not marker.exists()


def test_mismatched_layout_is_refused(tmp_path):
    random_policy(tmp_path / "p.pt", in_dim=3)  # 3 inputs but the meta says 'default' (5)
    with pytest.raises(PolicyFileError, match=r"layer 0: expected weight \(\?, 5\)"):
        load_policy(tmp_path / "p.pt")
    random_policy(tmp_path / "q.pt")
    with pytest.raises(PolicyFileError, match="observation mismatch"):
        load_policy(tmp_path / "q.pt", expect_obs=ObservationSpec("seed"))


def test_other_torch_file_is_refused(tmp_path):
    torch.save({"weights": torch.zeros(3)}, tmp_path / "o.pt")
    with pytest.raises(PolicyFileError, match="expected format 'rlpilot-policy'"):
        load_policy(tmp_path / "o.pt")


def test_missing_file(tmp_path):
    with pytest.raises(PolicyFileError, match="expected a policy file, got no file"):
        load_policy(tmp_path / "none.pt")
