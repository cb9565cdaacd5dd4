"""The actor as ONNX: ``rlpilot export POLICY.safetensors --onnx X.onnx`` writes it,
``rlpilot autopilot --controller onnx:X.onnx`` flies it (onnxruntime, CPU).

**The actor alone is in the graph**: input ``obs`` (float32, ``[N, d]``), one ``Gemm`` per
linear layer (``transB=1``, weights ``"0.weight"``, ``"0.bias"``, ... as in the policy
file), each followed by its activation (``Relu``, ``Tanh``, none), then the output mapping
to [-1, 1] (``Tanh``, or ``Clip`` to [-1, 1]); output ``action`` (float32, ``[N, a]``),
exactly :meth:`rlpilot.autopilot.policy_file.Policy.act`. Opset 17, IR version 8.

**Not in the graph**: the observer (the observation layout and scaling, the disturbance
and trim estimators: :mod:`rlpilot.autopilot.observation`), the action scaling (absolute
or incremental command) and the elevator limits (travel, rate, period:
:mod:`rlpilot.autopilot.limits`). They are rlpilot's flight computer's, and they come from
the policy file's meta, which the model carries whole: ``metadata_props`` key
``rlpilot_meta`` (the meta JSON text, byte for byte) and ``rlpilot_sha256`` (the policy
file's content hash, over that text and the weights). A flight computer other than
rlpilot's must rebuild them from that meta.

Loading (:func:`load_onnx_policy`) checks the file (regular, at most 16 MiB), the meta (the
policy file's checks), the weights (float32, finite, chaining the observation to the
action within the policy file's bounds) against the hash, and that the graph is exactly the
one the meta and weights describe; any problem is one line. The result is a
:class:`~rlpilot.autopilot.policy_file.Policy` whose ``act`` runs onnxruntime, so the same
:class:`~rlpilot.autopilot.policy_file.PolicyController` (observer, action scaling, limits)
flies it. ``onnx`` and ``onnxruntime`` (the ``[onnx]`` extra) are imported only here, only
when an ONNX file is written or read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot import models
from rlpilot.autopilot.limits import ElevatorLimits
from rlpilot.autopilot.observation import spec_class
from rlpilot.autopilot import safetensors_file as st
from rlpilot.autopilot.policy_file import (MAX_MACS, MAX_PARAMETERS, Policy, PolicyFileError, content_hash,
                                           same_limits)
from rlpilot.autopilot.policy_meta import ACTION_DIMS, MAX_WIDTH, check_meta, model_of, parse_meta

SUFFIX = ".onnx"
META_KEY, HASH_KEY = "rlpilot_meta", "rlpilot_sha256"
OPSET, IR_VERSION = 17, 8
MAX_FILE_BYTES = 16 << 20
EXTRA_HINT = "pip install -e '.[onnx]' (onnx, onnxruntime)"


def _onnx():
    try:
        import onnx
        from onnx import helper, numpy_helper
    except ImportError:
        raise PolicyFileError(f"expected the onnx package for ONNX files, got none installed: {EXTRA_HINT}") from None
    return onnx, helper, numpy_helper


def actor_model(policy: Policy, meta_text: str | None = None):
    """The actor of ``policy`` as an ONNX ``ModelProto``, carrying its meta and hash."""
    onnx, helper, numpy_helper = _onnx()
    TensorProto = onnx.TensorProto
    d_in = int(policy.weights[0][0].shape[1])
    d_out = int(policy.weights[-1][0].shape[0])
    inits, nodes, x = [], [], "obs"
    for i, ((w, b), act) in enumerate(zip(policy.weights, policy.activations)):
        inits += [numpy_helper.from_array(np.asarray(w, np.float32), f"{i}.weight"),
                  numpy_helper.from_array(np.asarray(b, np.float32), f"{i}.bias")]
        y = f"{i}.linear"
        nodes.append(helper.make_node("Gemm", [x, f"{i}.weight", f"{i}.bias"], [y], name=f"{i}.gemm", transB=1))
        if act != "none":
            nodes.append(helper.make_node({"relu": "Relu", "tanh": "Tanh"}[act], [y], [f"{i}.{act}"], name=f"{i}.{act}"))
            y = f"{i}.{act}"
        x = y
    if policy.output == "tanh":
        nodes.append(helper.make_node("Tanh", [x], ["action"], name="output.tanh"))
    else:
        inits += [numpy_helper.from_array(np.array(-1.0, np.float32), "output.low"),
                  numpy_helper.from_array(np.array(1.0, np.float32), "output.high")]
        nodes.append(helper.make_node("Clip", [x, "output.low", "output.high"], ["action"], name="output.clip"))
    graph = helper.make_graph(
        nodes, "rlpilot_actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", d_in])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", d_out])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="rlpilot",
                              ir_version=IR_VERSION)
    text = meta_text if meta_text is not None else json.dumps(policy.meta, sort_keys=True)
    helper.set_model_props(model, {META_KEY: text, HASH_KEY: policy.sha256})
    return model


def policy_meta_text(path: str | Path) -> str:
    """The meta JSON text of the policy file at ``path``, byte for byte (what its hash covers)."""
    with st.open_bounded(Path(path)) as (f, size):
        return st.read_header(f, size).metadata["meta"]


def save_onnx(policy: Policy, path: str | Path, meta_text: str | None = None) -> Path:
    """Write ``policy``'s actor to ``path`` (``.onnx``), carrying ``meta_text`` (the policy
    file's, :func:`policy_meta_text`; default its meta as JSON); ValueError (one line) otherwise."""
    p = Path(path)
    if p.suffix != SUFFIX:
        raise ValueError(f"expected --onnx to name a {SUFFIX} file, got {str(p)!r}")
    onnx, _, _ = _onnx()
    model = actor_model(policy, meta_text)
    onnx.checker.check_model(model, full_check=True)
    try:
        p.write_bytes(model.SerializeToString())
    except OSError as exc:
        raise ValueError(f"{p}: cannot write the ONNX file ({exc.strerror or type(exc).__name__})") from None
    return p


def _read_model(p: Path):
    onnx, _, _ = _onnx()
    try:
        if not p.is_file():
            raise PolicyFileError(f"expected an ONNX actor file, got no file at {str(p)!r}")
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PolicyFileError(f"{p}: expected an ONNX actor of at most {MAX_FILE_BYTES} bytes, got {size}")
        data = p.read_bytes()
    except OSError as exc:
        raise PolicyFileError(f"{p}: cannot read the ONNX file ({exc.strerror or type(exc).__name__})") from None
    try:
        model = onnx.load_from_string(data)
    except Exception as exc:  # protobuf's DecodeError and kin: what a corrupt file raises
        raise PolicyFileError(f"{p}: expected an ONNX model, got bytes that do not parse "
                              f"({type(exc).__name__})") from None
    return model, data


def _props(p: Path, model) -> tuple[str, str]:
    props = {e.key: e.value for e in model.metadata_props}
    if META_KEY not in props or HASH_KEY not in props:
        raise PolicyFileError(f"{p}: expected an rlpilot actor (metadata_props {META_KEY}, {HASH_KEY}), got keys "
                              f"{sorted(props)!r:.80}")
    return props[META_KEY], props[HASH_KEY]


def _weights(p: Path, model, layers: list[str], in_dim: int, out_dim: int) -> dict[str, np.ndarray]:
    _, _, numpy_helper = _onnx()
    tensors = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer
               if not t.name.startswith("output.")}
    params = macs = 0
    for i in range(len(layers)):
        w, b = tensors.get(f"{i}.weight"), tensors.get(f"{i}.bias")
        if (w is None or b is None or w.dtype != np.float32 or b.dtype != np.float32 or w.ndim != 2
                or b.shape != (w.shape[0],) or w.shape[1] != in_dim or not 1 <= w.shape[0] <= MAX_WIDTH):
            raise PolicyFileError(f"{p}: layer {i}: expected float32 weight (1..{MAX_WIDTH}, {in_dim}) and matching "
                                  f"bias, got {None if w is None else w.shape} / {None if b is None else b.shape}")
        params += w.size + b.size
        macs += w.size
        in_dim = w.shape[0]
    if in_dim != out_dim:
        raise PolicyFileError(f"{p}: expected a {out_dim}-dimensional action, got {in_dim}")
    if params > MAX_PARAMETERS or macs > MAX_MACS:
        raise PolicyFileError(f"{p}: expected at most {MAX_PARAMETERS:,} parameters and {MAX_MACS:,} multiply-adds, "
                              f"got {params:,} and {macs:,}")
    for name, arr in sorted(tensors.items()):
        if not np.isfinite(arr).all():
            raise PolicyFileError(f"{p}: tensor {name!r:.40}: expected finite weights, got NaN or infinite values")
    return tensors


class OnnxPolicy(Policy):
    """A :class:`Policy` whose ``act`` runs the ONNX actor in onnxruntime (float32)."""

    def __init__(self, weights, activations, output, meta, sha256, session):
        super().__init__(weights, activations, output, meta, sha256)
        self.session = session
        self.d_in = int(weights[0][0].shape[1])

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        out = self.session.run(None, {"obs": x.reshape(-1, self.d_in)})[0]
        return out[0] if x.ndim == 1 else out


def load_onnx_policy(path: str | Path, expect_limits: ElevatorLimits | None = None,
                     expect_model: str | None = None) -> OnnxPolicy:
    """Load and verify an ONNX actor written by :func:`save_onnx`; any problem is a
    :class:`PolicyFileError` (one line). ``expect_limits``/``expect_model`` as
    :func:`~rlpilot.autopilot.policy_file.load_policy`'s."""
    p = Path(path)
    model, data = _read_model(p)
    meta_text, digest = _props(p, model)
    try:
        meta = parse_meta(meta_text)
        check_meta(meta)
        model_name = model_of(meta)
        obs = spec_class(models.get(model_name)).from_dict(meta["observation"])
    except ValueError as exc:
        raise PolicyFileError(f"{p}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    if expect_model is not None and model_name != expect_model:
        raise PolicyFileError(f"{p}: expected a {expect_model} policy, got a {model_name} policy")
    layers = list(meta["layers"])
    tensors = _weights(p, model, layers, obs.size, ACTION_DIMS[model_name])
    actual = content_hash(meta_text, tensors)
    if actual != digest:
        raise PolicyFileError(f"{p}: content hash mismatch: file says {digest[:12]:.12}, content is {actual[:12]}")
    weights = [(tensors[f"{i}.weight"], tensors[f"{i}.bias"]) for i in range(len(layers))]
    plain = Policy(weights, layers, meta["output"], meta, digest)
    want = actor_model(plain, meta_text)
    if (list(model.graph.node) != list(want.graph.node) or model.graph.input != want.graph.input
            or model.graph.output != want.graph.output or len(model.graph.initializer) != len(want.graph.initializer)):
        raise PolicyFileError(f"{p}: expected the actor graph its meta describes (layers {layers}, output "
                              f"{meta['output']}), got another graph")
    if expect_limits is not None and not same_limits(expect_limits, plain.limits):
        raise PolicyFileError(f"{p}: elevator limits mismatch: autopilot has {expect_limits.degrees()}, policy has "
                              f"{plain.limits.degrees()} (deg, deg/s, s)")
    return OnnxPolicy(weights, layers, meta["output"], meta, digest, _session(data))


def _session(data: bytes) -> Any:
    try:
        import onnxruntime as ort
    except ImportError:
        raise PolicyFileError(f"expected onnxruntime to fly an ONNX actor, got none installed: {EXTRA_HINT}") from None
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1  # one decision at 100 Hz: no thread pool
    opts.log_severity_level = 3
    return ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
