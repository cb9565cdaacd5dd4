"""Does a training run fit in this machine's memory? Checked before anything is allocated
(``rlpilot train``): a ``buffer_size`` of 10**12 or an ``n_envs`` of 10**7 is a one-line
error naming what it needs and what is available, not a MemoryError traceback minutes in.

The estimate is what SB3 and rlpilot allocate, in float32 (4 bytes):

- off-policy (ddpg, td3, sac): the replay buffer, ``max(buffer_size // n_envs, 1)`` rows of
  ``n_envs`` transitions, each observation and next observation, action, reward, done and
  timeout: ``(2 obs + act + 3)`` floats (SB3's ``ReplayBuffer`` without
  ``optimize_memory_usage``);
- on-policy (ppo, a2c): the rollout buffer, ``n_steps × n_envs`` of observation, action,
  reward, return, episode start, value, log-probability and advantage: ``(obs + act + 6)``;
- per environment: ``ENV_BYTES`` for the batched env's state (measured with tracemalloc: a
  pitch env about 1.9 KiB at its peak, a longitudinal one 2.8 KiB; rounded up), and the
  batched forward pass of actor and critic (their layer widths, a few copies).

Available is ``MemAvailable`` from /proc/meminfo (else ``os.sysconf``'s available pages);
where neither is known the check is skipped.
"""

from __future__ import annotations

import os
from typing import Any

FLOAT_BYTES = 4
ENV_BYTES = 4096          # one environment of the batched env (see the module docstring)
ACTIVATION_COPIES = 2     # a batched forward pass: activations and torch's temporaries
OFF_POLICY = ("ddpg", "td3", "sac")


def available_bytes() -> int | None:
    """Memory available to a new allocation now [bytes], None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def needed_bytes(cfg: Any, obs_dim: int, act_dim: int) -> list[tuple[str, int]]:
    """(what, bytes) of the run's big allocations (see the module docstring)."""
    n = cfg.n_envs
    if cfg.algo in OFF_POLICY:
        rows = max(cfg.buffer_size // n, 1)
        per = 2 * obs_dim + act_dim + 3
        held = "" if rows * n == cfg.buffer_size else f" -> {rows * n} transitions"
        buf = ("replay buffer", f"buffer_size {cfg.buffer_size}{held} × {per} floats", rows * n * per * FLOAT_BYTES)
    else:
        per = obs_dim + act_dim + 6
        buf = ("rollout buffer", f"n_steps {cfg.n_steps} × n_envs {n} × {per} floats",
               cfg.n_steps * n * per * FLOAT_BYTES)
    widths = sum(cfg.actor_net) + sum(cfg.critic_net) + obs_dim + act_dim
    envs = n * (ENV_BYTES + ACTIVATION_COPIES * widths * FLOAT_BYTES)
    return [(f"{buf[0]} ({buf[1]})", buf[2]), (f"environments (n_envs {n})", envs)]


def check_memory(cfg: Any, model_kind: Any, available: int | None = None) -> None:
    """ValueError (one line, both numbers) if the run ``cfg`` of ``model_kind`` cannot fit
    in ``available`` bytes (default: what this machine has available now)."""
    from rlpilot import models
    from rlpilot.rl.task_options import task_of

    task = task_of(model_kind, cfg.task, cfg.env_kwargs)
    obs_dim, act_dim = int(task.observation.size), models.get(model_kind).n_commands
    available = available_bytes() if available is None else available
    if available is None:
        return
    parts = needed_bytes(cfg, obs_dim, act_dim)
    total = sum(b for _, b in parts)
    if total > available:
        shown = " + ".join(f"{what} {_size(b)}" for what, b in parts)
        raise ValueError(f"expected hyper-parameters that fit in memory, got {shown} = {_size(total)} needed, "
                         f"{_size(available)} available (MemAvailable); lower buffer_size or n_envs")


def _size(n: int) -> str:
    for unit, shift in (("TiB", 40), ("GiB", 30), ("MiB", 20)):
        if n >= 1 << shift:
            return f"{n / (1 << shift):.1f} {unit}"
    return f"{n / 1024:.1f} KiB"
