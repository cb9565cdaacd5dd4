"""Hostile, corrupt, foreign and oversize policy files: each refused with a one-line
PolicyFileError, before the weights are read where the header already says enough (issue
25: dtype, duplicate names, nesting, metadata size, the network's size and cost)."""

import json
import os
import pickle
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rlpilot.autopilot import policy_file, safetensors_file
from rlpilot.autopilot.policy_file import load_policy, save_policy, write_policy_file
from test_policy_file import refused

ROOT = Path(__file__).resolve().parent.parent
META = {"algo": "ddpg", "preset": "default",
        "observation": {"layout": "default", "err_scale_deg": 5.0, "q_scale_deg_s": 20.0,
                        "goal_scale_deg": 10.0, "cmd_scale_deg": 15.0, "int_max_deg_s": 1.0},
        "action": {"mode": "rate", "limit_deg": 15.0, "rate_limit_deg_s": 60.0, "dt_s": 0.02}}


def meta_text(layers):
    return json.dumps(dict(META, layers=layers, output="tanh"), sort_keys=True)


def good(path, hidden=16):
    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(hidden, 5)), rng.normal(size=hidden)), (rng.normal(size=(1, hidden)), rng.normal(size=1))]
    return save_policy(path, w, ["relu", "none"], "tanh", META)


def header_of(shapes, layers=None, dtype="F32", metadata=None):
    """A header (dict) declaring ``shapes`` back to back, and the data size it declares."""
    layers = layers or ["relu"] * (len(shapes) // 2 - 1) + ["none"]
    h = {"__metadata__": metadata or {"format": "rlpilot-policy", "version": "1", "meta": meta_text(layers),
                                      "sha256": "0" * 64}}
    off = 0
    for name, shape in shapes.items():
        n = 4 * int(np.prod(shape))
        h[name] = {"dtype": dtype, "shape": list(shape), "data_offsets": [off, off + n]}
        off += n
    return h, off


def raw(path, header, data=b"", declared=None):
    """A safetensors file written by hand: any header text, any declared header length."""
    text = (header if isinstance(header, str) else json.dumps(header)).encode()
    path.write_bytes(struct.pack("<Q", len(text) if declared is None else declared) + text + data)
    return path


def mlp_shapes(dims):
    out = {}
    for i in range(len(dims) - 1):
        out[f"{i}.weight"], out[f"{i}.bias"] = (dims[i + 1], dims[i]), (dims[i + 1],)
    return out


# --- foreign files: a .pt, a checkpoint, a pickle, a zip --------------------------------------

def test_an_old_pt_names_the_conversion(tmp_path):
    import torch

    torch.save({"format": "rlpilot-policy", "version": 1, "meta": "{}", "tensors": {}, "sha256": ""},
               tmp_path / "old.pt")
    msg = refused(tmp_path / "old.pt")
    assert msg == (f"{tmp_path / 'old.pt'}: expected an rlpilot policy file (.safetensors); got a torch .pt file "
                   f"(a pickle in a zip), the old policy format: convert it once with `rlpilot convert-policy "
                   f"{tmp_path / 'old.pt'}` (writes old.safetensors)")
    (tmp_path / "p.pkl").write_bytes(pickle.dumps({"a": 1}, protocol=4))
    assert "got a pickle, the old policy format: convert it once with `rlpilot convert-policy" in \
        refused(tmp_path / "p.pkl")


@pytest.mark.parametrize("verb", [["eval", "-c"], ["autopilot", "--policy"], ["demo", "--policy"]])
def test_the_verbs_answer_a_pt_with_one_line_naming_convert_policy(tmp_path, verb):
    import torch

    torch.save({"format": "rlpilot-policy"}, tmp_path / "old.pt")
    r = subprocess.run([sys.executable, "-m", "rlpilot", *verb, "old.pt"], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "old.pt: expected an rlpilot policy file (.safetensors); got a torch .pt file" in lines[0]
    assert "convert it once with `rlpilot convert-policy old.pt`" in lines[0]


def test_an_sb3_checkpoint_and_another_zip(tmp_path):
    with zipfile.ZipFile(tmp_path / "ckpt.zip", "w") as z:
        z.writestr("data", "{}")
        z.writestr("policy.pth", b"")
    assert "got a stable-baselines3 checkpoint (a whole SB3 model): run `rlpilot export " \
           f"{tmp_path / 'ckpt.zip'} --out {tmp_path / 'ckpt.safetensors'}` first" in refused(tmp_path / "ckpt.zip")
    with zipfile.ZipFile(tmp_path / "x.zip", "w") as z:
        z.writestr("readme.txt", "hi")
    assert "got a zip archive (first member 'readme.txt')" in refused(tmp_path / "x.zip")


# --- the file: regular, bounded, whole ---------------------------------------------------------

def test_missing_directory_and_fifo_are_refused_without_blocking(tmp_path):
    assert "expected a policy file, got no file" in refused(tmp_path / "none.safetensors")
    assert "expected a policy file, got no file at" in refused(tmp_path) and "(a directory)" in refused(tmp_path)
    os.mkfifo(tmp_path / "fifo.safetensors")  # no writer: a blocking open would hang here
    assert "expected a regular file, got a FIFO; not read" in refused(tmp_path / "fifo.safetensors")


def test_a_3_gb_file_is_refused_before_it_is_read(tmp_path):
    with open(tmp_path / "big.safetensors", "wb") as f:
        f.truncate(3 << 30)  # sparse: no disk used
    assert "expected a file of at most 16 MiB (MAX_FILE_BYTES), got 3221225472 bytes; not read" in \
        refused(tmp_path / "big.safetensors")


def test_garbage_truncated_tampered_and_trailing_bytes(tmp_path):
    (tmp_path / "g.safetensors").write_bytes(b"not a policy")
    assert "expected a safetensors header of at most 256 KiB (MAX_HEADER_BYTES)" in refused(tmp_path / "g.safetensors")
    (tmp_path / "s.safetensors").write_bytes(b"abc")
    assert "expected a safetensors file (8-byte header length, JSON header, data), got 3 bytes" in \
        refused(tmp_path / "s.safetensors")
    good(tmp_path / "p.safetensors")
    data = (tmp_path / "p.safetensors").read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[:-10])
    assert "bytes of tensor data after the header, got" in refused(tmp_path / "cut.safetensors")
    (tmp_path / "cut2.safetensors").write_bytes(data[:100])
    assert "expected a header of" in refused(tmp_path / "cut2.safetensors")
    (tmp_path / "long.safetensors").write_bytes(data + b"\0" * 4)
    assert "bytes of tensor data after the header, got" in refused(tmp_path / "long.safetensors")
    flipped = bytearray(data)
    flipped[-3] ^= 0x01  # a weight's bit
    (tmp_path / "x.safetensors").write_bytes(bytes(flipped))
    assert "content hash mismatch" in refused(tmp_path / "x.safetensors")


# --- the header: float32 only, unique names, well formed (finding 13) --------------------------

@pytest.mark.parametrize("dtype", ["float64", "complex64", "float16", "int32"])
def test_tensors_of_another_dtype_are_refused(tmp_path, dtype):
    from safetensors.numpy import save

    arrays = {"0.weight": np.zeros((1, 5), dtype), "0.bias": np.zeros(1, dtype)}
    data = save(arrays, metadata={"format": "rlpilot-policy", "version": "1", "meta": meta_text(["none"]),
                                  "sha256": "0" * 64})
    (tmp_path / "d.safetensors").write_bytes(data)
    name = {"float64": "F64", "complex64": "C64", "float16": "F16", "int32": "I32"}[dtype]
    assert f"tensor '0.bias': expected dtype F32 (float32), got '{name}'" in refused(tmp_path / "d.safetensors")


def test_a_unicode_dtype_is_refused(tmp_path):
    h, size = header_of(mlp_shapes([5, 1]), dtype="<U1")
    assert "expected dtype F32 (float32), got '<U1'" in refused(raw(tmp_path / "u.safetensors", h, bytes(size)))


def test_a_duplicate_tensor_name_is_refused(tmp_path):
    h, size = header_of(mlp_shapes([5, 1]))
    text = json.dumps(h)
    dup = text[:-1] + ', "0.bias": ' + json.dumps(h["0.bias"]) + "}"
    assert "header: expected unique names in a JSON object, got '0.bias' twice" in \
        refused(raw(tmp_path / "dup.safetensors", dup, bytes(size)))
    md = '{"__metadata__": {"format": "rlpilot-policy", "format": "x"}}'
    assert "got 'format' twice" in refused(raw(tmp_path / "dupmeta.safetensors", md))


@pytest.mark.parametrize("mutate, expected", [
    (lambda h: "{not json", "header: expected JSON text, got a parse error"),
    (lambda h: "[1, 2]", "header: expected a JSON object, got list"),
    (lambda h: {**h, "__metadata__": {"format": 1}}, "header __metadata__: expected an object of strings"),
    (lambda h: {**h, "0.bias": {"dtype": "F32", "shape": [1]}}, "expected the keys data_offsets, dtype, shape"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "shape": [1, 1, 1]}}, "expected a shape of at most 2 sizes"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "shape": [-1]}}, "expected a shape of at most 2 sizes >= 0"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "data_offsets": [20, 28]}}, "expected 4 bytes for shape (1,)"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "data_offsets": [24, 28]}}, "expected its data at offset 20"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "data_offsets": [16, 20]}}, "expected its data at offset 20"),
    (lambda h: {**h, "0.bias": {**h["0.bias"], "data_offsets": "0-4"}}, "expected data_offsets [begin, end]"),
    (lambda h: json.dumps(h).replace('"0.bias"', '"' + "n" * 300 + '"'), "expected a name of at most 200"),
    (lambda h: json.dumps(h)[:-1] + ', "x": NaN}', "expected finite numbers in JSON, got NaN"),
])
def test_malformed_headers_are_refused_in_one_line(tmp_path, mutate, expected):
    h, size = header_of(mlp_shapes([5, 1]))
    assert expected in refused(raw(tmp_path / "m.safetensors", mutate(h), bytes(size)))


def test_a_header_that_claims_more_than_the_file_or_the_cap(tmp_path):
    assert "got 1099511627776 bytes declared; not read" in \
        refused(raw(tmp_path / "a.safetensors", "{}", declared=1 << 40))
    assert "expected a header of 5000 bytes (as declared) inside the file, got a file of 10 bytes" in \
        refused(raw(tmp_path / "b.safetensors", "{}", declared=5000))


def test_too_many_tensors_are_refused(tmp_path):
    h, size = header_of({f"t{i}": (1,) for i in range(safetensors_file.MAX_TENSORS + 1)})
    assert "expected at most 64 tensors (MAX_TENSORS), got 65" in refused(raw(tmp_path / "t.safetensors", h, bytes(size)))


# --- nesting and size of the header and of the meta (finding 13: a 916-byte file hung) ----------

def test_a_deeply_nested_header_is_refused_before_it_is_parsed(tmp_path):
    deep = '{"x": ' + "[" * 100_000 + "]" * 100_000 + "}"
    assert "header: expected JSON nested at most 3 deep (MAX_HEADER_DEPTH), got 100001" in \
        refused(raw(tmp_path / "deep.safetensors", deep))
    # brackets inside strings are text, not nesting
    h, size = header_of(mlp_shapes([5, 16, 1]))
    h["__metadata__"]["meta"] = h["__metadata__"]["meta"].replace('"algo": "ddpg"', '"algo": "[[[[[[{{{{\\\\\\"x"')
    assert "content hash mismatch" in refused(raw(tmp_path / "s.safetensors", h, bytes(size)))


def test_a_deeply_nested_meta_is_refused_naming_the_bound(tmp_path):
    write_policy_file(tmp_path / "deep.safetensors", "[" * 30_000 + "]" * 30_000, {})
    assert "meta: expected JSON nested at most 12 deep (MAX_META_DEPTH), got 30000" in \
        refused(tmp_path / "deep.safetensors")
    # the shape of the old finding: a small list of lists sharing one reference, 60 deep
    write_policy_file(tmp_path / "d60.safetensors", "[" * 60 + "]" * 60, {})
    assert "nested at most 12 deep (MAX_META_DEPTH), got 60" in refused(tmp_path / "d60.safetensors")


def test_a_huge_meta_and_a_huge_header_are_refused(tmp_path):
    text = meta_text(["relu", "none"])[:-1] + ', "notes": "' + "x" * (70 << 10) + '"}'
    write_policy_file(tmp_path / "big.safetensors", text, {})
    assert "meta: expected at most 65536 characters (MAX_META_CHARS), got" in refused(tmp_path / "big.safetensors")
    write_policy_file(tmp_path / "huge.safetensors", '"' + '\\"' * (150 << 10) + '"', {})
    assert "(MAX_HEADER_BYTES), got" in refused(tmp_path / "huge.safetensors")


@pytest.mark.parametrize("metadata, expected", [
    ({"format": "other", "version": "1", "meta": "{}", "sha256": ""}, "expected format 'rlpilot-policy', got 'other'"),
    ({"format": "rlpilot-policy", "version": "2", "meta": "{}", "sha256": ""}, "expected policy format version '1'"),
    ({"format": "rlpilot-policy", "version": "1", "meta": "{}"}, "expected the metadata keys format, meta, sha256"),
    ({"format": "rlpilot-policy", "version": "1", "meta": "{}", "sha256": "", "x": ""}, "('x')"),
])
def test_the_metadata_block_is_checked(tmp_path, metadata, expected):
    assert expected in refused(raw(tmp_path / "m.safetensors", {"__metadata__": metadata}))


# --- the network: shapes chain the layers, size and cost bounded (finding 14) -----------------

def test_16_layers_of_2800_claimed_by_a_header_are_refused_naming_the_bound(tmp_path):
    """The 29 MiB file of the finding: its header alone (no data) is enough to refuse it."""
    h, size = header_of(mlp_shapes([5] + [2800] * 15 + [1]))
    assert size > 29 << 20
    msg = refused(raw(tmp_path / "deep.safetensors", h))
    assert "meta layers: expected a list of 1..8 activations (MAX_LAYERS), got a list of 16" in msg


@pytest.mark.parametrize("dims", [[5, 2800, 2800, 2800, 1], [5, 4096, 4096, 1]])
def test_a_wide_network_claimed_by_a_header_is_refused_before_its_data_is_read(tmp_path, dims):
    h, _ = header_of(mlp_shapes(dims))
    msg = refused(raw(tmp_path / "wide.safetensors", h))  # no data: reading it would be "a cut file"
    macs = sum(a * b for a, b in zip(dims, dims[1:]))
    assert (f"expected a network of at most 2,000,000 parameters (MAX_PARAMETERS) and 2,000,000 multiply-adds "
            f"per decision (MAX_MACS), got {macs + sum(dims[1:]):,} parameters and {macs:,} multiply-adds") in msg


def test_a_real_moderately_oversize_file_is_refused_and_one_at_half_the_bound_flies(tmp_path):
    rng = np.random.default_rng(0)

    def net(dims):
        return [(rng.normal(0, 0.05, (o, i)).astype(np.float32), np.zeros(o, np.float32))
                for i, o in zip(dims, dims[1:])]

    dims = [5, 1500, 1500, 1]  # 2.26 M parameters, a 9 MB file
    save_policy(tmp_path / "big.safetensors", net(dims), ["relu", "relu", "none"], "tanh", META)
    assert (tmp_path / "big.safetensors").stat().st_size > 9_000_000
    assert "got 2,262,001 parameters and 2,259,000 multiply-adds (3 layers); not read" in \
        refused(tmp_path / "big.safetensors")
    ok = [5, 1000, 1000, 1]  # ~1 M: 10x the shipped seed actor, within the bounds
    save_policy(tmp_path / "ok.safetensors", net(ok), ["relu", "relu", "none"], "tanh", META)
    assert load_policy(tmp_path / "ok.safetensors").act(np.zeros(5)).shape == (1,)


def test_the_bounds_are_far_above_the_shipped_networks():
    from rlpilot.autopilot.policy_file import shipped_policies, shipped_policy

    for name in shipped_policies():
        w = load_policy(shipped_policy(name)).weights
        params = sum(a.size + b.size for a, b in w)
        assert 10 * params < policy_file.MAX_PARAMETERS and len(w) * 2 <= 8, name


@pytest.mark.parametrize("shapes, expected", [
    (mlp_shapes([5, 16, 1]) | {"2.weight": (1, 1)}, "expected one weight and bias per layer, got an extra tensor '2.weight'"),
    ({k: v for k, v in mlp_shapes([5, 16, 1]).items() if k != "1.bias"}, "layer 1: expected weight (1..4096, 16)"),
    (mlp_shapes([5, 5000, 1]), "layer 0: expected weight (1..4096, 5) and matching bias, got (5000, 5) / (5000,)"),
    (mlp_shapes([3, 16, 1]), "layer 0: expected weight (1..4096, 5)"),
    (mlp_shapes([5, 16, 2]), "expected a 1-dimensional action (pitch), got 2"),
])
def test_shapes_must_chain_the_declared_layers(tmp_path, shapes, expected):
    h, size = header_of(shapes, layers=["relu", "none"])
    assert expected in refused(raw(tmp_path / "s.safetensors", h, bytes(size)))


def test_nan_weights_are_refused(tmp_path):
    w = [(np.ones((4, 5)), np.ones(4)), (np.ones((1, 4)), np.array([np.nan]))]
    save_policy(tmp_path / "nan.safetensors", w, ["relu", "none"], "tanh", META)
    assert "tensor '1.bias': expected finite weights, got 1 NaN or infinite value(s) of 1" in \
        refused(tmp_path / "nan.safetensors")


def test_loaded_weights_are_read_only(tmp_path):
    good(tmp_path / "p.safetensors")
    w, _ = load_policy(tmp_path / "p.safetensors").weights[0]
    with pytest.raises(ValueError):
        w[0, 0] = 1.0


@pytest.mark.parametrize("verb", [["train"], ["export", "ckpt.zip"], ["convert-policy", "old.pt"]])
def test_writing_a_pt_is_refused_in_one_line(tmp_path, verb):
    """Training, export and conversion write the new format only: ``--out X.pt`` is an error."""
    r = subprocess.run([sys.executable, "-m", "rlpilot", *verb, "--out", "x.pt"], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "expected --out to name a .safetensors policy file" in lines[0] and not (tmp_path / "x.pt").exists()
