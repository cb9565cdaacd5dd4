"""CAPS (Mysore et al., 2021): action smoothness built into the actor's loss.

CAPS adds to the actor loss a temporal term ``λ_T·‖π(s_t) − π(s_{t+1})‖`` (consecutive
states should get similar actions) and a spatial term ``λ_S·‖π(s) − π(s̃)‖`` with
``s̃ ~ N(s, σ_S)`` (nearby states should get similar actions).

stable-baselines3 has no CAPS. Rather than forking SB3's ``train()``, :class:`CapsMixin`
wraps the actor optimiser's ``step``: just before each actor update it samples a
minibatch of transitions from the replay buffer, back-propagates the CAPS terms into the
actor's gradients (which already hold the policy-gradient loss), then lets the optimiser
step. The result is exactly ``∇(L_actor + L_CAPS)`` with the CAPS expectation taken over an
independent minibatch of the same buffer. Works with TD3, DDPG (a TD3 in SB3) and SAC. For TD3
and DDPG, rl/fused_update.py computes the same sum in one pass (CAPS' batches beside the
policy minibatch) and one backward; SAC goes through the optimiser hook.
"""

from __future__ import annotations

import torch as th
from stable_baselines3 import DDPG, SAC, TD3

from rlpilot.rl.fused_update import FusedTD3Mixin


class CapsMixin:
    """Adds CAPS to an SB3 off-policy algorithm with an ``actor`` and a replay buffer."""

    caps_lambda_t: float = 0.0
    caps_lambda_s: float = 0.0
    caps_sigma_s: float = 0.05
    caps_batch: int = 128

    def configure_caps(self, lambda_t: float, lambda_s: float, sigma_s: float = 0.05,
                       batch: int = 128) -> None:
        self.caps_lambda_t = float(lambda_t)
        self.caps_lambda_s = float(lambda_s)
        self.caps_sigma_s = float(sigma_s)
        self.caps_batch = int(batch)
        self._install_caps()

    def _excluded_save_params(self) -> list[str]:
        # the training callback's moving-average actor (train.py, ema_steps) is not saved
        return [*super()._excluded_save_params(), "actor_ema"]

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        self._install_caps()

    def _install_caps(self) -> None:
        opt = self.actor.optimizer  # type: ignore[attr-defined]
        if getattr(opt, "_caps_wrapped", False):
            return
        inner = opt.step

        def step(closure=None):
            self._caps_backward()
            return inner(closure) if closure is not None else inner()

        opt.step = step
        opt._caps_wrapped = True
        opt._unwrapped_step = inner  # for rl/fused_update.py, which puts CAPS in the actor's loss

    def _caps_action(self, obs: th.Tensor) -> th.Tensor:
        if isinstance(self, SAC):
            return self.actor(obs, deterministic=True)
        return self.actor(obs)  # type: ignore[attr-defined]

    def caps_terms(self, a: th.Tensor, a_next: th.Tensor | None, a_near: th.Tensor | None) -> th.Tensor:
        """λ_T·mean‖a − a_next‖ + λ_S·mean‖a − a_near‖ (a term whose action is None: 0)."""
        loss = th.zeros((), device=a.device)
        if a_next is not None:
            loss = loss + self.caps_lambda_t * th.linalg.vector_norm(a - a_next, dim=1).mean()
        if a_near is not None:
            loss = loss + self.caps_lambda_s * th.linalg.vector_norm(a - a_near, dim=1).mean()
        return loss

    def _caps_backward(self) -> None:
        if self.caps_lambda_t <= 0 and self.caps_lambda_s <= 0:
            return
        buf = self.replay_buffer  # type: ignore[attr-defined]
        if buf is None or buf.size() < 2:
            return
        data = buf.sample(self.caps_batch, env=self._vec_normalize_env)  # type: ignore[attr-defined]
        obs = data.observations
        a = self._caps_action(obs)
        a_next = self._caps_action(data.next_observations) if self.caps_lambda_t > 0 else None
        a_near = (self._caps_action(obs + self.caps_sigma_s * th.randn_like(obs))
                  if self.caps_lambda_s > 0 else None)
        loss = self.caps_terms(a, a_next, a_near)
        loss.backward()
        self.logger.record("train/caps_loss", float(loss.item()))  # type: ignore[attr-defined]


class CapsDDPG(FusedTD3Mixin, CapsMixin, DDPG):
    """DDPG with CAPS smoothness regularisation."""


class CapsTD3(FusedTD3Mixin, CapsMixin, TD3):
    """TD3 with CAPS smoothness regularisation."""


class CapsSAC(CapsMixin, SAC):
    """SAC with CAPS smoothness regularisation (on its deterministic action)."""
