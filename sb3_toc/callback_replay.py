"""
What :class:`~sb3_toc.CuriosityCallback` does for an off-policy model (SAC, TD3, DQN): each new transition's reward
labelled before the replay buffer stores it (its env's reward kept in the :class:`~sb3_toc.RewardLedger`), the stored
rewards refreshed with the current module, and the switch of reward mode that relabels them. A mixin of the callback,
reading its settings and state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_toc.checks import check_model, check_replay_buffer
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.replay.ledger import RewardLedger, reward_coefficients
from sb3_toc.replay.slots import read_transitions, stored_slots
from sb3_toc.steps import step_rewards, true_next_observations, true_terminations


class ReplayCuriosity:
    """The off-policy half of :class:`~sb3_toc.CuriosityCallback` (see the module docstring)."""

    curiosity: CuriosityModule
    model: Any
    locals: dict[str, Any]
    training_env: Any
    rewards: RewardLedger | None

    @property
    def replay_buffer(self) -> ReplayBuffer:
        """:return: the model's replay buffer"""
        return self.model.replay_buffer  # type: ignore[attr-defined]

    def _init_replay(self) -> None:
        """Off-policy models: check the replay buffer, prepare the module, set up (or apply a loaded) reward ledger."""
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

    def _stored_transitions(self) -> int:
        return self.replay_buffer.size() * self.replay_buffer.n_envs

    def _refreshes(self) -> bool:
        """:return: whether the stored rewards are refreshed: off-policy, ``refresh_freq`` set, a refreshable module"""
        return self.refresh_freq is not None and not self.on_policy and self.curiosity.refreshable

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
