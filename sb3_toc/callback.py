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

import warnings
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import obs_as_tensor

from sb3_toc.callback_file import read_checkpoint, write_checkpoint
from sb3_toc.callback_replay import ReplayCuriosity
from sb3_toc.callback_rollouts import RolloutCuriosity
from sb3_toc.checks import (
    check_arguments,
    check_two_value_heads,
    check_wrapped_module,
)
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.intrinsic_value import DEFAULT_INTRINSIC_GAMMA, IntrinsicCritic
from sb3_toc.networks import fused_adam_kwargs
from sb3_toc.optim import adam_step, zero_grad
from sb3_toc.replay.ledger import TRAINED_REWARD_KEY, RewardLedger
from sb3_toc.replay.slots import NumpyObs
from sb3_toc.steps import (
    EpisodeReturns,
    RecentValues,
    RolloutTransitions,
    mark_trained_rewards,
)
from sb3_toc.wrapper import CuriosityWrapper

__all__ = ["TRAINED_REWARD_KEY", "CuriosityCallback", "load_reward_ledger"]


def load_reward_ledger(path: str) -> RewardLedger | None:
    """
    :param path: a file :meth:`CuriosityCallback.save` wrote
    :return: its reward ledger (:meth:`RewardLedger.from_file <sb3_toc.RewardLedger.from_file>`)
    """
    return RewardLedger.from_file(path)


class CuriosityCallback(RolloutCuriosity, ReplayCuriosity, BaseCallback):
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
        self._init_replay()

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

    def _on_step(self) -> bool:
        if self.on_policy:
            self._label_rollout_step()
            return True
        # Counted from the model's step, not this learn() call's: a run resumed from a checkpoint keeps the schedule.
        env_steps = self.num_timesteps // self.training_env.num_envs
        if env_steps % self.train_freq == 0 and self._stored_transitions() >= max(self.learning_starts, 1):
            self.train()  # nothing for a module that trains nothing (RE3)
        self._label_new_transitions()
        if self._refreshes() and self.num_timesteps - self.last_refresh_timestep >= self.refresh_freq:
            self.refresh_rewards()
        return True

    def _on_training_end(self) -> None:
        if self._refreshes():
            self.refresh_rewards()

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
            "method": self.curiosity.name,
            "curiosity": self.curiosity.state_dict(),
            "optimizer": None if self.optimizer is None else self.optimizer.state_dict(),
            "rewards": rewards,
            "n_updates": self.n_updates,
            "last_refresh_timestep": self.last_refresh_timestep,
            "intrinsic_critic": self._pending_critic_state if self.critic is None else self.critic.state_dict(),
        }
        write_checkpoint(checkpoint, path)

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
        checkpoint = read_checkpoint(path, self.curiosity.device)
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
