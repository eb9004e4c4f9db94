"""
What :class:`~sb3_toc.CuriosityCallback` does for an on-policy model (PPO, A2C): each step's reward labelled before
the rollout buffer stores it (the mix of both, or with two value heads the env's own while the intrinsic critic
keeps the intrinsic one, :mod:`sb3_toc.intrinsic_value`), and at each rollout's end the advantages combined and the
module trained on the rollout's transitions. A mixin of the callback, reading its settings and state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_toc.checks import check_model, check_on_policy
from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.intrinsic_value import IntrinsicCritic
from sb3_toc.replay.ledger import mix_rewards
from sb3_toc.steps import RolloutTransitions, copy_obs, step_rewards, true_next_observations


class RolloutCuriosity:
    """The on-policy half of :class:`~sb3_toc.CuriosityCallback` (see the module docstring)."""

    curiosity: CuriosityModule
    model: Any
    locals: dict[str, Any]
    logger: Any
    critic: IntrinsicCritic | None
    _rollout: RolloutTransitions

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
        too_few = self._rollout.collected < self.learning_starts
        if transitions is None or too_few or self.gradient_steps == 0 or not self.curiosity.trains:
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
