"""
:class:`CuriosityCallback`: trains a curiosity module on replay samples and keeps the rewards in
the replay buffer equal to the current module's intrinsic rewards.

How the rewards SAC trains on are kept fresh (each ``_on_step`` trains the module if due, then
labels the new transitions, then refreshes the stored ones if due):

1. **New transitions.** SB3's ``collect_rollouts`` calls ``callback.on_step()`` after ``env.step()``
   and before storing the transition. ``_on_step`` computes the intrinsic reward of the new
   transitions (batched over the envs, ``s_{t+1}`` taken from ``infos[i]["terminal_observation"]``
   where an episode ended) and overwrites ``locals["rewards"]`` in place, so the buffer stores
   ``extrinsic_coef * r_e + intrinsic_coef * r_i`` (weights set by :class:`CuriosityWrapper`).
2. **Stored transitions.** Every ``refresh_freq`` timesteps, and at the end of ``learn()``, the
   intrinsic reward of every stored transition is recomputed with the current module and
   normaliser, in chunks of ``refresh_batch_size``, and the buffer's rewards are rewritten.

Staleness bound: while ``learn()`` runs, every reward in the buffer was computed by the module
(weights and normaliser) as it was less than ``refresh_freq`` timesteps earlier; after ``learn()``
returns they are exactly the current module's. ``refresh_freq=None`` turns refreshing off
(rewards then stay as computed at insertion).

The buffer stays an ordinary SB3 buffer: the callback reads it by slot (see :mod:`sb3_toc.replay.ledger`)
and keeps the env's own reward of every stored transition in :attr:`CuriosityCallback.rewards`,
a :class:`~sb3_toc.replay.RewardLedger` aligned with the buffer's ``(pos, env)`` slots, so a later
phase relabels the buffer in one call: ``callback.rewards.relabel(model.replay_buffer)``.

Save / resume: :meth:`CuriosityCallback.save` writes one companion file (by convention
``<model_path>_curiosity.pt`` next to ``model.save(model_path)`` and
``model.save_replay_buffer(...)``) holding the module's weights and normalisers, the optimizer and
the reward ledger; :meth:`CuriosityCallback.load` restores them into a callback built around a
module made with the same ``make_curiosity`` arguments.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import obs_as_tensor

from sb3_toc.checks import (
    check_arguments,
    check_model,
    check_on_policy,
    check_replay_buffer,
    check_two_value_heads,
    check_wrapped_module,
)
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.intrinsic_value import DEFAULT_INTRINSIC_GAMMA, IntrinsicCritic
from sb3_toc.networks import fused_adam_kwargs
from sb3_toc.optim import adam_step, zero_grad
from sb3_toc.replay.ledger import TRAINED_REWARD_KEY, RewardLedger, mix_rewards, reward_coefficients
from sb3_toc.replay.slots import NumpyObs, read_transitions, stored_slots
from sb3_toc.steps import (
    EpisodeReturns,
    RecentValues,
    RolloutTransitions,
    copy_obs,
    mark_trained_rewards,
    step_rewards,
    true_next_observations,
    true_terminations,
)
from sb3_toc.wrapper import CuriosityWrapper

__all__ = ["TRAINED_REWARD_KEY", "CuriosityCallback", "load_reward_ledger"]

CHECKPOINT_FORMAT_VERSION = 1


def load_reward_ledger(path: str) -> RewardLedger | None:
    """
    :param path: a file :meth:`CuriosityCallback.save` wrote
    :return: its reward ledger (:meth:`RewardLedger.from_file <sb3_toc.RewardLedger.from_file>`)
    """
    return RewardLedger.from_file(path)


class CuriosityCallback(BaseCallback):
    """
    Train a curiosity module on minibatches of the model's replay buffer (Adam) and make the
    rewards stored in it the module's intrinsic rewards (see the module docstring for the
    mechanism and its staleness bound), for an off-policy model (SAC, TD3, DQN, ...) whose envs are
    wrapped in :class:`~sb3_toc.CuriosityWrapper`.

    **On-policy models** (PPO, A2C; any ``n_envs``): each step's reward is made ``extrinsic_coef * r_e +
    intrinsic_coef * r_i`` before the rollout buffer stores it, so the returns and advantages SB3 computes at the
    end of the rollout are those of the curiosity reward; at the end of each rollout the module trains on the
    rollout's transitions (``gradient_steps`` passes in shuffled minibatches of ``batch_size``, once
    ``learning_starts`` transitions have been collected). ``train_freq``, ``refresh_freq`` and the reward ledger
    are off-policy only (a rollout's rewards are used once). With ``two_value_heads`` (the default for RND), the
    rollout buffer stores the env's own reward instead, and a second critic gives the advantages of a non-episodic
    intrinsic return (:mod:`sb3_toc.intrinsic_value`): the policy follows ``extrinsic_coef * A_E + intrinsic_coef *
    A_I``; without, the intrinsic return is episodic, mixed into the task's.

    .. code-block:: python

        model.learn(2_000, callback=CuriosityCallback(curiosity))

    Logs ``curiosity/<loss name>`` for each of the module's losses (e.g. ``curiosity/touch_loss``,
    ``curiosity/forward_loss``), ``curiosity/intrinsic_reward_mean`` and
    ``curiosity/intrinsic_reward_std`` (over the last ``reward_log_window`` new transitions),
    ``curiosity/ep_task_return_mean`` and ``curiosity/ep_trained_return_mean`` (the returns of the env's
    own reward and of the reward stored for training, over the last 100 episodes, wherever ``Monitor``
    sits: SB3's ``rollout/ep_rew_mean`` reads Monitor, which outside the wrapper sees 0 during an
    intrinsic exploration) and ``curiosity/n_updates``.

    :param curiosity: the module to train (moved to the model's device); ``None``: the module of the first
        training env's :class:`~sb3_toc.CuriosityWrapper` (for configurations that build it by name, e.g. rl-zoo3)
    :param learning_rate: Adam learning rate of the module
    :param batch_size: minibatch size of the module's updates
    :param train_freq: train the module every ``train_freq`` env steps (calls of ``env.step``), counted from the
        model's ``num_timesteps``, so that a ``learn()`` that goes on from a saved model keeps the schedule
    :param gradient_steps: module updates each time it trains
    :param learning_starts: stored transitions needed before the module trains
    :param refresh_freq: recompute the rewards of all stored transitions every ``refresh_freq``
        timesteps (``None``: never)
    :param refresh_batch_size: chunk size of that recomputation
    :param reward_log_window: number of recent intrinsic rewards the logged mean and std are over
    :param episodic: ``None`` (default): ``False`` for off-policy models and ``True`` for on-policy ones.
        ``False``: the intrinsic return is non-episodic, as in RND: an episode that
        terminates (a success, an object out of bounds) is stored as a time-out, so SAC bootstraps through it
        and ending an episode does not forfeit the curiosity to come; the true termination is kept in the
        ledger (:meth:`RewardLedger.relabel` restores it for the task reward). This holds while the trained reward
        has no task part: a step whose extrinsic weight is not 0 (``"extrinsic"`` or ``"mixed"`` mode) keeps its
        termination, and :meth:`set_reward_mode` restores the stored ones when it switches to such a mode.
        ``True``: terminations stay terminations. Time limits are time-outs either way. On-policy models: with two
        value heads the intrinsic return is non-episodic (``None`` or ``False``), else episodic (``None`` or ``True``)
    :param two_value_heads: on-policy models only: a second critic for a non-episodic intrinsic return beside the
        model's for the task return (:mod:`sb3_toc.intrinsic_value`); ``None``: for RND (as its authors train PPO),
        not for the other methods
    :param intrinsic_gamma: the discount of that intrinsic return (RND's 0.99)
    :param verbose: verbosity level
    """

    def __init__(
        self,
        curiosity: CuriosityModule | None = None,
        learning_rate: float = 1e-4,
        batch_size: int = 128,
        train_freq: int = 1,
        gradient_steps: int = 1,
        learning_starts: int = 256,
        refresh_freq: int | None = 1_000,
        refresh_batch_size: int = 256,
        reward_log_window: int = 1_000,
        episodic: bool | None = None,
        two_value_heads: bool | None = None,
        intrinsic_gamma: float = DEFAULT_INTRINSIC_GAMMA,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        positive = {
            "batch_size": batch_size,
            "train_freq": train_freq,
            "refresh_batch_size": refresh_batch_size,
            "reward_log_window": reward_log_window,
            "refresh_freq": 1 if refresh_freq is None else refresh_freq,  # None: never refresh
        }
        non_negative = {"gradient_steps": gradient_steps, "learning_starts": learning_starts}
        check_arguments(curiosity, episodic, learning_rate, positive, non_negative)
        check_two_value_heads(two_value_heads, intrinsic_gamma)
        self.curiosity = curiosity
        self._module_given = curiosity is not None  # else the wrapper's, taken when training starts
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.train_freq = train_freq
        self.gradient_steps = gradient_steps
        self.learning_starts = learning_starts
        self.refresh_freq = refresh_freq
        self.refresh_batch_size = refresh_batch_size
        #: As given (``None``: non-episodic for off-policy models, episodic for on-policy ones; see the class).
        self.episodic_setting = episodic
        self.episodic = bool(episodic)
        self.optimizer: th.optim.Adam | None = None
        # On-policy models (PPO, A2C): the transitions of the rollout under way, which the module trains on at its end.
        self.on_policy = False
        self._rollout = RolloutTransitions()
        #: As given (``None``: for RND); :attr:`critic` is made when an on-policy ``learn()`` starts with two heads.
        self.two_value_heads_setting = two_value_heads
        self.intrinsic_gamma = intrinsic_gamma
        #: The critic of the non-episodic intrinsic return (on-policy models with two value heads), else ``None``.
        self.critic: IntrinsicCritic | None = None
        self._pending_critic_state: dict[str, Any] | None = None
        #: Per-slot rewards of the replay buffer (extrinsic ones included); set when training starts.
        self.rewards: RewardLedger | None = None
        self.n_updates = 0
        self.last_refresh_timestep = 0
        self._buffer_id: int | None = None
        self._pending_optimizer_state: dict[str, Any] | None = None
        self._pending_rewards: RewardLedger | None = None
        # The saved ledger as loaded, written back unchanged by a save() before learn() has applied it.
        self._pending_rewards_state: dict[str, Any] | None = None
        self._recent_rewards = RecentValues(reward_log_window)
        self._returns = EpisodeReturns()
        self._last_timestep: int | None = None  # where the last step was, to see when learn() reset the envs

    @property
    def replay_buffer(self) -> ReplayBuffer:
        """:return: the model's replay buffer"""
        return self.model.replay_buffer  # type: ignore[attr-defined]

    def _init_callback(self) -> None:
        if self.curiosity is None:
            wrapped = self.training_env.env_is_wrapped(CuriosityWrapper)
            if not wrapped[0]:
                raise ValueError("CuriosityCallback made without a module needs envs wrapped in CuriosityWrapper")
            self.curiosity = self.training_env.get_attr("curiosity", indices=[0])[0]
        elif self._module_given:
            check_wrapped_module(self.curiosity, self.training_env)
        wrapped = self.training_env.env_is_wrapped(CuriosityWrapper)
        if any(wrapped):  # the wrappers stop warning that nothing adds the curiosity reward
            self.training_env.env_method("attach_callback", indices=[i for i, flag in enumerate(wrapped) if flag])
        if isinstance(self.model, OnPolicyAlgorithm):
            self._init_on_policy()
            return
        if self.two_value_heads_setting:
            raise ValueError(
                f"two_value_heads=True is for on-policy models (PPO, A2C); {type(self.model).__name__} bootstraps its "
                f"one critic: for a non-episodic intrinsic return leave episodic=None (or False)"
            )
        self.episodic = bool(self.episodic_setting)
        buffer = check_replay_buffer(self.model, self.episodic)
        check_model(self.model, self.curiosity, self.training_env)
        self._prepare_module()
        if self._pending_rewards is not None:
            self._pending_rewards.check_aligned(buffer)
            self.rewards, self._pending_rewards, self._pending_rewards_state = self._pending_rewards, None, None
        elif self.rewards is None or self._buffer_id != id(buffer):
            if buffer.size() > 0:
                raise ValueError(
                    f"the replay buffer already holds {buffer.size() * buffer.n_envs} transitions whose rewards "
                    f"this callback did not label: load the curiosity state saved with it (callback.load)"
                )
            self.rewards = RewardLedger(buffer.buffer_size, buffer.n_envs)
        self.rewards.episodic = self.episodic  # the callback's setting decides the rule, whatever a loaded file said
        self._buffer_id = id(buffer)

    def _init_on_policy(self) -> None:
        """PPO, A2C: each step's reward is labelled before the rollout buffer stores it; the module trains later."""
        two_heads = (
            self.curiosity.name == "rnd" if self.two_value_heads_setting is None else self.two_value_heads_setting
        )
        check_on_policy(self.model, self.episodic_setting, two_heads)
        self.on_policy, self.episodic = True, not two_heads
        check_model(self.model, self.curiosity, self.training_env)
        self._prepare_module()
        self._rollout.clear()
        if not two_heads:
            self.critic = None
        elif self.critic is None or self.critic.model is not self.model:
            self.critic = IntrinsicCritic(self.model, self.intrinsic_gamma)
        if self.critic is not None:
            self.critic.clear()
            if self._pending_critic_state is not None:
                self.critic.load_state_dict(self._pending_critic_state)
                self._pending_critic_state = None

    def _prepare_module(self) -> None:
        """Move the module to the model's device; make its Adam optimizer once, with a loaded state if any."""
        self.curiosity.to(self.model.device)
        if self.optimizer is None and self.curiosity.trains:
            trainable = [parameter for parameter in self.curiosity.parameters() if parameter.requires_grad]
            self.optimizer = th.optim.Adam(trainable, lr=self.learning_rate, **fused_adam_kwargs(th.optim.Adam))
        if self._pending_optimizer_state is not None:
            self.optimizer.load_state_dict(self._pending_optimizer_state)
            self._pending_optimizer_state = None

    def _on_training_start(self) -> None:
        self._check_it_trains(int(self.locals.get("total_timesteps", self.num_timesteps)))
        # learn(reset_num_timesteps=True) restarts the timestep count, and resets the envs: their episodes restart.
        self.last_refresh_timestep = min(self.last_refresh_timestep, self.num_timesteps)
        if self.num_timesteps != self._last_timestep:
            self._returns.restart()
        self._last_timestep = self.num_timesteps

    def _check_it_trains(self, total_timesteps: int) -> None:
        """
        At ``learn()``'s start: refuse a module that can never train (``learning_starts`` beyond what the replay
        buffer holds), warn about one that will not train in this ``learn()`` (``learning_starts`` beyond the
        transitions it will have), each in one line: the rewards would come from an untrained network.
        """
        if not self.curiosity.trains:
            return
        remaining = max(total_timesteps - self.num_timesteps, 0)
        if self.on_policy:
            available, where = self._rollout.collected + remaining, "collected"
        else:
            capacity = self.replay_buffer.buffer_size * self.replay_buffer.n_envs
            if self.learning_starts > capacity:
                raise ValueError(
                    f"CuriosityCallback(learning_starts={self.learning_starts}) can never train: the replay buffer "
                    f"holds at most {capacity} transitions (buffer_size); lower learning_starts or enlarge the buffer"
                )
            available, where = min(self._stored_transitions() + remaining, capacity), "stored"
        if self.learning_starts > available:
            warnings.warn(
                f"CuriosityCallback(learning_starts={self.learning_starts}) will not train in this learn(): by its end "
                f"{available} transitions are {where}, so the curiosity rewards come from an untrained module; lower "
                f"learning_starts or train longer",
                stacklevel=2,
            )

    def _on_rollout_start(self) -> None:
        if self.on_policy:
            self._rollout.clear()
            if self.critic is not None:
                self.critic.clear()

    def _on_rollout_end(self) -> None:
        if self.on_policy:
            if self.critic is not None:  # the advantages first, from the rewards the rollout was labelled with
                for name, value in self.critic.combine_and_train(self.model._last_obs).items():
                    self.logger.record(f"curiosity/{name}", value)
            self._train_on_rollout()

    def _on_step(self) -> bool:
        if self.on_policy:
            self._label_rollout_step()
            return True
        # Counted from the model's step, not this learn() call's: a run resumed from a checkpoint keeps the schedule.
        env_steps = self.num_timesteps // self.training_env.num_envs
        due = env_steps % self.train_freq == 0 and self._stored_transitions() >= max(self.learning_starts, 1)
        if due and self.curiosity.trains:
            self.train()
        self._label_new_transitions()
        if self._refreshes() and self.num_timesteps - self.last_refresh_timestep >= self.refresh_freq:
            self.refresh_rewards()
        return True

    def _refreshes(self) -> bool:
        """:return: whether the stored rewards are refreshed: off-policy, ``refresh_freq`` set, a refreshable module"""
        return self.refresh_freq is not None and not self.on_policy and self.curiosity.refreshable

    def _on_training_end(self) -> None:
        if self._refreshes():
            self.refresh_rewards()

    def _label_rollout_step(self) -> None:
        """
        On-policy: make the reward about to be stored in the rollout buffer the mix of both (before SB3 adds the value
        bootstrap of a time-out and, at the rollout's end, computes returns and advantages from it), and keep the
        transition for the module's training at the end of the rollout. With two value heads the buffer stores the
        env's reward, and the intrinsic critic keeps the intrinsic one with both weights.
        """
        infos, dones = self.locals["infos"], self.locals["dones"]
        extrinsic, extrinsic_coef, intrinsic_coef = step_rewards(infos)
        next_observations = true_next_observations(self.locals["new_obs"], dones, infos)
        observations = copy_obs(self.model._last_obs)  # s_t: SB3 moves _last_obs on after storing the step
        actions = np.array(self.locals["clipped_actions"])  # what the envs carried out
        intrinsic = self._reward(observations, actions, next_observations, new=True)
        rewards: np.ndarray = self.locals["rewards"]
        mixed = mix_rewards(extrinsic, intrinsic, extrinsic_coef, intrinsic_coef)
        if self.critic is None:
            rewards[:] = mixed
        else:
            rewards[:] = extrinsic
            self.critic.record(intrinsic, extrinsic_coef, intrinsic_coef)
        self._rollout.add(observations, actions, next_observations)
        self.curiosity.episode_ends(dones)
        self._log_step(intrinsic, infos, mixed, dones)

    def _train_on_rollout(self) -> None:
        """
        On-policy: ``gradient_steps`` passes over the rollout's transitions in shuffled minibatches of ``batch_size``
        (once ``learning_starts`` transitions have been collected in all), and log the losses.
        """
        transitions = self._rollout.take()
        if transitions is None or self._rollout.collected < self.learning_starts or self.gradient_steps == 0:
            return
        if not self.curiosity.trains:
            return
        assert self.optimizer is not None
        history: dict[str, list[float]] = {}
        batches = self._rollout.minibatches(
            transitions, self.curiosity.device, self.gradient_steps, self.batch_size, seed=int(self.n_updates)
        )
        for batch in batches:
            self._update(*batch, history)
            self.n_updates += 1
        self._log_losses(history)

    def _stored_transitions(self) -> int:
        return self.replay_buffer.size() * self.replay_buffer.n_envs

    def _reward(
        self, observations: NumpyObs, actions: np.ndarray, next_observations: NumpyObs, new: bool
    ) -> np.ndarray:
        """Intrinsic rewards of numpy transitions, computed on the model's device."""
        device = self.curiosity.device
        rewards = self.curiosity.intrinsic_reward(
            obs_as_tensor(observations, device),
            th.as_tensor(actions, device=device),
            obs_as_tensor(next_observations, device),
            update_stats=new,
        )
        return rewards.cpu().numpy()

    def _label_new_transitions(self) -> None:
        """Make the reward about to be stored for each env's new transition include its intrinsic reward."""
        infos, dones = self.locals["infos"], self.locals["dones"]
        extrinsic, extrinsic_coef, intrinsic_coef = step_rewards(infos)
        next_observations = true_next_observations(self.locals["new_obs"], dones, infos)
        # s_t: SB3 moves ``_last_obs`` on to ``new_obs`` only when it stores the transition, after this callback.
        observations = self.model._last_obs
        intrinsic = self._reward(observations, self.locals["buffer_actions"], next_observations, new=True)  # type: ignore[arg-type]
        terminated = true_terminations(dones, infos)
        assert self.rewards is not None
        # The ledger's one termination rule: SB3 stores a step marked "TimeLimit.truncated" as a time-out.
        for index in np.flatnonzero(self.rewards.stores_as_timeout(terminated, extrinsic_coef)):
            infos[index]["TimeLimit.truncated"] = True
        rewards: np.ndarray = self.locals["rewards"]
        rewards[:] = self.rewards.record(
            self.replay_buffer, extrinsic, intrinsic, extrinsic_coef, intrinsic_coef, terminated
        )
        self.curiosity.episode_ends(dones)
        self._log_step(intrinsic, infos, rewards, dones)

    def _log_step(
        self, intrinsic: np.ndarray, infos: list[dict[str, Any]], trained: np.ndarray, dones: np.ndarray
    ) -> None:
        """
        Leave the stored rewards and, at an episode's end, its returns in the infos, for the callbacks after this one
        (:class:`~sb3_toc.steps.EpisodeReturns`, the one place they are summed); log the recent intrinsic rewards and
        episode returns.
        """
        mark_trained_rewards(infos, trained)
        self._recent_rewards.extend(intrinsic)
        self.logger.record("curiosity/intrinsic_reward_mean", self._recent_rewards.mean())
        self.logger.record("curiosity/intrinsic_reward_std", self._recent_rewards.std())
        self._last_timestep = self.num_timesteps
        if self._returns.add(infos, trained, dones):  # recorded when an episode ends: SB3 dumps its logs then
            for kind, values in self._returns.recent.items():
                self.logger.record(f"curiosity/ep_{kind}_return_mean", float(np.mean(values)))

    def train(self) -> None:
        """Run ``gradient_steps`` Adam updates of the module on minibatches of the replay buffer, and log the losses."""
        if not self.curiosity.trains:  # RE3: nothing to train
            return
        assert self.optimizer is not None, "the callback is not initialised: pass it to model.learn()"
        history: dict[str, list[float]] = {}
        for _ in range(self.gradient_steps):
            batch = self.replay_buffer.sample(self.batch_size)
            self._update(batch.observations, batch.actions, batch.next_observations, history)
        self.n_updates += self.gradient_steps
        self._log_losses(history)

    def _update(
        self, observations: Any, actions: th.Tensor, next_observations: Any, history: dict[str, list[float]]
    ) -> None:
        """One Adam update of the module on a minibatch; its losses are appended to ``history``."""
        assert self.optimizer is not None
        losses = self.curiosity.compute_loss(observations, actions, next_observations)
        zero_grad(self.optimizer)
        losses["loss"].backward()
        adam_step(self.optimizer)
        for name, value in self.curiosity.last_loss_values.items():
            history.setdefault(name, []).append(value)

    def _log_losses(self, history: dict[str, list[float]]) -> None:
        """Log the update count and each loss's mean over the updates in ``history``."""
        self.logger.record("curiosity/n_updates", self.n_updates)
        for name, values in history.items():
            self.logger.record(f"curiosity/{name}", float(np.mean(values)))

    def set_reward_mode(self, reward_mode: str, extrinsic_coef: float = 1.0, intrinsic_coef: float = 1.0) -> None:
        """
        Switch what SAC trains on, for the transitions to come and the stored ones: every env's
        :meth:`CuriosityWrapper.set_reward_mode <sb3_toc.CuriosityWrapper.set_reward_mode>`, then
        :meth:`RewardLedger.relabel <sb3_toc.RewardLedger.relabel>` of the replay buffer with the mode's weights.
        Terminations follow the one rule of a non-episodic callback (``episodic=False``): a reward with a task part
        (``"extrinsic"``, or ``"mixed"`` with ``extrinsic_coef`` other than 0) keeps the true terminations, restored in
        the stored transitions, while an intrinsic-only one stores them as time-outs (the two-phase run's switch,
        ``sb3_toc.lab``, relabels the same way). E.g. the downstream phase in one's own loop:

        .. code-block:: python

            callback.set_reward_mode("extrinsic")
            model.learn(50_000, callback=callback, reset_num_timesteps=False)

        :param reward_mode: ``"intrinsic"``, ``"extrinsic"`` or ``"mixed"``
        :param extrinsic_coef: weight of the env's reward in ``"mixed"`` mode
        :param intrinsic_coef: weight of the intrinsic reward in ``"mixed"`` mode
        :raises ValueError: for an unknown mode or a weight that is not finite (nothing is changed)
        """
        assert self.rewards is not None, "the callback is not initialised: pass it to model.learn() first"
        weights = reward_coefficients(reward_mode, extrinsic_coef, intrinsic_coef)
        self.training_env.env_method("set_reward_mode", reward_mode, extrinsic_coef, intrinsic_coef)
        self.rewards.relabel(self.replay_buffer, *weights)

    def refresh_rewards(self) -> None:
        """
        Recompute the intrinsic reward of every stored transition with the current module and rewrite the buffer.

        :raises ValueError: for a module whose rewards cannot be recomputed (``refreshable`` False: E3B's episodic one)
        """
        assert self.rewards is not None, "the callback is not initialised: pass it to model.learn()"
        if not self.curiosity.refreshable:
            raise ValueError(
                f"{self.curiosity.name}'s rewards depend on the episode they were collected in, not on the transition "
                f"alone: they are kept as labelled and cannot be refreshed"
            )
        buffer = self.replay_buffer
        batch_inds, env_inds = stored_slots(buffer)
        for start in range(0, len(batch_inds), self.refresh_batch_size):
            chunk = slice(start, start + self.refresh_batch_size)
            transitions = read_transitions(buffer, batch_inds[chunk], env_inds[chunk])
            self.rewards.rewrite_intrinsic(
                buffer, batch_inds[chunk], env_inds[chunk], self._reward(*transitions, new=False)
            )
        self.last_refresh_timestep = self.num_timesteps

    def save(self, path: str) -> None:
        """
        Write the curiosity state: the module's weights and normalisers, the optimizer, the reward
        ledger (aligned with the replay buffer as it is now: save the buffer at the same time; a ledger
        loaded but not yet applied by ``learn()`` is written back as loaded) and the update counters.

        :param path: the companion file, by convention ``<model_path>_curiosity.pt`` (written into ``<path>.partial``,
            then renamed: a failed write leaves what was at ``path``)
        :raises OSError: naming the file, if it cannot be written (a full disk, a missing folder)
        """
        rewards = self._pending_rewards_state if self.rewards is None else self.rewards.state_dict(self.replay_buffer)
        checkpoint = {
            "format_version": CHECKPOINT_FORMAT_VERSION,
            "method": self.curiosity.name,
            "curiosity": self.curiosity.state_dict(),
            "optimizer": None if self.optimizer is None else self.optimizer.state_dict(),
            "rewards": rewards,
            "n_updates": self.n_updates,
            "last_refresh_timestep": self.last_refresh_timestep,
            "intrinsic_critic": self._pending_critic_state if self.critic is None else self.critic.state_dict(),
        }
        partial = f"{path}.partial"
        try:
            th.save(checkpoint, partial)
            os.replace(partial, path)
        except (OSError, RuntimeError) as error:  # torch reports a full disk as a RuntimeError of its zip writer
            with contextlib.suppress(OSError):
                os.remove(partial)
            reason = (str(error).strip().splitlines() or [type(error).__name__])[-1][:200]
            raise OSError(f"{path} could not be written ({reason}): free some disk space or save elsewhere") from error

    def load(self, path: str) -> None:
        """
        Restore what :meth:`save` wrote. The module's weights load now; the optimizer state and the
        reward ledger are applied when ``learn()`` starts, after checking that the model's replay
        buffer is the one saved with them.

        :param path: the companion file
        :raises ValueError: if the file is not a curiosity checkpoint (garbled, cut short), or is from another format
            version or another method, naming the file
        """
        if self.curiosity is None:
            raise ValueError("load() needs the module to load into: make the callback with CuriosityCallback(module)")
        try:
            checkpoint = th.load(path, map_location=self.curiosity.device, weights_only=True)
        except FileNotFoundError:
            raise
        except Exception as error:  # a garbled or cut file: torch's zip reader, pickle, or a decode error
            reason = (str(error).strip().splitlines() or [""])[0][:200]
            raise ValueError(
                f"{path} is not a curiosity checkpoint ({type(error).__name__}: {reason}): give the file "
                f"CuriosityCallback.save wrote"
            ) from error
        if not isinstance(checkpoint, dict):
            raise ValueError(f"{path} holds a {type(checkpoint).__name__}, not a curiosity checkpoint")
        if checkpoint.get("format_version") != CHECKPOINT_FORMAT_VERSION:
            raise ValueError(
                f"{path} has curiosity checkpoint format {checkpoint.get('format_version')!r}, "
                f"this version reads {CHECKPOINT_FORMAT_VERSION}"
            )
        self.curiosity.load_checkpoint_state(checkpoint["method"], checkpoint["curiosity"])
        self.n_updates = int(checkpoint["n_updates"])
        self.last_refresh_timestep = int(checkpoint["last_refresh_timestep"])
        self._pending_optimizer_state = checkpoint["optimizer"]
        self._pending_critic_state = checkpoint.get("intrinsic_critic")  # absent from files before two value heads
        self._pending_rewards_state = checkpoint["rewards"]
        self._pending_rewards = (
            None if checkpoint["rewards"] is None else RewardLedger.from_state_dict(checkpoint["rewards"])
        )
        self._buffer_id = None
