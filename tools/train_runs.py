"""What tools/reproduce_thesis.py and tools/compare_algos.py share: training runs as
``rlpilot train`` processes (K at once), reading a run back (its periodic evaluations in
progress.csv, its report.json, its policy file) and the median / range cells of the tables.

A run is a directory holding ``policy.safetensors`` (the best checkpoint, as exported), ``train.log``
(the training's stdout and stderr), SB3's ``progress.csv`` and train.py's ``report.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

ROOT = Path(__file__).resolve().parent.parent
#: The periodic evaluation's columns in progress.csv (rl/train.py's callback).
EVAL_KEYS = ("eval/score", "eval/settling_time_s", "eval/overshoot_pct", "eval/sse_deg",
             "eval/elevator_tv_deg_s")


@dataclass
class Run:
    """One training: ``rlpilot train --preset P --algo A --seed S`` into ``run_dir``."""

    algo: str
    seed: int
    run_dir: Path
    preset: str = "default"
    timesteps: int | None = None
    eval_every: int | None = None
    env_kwargs: dict[str, str] = field(default_factory=dict)
    task: str | None = None  # the task preset, where env_kwargs cannot say it (older train CLI)

    @property
    def policy(self) -> Path:
        return self.run_dir / "policy.safetensors"

    def done(self) -> bool:
        """Whether the run already finished with this budget (its report says so)."""
        rep = read_report(self.run_dir)
        return bool(rep) and self.policy.is_file() and rep.get("algo") == self.algo and \
            (self.timesteps is None or rep.get("timesteps", 0) >= self.timesteps)

    def command(self, with_env_kwargs: bool) -> list[str]:
        """The training command. Without ``--env-kwargs`` in this checkout's ``rlpilot train``
        (TrainConfig.env_kwargs, issue 14), the same training through ``train()`` with the
        task preset named (``task``)."""
        if with_env_kwargs or not self.env_kwargs:
            cmd = [sys.executable, "-m", "rlpilot", "train", "--preset", self.preset, "--algo", self.algo,
                   "--seed", str(self.seed), "--out", str(self.policy), "--run-dir", str(self.run_dir),
                   "--no-progress"]
            cmd += ["--timesteps", str(self.timesteps)] if self.timesteps else []
            cmd += ["--eval-every", str(self.eval_every)] if self.eval_every else []
            if self.env_kwargs:
                cmd += ["--env-kwargs", *(f"{k}={v}" for k, v in self.env_kwargs.items())]
            return cmd
        over = dict(task=self.task, seed=self.seed, timesteps=self.timesteps, eval_every=self.eval_every)
        code = ("import logging, sys; logging.basicConfig(level=logging.INFO, format='%(asctime)s %(message)s')\n"
                "from rlpilot.rl.train import get_train_config, train\n"
                f"cfg = get_train_config({self.preset!r}, {self.algo!r}, **{over!r})\n"
                f"train(cfg, {str(self.policy)!r}, {str(self.run_dir)!r}, progress_bar=False, "
                f"command=' '.join(sys.argv))\n")
        return [sys.executable, "-c", code]


def train_has_env_kwargs() -> bool:
    """Whether this checkout's ``rlpilot train`` takes ``--env-kwargs``."""
    from rlpilot.rl import train

    p = argparse.ArgumentParser()
    train.configure_parser(p)
    return "--env-kwargs" in p.format_help()


def train_all(runs: Sequence[Run], jobs: int = 1, log=print) -> list[Run]:
    """Train every run not already done, ``jobs`` at once; returns the failed ones (their
    log's tail printed). The processes inherit this one's niceness."""
    env_kw = train_has_env_kwargs()
    todo = [r for r in runs if not r.done()]
    for r in runs:
        if r not in todo:
            log(f"{r.run_dir}: done already (report.json), not trained again")
    running: list[tuple[Run, subprocess.Popen, Any, float]] = []
    failed: list[Run] = []
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    while todo or running:
        while todo and len(running) < max(1, jobs):
            r = todo.pop(0)
            r.run_dir.mkdir(parents=True, exist_ok=True)
            f = open(r.run_dir / "train.log", "w")
            cmd = r.command(env_kw)
            log(f"train {r.algo} seed {r.seed} -> {r.run_dir}")
            running.append((r, subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env),
                            f, time.perf_counter()))
        time.sleep(0.2)
        for item in list(running):
            r, proc, f, t0 = item
            if proc.poll() is None:
                continue
            running.remove(item)
            f.close()
            if proc.returncode != 0:
                failed.append(r)
                tail = (r.run_dir / "train.log").read_text(errors="replace").strip().splitlines()[-5:]
                log(f"{r.run_dir}: training failed (exit {proc.returncode}):\n  " + "\n  ".join(tail))
            else:
                log(f"{r.run_dir}: done in {time.perf_counter() - t0:.0f} s")
    return failed


def read_report(run_dir: Path) -> dict[str, Any]:
    p = Path(run_dir) / "report.json"
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return {}


def _num(text: str | None) -> float | None:
    if text in (None, "", "-"):
        return None
    try:
        return float(text)
    except ValueError:
        return None


#: rl/train.py's line per periodic evaluation: "eval @STEP (WEIGHTS): score S settle T s,
#: overshoot O %, sse E deg, tv V deg/s" ("-" where a figure has no value: not settled).
EVAL_LINE = re.compile(r"eval @(\d+) \(\w+\): score (\S+) settle (\S+) s, overshoot (\S+) %, "
                       r"sse (\S+) deg, tv (\S+) deg/s")


def read_evals(run_dir: Path) -> list[dict[str, float]]:
    """The periodic evaluations of a run: one dict per evaluation, ``step`` and the
    ``eval/...`` figures (NaN: no value, e.g. not settled in every case). From the run's
    train.log (every evaluation, at its step); without one, from progress.csv's rows that
    carry both an evaluation and ``time/total_timesteps`` (SB3 logs an evaluation at its next
    dump, so the step is that dump's and an evaluation overwritten before it is missing)."""
    out: list[dict[str, float]] = []
    log = Path(run_dir) / "train.log"
    if log.is_file():
        for m in EVAL_LINE.finditer(log.read_text(errors="replace")):
            vals = [_num(x) for x in m.groups()[1:]]
            out.append({"step": float(m.group(1)),
                        **{k: math.nan if v is None else v for k, v in zip(EVAL_KEYS, vals)}})
        if out:
            return out
    p = Path(run_dir) / "progress.csv"
    if not p.is_file():
        return []
    with open(p, newline="") as f:
        for row in csv.DictReader(f):
            score, step = _num(row.get("eval/score")), _num(row.get("time/total_timesteps"))
            if score is None or step is None or (out and out[-1]["step"] == step):
                continue
            out.append({"step": step, **{k: math.nan if _num(row.get(k)) is None else _num(row.get(k))
                                         for k in EVAL_KEYS}})
    return out


# -- table cells ---------------------------------------------------------------------------

def median(values: Iterable[float]) -> float:
    """The median; inf (a case that never settled) counts as the largest value."""
    v = sorted(values)
    if not v:
        return math.nan
    m = len(v) // 2
    if len(v) % 2:
        return v[m]
    return v[m] if math.isinf(v[m]) else (v[m - 1] + v[m]) / 2


def fmt(v: float | None, nd: int = 2, never: str = "never") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if math.isinf(v):
        return never
    if nd == 0 and v != round(v):  # a median of two counts
        return f"{v:.1f}"
    return f"{v:.{nd}f}"


def spread(values: Sequence[float | None], nd: int = 2, never: str = "never") -> str:
    """``median [low–high]`` over seeds (one value: itself)."""
    v = [math.nan if x is None else float(x) for x in values]
    v = [x for x in v if not math.isnan(x)]
    if not v:
        return "–"
    if len(v) == 1 or min(v) == max(v):
        return fmt(v[0], nd, never)
    return f"{fmt(median(v), nd, never)} [{fmt(min(v), nd, never)}–{fmt(max(v), nd, never)}]"


def write_markdown(path: Path, title: str, headers: Sequence[str], rows: Sequence[Sequence[str]],
                   notes: Sequence[str] = ()) -> None:
    lines = [f"# {title}", "", "| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    if notes:
        lines += [""] + list(notes)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
