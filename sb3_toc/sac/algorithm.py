"""
:class:`SharedEncoderSAC`: SB3's SAC with one image encoder shared by the actor and the critics
(:class:`~sb3_toc.sac.policies.SharedEncoderSACPolicy`), and a reward scale.

It is SB3's ``SAC`` (same collection, entropy tuning, twin critics, target networks, logging, save
and load) with its ``train()`` rewritten so that each sampled frame is encoded once per network that
needs it. Per gradient step:

1. ``f = enc(s)`` with gradient (the only pass that back-propagates into the encoder);
2. without gradient: ``enc(s')`` for the next action and ``enc_target(s')`` for the target critics;
3. the actor and the entropy coefficient read ``f.detach()``; the critic loss trains the critic heads
   and the encoder through ``f``; the actor loss reads the critics on ``f.detach()``.

SB3's ``SAC.train`` runs five encoder passes per step, three of them with gradient. The update is
the same soft actor-critic update except that the actor's gradient does not reach the encoder,
as in SAC-AE and DrQ (Yarats et al.), where this is what made image SAC stable.

``reward_scale`` multiplies the rewards in the critic target (the paper's SAC table uses 100).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_toc.sac.policies import SharedEncoderSACPolicy


class SharedEncoderSAC(SAC):
    """
    Soft actor-critic with a shared, critic-trained image encoder (see the module docstring).

    .. code-block:: python

        model = SharedEncoderSAC("SharedEncoderPolicy", env, batch_size=64, train_freq=2)

    :param policy: ``"SharedEncoderPolicy"`` (:class:`~sb3_toc.sac.policies.SharedEncoderSACPolicy`, for vector,
        image and Dict observations alike) or a subclass of it; SB3's names (``"MultiInputPolicy"``, ...) are
        refused rather than silently meaning this one policy
    :param env: the environment
    :param reward_scale: factor applied to the rewards in the critic's target (must be positive)
    :param kwargs: SB3 ``SAC``'s other parameters (``use_sde`` is not supported)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"SharedEncoderPolicy": SharedEncoderSACPolicy}
    policy: SharedEncoderSACPolicy

    def __init__(self, policy: str | type[SharedEncoderSACPolicy], env: Any, reward_scale: float = 1.0, **kwargs: Any):
        if not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive number, got {reward_scale}")
        if isinstance(policy, str) and policy not in self.policy_aliases:
            raise ValueError(
                f"SharedEncoderSAC has one policy, 'SharedEncoderPolicy' (vector, image and Dict observations "
                f"alike), got {policy!r}"
            )
        if isinstance(policy, type) and not issubclass(policy, SharedEncoderSACPolicy):
            raise ValueError(f"SharedEncoderSAC needs a SharedEncoderSACPolicy, got {policy.__name__}")
        self.reward_scale = float(reward_scale)
        super().__init__(policy, env, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC updates with one encoder pass per network that reads a frame (see the module docstring)."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        policy = self.policy
        ent_coef_losses, ent_coefs, actor_losses, critic_losses = [], [], [], []

        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

            # Each sampled batch is preprocessed (uint8 images to [0, 1]) once, the next observations for both encoders.
            next_observations = policy.preprocess(replay_data.next_observations)
            features = policy.encoder(policy.preprocess(replay_data.observations))
            actions_pi, log_prob = policy.actor_from_features(features.detach())
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with th.no_grad():
                next_features = policy.encoder(next_observations)
                next_actions, next_log_prob = policy.actor_from_features(next_features)
                target_features = self.critic_target.features_extractor(next_observations)
                next_q_values = policy.q_from_features(self.critic_target, target_features, next_actions)
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                rewards = self.reward_scale * replay_data.rewards
                target_q_values = rewards + (1 - replay_data.dones) * discounts * next_q_values

            current_q_values = policy.q_from_features(self.critic, features, replay_data.actions)
            critic_loss = 0.5 * sum(
                F.mse_loss(current_q_values[:, index : index + 1], target_q_values)
                for index in range(current_q_values.shape[1])
            )
            assert isinstance(critic_loss, th.Tensor)
            self._check_finite("critic loss", critic_loss)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            min_qf_pi, _ = th.min(
                policy.q_from_features(self.critic, features.detach(), actions_pi), dim=1, keepdim=True
            )
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            self._check_finite("actor loss", actor_loss)
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                self._polyak_update()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))

    def _polyak_update(self) -> None:
        """
        The target critics' soft update, ``target = (1 - tau) * target + tau * online`` over every parameter, as
        SB3's ``polyak_update`` computes it (the same two operations, so the same values) in two multi-tensor
        calls instead of a Python loop over the tensors; batch-norm statistics, if any, are copied.
        """
        with th.no_grad():
            online, target = list(self.critic.parameters()), list(self.critic_target.parameters())
            th._foreach_mul_(target, 1 - self.tau)
            th._foreach_add_(target, online, alpha=self.tau)
        polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

    @staticmethod
    def _check_finite(name: str, loss: th.Tensor) -> None:
        if not th.isfinite(loss):
            raise FloatingPointError(
                f"SharedEncoderSAC: the {name} is {loss.item()}; check the observations and rewards for NaN / inf "
                f"or lower the learning rate"
            )
