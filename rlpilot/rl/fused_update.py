"""TD3/DDPG's gradient steps, the same update as stable-baselines3's ``TD3.train`` at a
fraction of its cost on a CPU.

Why: the learner is the cost of training (docs/training.md, "Faster training"), and on a
2-core CPU with a 256×256 critic a good part of SB3's gradient step was not the network's
arithmetic: a replay-buffer draw and ``th.tensor`` copy per minibatch, a per-tensor Adam,
a per-tensor Polyak loop, CAPS' own minibatch, three actor passes and a second backward,
and the critic's weight gradients computed (then thrown away) in the actor's backward.
:meth:`FusedTD3Mixin.train` does the same arithmetic without them:

- all the ``gradient_steps`` minibatches (and CAPS' minibatches) of one call gathered at
  once from the buffer's arrays, with the very random draws ``ReplayBuffer.sample`` would
  make, in its order;
- the critic frozen (``requires_grad_(False)``) while the actor's loss is back-propagated:
  the gradient reaching the actor is the same, the critic's discarded one is not computed;
- CAPS (rl/caps.py) in the actor's loss: one actor pass over the policy minibatch and CAPS'
  three batches together, one backward: ``∇(L_actor + L_CAPS)``, as before;
- Adam's fused kernel (one pass over all tensors, not a few per tensor), Polyak averaging as
  one ``_foreach_lerp_`` (target + τ·(param − target), SB3's ``polyak_update``).

The result is the update SB3 computes, to floating-point rounding, given the same random
state (tests/test_fused_update.py holds it against ``TD3.train`` with CAPS, for DDPG and TD3).
``fused_update = False`` on a model runs SB3's own ``train`` (and CAPS through its optimiser
hook). Anything else than a plain ``ReplayBuffer`` without VecNormalize (a dict, n-step or
memory-optimised buffer) falls back to ``ReplayBuffer.sample`` per minibatch.

Only on verified versions. The update calls torch's private kernels (``_fused_adam_``,
``_foreach_add_``, ``_foreach_lerp_``), reads the optimiser's hook dicts and SB3's private
``_n_updates`` / ``_update_learning_rate``, and copies the order of ``ReplayBuffer.sample``'s
draws: any release of either library may change one of them. So :data:`VERIFIED` lists the
(torch, stable-baselines3) releases (major.minor.patch) on which tests/test_fused_update.py
passed; the installed ones are read once, at import (``importlib.metadata``). On any other
pair a model's ``fused_update`` is False (SB3's own ``train``) and one log line says why.
Setting ``model.fused_update = True`` by hand still forces the fused update (the
equivalence test does, to verify a pair).

To verify a new pair: install it, run ``pytest tests/test_fused_update.py``; if it passes,
add the pair to :data:`VERIFIED` (and, to make it the project's, pin it in requirements.txt).
"""

from __future__ import annotations

import importlib.metadata
import logging
import re
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
import torch.optim.optimizer as _optim_mod
from stable_baselines3.common.buffers import ReplayBuffer


log = logging.getLogger(__name__)

#: the (torch, stable-baselines3) releases on which tests/test_fused_update.py passed
VERIFIED: tuple[tuple[str, str], ...] = (("2.13.0", "2.9.2"),)


def release(version: str) -> tuple[int, int, int] | None:
    """``major.minor.patch`` of a version string (``2.13.0+cpu`` → (2, 13, 0): a local build
    or a pre-release counts as its release; a missing patch is 0); None for a string that
    does not start with one."""
    m = re.match(r"(\d+)\.(\d+)(?:\.(\d+))?", version)
    return (int(m[1]), int(m[2]), int(m[3] or 0)) if m else None


def installed_versions() -> tuple[str, str]:
    """The installed torch and stable-baselines3 versions ("unknown" where not found)."""
    found = []
    for dist in ("torch", "stable-baselines3"):
        try:
            found.append(importlib.metadata.version(dist))
        except importlib.metadata.PackageNotFoundError:
            found.append("unknown")
    return found[0], found[1]


def off_reason(found: tuple[str, str]) -> str | None:
    """None where ``found`` (torch, stable-baselines3) is a verified pair, else the line
    that says why the fused update is off."""
    have = (release(found[0]), release(found[1]))
    if None not in have and have in {(release(t), release(s)) for t, s in VERIFIED}:
        return None
    verified = ", ".join(f"torch {t} / stable-baselines3 {s}" for t, s in VERIFIED)
    return f"fused update off: verified on {verified}, found torch {found[0]} / SB3 {found[1]}: SB3's own update"


class VersionGate:
    """Whether the fused update may run with the ``found`` versions; tells why not once."""

    def __init__(self, found: tuple[str, str]):
        self.found = found
        self.why_off = off_reason(found)
        self._told = False

    def allows(self) -> bool:
        if self.why_off is not None and not self._told:
            self._told = True
            log.warning(self.why_off)
        return self.why_off is None


#: the installed versions, checked once at import
GATE = VersionGate(installed_versions())


def _plain_buffer(buf: Any, vec_normalize: Any) -> bool:
    return (type(buf) is ReplayBuffer and not buf.optimize_memory_usage and vec_normalize is None)


class FusedTD3Mixin:
    """``train()`` for SB3's TD3 and DDPG (with :class:`~rlpilot.rl.caps.CapsMixin`)."""

    fused_update: bool = True

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        if not GATE.allows():  # an unverified torch / SB3 pair: SB3's own train()
            self.fused_update = False

    def _excluded_save_params(self) -> list[str]:
        # decided by the versions that load a checkpoint, not by those that saved it
        return [*super()._excluded_save_params(), "fused_update"]  # type: ignore[misc]

    def _fuse_optimisers(self) -> None:
        """Adam's fused kernel (torch's ``fused=True``: one pass over all tensors; on this
        CPU 3× faster than ``foreach`` for the 256×256 critic, the same update to rounding).
        At every call: loading a checkpoint restores the optimisers' saved param_groups."""
        for opt in (self.actor.optimizer, self.critic.optimizer):  # type: ignore[attr-defined]
            if not isinstance(opt, th.optim.Adam):
                continue
            for g in opt.param_groups:
                if not g.get("fused"):
                    g["fused"], g["foreach"] = True, False

    def _adam_step(self, opt: th.optim.Optimizer, fallback: Any = None) -> None:
        """``opt.step()`` for a fused Adam (see :meth:`_fuse_optimisers`): the very kernel
        calls torch's ``_fused_adam`` makes (one ``_foreach_add_`` of the step counts, one
        ``_fused_adam_``), without the ``Optimizer.step`` wrapper's per-call bookkeeping
        (hooks, profiler record, state look-up per tensor), which cost as much as the
        kernel here. Anything else (state not yet made, amsgrad, maximize, several groups,
        a parameter without a gradient, hooks) goes through ``fallback`` (default ``opt.step``)."""
        groups = opt.param_groups
        g = groups[0]
        params = g["params"]
        ok = (type(opt) is th.optim.Adam and len(groups) == 1 and g.get("fused") and not g["amsgrad"]
              and not g["maximize"] and not g.get("differentiable") and not g.get("decoupled_weight_decay")
              and not opt._optimizer_step_pre_hooks and not opt._optimizer_step_post_hooks
              and not _optim_mod._global_optimizer_pre_hooks
              and not _optim_mod._global_optimizer_post_hooks)
        grads = [p.grad for p in params] if ok else []
        state = [opt.state.get(p) for p in params] if ok else []
        if not ok or any(gr is None or gr.is_sparse for gr in grads) or any(not st for st in state):
            (fallback or opt.step)()
            return
        steps = [st["step"] for st in state]
        th._foreach_add_(steps, 1)
        beta1, beta2 = g["betas"]
        th._fused_adam_(params, grads, [st["exp_avg"] for st in state], [st["exp_avg_sq"] for st in state], [],
                        steps, amsgrad=False, lr=g["lr"], beta1=beta1, beta2=beta2,
                        weight_decay=g["weight_decay"], eps=g["eps"], maximize=False, grad_scale=None, found_inf=None)

    # -- the minibatches ---------------------------------------------------------------
    def _draw(self, buf: ReplayBuffer, n: int, upper: int) -> tuple[np.ndarray, np.ndarray]:
        # ReplayBuffer.sample's two draws (BaseBuffer.sample, then _get_samples), in its order
        return np.random.randint(0, upper, size=n), np.random.randint(0, high=buf.n_envs, size=(n,))

    def _gather(self, buf: ReplayBuffer, inds: np.ndarray, envs: np.ndarray) -> dict[str, th.Tensor]:
        def t(a: np.ndarray) -> th.Tensor:
            return th.from_numpy(np.ascontiguousarray(a)).to(self.device)  # type: ignore[attr-defined]

        done = buf.dones[inds, envs] * (1 - buf.timeouts[inds, envs])
        return {"obs": t(buf.observations[inds, envs, :]), "act": t(buf.actions[inds, envs, :]),
                "next_obs": t(buf.next_observations[inds, envs, :]),
                "done": t(done.reshape(-1, 1).astype(np.float32, copy=False)),
                "rew": t(buf.rewards[inds, envs].reshape(-1, 1))}

    def _minibatches(self, gradient_steps: int, batch_size: int, caps_at: list[bool]) -> list[dict]:
        """One dict per gradient step: ``obs``, ``act``, ``next_obs``, ``done``, ``rew`` (and
        ``caps_obs``, ``caps_next_obs`` where CAPS runs at that step), gathered in one go."""
        buf = self.replay_buffer  # type: ignore[attr-defined]
        if not _plain_buffer(buf, self._vec_normalize_env):  # type: ignore[attr-defined]
            out = []
            for caps in caps_at:
                d = buf.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[attr-defined]
                mb = {"obs": d.observations, "act": d.actions, "next_obs": d.next_observations,
                      "done": d.dones, "rew": d.rewards}
                if getattr(d, "discounts", None) is not None:  # an n-step buffer's γ^n
                    mb["discount"] = d.discounts
                if caps:
                    c = buf.sample(self.caps_batch, env=self._vec_normalize_env)  # type: ignore[attr-defined]
                    mb.update(caps_obs=c.observations, caps_next_obs=c.next_observations)
                out.append(mb)
            return out
        upper = buf.buffer_size if buf.full else buf.pos
        draws, sizes = [], []
        for caps in caps_at:
            draws.append(self._draw(buf, batch_size, upper))
            sizes.append(batch_size)
            if caps:
                draws.append(self._draw(buf, self.caps_batch, upper))  # type: ignore[attr-defined]
                sizes.append(self.caps_batch)  # type: ignore[attr-defined]
        allx = self._gather(buf, np.concatenate([d[0] for d in draws]), np.concatenate([d[1] for d in draws]))
        parts = {k: th.split(v, sizes) for k, v in allx.items()}
        out, j = [], 0
        for caps in caps_at:
            mb = {k: parts[k][j] for k in allx}
            j += 1
            if caps:
                mb.update(caps_obs=parts["obs"][j], caps_next_obs=parts["next_obs"][j])
                j += 1
            out.append(mb)
        return out

    # -- the update -----------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if not self.fused_update or self.critic_batch_norm_stats or self.actor_batch_norm_stats:  # type: ignore[attr-defined]
            return super().train(gradient_steps, batch_size)  # type: ignore[misc]
        actor, critic = self.actor, self.critic  # type: ignore[attr-defined]
        self._fuse_optimisers()
        self.policy.set_training_mode(True)  # type: ignore[attr-defined]
        self._update_learning_rate([actor.optimizer, critic.optimizer])  # type: ignore[attr-defined]
        buf = self.replay_buffer  # type: ignore[attr-defined]
        caps_on = (self.caps_lambda_t > 0 or self.caps_lambda_s > 0) and buf.size() >= 2  # type: ignore[attr-defined]
        n0 = self._n_updates  # type: ignore[attr-defined]
        policy_at = [(n0 + i + 1) % self.policy_delay == 0 for i in range(gradient_steps)]  # type: ignore[attr-defined]
        batches = self._minibatches(gradient_steps, batch_size, [caps_on and p for p in policy_at])
        critic_params = list(critic.parameters())
        targets = list(self.critic_target.parameters()) + list(self.actor_target.parameters())  # type: ignore[attr-defined]
        sources = critic_params + list(actor.parameters())
        # CAPS is in the loss: the actor's optimiser steps without CAPS' hook (rl/caps.py)
        actor_step = getattr(actor.optimizer, "_unwrapped_step", actor.optimizer.step)
        critic_losses, actor_losses, caps_losses = [], [], []
        for mb, policy_step in zip(batches, policy_at):
            self._n_updates += 1  # type: ignore[attr-defined]
            with th.no_grad():
                # SB3's target policy smoothing (DDPG: clipped to 0, still drawn: the same random state)
                noise = mb["act"].clone().data.normal_(0, self.target_policy_noise)  # type: ignore[attr-defined]
                noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)  # type: ignore[attr-defined]
                next_a = (self.actor_target(mb["next_obs"]) + noise).clamp(-1, 1)  # type: ignore[attr-defined]
                next_q = th.cat(self.critic_target(mb["next_obs"], next_a), dim=1)  # type: ignore[attr-defined]
                next_q, _ = th.min(next_q, dim=1, keepdim=True)
                discount = mb.get("discount", self.gamma)  # type: ignore[attr-defined]
                target_q = mb["rew"] + (1 - mb["done"]) * discount * next_q
            current = critic(mb["obs"], mb["act"])
            critic_loss = sum(F.mse_loss(q, target_q) for q in current)
            critic.optimizer.zero_grad()
            critic_loss.backward()
            self._adam_step(critic.optimizer)
            critic_losses.append(critic_loss.detach())
            if not policy_step:
                continue
            pieces = [mb["obs"]]
            if "caps_obs" in mb:  # CAPS' batches beside the policy minibatch, in one actor pass
                co = mb["caps_obs"]
                pieces.append(co)
                if self.caps_lambda_t > 0:  # type: ignore[attr-defined]
                    pieces.append(mb["caps_next_obs"])
                if self.caps_lambda_s > 0:  # type: ignore[attr-defined]
                    pieces.append(co + self.caps_sigma_s * th.randn_like(co))  # type: ignore[attr-defined]
            a_all = actor(th.cat(pieces)) if len(pieces) > 1 else actor(pieces[0])
            chunks = list(th.split(a_all, [x.shape[0] for x in pieces]))
            for p in critic_params:
                p.requires_grad_(False)
            actor_loss = -critic.q1_forward(mb["obs"], chunks[0]).mean()
            for p in critic_params:
                p.requires_grad_(True)
            loss = actor_loss
            if len(chunks) > 1:
                a = chunks[1]
                a_next = chunks[2] if self.caps_lambda_t > 0 else None  # type: ignore[attr-defined]
                a_near = chunks[-1] if self.caps_lambda_s > 0 else None  # type: ignore[attr-defined]
                caps_loss = self.caps_terms(a, a_next, a_near)  # type: ignore[attr-defined]
                loss = loss + caps_loss
                caps_losses.append(caps_loss.detach())
            actor_losses.append(actor_loss.detach())
            actor.optimizer.zero_grad()
            loss.backward()
            self._adam_step(actor.optimizer, actor_step)
            with th.no_grad():
                th._foreach_lerp_(targets, sources, self.tau)  # type: ignore[attr-defined]
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")  # type: ignore[attr-defined]
        if actor_losses:
            self.logger.record("train/actor_loss", float(th.stack(actor_losses).mean()))  # type: ignore[attr-defined]
        self.logger.record("train/critic_loss", float(th.stack(critic_losses).mean()))  # type: ignore[attr-defined]
        if caps_losses:
            self.logger.record("train/caps_loss", float(caps_losses[-1]))  # type: ignore[attr-defined]
