"""Policy files: round trip, torch-free loading, verification, and refusal of hostile,
corrupt or mismatched files (each a one-line PolicyFileError, before any big read)."""

import io
import json
import math
import os
import pickle
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch

from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.observation import ObservationSpec
from rlpilot.autopilot.policy_file import (PolicyFileError, content_hash, load_policy, save_policy,
                                           shipped_long_policy, shipped_policies, shipped_policy)
from rlpilot.autopilot.torch_archive import MAX_MEMBERS, ArchiveError, read_torch_archive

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
    arrays = {k: np.asarray(v, dtype=np.float32) for k, v in tensors.items()}
    torch.save({"format": "rlpilot-policy", "version": 1, "meta": meta_text,
                "tensors": {k: torch.from_numpy(v.copy()) for k, v in arrays.items()},
                "sha256": content_hash(meta_text, arrays)}, path)


def refused(path, **kw):
    with pytest.raises(PolicyFileError) as e:
        load_policy(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


def raw_zip(path, members):
    """A zip written by hand: (name, method, payload, declared size, crc) per member, so a
    member can claim any size and carry any deflate stream."""
    out, central = bytearray(), bytearray()
    for name, method, payload, size, crc in members:
        n = name.encode()
        offset = len(out)
        out += struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, method, 0, 0, crc,
                           len(payload), size, len(n), 0) + n + payload
        central += struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, method, 0, 0,
                               crc, len(payload), size, len(n), 0, 0, 0, 0, 0, offset) + n
    cd_offset = len(out)
    out += central + struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, len(members), len(members),
                                 len(central), cd_offset, 0)
    Path(path).write_bytes(bytes(out))


def zero_bomb(mib):
    """A raw deflate stream of ``mib`` MiB of zeros, about 1 KB per MiB (no big compress:
    full-flush blocks of 1 MiB of zeros are identical, so the stream is one block repeated)."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    c.compress(bytes(1 << 20))
    c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(bytes(1 << 20)) + c.flush(zlib.Z_FULL_FLUSH)
    return block * mib + c.flush()


# --- round trip and the torch-free reader -------------------------------------------------

def test_round_trip_and_forward_pass(tmp_path):
    digest, w = random_policy(tmp_path / "p.pt")
    pol = load_policy(tmp_path / "p.pt")
    assert pol.sha256 == digest and pol.meta["algo"] == "ddpg"
    x = np.random.default_rng(1).normal(size=(8, 5)).astype(np.float32)
    ref = np.tanh(np.maximum(x @ w[0][0].T + w[0][1], 0) @ w[1][0].T + w[1][1])
    np.testing.assert_allclose(pol.act(x), ref, atol=1e-5)


def same_bits(a, b):
    return a.dtype == b.dtype == np.float32 and a.shape == b.shape and \
        np.array_equal(a.view(np.uint32), b.view(np.uint32))


@pytest.mark.parametrize("name", ["ddpg.pt", "ddpg_seed.pt", "fresh"])
def test_weights_equal_torch_load_bit_for_bit(tmp_path, name):
    if name == "fresh":
        path = tmp_path / "fresh.pt"
        random_policy(path, hidden=33, seed=7)
    else:
        path = shipped_policy(name)
    ref = torch.load(path, weights_only=True)
    pol = load_policy(path)
    assert pol.meta == json.loads(ref["meta"]) and pol.sha256 == ref["sha256"]
    for i, (w, b) in enumerate(pol.weights):
        assert same_bits(w, ref["tensors"][f"{i}.weight"].numpy())
        assert same_bits(b, ref["tensors"][f"{i}.bias"].numpy())
    assert 2 * len(pol.weights) == len(ref["tensors"])


def test_the_reader_respects_offsets_shared_storages_and_byteorder(tmp_path):
    base = torch.arange(24, dtype=torch.float32) * 0.37 - 3.0
    torch.save({"all": base, "tail": base[5:], "mat": base[4:16].view(3, 4), "empty": base[:0]},
               tmp_path / "v.pt")
    with open(tmp_path / "v.pt", "rb") as f:
        got = read_torch_archive(f)
    ref = torch.load(tmp_path / "v.pt", weights_only=True)
    for k in ref:
        assert same_bits(got[k].array, ref[k].numpy()), k
    # the same archive written big-endian (byteorder member + swapped storages) reads the same
    with zipfile.ZipFile(tmp_path / "v.pt") as src, zipfile.ZipFile(tmp_path / "big.pt", "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename.endswith("/byteorder"):
                data = b"big"
            elif "/data/" in info.filename:
                data = np.frombuffer(data, "<f4").astype(">f4").tobytes()
            dst.writestr(info.filename, data)
    with open(tmp_path / "big.pt", "rb") as f:
        big = read_torch_archive(f)
    for k in ref:
        assert same_bits(big[k].array, ref[k].numpy()), k


def test_loading_the_shipped_policy_does_not_import_torch():
    code = ("import sys\nfrom rlpilot.autopilot.policy_file import load_policy, shipped_policy\n"
            "load_policy(shipped_policy())\nprint(sorted(m for m in sys.modules if m == 'torch' "
            "or m.startswith('torch.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout
    assert out.strip() == "[]"


def test_shipped_policies_are_package_data():
    assert shipped_policies() == ["ddpg.pt", "ddpg_longitudinal.pt", "ddpg_seed.pt"]
    p = shipped_policy()
    assert p.name == "ddpg.pt" and p.is_file() and p.parent.parts[-3:] == ("rlpilot", "data", "policies")
    # the repository's policies/ paths (what users type) are the same files
    assert (ROOT / "policies" / "ddpg.pt").resolve() == p.resolve()
    long_policy = shipped_long_policy()
    assert long_policy is not None and long_policy.name == "ddpg_longitudinal.pt" and long_policy.is_file()
    assert (ROOT / "policies" / "ddpg_longitudinal.pt").resolve() == long_policy.resolve()
    with pytest.raises(PolicyFileError, match=r"expected a shipped policy in ddpg.pt, ddpg_longitudinal.pt, "
                                              r"ddpg_seed.pt, got 'nope.pt'"):
        shipped_policy("nope.pt")


# --- corrupt and foreign files ------------------------------------------------------------

def test_truncated_file_is_refused_with_one_line(tmp_path):
    random_policy(tmp_path / "p.pt")
    data = (tmp_path / "p.pt").read_bytes()
    (tmp_path / "t.pt").write_bytes(data[: len(data) // 2])
    assert "expected an rlpilot policy file" in refused(tmp_path / "t.pt")


def test_garbage_file_is_refused(tmp_path):
    (tmp_path / "g.pt").write_bytes(b"not a policy at all")
    assert "expected an rlpilot policy file" in refused(tmp_path / "g.pt")


def test_tampered_weights_fail_the_hash(tmp_path):
    random_policy(tmp_path / "p.pt")
    blob = torch.load(tmp_path / "p.pt", weights_only=True)
    blob["tensors"]["0.weight"][0, 0] += 1.0
    torch.save(blob, tmp_path / "x.pt")
    assert "content hash mismatch" in refused(tmp_path / "x.pt")


def test_file_with_code_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    torch.save({"format": "rlpilot-policy", "x": Evil()}, tmp_path / "evil.pt")
    assert "expected only tensors and plain data, got a reference to" in refused(tmp_path / "evil.pt")
    assert not marker.exists()


def test_forbidden_global_os_system_is_refused_without_running_it(tmp_path):
    marker = tmp_path / "pwned"

    class Shell:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    random_policy(tmp_path / "p.pt")
    with zipfile.ZipFile(tmp_path / "p.pt") as src, zipfile.ZipFile(tmp_path / "evil.pt", "w") as dst:
        for info in src.infolist():  # a real policy archive whose pickle is replaced
            data = src.read(info)
            if info.filename.endswith("/data.pkl"):
                data = pickle.dumps({"format": "rlpilot-policy", "run": Shell()}, protocol=2)
            dst.writestr(info.filename, data)
    msg = refused(tmp_path / "evil.pt")
    assert "expected only tensors and plain data, got a reference to" in msg
    assert "system" in msg and "nothing was run" in msg
    assert not marker.exists()


@pytest.mark.parametrize("pkl, expected", [
    (b"\x80\x02cbuiltins\neval\nq\x00.", "got a reference to builtins.eval; not loaded (nothing was run)"),
    (b"\x80\x04\x8e" + struct.pack("<Q", 1 << 40) + b"x", "expected a readable pickle, got MemoryError"),
    (b"\x80\x04\x8d" + struct.pack("<Q", 30 << 30) + b"x", "expected a readable pickle, got UnpicklingError"),
    (b"\x80\x02ccollections\nOrderedDict\n]\x85R.", "expected a readable pickle, got TypeError"),
])
def test_hostile_pickles_are_refused_with_one_line(tmp_path, pkl, expected):
    with zipfile.ZipFile(tmp_path / "h.pt", "w") as z:
        z.writestr("x/data.pkl", pkl)
        z.writestr("x/version", "3\n")
    assert expected in refused(tmp_path / "h.pt")


class Ref:
    def __init__(self, pid):
        self.pid = pid


class RefPickler(pickle.Pickler):
    def persistent_id(self, obj):
        return obj.pid if isinstance(obj, Ref) else None


@pytest.mark.parametrize("pid, storage, expected", [
    (("storage", 0, "0", "cpu", 1), b"", "expected a torch storage type, got 0"),
    (("storage", torch.FloatStorage, "../../x", "cpu", 1), b"", "expected a storage key, location and size"),
    (("storage", torch.FloatStorage, "7", "cpu", 1), b"", "expected a member x/data/7, got none"),
    (("storage", torch.FloatStorage, "0", "cpu", 5), bytes(8), "storage 0: expected 5 x 4 bytes, got 8"),
    (("blob", 1), b"", "expected a storage reference ('storage', type, key, location, size)"),
])
def test_bad_storage_references_are_refused(tmp_path, pid, storage, expected):
    buf = io.BytesIO()
    RefPickler(buf, protocol=2).dump({"format": "rlpilot-policy", "t": Ref(pid)})
    with zipfile.ZipFile(tmp_path / "s.pt", "w") as z:
        z.writestr("x/data.pkl", buf.getvalue())
        z.writestr("x/data/0", storage)
        z.writestr("x/version", "3\n")
    assert expected in refused(tmp_path / "s.pt")


def test_other_torch_file_is_refused(tmp_path):
    torch.save({"weights": torch.zeros(3)}, tmp_path / "o.pt")
    assert "expected format 'rlpilot-policy'" in refused(tmp_path / "o.pt")


def test_missing_file(tmp_path):
    assert "expected a policy file, got no file" in refused(tmp_path / "none.pt")
    assert "expected a policy file, got no file" in refused(tmp_path)  # a directory


@pytest.mark.parametrize("tensor, expected", [
    (torch.zeros(5, 3, dtype=torch.float64), "expected float32 tensors (torch.FloatStorage), got torch.DoubleStorage"),
    (torch.zeros(3, 5).t(), "expected a contiguous tensor, got size (5, 3) with stride (1, 5)"),
])
def test_other_dtypes_and_strided_tensors_are_refused(tmp_path, tensor, expected):
    torch.save({"format": "rlpilot-policy", "tensors": {"0.weight": tensor}}, tmp_path / "d.pt")
    assert expected in refused(tmp_path / "d.pt")


# --- size caps: on disk, per member, in all, compression ratio, central directory -------

def test_a_3_gb_file_is_refused_before_it_is_read(tmp_path):
    with open(tmp_path / "big.pt", "wb") as f:
        f.write(b"PK\x03\x04")
        f.truncate(3 << 30)  # sparse: no disk used
    msg = refused(tmp_path / "big.pt")
    assert "expected a policy file of at most 64 MiB, got 3221225472 bytes; not read" in msg


def test_a_2_mb_zip_bomb_is_refused_before_decompressing(tmp_path):
    stream = zero_bomb(2048)  # 2 GiB of zeros in ~2 MB
    assert len(stream) < 3 << 20
    raw_zip(tmp_path / "bomb.pt", [("x/version", 0, b"3\n", 2, zlib.crc32(b"3\n")),
                                   ("x/data.pkl", 8, stream, 2 << 30, 0)])
    msg = refused(tmp_path / "bomb.pt")
    assert "x/data.pkl: expected at most 32 MiB decompressed per member, got 2147483648 bytes " \
           "declared; nothing decompressed" in msg


def test_zip_bomb_memory_stays_bounded(tmp_path):
    """In a fresh process, refusing the bomb adds almost nothing to the peak memory."""
    raw_zip(tmp_path / "bomb.pt", [("x/data.pkl", 8, zero_bomb(2048), 2 << 30, 0)])
    code = ("import resource, sys\nfrom rlpilot.autopilot.policy_file import PolicyFileError, load_policy\n"
            "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            "try:\n    load_policy(sys.argv[1])\nexcept PolicyFileError:\n    pass\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "bomb.pt")], capture_output=True,
                         text=True, cwd=ROOT, check=True).stdout
    assert int(out) < 32 * 1024  # KiB: far less than one member cap, let alone 2 GiB


def test_members_whose_sizes_add_up_past_the_total_cap_are_refused(tmp_path):
    members = [(f"x/data/{i}", 0, b"", 30 << 20, 0) for i in range(3)]  # stored, sizes declared
    raw_zip(tmp_path / "sum.pt", members)
    assert "expected at most 64 MiB decompressed in all, got 94371840 bytes declared; nothing " \
           "decompressed" in refused(tmp_path / "sum.pt")


def test_absurd_compression_ratio_is_refused(tmp_path):
    raw_zip(tmp_path / "ratio.pt", [("x/data.pkl", 8, zero_bomb(8), 8 << 20, 0)])
    msg = refused(tmp_path / "ratio.pt")
    assert "x/data.pkl: expected a compression ratio of at most 100, got 8388608 bytes from" in msg


def test_a_member_that_lies_about_its_size_is_cut_at_its_declared_size(tmp_path):
    """A bomb whose directory claims 1000 bytes: reading stops at 1000 and the CRC fails."""
    raw_zip(tmp_path / "liar.pt", [("x/version", 0, b"3\n", 2, zlib.crc32(b"3\n")),
                                   ("x/data.pkl", 8, zero_bomb(512), 1000, 12345)])
    assert "x/data.pkl: expected a readable member, got Bad CRC-32" in refused(tmp_path / "liar.pt")


def test_too_many_members_are_refused_before_the_directory_is_parsed(tmp_path):
    with zipfile.ZipFile(tmp_path / "many.pt", "w") as z:
        for i in range(MAX_MEMBERS + 1):
            z.writestr(f"x/data/{i}", b"")
    assert f"expected at most {MAX_MEMBERS} members" in refused(tmp_path / "many.pt")


def test_unsupported_compression_is_refused(tmp_path):
    with zipfile.ZipFile(tmp_path / "lz.pt", "w", compression=zipfile.ZIP_LZMA) as z:
        z.writestr("x/data.pkl", b"x" * 100)
    assert "expected a stored or deflated member, got compression method 14" in refused(tmp_path / "lz.pt")


def test_archive_errors_are_value_errors_with_one_line():
    assert issubclass(ArchiveError, ValueError) and issubclass(PolicyFileError, ValueError)


# --- weights and meta: finite, typed, in range ---------------------------------------------

def test_nan_weights_are_refused(tmp_path):
    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(4, 5)), rng.normal(size=4)), (rng.normal(size=(1, 4)), np.array([math.nan]))]
    save_policy(tmp_path / "nan.pt", w, ["relu", "none"], "tanh", META)
    assert "tensor '1.bias': expected finite weights, got 1 NaN or infinite value(s) of 1" \
        in refused(tmp_path / "nan.pt")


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
    random_policy(tmp_path / "m.pt", meta=with_meta(**changes))
    assert expected in refused(tmp_path / "m.pt")


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_in_the_meta_are_refused(tmp_path, literal):
    text = json.dumps(dict(META, layers=["relu", "none"], output="tanh")).replace('"dt_s": 0.02', f'"dt_s": {literal}')
    rng = np.random.default_rng(0)
    write_blob(tmp_path / "inf.pt", text, {"0.weight": rng.normal(size=(4, 5)), "0.bias": np.zeros(4),
                                           "1.weight": rng.normal(size=(1, 4)), "1.bias": np.zeros(1)})
    assert "meta: expected finite numbers, got" in refused(tmp_path / "inf.pt")


def test_meta_nested_too_deep_is_refused(tmp_path):
    write_blob(tmp_path / "deep.pt", "[" * 100_000 + "]" * 100_000, {})
    assert "meta: expected a JSON object, got one nested too deep" in refused(tmp_path / "deep.pt")


def test_mismatched_layout_is_refused(tmp_path):
    random_policy(tmp_path / "p.pt", in_dim=3)  # 3 inputs but the meta says 'default' (5)
    assert "layer 0: expected weight (?, 5)" in refused(tmp_path / "p.pt")
    random_policy(tmp_path / "q.pt")
    assert "observation mismatch" in refused(tmp_path / "q.pt", expect_obs=ObservationSpec("seed"))


def test_mismatched_limits_are_refused_showing_both_sides(tmp_path):
    random_policy(tmp_path / "p.pt")
    assert load_policy(tmp_path / "p.pt", expect_limits=ElevatorLimits.from_degrees(15.0, 60.0, 0.02))
    msg = refused(tmp_path / "p.pt", expect_limits=ElevatorLimits.from_degrees(5.0, 60.0, 0.02))
    assert "elevator limits mismatch: autopilot has ±5°, 60°/s, dt 0.02 s; policy has ±15°, 60°/s, dt 0.02 s" in msg


def test_goal_range_of_the_shipped_policy():
    """ddpg.pt was trained on the whole pitch envelope the autopilot accepts (±10°)."""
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
    from rlpilot.autopilot.long_policy import LongPolicyController, load_long_policy, long_limits
    from rlpilot.autopilot.observation import LongObservationSpec

    digest, w = long_policy(tmp_path / "l.pt")
    pol = load_long_policy(tmp_path / "l.pt")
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
    assert load_policy(tmp_path / "l.pt", expect_model="longitudinal").sha256 == digest


def test_a_policy_of_the_other_model_is_refused_with_one_line(tmp_path):
    long_policy(tmp_path / "l.pt")
    msg = refused(tmp_path / "l.pt", expect_model="pitch")
    assert msg.endswith("expected a pitch policy, got a longitudinal policy")
    random_policy(tmp_path / "p.pt")  # no "model": a pitch policy
    assert refused(tmp_path / "p.pt", expect_model="longitudinal").endswith(
        "expected a longitudinal policy, got a pitch policy")
    assert load_policy(tmp_path / "p.pt", expect_model="pitch").meta["algo"] == "ddpg"


@pytest.mark.parametrize("changes, expected", [
    ({"model": "sideways"}, "meta model: expected one of pitch, longitudinal, got str 'sideways'"),
    ({"model": 2}, "meta model: expected one of pitch, longitudinal, got int 2"),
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
    long_policy(tmp_path / "m.pt", meta=long_meta(**changes))
    assert expected in refused(tmp_path / "m.pt")


def test_the_action_width_follows_the_model(tmp_path):
    long_policy(tmp_path / "one.pt", out_dim=1)
    assert "expected a 2-dimensional action (longitudinal), got 1" in refused(tmp_path / "one.pt")
    long_policy(tmp_path / "raw.pt", in_dim=9)  # long_raw has 7 inputs
    meta = long_meta(observation={"layout": "long_raw", **{k: v for k, v in LONG_META["observation"].items()
                                                            if k != "layout"}})
    long_policy(tmp_path / "raw.pt", meta=meta, in_dim=9)
    assert "layer 0: expected weight (?, 7)" in refused(tmp_path / "raw.pt")
    rng = np.random.default_rng(0)
    save_policy(tmp_path / "two.pt", [(rng.normal(size=(4, 5)), np.zeros(4)), (rng.normal(size=(2, 4)), np.zeros(2))],
                ["relu", "none"], "tanh", META)
    assert "expected a 1-dimensional action (pitch), got 2" in refused(tmp_path / "two.pt")


def test_a_long_rel_policy_carries_its_estimator_and_refuses_a_bad_one(tmp_path):
    from rlpilot.autopilot.long_dist import long_nominal_model
    from rlpilot.autopilot.long_policy import LongPolicyController, load_long_policy
    from rlpilot.autopilot.observation import LongObservationSpec

    spec = LongObservationSpec("long_rel", dist_tau_s=0.25)
    long_policy(tmp_path / "r.pt", meta=long_meta(observation=spec.to_dict()))
    ctl = LongPolicyController(load_long_policy(tmp_path / "r.pt"))
    assert ctl.observer.spec == spec and ctl.observer.moment.model == long_nominal_model()
    for bad, expected in (({"model": [1.0, 2.0]}, "meta observation.model: expected 5 numbers"),
                          ({"model": [0.0, 0.0, -1.0, -1.0, -1.0]}, "expected pitch_coef > 0 and cm_de != 0"),
                          ({"dist_tau_s": 0.0}, "meta observation.dist_tau_s: expected a number in (0, 10]")):
        long_policy(tmp_path / "b.pt", meta=long_meta(observation={**spec.to_dict(), **bad}))
        assert expected in refused(tmp_path / "b.pt")


def test_a_long_est_policy_carries_both_estimators_and_refuses_a_bad_one(tmp_path):
    from rlpilot.autopilot.long_dist import long_axial_model
    from rlpilot.autopilot.long_policy import LongPolicyController, load_long_policy
    from rlpilot.autopilot.observation import LongObservationSpec

    spec = LongObservationSpec("long_est", dist_tau_s=0.08, thrust_tau_s=0.7)
    long_policy(tmp_path / "e.pt", meta=long_meta(observation=spec.to_dict()))
    ctl = LongPolicyController(load_long_policy(tmp_path / "e.pt"))
    assert ctl.observer.spec == spec and ctl.observer.thrust.model == long_axial_model()
    assert ctl.observer.moment is not None
    good = list(long_axial_model())
    for bad, expected in (({"axial_model": good[:5]}, "meta observation.axial_model: expected 15 numbers"),
                          ({"axial_model": [0.0] + good[1:]}, "meta observation.axial_model[0]: expected > 0"),
                          ({"axial_model": good[:14] + [-0.1]}, "meta observation.axial_model[14]: expected > 0 (>= 0"),
                          ({"thrust_tau_s": 0.0}, "meta observation.thrust_tau_s: expected a number in (0, 100]")):
        long_policy(tmp_path / "b.pt", meta=long_meta(observation={**spec.to_dict(), **bad}))
        assert expected in refused(tmp_path / "b.pt")
