"""``rlpilot export POLICY --onnx X.onnx`` and ``rlpilot autopilot --controller onnx:X.onnx``:
the ONNX actor (onnxruntime, float32) against the numpy one and the whole decision (the
command in radians) against the Python flight computer, over 10,000 frames recorded from
flights of every shipped policy; the file carries the meta and refuses corruption; and the
autopilot flies it in a lockstep sitl flight."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import onnx
import pytest

from rlpilot.autopilot.policy_file import LongPolicyController
from rlpilot.autopilot.make import make_controller
from rlpilot.autopilot.onnx_policy import META_KEY, HASH_KEY, load_onnx_policy, policy_meta_text
from rlpilot.autopilot.policy_file import PolicyController, PolicyFileError, load_policy, shipped_policies, shipped_policy
from rlpilot.errors import CliError
from rlpilot.evaluate import get_scenario, simulate
from support import simulate_long
from rlpilot.link.gcs import GroundStation
from rlpilot.link.trace import read_trace

from support import BAR_SSE_DEG, ENV, RL, finish, free_port, sitl, start_autopilot, wait_for

FRAMES = 10_000
TOL = 1e-5


def export(name: str, out) -> subprocess.CompletedProcess:
    return subprocess.run(RL + ["export", str(shipped_policy(name)), "--onnx", str(out)], capture_output=True,
                          text=True, timeout=120, env=ENV)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("onnx")
    out = {}
    for name in shipped_policies():
        path = d / name.replace(".safetensors", ".onnx")
        r = export(name, path)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith(f"wrote {path}: the actor of ") and "not in the graph" in r.stdout
        out[name] = path
    return out


class Recorder:
    """A controller that flies ``inner`` and records every call (a reset as None)."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []
        self.name = inner.name

    def reset(self):
        self.calls.append(None)
        self.inner.reset()

    def command(self, m, previous):
        self.calls.append((m, previous))
        return self.inner.command(m, previous)


class Tap:
    """A policy's ``act`` that keeps every observation it is handed."""

    def __init__(self, policy, seen: list):
        self.policy, self.seen = policy, seen

    def act(self, obs):
        self.seen.append(np.array(obs, dtype=np.float32))
        return self.policy.act(obs)


def recorded_flights(name: str):
    """At least FRAMES decisions of the Python flight computer, flying the policy through
    the scenarios (gusts, noise, perturbed plants), recorded as (measurement, previous)."""
    pol = load_policy(shipped_policy(name))
    long = pol.meta.get("model") == "longitudinal"
    rec = Recorder(LongPolicyController(pol) if long else PolicyController(pol))
    cases = ([c for s in ("combined", "nominal") for c in get_scenario(s, "longitudinal").cases] if long else
             [c for s in ("turbulent", "perturbed", "gusty", "nominal") for c in get_scenario(s).cases])
    for case in cases * 10:
        rec.reset()
        simulate_long(rec, case) if long else simulate(rec, case)
        if len(rec.calls) - rec.calls.count(None) >= FRAMES:
            return pol, long, rec.calls
    raise AssertionError(f"expected {FRAMES} frames, got {len(rec.calls)}")


@pytest.mark.parametrize("name", ["ddpg.safetensors", "ddpg_seed.safetensors", "ddpg_longitudinal.safetensors"])
def test_onnx_actor_and_command_equal_the_python_flight_computers(exported, name):
    assert name in shipped_policies()
    pol, long, calls = recorded_flights(name)
    onnx_pol = load_onnx_policy(exported[name])
    assert onnx_pol.sha256 == pol.sha256 and onnx_pol.meta == pol.meta
    make = (lambda p: LongPolicyController(p)) if long else PolicyController
    py, ox = make(pol), make(onnx_pol)
    obs: list[np.ndarray] = []
    py.policy = Tap(pol, obs)  # the observations the Python flight computer hands its actor
    worst_cmd, n = 0.0, 0
    for call in calls:
        if call is None:
            py.reset()
            ox.reset()
            continue
        a, b = np.atleast_1d(py.command(*call)), np.atleast_1d(ox.command(*call))
        worst_cmd = max(worst_cmd, float(np.abs(a - b).max()))
        n += 1
    assert n >= FRAMES and len(obs) == n
    assert worst_cmd <= TOL, f"command (rad) differs by {worst_cmd:.3g}"
    obs = np.array(obs)
    assert np.ptp(obs, axis=0).max() > 0.1  # a flight, not one state
    x = obs.astype(np.float32)
    ref, got = pol.act(x), onnx_pol.act(x)
    assert got.shape == ref.shape == (len(x), 2 if long else 1)
    assert np.abs(got - ref).max() <= TOL
    assert np.abs(onnx_pol.act(x[0]) - pol.act(x[0])).max() <= TOL and onnx_pol.act(x[0]).shape == pol.act(x[0]).shape


def test_the_file_carries_the_meta_and_refuses_corruption(exported, tmp_path):
    src = shipped_policy("ddpg.safetensors")
    m = onnx.load(str(exported["ddpg.safetensors"]))
    props = {p.key: p.value for p in m.metadata_props}
    assert props[META_KEY] == policy_meta_text(src)  # the policy file's meta, byte for byte
    assert props[HASH_KEY] == load_policy(src).sha256 and json.loads(props[META_KEY])["layers"]
    assert [n.op_type for n in m.graph.node] == ["Gemm", "Relu", "Gemm", "Relu", "Gemm", "Tanh"]
    data = exported["ddpg.safetensors"].read_bytes()
    cases = {"garbage.onnx": b"\x07not an onnx model at all" * 10, "truncated.onnx": data[: len(data) // 2]}
    w = m.graph.initializer[0]
    raw = bytearray(w.raw_data)
    raw[0] ^= 0x40  # one weight's bit: the hash refuses it
    w.raw_data = bytes(raw)
    cases["weight.onnx"] = m.SerializeToString()
    m2 = onnx.load(str(exported["ddpg.safetensors"]))
    m2.graph.node[1].op_type = "Tanh"  # another activation than the meta's
    cases["graph.onnx"] = m2.SerializeToString()
    m3 = onnx.load(str(exported["ddpg.safetensors"]))
    del m3.metadata_props[:]
    cases["nometa.onnx"] = m3.SerializeToString()
    want = {"garbage.onnx": "do not parse", "truncated.onnx": "", "weight.onnx": "content hash mismatch",
            "graph.onnx": "expected the actor graph its meta describes", "nometa.onnx": "rlpilot_meta"}
    for fname, blob in cases.items():
        p = tmp_path / fname
        p.write_bytes(blob)
        with pytest.raises(PolicyFileError) as e:
            load_onnx_policy(p)
        msg = str(e.value)
        assert "\n" not in msg and str(p) in msg and want[fname] in msg, msg
        r = subprocess.run(RL + ["autopilot", "--controller", f"onnx:{p}", "--run-time-s", "1", "--sim",
                                 f"udpin:127.0.0.1:{free_port()}"], capture_output=True, text=True, timeout=60,
                           env=ENV) if fname == "weight.onnx" else None
        if r is not None:
            assert r.returncode == 2 and "content hash mismatch" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    with pytest.raises(CliError, match="expected a pitch policy, got a longitudinal"):
        make_controller(f"onnx:{exported['ddpg_longitudinal.safetensors']}")


def test_export_refuses_what_it_cannot_export(tmp_path):
    r = subprocess.run(RL + ["export", str(shipped_policy()), "--onnx", str(tmp_path / "x.txt")],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 2 and "expected --onnx to name a .onnx file" in r.stderr
    r = subprocess.run(RL + ["export", str(tmp_path / "run.zip"), "--onnx", str(tmp_path / "x.onnx")],
                       capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 2 and "expected a policy file (.safetensors) to export --onnx" in r.stderr
    assert not (tmp_path / "x.onnx").exists()


@pytest.mark.parametrize("model,policy,goal", [  # the longitudinal flight (24 s) in the slow tier
    ("pitch", "ddpg.safetensors", 3.0),
    pytest.param("longitudinal", "ddpg_longitudinal.safetensors", 2.0, marks=pytest.mark.slow)])
def test_autopilot_flies_the_onnx_actor_in_a_lockstep_sitl_flight(exported, procs, tmp_path, model, policy, goal):
    """The exported file is complete: the autopilot flies it in lockstep (the simulator waits
    for each reply, so the flight is the same on a busy machine) and holds the goal set
    over the GCS link; 10 s simulated, the goal set after 0.5 s."""
    from rlpilot.link.messages import Attitude

    gs = GroundStation("udpin:127.0.0.1:0")
    flag = [] if model == "pitch" else ["--model", model]
    try:
        cli_port = free_port()
        ap, port = start_autopilot(procs, gs, *flag, "--controller", f"onnx:{exported[policy]}", "--gcs",
                                   f"udpout:127.0.0.1:{gs.link.endpoint.local[1]}", "--gcs",
                                   f"udpout:127.0.0.1:{cli_port}")
        s = sitl(procs, "sitl", port, *flag, "--speedup", "2", "--duration", "10", tmp=tmp_path)
        wait_for(gs, lambda m: type(m) is Attitude and m.time_boot_ms >= 500, 30, "sim time 0.5 s")
        out = subprocess.run(RL + ["set-pitch", f"{goal:g}", "--gcs", f"udpin:127.0.0.1:{cli_port}", "--timeout-s",
                                   "5"], capture_output=True, text=True, timeout=60, env=ENV)
        assert out.returncode == 0, out.stderr
        assert finish(s) == 0
        assert procs.stop(ap) == 0
    finally:
        gs.close()
    st = json.loads((tmp_path / "sitl.json").read_text())
    assert st["frames"] == 500 and st["resent"] == 0  # 10 s at 50 Hz, lockstep
    tr = read_trace(tmp_path / "sitl.npz")
    assert abs(np.degrees(tr["theta_rad"][-50:]) - goal).max() < BAR_SSE_DEG
    assert f"flying onnx:{exported[policy]}" in ap.log.read_text()
