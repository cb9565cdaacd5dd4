"""``rlpilot export POLICY --c DIR``: the whole decision step as dependency-free C99, compiled
here by ``cc`` with a small driver (tools/c_driver.c) that reads recorded frames and writes
commands; its commands (radians, and the throttle) against the Python flight computer's over
10,000 frames recorded from flights of every shipped policy, as tests/test_onnx_export.py
records them.

The C is double precision throughout; the Python flight computer as flown casts the
observation to float32 and runs the actor in float32 (about 1e-7 rad apart). So the 1e-9
agreement is with the Python flight computer evaluated in double: the same observer and
controller code with the observation left in float64 and the actor's forward pass
(:meth:`Policy.act`'s arithmetic) in float64. The float32 one is held to the ONNX bar, 1e-5."""

from __future__ import annotations

import re
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from rlpilot.autopilot import observation
from rlpilot.autopilot.c_export import CExportError, HEADER_NAME, SOURCE_NAME, write_c
from rlpilot.autopilot.policy_file import LongPolicyController
from rlpilot.autopilot.policy_file import Policy, PolicyController, load_policy, save_policy, shipped_policies, \
    shipped_policy
from rlpilot import models
from rlpilot.evaluate.runner import simulate

from support import ENV, RL

ROOT = Path(__file__).resolve().parent.parent
DRIVER = ROOT / "tools" / "c_driver.c"
FRAMES = 10_000
TOL = 1e-9
TOL_FLOAT32 = 1e-5
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]
SHIPPED = ["ddpg.safetensors", "ddpg_seed.safetensors", "ddpg_longitudinal.safetensors"]


@pytest.fixture(scope="module")
def cc() -> str:
    path = shutil.which("cc")
    if path is None:
        pytest.fail("expected a C compiler `cc` on PATH for the C export tests, got none", pytrace=False)
    return path


def export(src: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(RL + ["export", str(src), "--c", str(out)], capture_output=True, text=True, timeout=120,
                          env=ENV)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("c")
    out = {}
    for name in shipped_policies():
        r = export(shipped_policy(name), d / Path(name).stem)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith(f"wrote {d / Path(name).stem / HEADER_NAME} and ")
        assert "double precision C99" in r.stdout
        out[name] = d / Path(name).stem
    return out


def build(cc: str, src_dir: Path, exe: Path, extra: tuple[str, ...] = ()) -> Path:
    r = subprocess.run([cc, *CFLAGS, *extra, "-I", str(src_dir), "-o", str(exe), str(DRIVER),
                        str(src_dir / SOURCE_NAME), "-lm"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and not r.stderr, r.stderr[:2000]
    return exe


class Recorder:
    """A controller that flies ``inner`` and records every call (a reset as None)."""

    def __init__(self, inner):
        self.inner, self.calls, self.name = inner, [], inner.name

    def reset(self):
        self.calls.append(None)
        self.inner.reset()

    def command(self, m, previous):
        self.calls.append((m, previous))
        return self.inner.command(m, previous)


_FLIGHTS: dict[str, list] = {}


def recorded_flights(name: str) -> list:
    """At least FRAMES decisions of the Python flight computer flying the shipped policy
    through the scenarios (gusts, noise, perturbed plants): (measurement, previous), None a reset."""
    if name not in _FLIGHTS:
        pol = load_policy(shipped_policy(name))
        long = pol.meta.get("model") == "longitudinal"
        rec = Recorder(LongPolicyController(pol) if long else PolicyController(pol))
        model = models.get("longitudinal" if long else "pitch")
        names = ("combined", "nominal") if long else ("turbulent", "perturbed", "gusty", "nominal")
        cases = [c for s in names for c in model.evaluation.get_scenario(s).cases]
        for case in cases * 10:
            rec.reset()
            simulate(rec, case, model=model)
            if len(rec.calls) - rec.calls.count(None) >= FRAMES:
                break
        assert len(rec.calls) - rec.calls.count(None) >= FRAMES
        _FLIGHTS[name] = rec.calls
    return _FLIGHTS[name]


def frames(calls: list, long: bool) -> np.ndarray:
    """The driver's records: kind, measurement, goal, previous command."""
    width = 9 if long else 5
    rows = []
    for call in calls:
        if call is None:
            rows.append([0.0] * width)
            continue
        m, prev = call
        if long:
            rows.append([1.0, m.theta_rad, m.q_rad_s, m.airspeed_m_s, m.alpha_rad, m.theta_goal_rad,
                         m.airspeed_goal_m_s, prev[0], prev[1]])
        else:
            rows.append([1.0, m.theta_rad, m.q_rad_s, m.theta_goal_rad, prev])
    return np.array(rows, dtype=np.float64)


def run_c(exe: Path, calls: list, long: bool, tmp: Path) -> np.ndarray:
    fin, fout = tmp / "frames.f64", tmp / "commands.f64"
    frames(calls, long).tofile(fin)
    r = subprocess.run([str(exe), str(fin), str(fout)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return np.fromfile(fout, dtype=np.float64).reshape(-1, 2 if long else 1)


class Float64Actor:
    """:meth:`Policy.act`'s forward pass in float64 (the same weights, promoted)."""

    def __init__(self, policy: Policy):
        self.p, self.w = policy, [(w.astype(np.float64), b.astype(np.float64)) for w, b in policy.weights]

    def act(self, obs):
        x = np.asarray(obs, dtype=np.float64)
        for (w, b), act in zip(self.w, self.p.activations):
            x = x @ w.T + b
            x = np.maximum(x, 0.0) if act == "relu" else (np.tanh(x) if act == "tanh" else x)
        return np.tanh(x) if self.p.output == "tanh" else np.clip(x, -1.0, 1.0)


class _Float64Numpy:
    """numpy, with float32 meaning float64: the observers' final cast left out."""

    float32 = np.float64

    def __getattr__(self, name):
        return getattr(np, name)


@contextmanager
def float64_observations():
    saved = observation.np
    observation.np = _Float64Numpy()
    try:
        yield
    finally:
        observation.np = saved


def python_commands(pol: Policy, calls: list, double: bool) -> np.ndarray:
    """The Python flight computer's command for every recorded step (in double: the
    observation in float64 and the actor in float64; else as flown)."""
    long = pol.meta.get("model") == "longitudinal"
    ctrl = LongPolicyController(pol) if long else PolicyController(pol)
    if double:
        ctrl.policy = Float64Actor(pol)
    out = []
    with float64_observations() if double else _nothing():
        for call in calls:
            if call is None:
                ctrl.reset()
                continue
            out.append(np.atleast_1d(ctrl.command(*call)))
    return np.array(out, dtype=np.float64)


@contextmanager
def _nothing():
    yield


def test_the_double_reference_is_double():
    call = next(c for c in recorded_flights("ddpg.safetensors") if c is not None)
    pol = load_policy(shipped_policy("ddpg.safetensors"))
    seen = []
    ctrl = PolicyController(pol)
    ctrl.policy = Float64Actor(pol)
    with float64_observations():
        ctrl.reset()
        ctrl.command(*call)
        seen.append(ctrl.last_obs)
    assert seen[0].dtype == np.float64
    assert PolicyController(pol).observer.observe(0.1, 0.0, 0.0, 0.0).dtype == np.float32  # restored


@pytest.mark.parametrize("name", SHIPPED)
def test_c_commands_equal_the_python_flight_computers(cc, exported, name, tmp_path):
    assert name in shipped_policies()
    pol = load_policy(shipped_policy(name))
    long = pol.meta.get("model") == "longitudinal"
    calls = recorded_flights(name)
    got = run_c(build(cc, exported[name], tmp_path / "driver"), calls, long, tmp_path)
    ref = python_commands(pol, calls, double=True)
    flown = python_commands(pol, calls, double=False)
    assert got.shape == ref.shape == flown.shape and len(got) >= FRAMES
    assert np.ptp(ref[:, 0]) > 0.05  # flights, not one state
    worst = np.abs(got - ref).max(axis=0)
    assert (worst <= TOL).all(), f"{name}: C vs Python (double) differs by {worst} (elevator rad, throttle)"
    worst32 = np.abs(got - flown).max(axis=0)
    assert (worst32 <= TOL_FLOAT32).all(), f"{name}: C vs Python as flown (float32 actor) differs by {worst32}"


def _variant(pol: Policy, layout: str, rng: np.random.Generator, acts=("tanh", "relu"), output="clip",
             mode=None) -> Policy:
    """A policy of another layout (random weights) with the meta of ``pol``."""
    long = pol.meta.get("model") == "longitudinal"
    spec_of = observation.LongObservationSpec if long else observation.ObservationSpec
    spec = spec_of.from_dict(spec_of.from_dict(dict(pol.meta["observation"], layout=layout)).to_dict())
    meta = dict(pol.meta, observation=spec.to_dict(), layers=list(acts) + ["none"], output=output)
    if mode is not None:
        meta["action"] = dict(pol.meta["action"], mode=mode)
    dims = [spec.size, 24, 16, int(pol.weights[-1][0].shape[0])]
    weights = [((rng.standard_normal((o, i)) * (1.5 / np.sqrt(i))).astype(np.float32),
                (rng.standard_normal(o) * 0.3).astype(np.float32)) for i, o in zip(dims[:-1], dims[1:])]
    return Policy(weights, meta["layers"], output, meta, "0" * 64)


@pytest.mark.parametrize("name, layout, mode", [
    ("ddpg.safetensors", "default", "deflection"), ("ddpg.safetensors", "default_dist", "rate"),
    ("ddpg.safetensors", "seed_goal", "rate"), ("ddpg.safetensors", "seed_qdot", "deflection"),
    ("ddpg_longitudinal.safetensors", "long_default", "deflection"),
    ("ddpg_longitudinal.safetensors", "long_rel", "rate")])
def test_the_other_layouts_equal_the_python_flight_computer(cc, name, layout, mode, tmp_path):
    """The supported layouts no shipped policy uses, on random actors (tanh/relu, clip output)
    over the shipped policy's recorded frames."""
    pol = _variant(load_policy(shipped_policy(name)), layout, np.random.default_rng(len(layout)), mode=mode)
    long = pol.meta.get("model") == "longitudinal"
    write_c(pol, tmp_path / "c", f"random {layout}")
    calls = recorded_flights(name)[:3000]
    got = run_c(build(cc, tmp_path / "c", tmp_path / "driver"), calls, long, tmp_path)
    ref = python_commands(pol, calls, double=True)
    assert np.ptp(ref[:, 0]) > 0.01
    worst = np.abs(got - ref).max(axis=0)
    assert (worst <= TOL).all(), f"{layout}: C vs Python (double) differs by {worst}"


def test_the_generated_c_allocates_nothing_and_compiles_warning_free(cc, exported, tmp_path):
    for name, d in exported.items():
        for f in (HEADER_NAME, SOURCE_NAME):
            text = re.sub(r"/\*.*?\*/", "", (d / f).read_text(), flags=re.S)  # the code, not the comments
            assert not re.search(r"\b(malloc|calloc|realloc|free|alloca|printf|stdio)\b", text), (name, f)
            includes = re.findall(r"#include\s*(\S+)", text)
            assert includes == ([] if f == HEADER_NAME else ["<math.h>", '"rlpilot_policy.h"'])
            assert "static const double WT0[" in text or f == HEADER_NAME
        r = subprocess.run([cc, *CFLAGS, "-pedantic", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes", "-c",
                            str(d / SOURCE_NAME), "-o", str(tmp_path / f"{d.name}.o")], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and r.stderr == "", r.stderr[:2000]
        defined = subprocess.run(["nm", "-g", "--defined-only", str(tmp_path / f"{d.name}.o")], capture_output=True,
                                 text=True).stdout.split()
        undefined = subprocess.run(["nm", "-u", str(tmp_path / f"{d.name}.o")], capture_output=True, text=True).stdout
        assert {"rlpilot_step", "rlpilot_reset"} <= set(defined)
        assert set(re.findall(r"\bU (\w+)", undefined)) <= {"tanh", "fabs", "rint"}, undefined


def test_export_refuses_what_it_cannot_export_in_one_line(exported, tmp_path):
    pol = load_policy(shipped_policy("ddpg_longitudinal.safetensors"))
    raw = _variant(pol, "long_raw", np.random.default_rng(0), acts=("relu", "relu"), output="tanh")
    src = tmp_path / "raw.safetensors"
    save_policy(src, raw.weights, raw.activations, raw.output, {k: v for k, v in raw.meta.items()
                                                               if k not in ("layers", "output")})
    assert load_policy(src).meta["observation"]["layout"] == "long_raw"
    cases = [(src, "expected a policy whose observation layout the C export supports", "got longitudinal layout "
              "'long_raw'"),
             (tmp_path / "run.zip", "expected a policy file (.safetensors) to export --c", "run.zip")]
    for path, want, came in cases:
        r = export(path, tmp_path / "out")
        assert r.returncode == 2 and want in r.stderr and came in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = subprocess.run(RL + ["export", str(shipped_policy()), "--c", str(tmp_path / "out"), "--onnx",
                             str(tmp_path / "x.onnx")], capture_output=True, text=True, timeout=120, env=ENV)
    assert r.returncode == 2 and "expected --c alone, got --c and --onnx" in r.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "x.onnx").exists()
    with pytest.raises(CExportError, match="long_raw"):
        write_c(raw, tmp_path / "direct")


def test_the_docs_example_compiles_against_the_export(cc, exported, tmp_path):
    text = (ROOT / "docs" / "c_export.md").read_text(encoding="utf-8")
    example = next(b for b in re.findall(r"```c\n(.*?)```", text, flags=re.S) if "every_20_ms" in b)
    (tmp_path / "example.c").write_text(example)
    r = subprocess.run([cc, *CFLAGS, "-pedantic", "-I", str(exported["ddpg.safetensors"]), "-c",
                        str(tmp_path / "example.c"), "-o", str(tmp_path / "example.o")], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stderr == "", r.stderr[:2000]
