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

Besides SB3's ``train/`` values it logs ``train/entropy``: the minibatch's mean ``-log pi`` of the policy's own
actions, an estimate of the policy's entropy (at most ``dim(action) * log 2`` for a policy on the ``[-1, 1]`` box,
the entropy of uniform random actions). Read beside ``train/ent_coef``: the entropy bonus a step carries in the soft
value is their product, against the rewards times ``reward_scale`` (results/archive/downstream/README.md).

``overlap_env_steps=True`` runs the env step of the next action while the gradient steps run: at the end of each
collection (every ``train_freq`` env steps), the next action is sampled from the policy as it is *before* the
updates and sent with ``VecEnv.step_async``; the updates run while the env steps, and the next collection starts
with ``step_wait``. It pays with envs that step in other processes (``SubprocVecEnv``; with ``DummyVecEnv`` the
step runs in ``step_wait``, after the updates, as without overlap). The cost is a policy lag: the first action of
each collection comes from the policy one round of updates older (with ``train_freq=2``, every other action).
Nothing else changes: the same transitions are stored, labelled and trained on in the same order, and no step
is in flight when ``learn()`` returns, a checkpoint is written or the env is reset.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import MaybeCallback, RolloutReturn, TrainFreq
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn
from torch.nn import functional as F

from sb3_toc.optim import adam_step, zero_grad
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
    :param overlap_env_steps: step the env during the gradient steps (see the module docstring; pays with a
        ``SubprocVecEnv``)
    :param kwargs: SB3 ``SAC``'s other parameters (``use_sde`` is not supported)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"SharedEncoderPolicy": SharedEncoderSACPolicy}
    policy: SharedEncoderSACPolicy

    def __init__(
        self,
        policy: str | type[SharedEncoderSACPolicy],
        env: Any,
        reward_scale: float = 1.0,
        overlap_env_steps: bool = False,
        **kwargs: Any,
    ):
        if not (np.isfinite(reward_scale) and reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive number, got {reward_scale}")
        if not isinstance(overlap_env_steps, bool):
            raise ValueError(f"overlap_env_steps must be True or False, got {overlap_env_steps!r}")
        self.overlap_env_steps = overlap_env_steps
        self._overlapped: _OverlappedVecEnv | None = None
        self._prefetched: tuple[np.ndarray, np.ndarray] | None = None
        if isinstance(policy, str) and policy not in self.policy_aliases:
            raise ValueError(
                f"SharedEncoderSAC has one policy, 'SharedEncoderPolicy' (vector, image and Dict observations "
                f"alike), got {policy!r}"
            )
        if isinstance(policy, type) and not issubclass(policy, SharedEncoderSACPolicy):
            raise ValueError(f"SharedEncoderSAC needs a SharedEncoderSACPolicy, got {policy.__name__}")
        self.reward_scale = float(reward_scale)
        super().__init__(policy, env, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_overlapped", "_prefetched", "_polyak_lists"]

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        # A step sent ahead belongs to the observation it was sampled on: drop it if learn() starts afresh.
        if reset_num_timesteps or self._last_obs is None:
            self._drain_env_step()
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _drain_env_step(self) -> None:
        """Receive and drop the results of a step sent ahead, if one is in flight."""
        if self._overlapped is not None:
            self._overlapped.drain()
        self._prefetched = None

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        SB3's collection; with ``overlap_env_steps``, through a VecEnv wrapper that knows of the step sent ahead,
        which is sent at the end when gradient steps and another collection follow in this ``learn()``.
        """
        collect = super().collect_rollouts
        if not self.overlap_env_steps:
            return collect(env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval)
        if self._overlapped is None or self._overlapped.venv is not env:
            self._drain_env_step()
            self._overlapped = _OverlappedVecEnv(env)
        rollout = collect(
            self._overlapped, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
        )
        updates_follow = self.num_timesteps > 0 and self.num_timesteps > self.learning_starts
        if rollout.continue_training and self.num_timesteps < self._total_timesteps and updates_follow:
            self._prefetched = self._sample_action(learning_starts, action_noise, env.num_envs)
            self._overlapped.send_ahead(self._prefetched[0])
        return rollout

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._prefetched is not None:
            prefetched, self._prefetched = self._prefetched, None
            return prefetched
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """
        SAC updates with one encoder pass per network that reads a frame (see the module docstring).

        SB3's update, in fewer operations and the same values: the entropy coefficient's loss is back-propagated
        with the actor's (their graphs are disjoint: the same gradients) and stepped after it (the coefficient the
        critic target and the actor loss read is taken before its step, as in SB3); the actor's backward pass
        stops at the actor's parameters (SB3 also fills the critics' gradients with it, which the next update's
        ``zero_grad`` discards unread); the Adam steps go through :func:`sb3_toc.optim.adam_step`; a
        parameter-free extractor (the ``state`` preset's) is run once on the next observations for the online and
        the target networks; each loss is read once, for its finiteness check and the log.
        """
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        policy = self.policy
        actor_parameters = [
            parameter
            for group in self.actor.optimizer.param_groups
            for parameter in group["params"]
            if parameter.requires_grad
        ]
        tune_ent_coef = self.ent_coef_optimizer is not None and self.log_ent_coef is not None
        if tune_ent_coef:
            actor_parameters.append(self.log_ent_coef)
        shared_next_features = policy.extractors_are_functions()
        ent_coef_losses, ent_coefs, actor_losses, critic_losses, entropies = [], [], [], [], []

        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

            # Each sampled batch is preprocessed (uint8 images to [0, 1]) once, the next observations for both encoders.
            next_observations = policy.preprocess(replay_data.next_observations)
            features = policy.encoder(policy.preprocess(replay_data.observations))
            actions_pi, log_prob = policy.actor_from_features(features.detach())
            log_prob = log_prob.reshape(-1, 1)
            entropies.append(-log_prob.detach().mean())

            ent_coef_loss = None
            if tune_ent_coef:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with th.no_grad():
                next_features = policy.encoder(next_observations)
                next_actions, next_log_prob = policy.actor_from_features(next_features)
                if shared_next_features:
                    target_features = next_features
                else:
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
            critic_losses.append(self._finite_value("critic loss", critic_loss))
            zero_grad(self.critic.optimizer)
            critic_loss.backward()
            adam_step(self.critic.optimizer)

            min_qf_pi, _ = th.min(
                policy.q_from_features(self.critic, features.detach(), actions_pi), dim=1, keepdim=True
            )
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            actor_losses.append(self._finite_value("actor loss", actor_loss))
            zero_grad(self.actor.optimizer)
            if ent_coef_loss is not None:
                zero_grad(self.ent_coef_optimizer)  # type: ignore[arg-type]
                (actor_loss + ent_coef_loss).backward(inputs=actor_parameters)
                adam_step(self.ent_coef_optimizer)  # type: ignore[arg-type]
            else:
                actor_loss.backward(inputs=actor_parameters)
            adam_step(self.actor.optimizer)

            if gradient_step % self.target_update_interval == 0:
                self._polyak_update()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        if entropies:
            self.logger.record("train/entropy", th.stack(entropies).mean().item())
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
        lists = self.__dict__.get("_polyak_lists")
        if lists is None or lists[0] is not self.critic or lists[1] is not self.critic_target:
            # The parameter lists, made once per pair of networks (walking the module tree costs more than the update).
            online, target = list(self.critic.parameters()), list(self.critic_target.parameters())
            lists = (self.critic, self.critic_target, online, target)
            self.__dict__["_polyak_lists"] = lists
        online, target = lists[2], lists[3]
        with th.no_grad():
            th._foreach_mul_(target, 1 - self.tau)
            th._foreach_add_(target, online, alpha=self.tau)
        polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

    @staticmethod
    def _finite_value(name: str, loss: th.Tensor) -> float:
        """:return: the scalar ``loss`` as a float; :raises FloatingPointError: if it is NaN or infinite"""
        value = loss.item()
        if not math.isfinite(value):
            raise FloatingPointError(
                f"SharedEncoderSAC: the {name} is {value}; check the observations and rewards for NaN / inf "
                f"or lower the learning rate"
            )
        return value


class _OverlappedVecEnv(VecEnvWrapper):
    """
    The training VecEnv as :meth:`SharedEncoderSAC.collect_rollouts` sees it with ``overlap_env_steps``: a step
    sent ahead (:meth:`send_ahead`) is not sent again when the collection steps with the same actions; a reset
    first receives it.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._in_flight: np.ndarray | None = None

    def send_ahead(self, actions: np.ndarray) -> None:
        """Send the step of ``actions`` now (its results come with the next ``step``)."""
        if self._in_flight is not None:
            raise RuntimeError("a step is already in flight: the previous one was sent ahead and never received")
        self.venv.step_async(actions)
        self._in_flight = actions

    def step_async(self, actions: np.ndarray) -> None:
        if self._in_flight is None:
            self.venv.step_async(actions)
        elif actions is not self._in_flight:
            raise RuntimeError("the collection stepped with other actions than those sent ahead")
        self._in_flight = None

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()

    def drain(self) -> None:
        """Receive and drop the results of the step in flight, if any."""
        if self._in_flight is not None:
            self._in_flight = None
            self.venv.step_wait()

    def reset(self) -> VecEnvObs:
        self.drain()
        return self.venv.reset()
