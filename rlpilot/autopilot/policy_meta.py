"""Checks on a policy file's metadata: every value typed, finite and in range.

The meta is JSON text inside the policy file. It is parsed with NaN, Infinity and numbers
that overflow to infinity refused, so every number in it is finite; then each value that
something reads (the observation layout and scaling, the action block, the layers, the
training goal range) is checked for its type and range against the same rules as the
aircraft configuration where the quantity is the same (``rlpilot/sim/aircraft.py``).
Every problem is a :class:`MetaError` whose message is one line naming the key, what was
expected and what came.
"""

from __future__ import annotations

import json
import math
from typing import Any

from rlpilot import models
from rlpilot.autopilot.limits import ACTION_MODES
from rlpilot.autopilot.layouts import LAYOUTS, LONG_LAYOUTS, flies_airspeed, own_policy_files
from rlpilot.sim.actuator import SERVOS
from rlpilot.sim.aircraft import Actuator, ConfigError, Rule, Throttle, Timing, rule_of

ACTIVATIONS = ("relu", "tanh", "none")
#: What a policy file flies: a registered model (``rlpilot.models``; a file without ``model``
#: flies the default one, the pure-pitch model, as every file did before there were two). A
#: model with a throttle flies the ``long_*`` layouts and carries a ``throttle`` block; a model
#: without a flight layer (6dof) has its policy meta checked by its learning layer
#: (``check_policy_meta``).
MODELS = models.names()
#: Outputs (actions) of each model's actor: one per command channel.
ACTION_DIMS = {m.name: m.n_commands for m in models.all_models()}
OUTPUTS = ("tanh", "clip")
#: Most layers and widest layer an actor may have (the shipped ones: 3 layers, 300 wide);
#: its size and cost per decision are bounded too (policy_file.MAX_PARAMETERS, MAX_MACS).
MAX_LAYERS = 8
MAX_WIDTH = 4096


class MetaError(ValueError):
    """Metadata that cannot be flown (one line)."""


#: The observation spec's numbers (rlpilot/autopilot/observation.py, ObservationSpec).
OBSERVATION_RULES = {
    "err_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "q_scale_deg_s": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "goal_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "cmd_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "int_max_deg_s": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "int_band_deg": Rule(lo=0.0, hi=90.0),
    "clip": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "dist_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "dist_tau_s": Rule(lo=0.0, hi=10.0),
    "dist_lag_s": Rule(lo=0.0, hi=10.0),
}
#: The action block (ElevatorLimits, ActionSpec): the aircraft's own rules for the same values.
ACTION_RULES = {
    "limit_deg": rule_of(Actuator, "limit_deg"),
    "rate_limit_deg_s": rule_of(Actuator, "rate_limit_deg_s"),
    "dt_s": rule_of(Timing, "dt_s"),
}
#: The longitudinal observation spec's numbers (LongObservationSpec): every one required.
LONG_OBSERVATION_RULES = {
    "err_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "q_scale_deg_s": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "goal_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "cmd_scale_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "int_max_deg_s": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "int_band_deg": Rule(lo=0.0, hi=90.0, lo_open=True),
    "v_err_scale_m_s": Rule(lo=0.0, hi=100.0, lo_open=True),
    "v_int_max_m_s_s": Rule(lo=0.0, hi=1000.0, lo_open=True),
    "v_int_band_m_s": Rule(lo=0.0, hi=100.0, lo_open=True),
    "throttle_scale": Rule(lo=0.0, hi=1.0, lo_open=True),
    "v_goal_mid_m_s": Rule(lo=0.0, hi=500.0),
    "v_goal_scale_m_s": Rule(lo=0.0, hi=500.0, lo_open=True),
    "clip": Rule(lo=0.0, hi=1000.0, lo_open=True),
}
#: The throttle block (ThrottleLimits): a fraction of full throttle, the aircraft's rules
#: for the rate and the period.
THROTTLE_RULES = {
    "low": Rule(lo=0.0, hi=1.0),
    "high": Rule(lo=0.0, hi=1.0),
    "rate_limit_per_s": rule_of(Throttle, "rate_limit_per_s"),
    "dt_s": rule_of(Timing, "dt_s"),
}
_ANGLE = Rule(lo=-90.0, hi=90.0)
_COEF = Rule(lo=-1e6, hi=1e6)  # the nominal model's k, cm0, cm_alpha, cm_q_eff, cm_de
_COUNT = Rule("int", lo=0)
_NONNEG = Rule(lo=0.0)


def _refuse_constant(name: str) -> Any:
    raise MetaError(f"meta: expected finite numbers, got {name}")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise MetaError(f"meta: expected finite numbers, got {text[:40]}")
    return v


def parse_meta(text: str) -> dict[str, Any]:
    """The meta JSON text as a dict, every number finite."""
    try:
        meta = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except MetaError:
        raise
    except RecursionError:
        raise MetaError("meta: expected a JSON object, got one nested too deep") from None
    except ValueError as exc:
        raise MetaError(f"meta: expected JSON text, got a parse error ({str(exc)[:80]})") from None
    if not isinstance(meta, dict):
        raise MetaError(f"meta: expected a JSON object, got {type(meta).__name__}")
    return meta


def _num(rule: Rule, value: Any, where: str) -> Any:
    try:
        return rule.check(value, where)
    except ConfigError as exc:
        raise MetaError(str(exc)) from None


def _table(meta: dict[str, Any], key: str, where: str = "meta") -> dict[str, Any]:
    v = meta.get(key)
    if not isinstance(v, dict):
        raise MetaError(f"{where} {key}: expected an object, got {_show(v)}")
    return v


def _show(v: Any) -> str:
    return "nothing" if v is None else f"{type(v).__name__} {v!r:.40}"


def _str(value: Any, where: str, choices: tuple[str, ...] | None = None, max_len: int = 200) -> str:
    if not isinstance(value, str) or (choices is not None and value not in choices) \
            or len(value) > max_len:
        want = f"one of {', '.join(choices)}" if choices else f"a string (at most {max_len} characters)"
        raise MetaError(f"{where}: expected {want}, got {_show(value)}")
    return value


def check_observation(obs: Any, where: str = "meta observation") -> None:
    if not isinstance(obs, dict):
        raise MetaError(f"{where}: expected an object, got {_show(obs)}")
    _str(obs.get("layout"), f"{where}.layout", tuple(LAYOUTS))
    known = set(OBSERVATION_RULES) | {"layout", "model"}
    unknown = sorted(set(obs) - known)
    if unknown:
        raise MetaError(f"{where}: unknown key {unknown[0]!r:.40}; expected {', '.join(sorted(known))}")
    for key, rule in OBSERVATION_RULES.items():
        if key in obs:
            _num(rule, obs[key], f"{where}.{key}")
    if obs.get("model") is not None:
        _check_model(obs["model"], f"{where}.model", ("k", "cm0", "cm_alpha", "cm_q_eff", "cm_de"))


def _check_model(model: Any, where: str, names: tuple[str, ...]) -> None:
    """A nominal model of an estimator: 5 numbers, the first > 0 and the last (cm_δe) != 0."""
    if not (isinstance(model, list) and len(model) == 5):
        raise MetaError(f"{where}: expected 5 numbers ({', '.join(names)}), got {_show(model)}")
    first, *_, cm_de = (_num(_COEF, v, f"{where}[{i}]") for i, v in enumerate(model))
    if not (first > 0 and cm_de != 0):
        raise MetaError(f"{where}: expected {names[0]} > 0 and cm_de != 0, got {names[0]} = {first}, "
                        f"cm_de = {cm_de}")


def _exact_keys(block: Any, known: set[str], where: str) -> dict[str, Any]:
    if not isinstance(block, dict):
        raise MetaError(f"{where}: expected an object, got {_show(block)}")
    if set(block) != known:
        extra = sorted(set(block) - known) or sorted(known - set(block))
        raise MetaError(f"{where}: expected the keys {', '.join(sorted(known))}, got "
                        f"{', '.join(sorted(map(str, block)))[:160]} ({extra[0]!r:.40})")
    return block


def check_long_observation(obs: Any, where: str = "meta observation") -> None:
    """A ``long_*`` layout with every number of LongObservationSpec, typed and in range
    (``long_rel`` also its estimator's ``dist_tau_s`` and nominal ``model``; ``long_est``
    those and its thrust observer's ``thrust_tau_s`` and ``axial_model``)."""
    if not isinstance(obs, dict):
        raise MetaError(f"{where}: expected an object, got {_show(obs)}")
    layout = _str(obs.get("layout"), f"{where}.layout", tuple(LONG_LAYOUTS))
    extra = {"dist_tau_s", "model"} if layout in ("long_rel", "long_est") else set()
    extra |= {"thrust_tau_s", "axial_model"} if layout == "long_est" else set()
    obs = _exact_keys(obs, set(LONG_OBSERVATION_RULES) | {"layout"} | extra, where)
    for key, rule in LONG_OBSERVATION_RULES.items():
        _num(rule, obs[key], f"{where}.{key}")
    if extra:
        _num(Rule(lo=0.0, hi=10.0, lo_open=True), obs["dist_tau_s"], f"{where}.dist_tau_s")
        _check_model(obs["model"], f"{where}.model", ("pitch_coef", "cm0", "cm_alpha", "cm_q_c", "cm_de"))
    if "axial_model" in extra:
        _num(Rule(lo=0.0, hi=100.0, lo_open=True), obs["thrust_tau_s"], f"{where}.thrust_tau_s")
        _check_axial(obs["axial_model"], f"{where}.axial_model")


def _check_axial(model: Any, where: str) -> None:
    """The thrust observer's nominal aircraft: 15 numbers, ρS/2, mass, power and the throttle
    rate > 0, the throttle lag >= 0 (rlpilot.autopilot.disturbance)."""
    if not (isinstance(model, list) and len(model) == 15):
        raise MetaError(f"{where}: expected 15 numbers (rho_s/2, mass, g, cl0, cl_alpha, cl_q_c, cl_de, cd0, "
                        f"cd_alpha, k_induced, cd_de, power, v_min, throttle rate, throttle lag), got {_show(model)}")
    vals = [_num(_COEF, v, f"{where}[{i}]") for i, v in enumerate(model)]
    bad = [i for i in (0, 1, 11, 13) if not vals[i] > 0] + ([14] if vals[14] < 0 else [])
    if bad:
        raise MetaError(f"{where}[{bad[0]}]: expected > 0 (>= 0 for the lag), got {vals[bad[0]]}")


def check_throttle(block: Any, where: str = "meta throttle") -> None:
    """The throttle limits block: low < high in 0..1, the rate limit and the period."""
    block = _exact_keys(block, set(THROTTLE_RULES), where)
    for key, rule in THROTTLE_RULES.items():
        _num(rule, block[key], f"{where}.{key}")
    if not block["low"] < block["high"]:
        raise MetaError(f"{where}: expected low < high, got {block['low']!r} and {block['high']!r}")


def model_of(meta: dict[str, Any]) -> str:
    """The model a (checked) meta flies: the default (``pitch``) unless it names another."""
    return _str(meta.get("model", models.DEFAULT), "meta model", MODELS)


def check_action(action: Any, where: str = "meta action") -> None:
    if not isinstance(action, dict):
        raise MetaError(f"{where}: expected an object, got {_show(action)}")
    known = set(ACTION_RULES) | {"mode"}
    if set(action) != known:
        extra = sorted(set(action) - known) or sorted(known - set(action))
        raise MetaError(f"{where}: expected the keys {', '.join(sorted(known))}, got "
                        f"{', '.join(sorted(action))[:120]} ({extra[0]!r:.40})")
    _str(action["mode"], f"{where}.mode", ACTION_MODES)
    for key, rule in ACTION_RULES.items():
        _num(rule, action[key], f"{where}.{key}")


def check_task(task: Any, where: str = "meta task") -> None:
    """The training task: only what the flight computer reads (the goal range flown in
    training, the envelope, the servo) is checked beyond being an object."""
    if not isinstance(task, dict):
        raise MetaError(f"{where}: expected an object, got {_show(task)}")
    if "goal_range_deg" in task:
        g = task["goal_range_deg"]
        if not (isinstance(g, list) and len(g) == 2):
            raise MetaError(f"{where}.goal_range_deg: expected [low, high] in degrees, got {_show(g)}")
        lo, hi = (_num(_ANGLE, v, f"{where}.goal_range_deg[{i}]") for i, v in enumerate(g))
        if not lo < hi:
            raise MetaError(f"{where}.goal_range_deg: expected low < high, got [{lo}, {hi}]")
    if "servo" in task:
        _str(task["servo"], f"{where}.servo", SERVOS)
    if "envelope_deg" in task:
        _num(Rule(lo=0.0, hi=90.0, lo_open=True), task["envelope_deg"], f"{where}.envelope_deg")


def check_meta(meta: dict[str, Any]) -> None:
    """Every value of the meta that something reads, typed and in range."""
    layers = meta.get("layers")
    if not (isinstance(layers, list) and 1 <= len(layers) <= MAX_LAYERS):
        got = f"a list of {len(layers)}" if isinstance(layers, list) else _show(layers)
        raise MetaError(f"meta layers: expected a list of 1..{MAX_LAYERS} activations (MAX_LAYERS), got {got}")
    for i, a in enumerate(layers):
        _str(a, f"meta layers[{i}]", ACTIVATIONS)
    _str(meta.get("output"), "meta output", OUTPUTS)
    for key in ("algo", "preset", "command", "weights", "task_hash"):
        if key in meta:  # a training command names paths: longer
            _str(meta[key], f"meta {key}", max_len=2000 if key == "command" else 200)
    model = models.get(model_of(meta))
    if own_policy_files(model):  # the learning layer checks its policies (the 6-DOF model's)
        check = getattr(model.learning, "check_policy_meta", None)
        if check is None:
            raise MetaError(f"meta model: expected a model with policy files, got {model.name!r} (no training)")
        check(meta)
    elif flies_airspeed(model):
        check_long_observation(meta.get("observation"))
        check_action(meta.get("action"))
        check_throttle(meta.get("throttle"))
        a, t = meta["action"]["dt_s"], meta["throttle"]["dt_s"]
        if a != t:
            raise MetaError(f"meta throttle.dt_s: expected the elevator's period {a!r}, got {t!r}")
    else:
        check_observation(meta.get("observation"))
        check_action(meta.get("action"))
    if "task" in meta:
        check_task(meta["task"])
    if "timesteps" in meta:
        _num(_COUNT, meta["timesteps"], "meta timesteps")
    if "wall_s" in meta:
        _num(_NONNEG, meta["wall_s"], "meta wall_s")
    if "eval" in meta:
        ev = _table(meta, "eval")
        for key, v in ev.items():
            if v is not None:
                _num(Rule(), v, f"meta eval.{key}")
