"""Policy files (safetensors): round trip, torch-free loading, the content hash, the meta's
checks, longitudinal files, and the one-time conversion of an old ``.pt``. Hostile and
oversize files: tests/test_policy_file_bounds.py."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.observation import ObservationSpec
from rlpilot.autopilot.policy_file import (PolicyFileError, content_hash, load_policy, save_policy,
                                           shipped_long_policy, shipped_policies, shipped_policy,
                                           write_policy_file)

ROOT = Path(__file__).resolve().parent.parent
META = {"algo": "ddpg", "preset": "default", "observation": ObservationSpec().to_dict(),
        "action": {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02}}


def random_policy(path, in_dim=5, hidden=16, seed=0, meta=META):
    rng = np.random.default_rng(seed)
    w = [(rng.normal(size=(hidden, in_dim)), rng.normal(size=hidden)),
         (rng.normal(size=(1, hidden)), rng.normal(size=1))]
    return save_policy(path, w, ["relu", "none"], "tanh", meta), w


def write_blob(path, meta_text, tensors):
    """A policy file with a meta text of our choosing and a valid content hash."""
    write_policy_file(path, meta_text, tensors)


def refused(path, **kw):
    with pytest.raises(PolicyFileError) as e:
        load_policy(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


def same_bits(a, b):
    return a.dtype == b.dtype == np.float32 and a.shape == b.shape and \
        np.array_equal(a.view(np.uint32), b.view(np.uint32))


def forward(weights, acts, x):
    """Policy.act's forward pass, on any (w, b) arrays."""
    x = np.asarray(x, dtype=np.float32)
    for (w, b), a in zip(weights, acts):
        x = x @ w.T + b
        x = np.maximum(x, 0.0) if a == "relu" else np.tanh(x) if a == "tanh" else x
    return np.tanh(x)


# --- round trip, the container, torch-free loading ------------------------------------------

def test_round_trip_and_forward_pass(tmp_path):
    digest, w = random_policy(tmp_path / "p.safetensors")
    pol = load_policy(tmp_path / "p.safetensors")
    assert pol.sha256 == digest and pol.meta["algo"] == "ddpg"
    x = np.random.default_rng(1).normal(size=(8, 5)).astype(np.float32)
    ref = np.tanh(np.maximum(x @ w[0][0].T + w[0][1], 0) @ w[1][0].T + w[1][1])
    np.testing.assert_allclose(pol.act(x), ref, atol=1e-5)


def test_a_policy_file_is_a_plain_safetensors_file(tmp_path):
    """Any safetensors reader opens it: the tensors, and the meta and hash in __metadata__."""
    from safetensors import safe_open
    from safetensors.numpy import load_file

    digest, w = random_policy(tmp_path / "p.safetensors", hidden=7)
    arrays = load_file(tmp_path / "p.safetensors")
    assert sorted(arrays) == ["0.bias", "0.weight", "1.bias", "1.weight"]
    assert same_bits(arrays["0.weight"], w[0][0].astype(np.float32))
    with safe_open(tmp_path / "p.safetensors", framework="numpy") as f:
        md = f.metadata()
    assert md["format"] == "rlpilot-policy" and md["version"] == "1" and md["sha256"] == digest
    assert json.loads(md["meta"])["layers"] == ["relu", "none"]
    assert content_hash(md["meta"], arrays) == digest


def test_the_name_must_end_in_safetensors(tmp_path):
    with pytest.raises(ValueError, match=r"expected a policy file name ending in .safetensors, got .*p.pt'"):
        random_policy(tmp_path / "p.pt")
    assert not (tmp_path / "p.pt").exists()


def test_loading_the_shipped_policy_does_not_import_torch():
    code = ("import sys\nfrom rlpilot.autopilot.policy_file import load_policy, shipped_policy\n"
            "load_policy(shipped_policy())\nprint(sorted(m for m in sys.modules if m == 'torch' "
            "or m.startswith('torch.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout
    assert out.strip() == "[]"


def test_shipped_policies_are_package_data():
    assert shipped_policies() == ["ddpg.safetensors", "ddpg_longitudinal.safetensors", "ddpg_seed.safetensors"]
    p = shipped_policy()
    assert p.name == "ddpg.safetensors" and p.is_file() and p.parent.parts[-3:] == ("rlpilot", "data", "policies")
    # the repository's policies/ paths (what users type) are the same files
    assert (ROOT / "policies" / "ddpg.safetensors").resolve() == p.resolve()
    long_policy = shipped_long_policy()
    assert long_policy is not None and long_policy.name == "ddpg_longitudinal.safetensors" and long_policy.is_file()
    assert (ROOT / "policies" / "ddpg_longitudinal.safetensors").resolve() == long_policy.resolve()
    with pytest.raises(PolicyFileError, match=r"expected a shipped policy in ddpg.safetensors, "
                                              r"ddpg_longitudinal.safetensors, ddpg_seed.safetensors, got 'ddpg.pt'"):
        shipped_policy("ddpg.pt")


#: The content hashes the shipped .pt files carried (git history keeps them): a converted file
#: carries its .pt's hash, so the same hash is the same meta and the same weights, bit for bit.
PT_HASHES = {"ddpg.safetensors": "5e586a18e185", "ddpg_seed.safetensors": "df2db7b29bf8",
             "ddpg_longitudinal.safetensors": "66a5da778455"}


@pytest.mark.parametrize("name", sorted(PT_HASHES))
def test_the_shipped_files_carry_the_hashes_of_the_pt_files_they_were_converted_from(name):
    assert load_policy(shipped_policy(name)).sha256.startswith(PT_HASHES[name])


def test_the_seed_files_beside_the_docs_load_and_no_pt_is_left():
    seeds = sorted((ROOT / "docs" / "seeds").glob("*.safetensors"))
    assert len(seeds) == 13
    for p in seeds:
        assert load_policy(p, expect_model="longitudinal").meta["model"] == "longitudinal"
    left = [str(p) for d in ("docs/seeds", "policies", "rlpilot/data/policies") for p in (ROOT / d).glob("*.pt")]
    assert left == []


# --- the one-time conversion of an old .pt --------------------------------------------------

def write_old_pt(path, meta_text, arrays, digest=None):
    """A policy file as the old save_policy wrote it: torch.save of the old dict layout."""
    import torch

    torch.save({"format": "rlpilot-policy", "version": 1, "meta": meta_text,
                "tensors": {k: torch.from_numpy(np.asarray(v, dtype=np.float32).copy()) for k, v in arrays.items()},
                "sha256": digest or content_hash(meta_text, arrays)}, path)


def old_policy(path, hidden=(64, 48), in_dim=5, seed=3):
    rng = np.random.default_rng(seed)
    dims = [in_dim, *hidden, 1]
    arrays = {}
    for i in range(len(dims) - 1):
        arrays[f"{i}.weight"] = rng.normal(0, 0.4, (dims[i + 1], dims[i])).astype(np.float32)
        arrays[f"{i}.bias"] = rng.normal(0, 0.1, dims[i + 1]).astype(np.float32)
    meta_text = json.dumps(dict(META, layers=["relu"] * len(hidden) + ["none"], output="tanh"), sort_keys=True)
    write_old_pt(path, meta_text, arrays)
    return arrays


def rlpilot(*argv, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "rlpilot", *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_a_converted_pt_flies_like_the_torch_loaded_pt(tmp_path):
    import torch

    old_policy(tmp_path / "old.pt")
    r = rlpilot("convert-policy", tmp_path / "old.pt")
    assert r.returncode == 0, r.stderr
    ref = torch.load(tmp_path / "old.pt", weights_only=True)
    assert f"wrote {tmp_path / 'old.safetensors'}: sha256 {ref['sha256'][:12]}, the same as" in r.stdout
    pol = load_policy(tmp_path / "old.safetensors")
    assert pol.sha256 == ref["sha256"] and pol.meta == json.loads(ref["meta"])
    t = ref["tensors"]
    for i, (w, b) in enumerate(pol.weights):
        assert same_bits(w, t[f"{i}.weight"].numpy()) and same_bits(b, t[f"{i}.bias"].numpy())
    obs = np.random.default_rng(5).uniform(-3, 3, (4096, 5)).astype(np.float32)
    torch_weights = [(t[f"{i}.weight"].numpy(), t[f"{i}.bias"].numpy()) for i in range(3)]
    assert np.array_equal(pol.act(obs), forward(torch_weights, pol.activations, obs))
    with torch.no_grad():  # and torch's own forward pass of the .pt's tensors
        x = torch.from_numpy(obs)
        for i in range(3):
            x = x @ t[f"{i}.weight"].T + t[f"{i}.bias"]
            x = torch.relu(x) if i < 2 else torch.tanh(x)
    np.testing.assert_allclose(pol.act(obs), x.numpy(), rtol=0, atol=2e-6)


def test_convert_with_out_and_refusals_in_one_line(tmp_path):
    old_policy(tmp_path / "old.pt")
    assert rlpilot("convert-policy", tmp_path / "old.pt", "--out", tmp_path / "new.safetensors").returncode == 0
    cases = [
        (["--out", tmp_path / "new.safetensors"], "new.safetensors: exists; not overwritten (pass --force)"),
        (["--out", tmp_path / "new.pt"], "expected --out to name a .safetensors policy file"),
    ]
    for argv, expected in cases:
        r = rlpilot("convert-policy", tmp_path / "old.pt", *argv)
        assert r.returncode == 2 and expected in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert rlpilot("convert-policy", tmp_path / "old.pt", "--out", tmp_path / "new.safetensors",
                   "--force").returncode == 0


def test_convert_refuses_a_pt_whose_hash_does_not_match(tmp_path):
    arrays = old_policy(tmp_path / "old.pt")
    write_old_pt(tmp_path / "bad.pt", json.dumps(dict(META, layers=["relu", "relu", "none"], output="tanh")),
                 arrays, digest="0" * 64)
    r = rlpilot("convert-policy", tmp_path / "bad.pt")
    assert r.returncode == 2 and "content hash mismatch: file says 000000000000" in r.stderr
    assert not (tmp_path / "bad.safetensors").exists()


def test_convert_reads_with_weights_only_and_never_runs_code(tmp_path):
    import torch

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    torch.save({"format": "rlpilot-policy", "version": 1, "x": Evil()}, tmp_path / "evil.pt")
    r = rlpilot("convert-policy", tmp_path / "evil.pt")
    assert r.returncode == 2 and "expected an old policy file torch.load(weights_only=True) reads, got " \
        "UnpicklingError" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not marker.exists() and not (tmp_path / "evil.safetensors").exists()


# --- weights and meta: finite, typed, in range ---------------------------------------------

def test_nan_weights_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(4, 5)), rng.normal(size=4)), (rng.normal(size=(1, 4)), np.array([math.nan]))]
    save_policy(tmp_path / "nan.safetensors", w, ["relu", "none"], "tanh", META)
    assert "tensor '1.bias': expected finite weights, got 1 NaN or infinite value(s) of 1" \
        in refused(tmp_path / "nan.safetensors")


def with_meta(**changes):
    meta = json.loads(json.dumps(META))
    for dotted, value in changes.items():
        d = meta
        *path, last = dotted.split("__")
        for k in path:
            d = d[k]
        d[last] = value
    return meta


@pytest.mark.parametrize("changes, expected", [
    ({"action__limit_deg": "15"}, "meta action.limit_deg: expected a number, got '15'"),
    ({"action__limit_deg": -15.0}, "meta action.limit_deg: expected a number in (0, 45], got -15.0"),
    ({"action__limit_deg": 1e6}, "meta action.limit_deg: expected a number in (0, 45], got 1000000.0"),
    ({"action__rate_limit_deg_s": None}, "meta action.rate_limit_deg_s: expected a number, got None"),
    ({"action__rate_limit_deg_s": True}, "meta action.rate_limit_deg_s: expected a number, got True"),
    ({"action__dt_s": 0.0}, "meta action.dt_s: expected a number in [0.001, 0.1], got 0.0"),
    ({"action__mode": "warp"}, "meta action.mode: expected one of deflection, rate, got str 'warp'"),
    ({"action__extra": 1}, "meta action: expected the keys dt_s, limit_deg, mode, rate_limit_deg_s"),
    ({"action": [1, 2]}, "meta action: expected an object, got list"),
    ({"observation__err_scale_deg": "2"}, "meta observation.err_scale_deg: expected a number, got '2'"),
    ({"observation__q_scale_deg_s": 0.0}, "meta observation.q_scale_deg_s: expected a number in (0, 1000], got 0.0"),
    ({"observation__clip": -1.0}, "meta observation.clip: expected a number in (0, 1000], got -1.0"),
    ({"observation__layout": 5}, "meta observation.layout: expected one of"),
    ({"observation__warp": 1.0}, "meta observation: unknown key 'warp'"),
    ({"observation__model": [1.0, 2.0]}, "meta observation.model: expected 5 numbers"),
    ({"observation__model": [0.0, 0.05, -0.5, -0.07, -1.28]}, "meta observation.model: expected k > 0"),
    ({"task": {"goal_range_deg": [8.0, -8.0]}}, "meta task.goal_range_deg: expected low < high, got [8.0, -8.0]"),
    ({"task": {"goal_range_deg": [-8.0, "8"]}}, "meta task.goal_range_deg[1]: expected a number, got '8'"),
    ({"task": {"envelope_deg": 1000.0}}, "meta task.envelope_deg: expected a number in (0, 90], got 1000.0"),
    ({"algo": 7}, "meta algo: expected a string (at most 200 characters), got int 7"),
    ({"timesteps": -1}, "meta timesteps: expected an integer >= 0, got -1"),
    ({"eval": {"sse_deg": "small"}}, "meta eval.sse_deg: expected a number, got 'small'"),
])
def test_bad_meta_values_are_one_line_errors(tmp_path, changes, expected):
    random_policy(tmp_path / "m.safetensors", meta=with_meta(**changes))
    assert expected in refused(tmp_path / "m.safetensors")


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_in_the_meta_are_refused(tmp_path, literal):
    text = json.dumps(dict(META, layers=["relu", "none"], output="tanh")).replace('"dt_s": 0.02', f'"dt_s": {literal}')
    rng = np.random.default_rng(0)
    write_blob(tmp_path / "inf.safetensors", text, {"0.weight": rng.normal(size=(4, 5)), "0.bias": np.zeros(4),
                                           "1.weight": rng.normal(size=(1, 4)), "1.bias": np.zeros(1)})
    assert "meta: expected finite numbers, got" in refused(tmp_path / "inf.safetensors")


def test_mismatched_layout_is_refused(tmp_path):
    random_policy(tmp_path / "p.safetensors", in_dim=3)  # 3 inputs but the meta says 'default' (5)
    assert "layer 0: expected weight (1..4096, 5)" in refused(tmp_path / "p.safetensors")
    random_policy(tmp_path / "q.safetensors")
    assert "observation mismatch" in refused(tmp_path / "q.safetensors", expect_obs=ObservationSpec("seed"))


def test_mismatched_limits_are_refused_showing_both_sides(tmp_path):
    random_policy(tmp_path / "p.safetensors")
    assert load_policy(tmp_path / "p.safetensors", expect_limits=ElevatorLimits.from_degrees(15.0, 60.0, 0.02))
    msg = refused(tmp_path / "p.safetensors", expect_limits=ElevatorLimits.from_degrees(5.0, 60.0, 0.02))
    assert "elevator limits mismatch: autopilot has ±5°, 60°/s, dt 0.02 s; policy has ±15°, 60°/s, dt 0.02 s" in msg


def test_goal_range_of_the_shipped_policy():
    """ddpg.safetensors was trained on the whole pitch envelope the autopilot accepts (±10°)."""
    assert load_policy(shipped_policy()).goal_range_deg == (-10.0, 10.0)


# -- longitudinal policy files: the model, the long layout and the throttle block -------------

LONG_META = {"model": "longitudinal", "algo": "ddpg", "preset": "default",
             "observation": {"layout": "long_default", "err_scale_deg": 2.0, "q_scale_deg_s": 20.0,
                             "goal_scale_deg": 10.0, "cmd_scale_deg": 15.0, "int_max_deg_s": 3.0,
                             "int_band_deg": 1.0, "v_err_scale_m_s": 2.0, "v_int_max_m_s_s": 5.0,
                             "v_int_band_m_s": 2.0, "throttle_scale": 0.5, "v_goal_mid_m_s": 51.0,
                             "v_goal_scale_m_s": 9.0, "clip": 5.0},
             "action": {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02},
             "throttle": {"low": 0.0, "high": 1.0, "rate_limit_per_s": 0.5, "dt_s": 0.02}}


def long_policy(path, meta=LONG_META, out_dim=2, in_dim=9, seed=0):
    rng = np.random.default_rng(seed)
    w = [(rng.normal(size=(16, in_dim)), rng.normal(size=16)), (rng.normal(size=(out_dim, 16)), rng.normal(size=out_dim))]
    return save_policy(path, w, ["relu", "none"], "tanh", meta), w


def long_meta(**changes):
    meta = json.loads(json.dumps(LONG_META))
    for dotted, value in changes.items():
        d = meta
        *path, last = dotted.split("__")
        for k in path:
            d = d[k]
        if value is ...:
            del d[last]
        else:
            d[last] = value
    return meta


def test_long_policy_round_trip_two_outputs_and_the_layout(tmp_path):
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy, long_limits
    from rlpilot.autopilot.observation import LongObservationSpec

    digest, w = long_policy(tmp_path / "l.safetensors")
    pol = load_long_policy(tmp_path / "l.safetensors")
    assert pol.sha256 == digest and pol.meta["model"] == "longitudinal"
    obs = np.random.default_rng(1).uniform(-1, 1, (8, 9)).astype(np.float32)
    ref = np.tanh(np.maximum(obs @ w[0][0].T.astype(np.float32) + w[0][1].astype(np.float32), 0)
                  @ w[1][0].T.astype(np.float32) + w[1][1].astype(np.float32))
    assert pol.act(obs).shape == (8, 2)
    np.testing.assert_allclose(pol.act(obs), ref, rtol=1e-5, atol=1e-6)
    el, th = long_limits(pol)
    assert (math.degrees(el.limit_rad), th.rate_limit_per_s, th.dt_s) == pytest.approx((15.0, 0.5, 0.02))
    assert LongPolicyController(pol).observer.spec == LongObservationSpec()
    # loading does not care which way it is asked: with expect_model="longitudinal" too
    assert load_policy(tmp_path / "l.safetensors", expect_model="longitudinal").sha256 == digest


def test_a_policy_of_the_other_model_is_refused_with_one_line(tmp_path):
    long_policy(tmp_path / "l.safetensors")
    msg = refused(tmp_path / "l.safetensors", expect_model="pitch")
    assert msg.endswith("expected a pitch policy, got a longitudinal policy")
    random_policy(tmp_path / "p.safetensors")  # no "model": a pitch policy
    assert refused(tmp_path / "p.safetensors", expect_model="longitudinal").endswith(
        "expected a longitudinal policy, got a pitch policy")
    assert load_policy(tmp_path / "p.safetensors", expect_model="pitch").meta["algo"] == "ddpg"


@pytest.mark.parametrize("changes, expected", [
    ({"model": "sideways"}, "meta model: expected one of pitch, longitudinal, 6dof, got str 'sideways'"),
    ({"model": 2}, "meta model: expected one of pitch, longitudinal, 6dof, got int 2"),
    ({"throttle": ...}, "meta throttle: expected an object, got nothing"),
    ({"throttle__low": ...}, "meta throttle: expected the keys dt_s, high, low, rate_limit_per_s"),
    ({"throttle__extra": 1.0}, "meta throttle: expected the keys dt_s, high, low, rate_limit_per_s"),
    ({"throttle__low": "0"}, "meta throttle.low: expected a number, got '0'"),
    ({"throttle__high": 1.5}, "meta throttle.high: expected a number in [0, 1], got 1.5"),
    ({"throttle__low": 0.8, "throttle__high": 0.2}, "meta throttle: expected low < high, got 0.8 and 0.2"),
    ({"throttle__rate_limit_per_s": 0.0}, "meta throttle.rate_limit_per_s: expected a positive number, got 0.0"),
    ({"throttle__rate_limit_per_s": True}, "meta throttle.rate_limit_per_s: expected a number, got True"),
    ({"throttle__dt_s": 5.0}, "meta throttle.dt_s: expected a number in [0.001, 0.1], got 5.0"),
    ({"throttle__dt_s": 0.01}, "meta throttle.dt_s: expected the elevator's period 0.02, got 0.01"),
    ({"action__limit_deg": -1.0}, "meta action.limit_deg: expected a number in (0, 45], got -1.0"),
    ({"observation__layout": "default_rel"}, "meta observation.layout: expected one of long_default, long_rel, long_est, long_raw"),
    ({"observation__v_err_scale_m_s": ...}, "meta observation: expected the keys clip, cmd_scale_deg"),
    ({"observation__dist_tau_s": 0.2}, "meta observation: expected the keys clip, cmd_scale_deg"),
    ({"observation__throttle_scale": 2.0}, "meta observation.throttle_scale: expected a number in (0, 1], got 2.0"),
    ({"observation__v_goal_scale_m_s": 0.0}, "meta observation.v_goal_scale_m_s: expected a number in (0, 500], got 0.0"),
    ({"observation__clip": None}, "meta observation.clip: expected a number, got None"),
    ({"observation__layout": "long_rel"}, "meta observation: expected the keys clip, cmd_scale_deg, dist_tau_s"),
    ({"observation__layout": "long_est"}, "meta observation: expected the keys axial_model, clip, cmd_scale_deg"),
])
def test_bad_longitudinal_meta_values_are_one_line_errors(tmp_path, changes, expected):
    long_policy(tmp_path / "m.safetensors", meta=long_meta(**changes))
    assert expected in refused(tmp_path / "m.safetensors")


def test_the_action_width_follows_the_model(tmp_path):
    long_policy(tmp_path / "one.safetensors", out_dim=1)
    assert "expected a 2-dimensional action (longitudinal), got 1" in refused(tmp_path / "one.safetensors")
    long_policy(tmp_path / "raw.safetensors", in_dim=9)  # long_raw has 7 inputs
    meta = long_meta(observation={"layout": "long_raw", **{k: v for k, v in LONG_META["observation"].items()
                                                            if k != "layout"}})
    long_policy(tmp_path / "raw.safetensors", meta=meta, in_dim=9)
    assert "layer 0: expected weight (1..4096, 7)" in refused(tmp_path / "raw.safetensors")
    rng = np.random.default_rng(0)
    save_policy(tmp_path / "two.safetensors", [(rng.normal(size=(4, 5)), np.zeros(4)), (rng.normal(size=(2, 4)), np.zeros(2))],
                ["relu", "none"], "tanh", META)
    assert "expected a 1-dimensional action (pitch), got 2" in refused(tmp_path / "two.safetensors")


def test_a_long_rel_policy_carries_its_estimator_and_refuses_a_bad_one(tmp_path):
    from rlpilot.autopilot.disturbance import long_nominal_model
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
    from rlpilot.autopilot.observation import LongObservationSpec

    spec = LongObservationSpec("long_rel", dist_tau_s=0.25)
    long_policy(tmp_path / "r.safetensors", meta=long_meta(observation=spec.to_dict()))
    ctl = LongPolicyController(load_long_policy(tmp_path / "r.safetensors"))
    assert ctl.observer.spec == spec and ctl.observer.moment.model == long_nominal_model()
    for bad, expected in (({"model": [1.0, 2.0]}, "meta observation.model: expected 5 numbers"),
                          ({"model": [0.0, 0.0, -1.0, -1.0, -1.0]}, "expected pitch_coef > 0 and cm_de != 0"),
                          ({"dist_tau_s": 0.0}, "meta observation.dist_tau_s: expected a number in (0, 10]")):
        long_policy(tmp_path / "b.safetensors", meta=long_meta(observation={**spec.to_dict(), **bad}))
        assert expected in refused(tmp_path / "b.safetensors")


def test_a_long_est_policy_carries_both_estimators_and_refuses_a_bad_one(tmp_path):
    from rlpilot.autopilot.disturbance import long_axial_model
    from rlpilot.autopilot.policy_file import LongPolicyController, load_long_policy
    from rlpilot.autopilot.observation import LongObservationSpec

    spec = LongObservationSpec("long_est", dist_tau_s=0.08, thrust_tau_s=0.7)
    long_policy(tmp_path / "e.safetensors", meta=long_meta(observation=spec.to_dict()))
    ctl = LongPolicyController(load_long_policy(tmp_path / "e.safetensors"))
    assert ctl.observer.spec == spec and ctl.observer.thrust.model == long_axial_model()
    assert ctl.observer.moment is not None
    good = list(long_axial_model())
    for bad, expected in (({"axial_model": good[:5]}, "meta observation.axial_model: expected 15 numbers"),
                          ({"axial_model": [0.0] + good[1:]}, "meta observation.axial_model[0]: expected > 0"),
                          ({"axial_model": good[:14] + [-0.1]}, "meta observation.axial_model[14]: expected > 0 (>= 0"),
                          ({"thrust_tau_s": 0.0}, "meta observation.thrust_tau_s: expected a number in (0, 100]")):
        long_policy(tmp_path / "b.safetensors", meta=long_meta(observation={**spec.to_dict(), **bad}))
        assert expected in refused(tmp_path / "b.safetensors")
