"""``rlpilot tune``: the thesis' reward search (§6.2.1) as an Optuna study.

Each trial trains the preset with reward weights and hyper-parameters drawn from
:mod:`rlpilot.rl.tune_space` (the preset's own values first: the baseline trial), is scored
by the periodic step-response evaluations of training (the checkpoint score of
models/pitch/bar.py: lower is better, nominal bar first, then off-nominal failures), reports each
evaluation to a median pruner, and records its figures as user attributes. The best trial
is written as a hyper-parameter file for ``rlpilot train --hyperparams FILE``.

The study lives in an RDB storage (SQLite for one machine, PostgreSQL for many): N workers
started with the same command share it; a worker killed mid-trial leaves a trial whose
heartbeat stops, which the next worker to look marks FAIL and retries once.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import shlex
import socket
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from rlpilot import models
from rlpilot.errors import CliError
from rlpilot.rl import tune_space
from rlpilot.rl.train_config import trainable_models

log = logging.getLogger(__name__)


def figures(model: Any) -> tuple[str, ...]:
    """The worst-case figures shown for ``model`` (its learning layer's ``TUNE_FIGURES``;
    all numeric ones are recorded)."""
    return models.get(model).learning.TUNE_FIGURES

#: the study attributes every worker must agree on (set by the first)
STUDY_KEYS = ("model", "algo", "preset", "timesteps", "eval_every", "n_envs", "seed")
MAX_FAILS_IN_A_ROW = 3


# -- storage and study ---------------------------------------------------------------------

def storage_url(url: str) -> str:
    """``url`` as SQLAlchemy will open it: a ``postgresql://`` URL without a driver names
    psycopg2 (SQLAlchemy 2.1 would ask for psycopg 3, which is not installed; psycopg2 is)."""
    import importlib.util

    from sqlalchemy.engine import make_url

    u = make_url(url)
    if u.drivername == "postgresql" and importlib.util.find_spec("psycopg") is None:
        u = u.set(drivername="postgresql+psycopg2")
    return u.render_as_string(hide_password=False)


def dashboard_command(url: str) -> str:
    """The optuna-dashboard command line for the study storage ``url``: the URL rlpilot opens
    (:func:`storage_url`, its driver named), which optuna-dashboard opens too."""
    return f"optuna-dashboard {storage_url(url)}"


def open_storage(url: str, heartbeat_s: int, grace_s: int) -> Any:
    """An Optuna RDB storage with a heartbeat; a trial whose heartbeat is older than
    ``grace_s`` is failed by the next worker that looks, and retried once."""
    import optuna
    import sqlalchemy.exc
    from sqlalchemy.engine import make_url

    try:
        url = storage_url(url)
        u = make_url(url)
    except (sqlalchemy.exc.ArgumentError, ValueError):
        raise CliError(f"expected --storage as an SQLAlchemy URL (sqlite:///runs/tune.db, "
                       f"postgresql://user@host:port/db), got {url!r}") from None
    shown = u.render_as_string(hide_password=True)
    kwargs: dict[str, Any] = {}
    if u.get_backend_name() == "sqlite":
        if u.database and u.database != ":memory:":
            Path(u.database).parent.mkdir(parents=True, exist_ok=True)
    elif u.get_backend_name() == "postgresql":
        kwargs = {"pool_pre_ping": True, "connect_args": {"connect_timeout": 10}}
    else:
        raise CliError(f"expected --storage sqlite:///FILE or postgresql://..., got {shown!r}")
    for attempt in range(3):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=kwargs, heartbeat_interval=heartbeat_s, grace_period=grace_s,
                    heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1))
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
            # N workers started at once on a new database race to create its tables
            if attempt == 2:
                raise
            time.sleep(1.0 + attempt)
        except Exception as exc:  # sqlalchemy / the driver: one line
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise CliError(f"cannot open --storage {shown}: {first}") from None
    raise AssertionError("unreachable")


def open_study(args: argparse.Namespace, storage: Any, cfg: Any, dims: list) -> Any:
    import optuna

    startup = args.startup_trials
    if args.sampler == "random":
        sampler = optuna.samplers.RandomSampler(seed=args.sampler_seed)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(n_startup_trials=startup, multivariate=True,
                                                 constant_liar=True, seed=args.sampler_seed)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=startup, n_warmup_steps=cfg.timesteps // 4)
    try:  # the worker that creates the study enqueues the preset itself as its first trial
        study = optuna.create_study(storage=storage, study_name=args.study, direction="minimize",
                                    sampler=sampler, pruner=pruner)
        study.enqueue_trial(tune_space.defaults(dims), user_attrs={"baseline": True})
    except optuna.exceptions.DuplicatedStudyError:  # the others share it
        study = optuna.load_study(storage=storage, study_name=args.study, sampler=sampler, pruner=pruner)
    want = {"model": args.model, "algo": cfg.algo, "preset": cfg.preset, "timesteps": cfg.timesteps,
            "eval_every": cfg.eval_every, "n_envs": cfg.n_envs, "seed": cfg.seed}
    have = study.user_attrs.get("rlpilot")
    if have is None:
        study.set_user_attr("rlpilot", want)
        study.set_user_attr("space", [d.describe() for d in dims])
    elif any(have.get(k) != want[k] for k in STUDY_KEYS):
        diff = ", ".join(f"{k} {have.get(k)!r} (this command: {want[k]!r})" for k in STUDY_KEYS
                         if have.get(k) != want[k])
        raise CliError(f"study {args.study!r} was created with {diff}; use the same options or another --study")
    return study


def counts(study: Any) -> dict[str, int]:
    from optuna.trial import TrialState

    out = {s.name: 0 for s in TrialState}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] += 1
    return out


# -- one trial ---------------------------------------------------------------------------------

def figures_of(res: dict[str, Any]) -> dict[str, Any]:
    """The worst-case figures of an evaluation result, JSON-safe (non-finite → None)."""
    out: dict[str, Any] = {"score": _finite(res.get("score"))}
    for k, v in (res.get("summary", {}).get("worst") or {}).items():
        if isinstance(v, (int, float)) and not isinstance(v, bool) or v is None:
            out[k] = _finite(v)
    out["bar_ok"] = bool((res.get("bar") or {}).get("ok"))
    return out


def _finite(v: Any) -> Any:
    return None if v is None or not math.isfinite(float(v)) else float(v)


def make_on_eval(trial: Any, record: dict[str, Any]):
    """The training hook for ``trial``: after each evaluation, report the run's best score so
    far (what the trial's value will be: the best checkpoint's) at its step, keep the best
    evaluation's figures as user attributes, end the run when the pruner says so."""
    import optuna

    best = [math.inf]

    def on_eval(num_timesteps: int, res: dict[str, Any]) -> None:
        score = float(res["score"])
        if score < best[0] or not record:
            best[0] = min(best[0], score)
            record.update(figures_of(res), best_step=int(num_timesteps))
            for k, v in record.items():
                trial.set_user_attr(k, v)
        trial.report(best[0], int(num_timesteps))
        if trial.should_prune():
            trial.set_user_attr("pruned_at", int(num_timesteps))
            raise optuna.TrialPruned(f"at step {num_timesteps}: best score {best[0]:.4g}")

    return on_eval


def make_objective(args: argparse.Namespace, cfg: Any, dims: list, root: Path):
    from rlpilot.rl.train import train

    worker = f"{socket.gethostname()}:{os.getpid()}"
    command = "rlpilot tune " + " ".join(shlex.quote(a) for a in sys.argv[2:])

    def objective(trial: Any) -> float:
        trial.set_user_attr("worker", worker)
        params = {d.name: d.suggest(trial) for d in dims}
        tcfg = tune_space.trial_config(cfg, params, args.model)
        trial.set_user_attr("reward", tcfg.env_kwargs["reward"])
        run_dir = root / f"trial_{trial.number}"
        log.info("trial %d (%s): reward %s", trial.number, worker, tcfg.env_kwargs["reward"])
        record: dict[str, Any] = {}
        try:
            rep = train(tcfg, run_dir / "policy.safetensors", run_dir, progress_bar=not args.no_progress,
                        command=f"{command}  # trial {trial.number}", model_kind=args.model,
                        on_eval=make_on_eval(trial, record))
        finally:  # a trial is never resumed: its replay buffer is only disk (tens of MB)
            (run_dir / "replay_buffer.pkl").unlink(missing_ok=True)
        final = figures_of({"score": rep["best_score"], "summary": {"worst": rep["best"]},
                            "bar": {"ok": rep["bar_ok"]}})
        for k, v in dict(final, best_step=rep["best_step"], wall_s=rep["wall_s"],
                         policy=str(run_dir / "policy.safetensors")).items():
            trial.set_user_attr(k, v)
        return float(rep["best_score"])

    return objective


# -- the best trial as a hyper-parameter file ------------------------------------------------

def write_best(study: Any, cfg: Any, model: str, path: Path) -> Any:
    """Write the study's best trial as the model's entry of ``path`` (dump_hyperparams: other
    entries of an existing file stay); the best trial, or None before the first complete one."""
    from rlpilot.rl.hyperparams import dump_hyperparams

    try:
        best = study.best_trial
    except ValueError:  # no complete trial yet
        return None
    a = best.user_attrs
    figs = ", ".join(f"{k} {_fmt(a.get(k))}" for k in figures(model) if k in a) or "figures in the study"
    comment = (f"rlpilot tune: study {study.study_name}, trial {best.number} (best of "
               f"{counts(study)['COMPLETE']} complete), score {best.value:.4g}; {figs}; "
               f"bar {'met' if a.get('bar_ok') else 'not met'}")
    dump_hyperparams(tune_space.trial_config(cfg, best.params, model), models.get(model).env_id, path, comment)
    return best


# -- the worker loop ----------------------------------------------------------------------------

def run_worker(study: Any, objective, target: int, poll_s: float, on_done=None) -> int:
    """Run trials until the study has ``target`` COMPLETE or PRUNED trials. A new trial is
    started only while finished + running < target (or a retry is waiting); otherwise the
    worker waits for the others' running trials, which finish or go stale and come back as
    retries. Returns how many trials this worker ran."""
    import optuna
    from optuna.trial import TrialState

    ran = fails = 0

    def after(st: Any, frozen: Any) -> None:
        nonlocal fails
        fails = fails + 1 if frozen.state == TrialState.FAIL else 0
        if on_done is not None:
            on_done(st, frozen)

    while True:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        c = counts(study)
        done = c["COMPLETE"] + c["PRUNED"]
        if done >= target:
            return ran
        if c["WAITING"] == 0 and done + c["RUNNING"] >= target:
            time.sleep(poll_s)
            continue
        study.optimize(objective, n_trials=1, catch=(Exception,), callbacks=[after])
        ran += 1
        if fails >= MAX_FAILS_IN_A_ROW:
            raise RuntimeError(f"{fails} trials in a row failed in this worker (see the log above)")


# -- summary ----------------------------------------------------------------------------------

def _fmt(v: Any, nd: int = 3) -> str:
    return "-" if v is None else (f"{v:.{nd}g}" if isinstance(v, float) else str(v))


def summary(study: Any, model: Any = models.DEFAULT) -> str:
    from rlpilot.tables import render

    rows = []
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        a, p = t.user_attrs, t.params
        note = "baseline" if a.get("baseline") else ""
        if "failed_trial" in t.system_attrs:
            note = (note + " " if note else "") + f"retry of {t.system_attrs['failed_trial']}"
        if "pruned_at" in a and t.state.name == "PRUNED":
            note = (note + " " if note else "") + f"pruned at {a['pruned_at']}"
        rows.append([t.number, t.state.name, _fmt(t.value if t.value is not None else a.get("score"), 4),
                     *(_fmt(a.get(k)) for k in figures(model)), "met" if a.get("bar_ok") else "-",
                     _fmt(p.get("learning_rate")), _fmt(p.get("gamma")), _fmt(p.get("action_noise")),
                     a.get("worker", "-"), note])
    head = ["trial", "state", "score", "settle s", "overshoot %", "SSE deg", "elev TV deg/s", "bar",
            "lr", "gamma", "noise", "worker", ""]
    return render(head, rows, align=["right", "left", *["right"] * 10, "left"])


def comparison(study: Any, best: Any, model: Any = models.DEFAULT) -> str | None:
    """The best trial's figures beside the baseline's (the preset's own values)."""
    from rlpilot.tables import render

    base = next((t for t in study.get_trials(deepcopy=False)
                 if t.user_attrs.get("baseline") and t.state.name in ("COMPLETE", "PRUNED")), None)
    if best is None or base is None:
        return None
    keys = ["score", *[k for k in figures(model) if k in best.user_attrs or k in base.user_attrs], "bar_ok"]
    rows = [[k, _fmt(base.user_attrs.get(k), 4), _fmt(best.user_attrs.get(k), 4)] for k in keys]
    return render(["figure (worst case)", f"preset (trial {base.number})", f"best (trial {best.number})"],
                  rows, align=["left", "right", "right"])


# -- CLI ----------------------------------------------------------------------------------------

def configure_parser(p: argparse.ArgumentParser) -> None:
    p.epilog = "Search space, objective, pruning and many machines: docs/training.md (rlpilot tune)."
    p.add_argument("--model", choices=trainable_models(), default=models.DEFAULT, help="the task (default pitch)")
    p.add_argument("--algo", default="ddpg", help="ddpg, td3, sac, ppo or a2c (default ddpg)")
    p.add_argument("--preset", default="default", help="the training preset searched around (default default)")
    p.add_argument("--study", required=True, help="study name; workers with the same name and storage share it")
    p.add_argument("--storage", default="sqlite:///runs/tune.db",
                   help="sqlite:///FILE (one machine) or postgresql://user@host:port/db (many); "
                        "default sqlite:///runs/tune.db")
    p.add_argument("--trials", type=int, required=True,
                   help="the study's total target: every worker stops once N trials are COMPLETE or PRUNED "
                        "(failed ones do not count; the baseline trial does); a worker starts a trial only "
                        "while finished + running < N")
    p.add_argument("--timesteps", type=int, default=None, help="environment steps per trial (default: the preset's)")
    p.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (pruning points)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel environments per trial (default: the preset's)")
    p.add_argument("--seed", type=int, default=None, help="training seed of every trial (default 0)")
    p.add_argument("--sampler", choices=("tpe", "random"), default="tpe", help="Optuna sampler (default tpe)")
    p.add_argument("--sampler-seed", type=int, default=None, help="seed of the sampler (default: none)")
    p.add_argument("--startup-trials", type=int, default=5,
                   help="trials before TPE models the space and the median pruner prunes (default 5)")
    p.add_argument("--out-preset", default=None, help="hyper-parameter file of the best trial "
                   "(default runs/tune/STUDY/best.yml)")
    p.add_argument("--run-dir", default=None, help="the trials' run dirs (default runs/tune/STUDY)")
    p.add_argument("--heartbeat-s", type=int, default=60, help="trial heartbeat interval [s] (default 60)")
    p.add_argument("--grace-s", type=int, default=180,
                   help="a running trial with no heartbeat for this long is failed and retried (default 180)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def require_tune_extra() -> None:
    """A one-line CliError where the ``[tune]`` extra (optuna, SQLAlchemy) is not installed."""
    try:
        import optuna  # noqa: F401
        import sqlalchemy  # noqa: F401
    except ModuleNotFoundError as exc:
        raise CliError(f"rlpilot tune needs rlpilot[tune] ({exc.name} is not installed): "
                       f"pip install 'rlpilot[tune]' (in a checkout: pip install -e '.[tune]')") from None


def main(args: argparse.Namespace) -> int:
    require_tune_extra()
    for name in ("trials", "timesteps", "eval_every", "n_envs", "heartbeat_s", "grace_s"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise CliError(f"expected --{name.replace('_', '-')} >= 1, got {v}")
    if args.startup_trials < 0:
        raise CliError(f"expected --startup-trials >= 0, got {args.startup_trials}")
    if args.grace_s <= args.heartbeat_s:
        raise CliError(f"expected --grace-s > --heartbeat-s, got {args.grace_s} <= {args.heartbeat_s}")
    try:
        from rlpilot.rl.train_config import get_train_config

        cfg = get_train_config(args.preset, args.algo, args.model, timesteps=args.timesteps, seed=args.seed,
                               n_envs=args.n_envs, eval_every=args.eval_every)
        dims = tune_space.search_space(cfg, args.model)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    storage = open_storage(args.storage, args.heartbeat_s, args.grace_s)
    study = open_study(args, storage, cfg, dims)
    root = Path(args.run_dir or Path("runs") / "tune" / args.study)
    out = Path(args.out_preset or root / "best.yml")
    print(f"study {args.study}: {counts(study)['COMPLETE']} complete trials of {args.trials}; "
          f"watch it with: {dashboard_command(args.storage)}", flush=True)

    def on_done(st: Any, frozen: Any) -> None:
        if frozen.state.name == "COMPLETE" and st.best_trial.number == frozen.number:
            write_best(st, cfg, args.model, out)

    try:
        ran = run_worker(study, make_objective(args, cfg, dims, root), args.trials, float(args.heartbeat_s), on_done)
    except RuntimeError as exc:
        print(f"rlpilot tune: error: {exc}", file=sys.stderr)
        return 1
    best = write_best(study, cfg, args.model, out)
    print(summary(study, args.model))
    cmp_ = comparison(study, best, args.model)
    if cmp_:
        print(cmp_)
    print(f"this worker ran {ran} trials; " + (f"wrote {out}: trial {best.number}, score {best.value:.4g} "
          f"(rlpilot train --hyperparams {out} --out policies/NAME.safetensors)" if best else "no complete trial yet"))
    return 0
