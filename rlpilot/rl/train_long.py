"""``rlpilot train --model longitudinal``: what the longitudinal task adds to the training loop
of :mod:`rlpilot.rl.train` (which is the same: the SB3 model, CAPS, the moving-average actor,
the checkpoint ranking, ``--resume``, ``--stop-at-bar``, the export).

- presets as data (:data:`LONG_TRAIN_PRESETS`): ``default`` per algorithm, on the task
  preset ``train`` of rl/long_task.py (the pitch default's hyper-parameters; the task's
  observation, reward, randomisation and goals are the task's);
- the batched env (:class:`~rlpilot.rl.long_vec_env.LongVecEnv`);
- the policy file's meta: ``"model": "longitudinal"``, the ``long_*`` observation layout,
  the elevator block ``action`` and the ``throttle`` block;
- the checkpoint ranking: the policy bar of issue 12 (:mod:`rlpilot.evaluate.long_quality`)
  on the longitudinal ``nominal`` scenario, and for a candidate that meets it the
  off-nominal bar on ``perturbed`` and ``gusty``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

from rlpilot.rl.train_config import ALGOS, TrainConfig

LONG_MODEL = "longitudinal"
LONG_PRESETS = ("default",)

# γ 0.98, the pitch default's. (With the airspeed error alone in the reward, 0.98 had not
# learned which way the throttle moves the airspeed by 180k steps and 0.99 was used; the
# training reward's v_progress term makes that signal immediate, and 0.99 was no better
# with it: docs/training.md, "Runs".)
# 700k steps: seed 2 met the policy bar at 395k, seed 0 at 645k (docs/training.md, "Runs").
_LONG_OFF = dict(task="train", gamma=0.98, timesteps=700_000, eval_every=5_000, ema_steps=5_000,
                 caps_lambda_t=0.5, caps_lambda_s=0.5)

LONG_TRAIN_PRESETS: dict[tuple[str, str], TrainConfig] = {
    ("default", "ddpg"): TrainConfig(algo="ddpg", **_LONG_OFF),
    ("default", "td3"): TrainConfig(algo="td3", **_LONG_OFF),
    ("default", "sac"): TrainConfig(algo="sac", **_LONG_OFF),
    ("default", "ppo"): TrainConfig(algo="ppo", task="train", learning_rate=3e-4, n_envs=16,
                                    n_steps=256, batch_size=512, timesteps=2_000_000, eval_every=20_000),
    ("default", "a2c"): TrainConfig(algo="a2c", task="train", learning_rate=7e-4, n_envs=16,
                                    n_steps=8, timesteps=2_000_000, eval_every=20_000),
}


def get_long_train_config(preset: str, algo: str, **overrides: Any) -> TrainConfig:
    if preset not in LONG_PRESETS:
        raise ValueError(f"expected --preset in {', '.join(LONG_PRESETS)} for --model longitudinal, "
                         f"got {preset!r} (the seed preset is the thesis' pure-pitch agent)")
    if algo not in ALGOS:
        raise ValueError(f"expected --algo in {', '.join(ALGOS)}, got {algo!r}")
    cfg = LONG_TRAIN_PRESETS[(preset, algo)]
    clean = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(cfg, **clean) if clean else cfg


def long_policy_meta(cfg: TrainConfig, command: str | None = None) -> dict[str, Any]:
    """The meta of a longitudinal policy file trained with ``cfg``."""
    from rlpilot.autopilot.limits import ThrottleLimits
    from rlpilot.sim.aircraft import default_config

    task = long_task_of(cfg)
    ac = default_config()
    thr = ThrottleLimits.from_config(ac)
    task_d = json.loads(json.dumps(dataclasses.asdict(task)))
    meta: dict[str, Any] = {
        "model": LONG_MODEL,
        "algo": cfg.algo,
        "preset": cfg.preset,
        "task": task_d,
        "observation": task.observation.to_dict(),
        "action": {"mode": task.action_mode, "limit_deg": ac.actuator.limit_deg,
                   "rate_limit_deg_s": ac.actuator.rate_limit_deg_s, "dt_s": ac.timing.dt_s},
        "throttle": {"low": thr.low, "high": thr.high, "rate_limit_per_s": thr.rate_limit_per_s,
                     "dt_s": thr.dt_s},
    }
    meta["task_hash"] = hashlib.sha256(json.dumps(task_d, sort_keys=True).encode()).hexdigest()[:16]
    meta.update({"train": cfg.to_dict(), "command": command or ""})
    return meta


def evaluate_long_model(model: Any, meta: dict[str, Any],
                        off_nominal: tuple[str, ...] | None = ("perturbed", "gusty")) -> dict[str, Any]:
    """As :func:`rlpilot.rl.train.evaluate_model` for a longitudinal model: each candidate
    (actor, target actor, moving average) flies the longitudinal ``nominal`` scenario; the
    score is the policy bar's (0 = met), +1 unless met; a candidate that meets it also
    flies ``off_nominal`` and scores 0.02 × its off-nominal penalty on top."""
    from rlpilot.autopilot.policy_speed import LongPolicyController
    from rlpilot.evaluate.long_quality import (check_long, long_off_nominal_failures,
                                               long_off_nominal_penalty, long_score)
    from rlpilot.evaluate.long_runner import run_long_scenario
    from rlpilot.evaluate.runner import jsonable
    from rlpilot.rl.evaluation import better_candidate
    from rlpilot.rl.export import WHICH, to_policy

    best = None
    for which in WHICH:
        if which != "actor" and getattr(model, which, None) is None:
            continue
        pol = to_policy(model, meta, which)
        c = check_long(run_long_scenario(LongPolicyController(pol), "nominal", keep_traces=False))
        score = long_score(c) + (0.0 if c["ok"] else 1.0)
        off = within = None
        if off_nominal and c["ok"]:
            flown = [r for sc in off_nominal for r in run_long_scenario(LongPolicyController(pol), sc)]
            off = long_off_nominal_penalty(flown)
            score += 0.02 * min(off, 20.0)
            within = f"{len(flown) - long_off_nominal_failures(flown)} of {len(flown)}"
        items = {k: v for k, v in c.items() if isinstance(v, dict)}
        res = {"summary": {"worst": jsonable({k: v["value"] for k, v in items.items()})}, "score": score,
               "bar": jsonable({"ok": c["ok"], **items}), "weights": which, "off_nominal_penalty": off,
               "off_nominal_within": within}
        best = better_candidate(best, res)
    return best


def show_long(res: dict[str, Any]) -> str:
    """One line of a longitudinal evaluation's worst figures."""
    w = res["summary"]["worst"]

    def f(k: str, nd: int = 2) -> str:
        v = w.get(k)
        return "-" if v is None else f"{v:.{nd}f}"

    return (f"settle {f('theta_settle_s')} s, OS {f('theta_overshoot_pct')} %, SSE {f('theta_sse_deg', 3)} deg, "
            f"|dV| {f('v_dev_max_m_s')} m/s, speed settle/limit {f('speed_settle_vs_limit')}, "
            f"V SSE {f('v_sse_m_s', 3)} m/s, TV {f('elevator_tv_deg_s')} deg/s, thr TV {f('throttle_tv_per_s', 3)}/s"
            + (f", off-nominal cases within {res['off_nominal_within']}" if res.get("off_nominal_within") else ""))


def long_task_of(cfg: TrainConfig) -> Any:
    """The LongTaskConfig ``cfg`` trains on: the preset ``cfg.task`` with ``cfg.env_kwargs``."""
    from rlpilot.rl.task_options import task_of

    return task_of("longitudinal", cfg.task, cfg.env_kwargs)


def make_long_env(cfg: TrainConfig) -> Any:
    from rlpilot.rl.long_vec_env import LongVecEnv

    return LongVecEnv(cfg.n_envs, long_task_of(cfg), seed=cfg.seed * 1000)
