"""
On-policy curiosity with two value functions, as RND's authors train PPO (Burda et al., 2018, section 2.3): the
task return, episodic, keeps the model's own critic; the intrinsic return is **non-episodic**, with its own discount
and its own critic (:class:`IntrinsicCritic`), and the policy follows ``extrinsic_coef * A_E + intrinsic_coef * A_I``.

Why: one return that mixes a positive intrinsic reward into an episodic task return pays the agent for staying
alive. On MiniGrid, where reaching the goal ends the episode, each step's intrinsic reward is about +1 and the
trained return is 80-90 against a task return of 0.1-0.2: ending the episode by success forfeits the curiosity to
come. A non-episodic intrinsic return bootstraps through the episode's end into the next episode's first state (the
agent's stream of experience goes on; the reset state's value is what follows a game over), so success costs
nothing.

How it fits SB3 without another algorithm class: :class:`~sb3_toc.CuriosityCallback` stores the env's own reward
in the rollout buffer, so SB3's PPO or A2C computes the task advantages ``A_E`` and trains its critic on the task
return as always; at the rollout's end (``on_rollout_end``, after SB3's ``compute_returns_and_advantage`` and before
``train()``) this critic's GAE over the rollout's intrinsic rewards gives ``A_I``, the buffer's advantages become
the weighted sum, and the critic trains on its returns. The intrinsic critic is a second policy of the model's own
class and arguments (its actor unused): the task critic's architecture and preprocessing, with its own weights, not
one trunk with two heads as in RND's code. Its value loss is the squared error, ``n_epochs`` passes (PPO's; A2C: 1)
in shuffled minibatches of the model's ``batch_size`` (A2C: the whole rollout), at the model's learning rate and
gradient-norm clip.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.utils import explained_variance, obs_as_tensor, update_learning_rate

from sb3_toc.checks import check_two_value_heads
from sb3_toc.replay.slots import NumpyObs

#: The intrinsic return's discount in RND's PPO (theirs for the task return is 0.999).
DEFAULT_INTRINSIC_GAMMA = 0.99


def intrinsic_advantages(
    rewards: np.ndarray, values: np.ndarray, last_values: np.ndarray, gamma: float, gae_lambda: float
) -> np.ndarray:
    """
    GAE of a non-episodic return: no episode end cuts it, each step bootstraps from the next stored state (after an
    episode's last step, the next episode's first).

    :param rewards: intrinsic rewards ``(n_steps, n_envs)``
    :param values: the critic's values of the rollout's states ``(n_steps, n_envs)``
    :param last_values: its values of the states after the rollout ``(n_envs,)``
    :param gamma: the discount
    :param gae_lambda: GAE's lambda
    :return: the advantages ``(n_steps, n_envs)``
    """
    advantages = np.zeros_like(rewards, dtype=np.float32)
    running = np.zeros(rewards.shape[1], dtype=np.float32)
    for step in reversed(range(len(rewards))):
        following = last_values if step == len(rewards) - 1 else values[step + 1]
        delta = rewards[step] + gamma * following - values[step]
        running = delta + gamma * gae_lambda * running
        advantages[step] = running
    return advantages


class IntrinsicCritic:
    """
    The value function of the non-episodic intrinsic return of an on-policy model (see the module docstring).

    :param model: the PPO or A2C model (its policy class and arguments, learning rate, ``gae_lambda``, gradient clip,
        ``n_epochs`` and ``batch_size`` where it has them)
    :param gamma: the intrinsic return's discount
    """

    def __init__(self, model: OnPolicyAlgorithm, gamma: float = DEFAULT_INTRINSIC_GAMMA) -> None:
        check_two_value_heads(True, gamma)
        self.model = model
        self.gamma = gamma
        self.policy = model.policy_class(  # type: ignore[call-arg]
            model.observation_space, model.action_space, model.lr_schedule, use_sde=model.use_sde, **model.policy_kwargs
        ).to(model.device)
        self._rewards: list[np.ndarray] = []
        self._coefficients: list[tuple[np.ndarray, np.ndarray]] = []
        self.n_updates = 0

    def record(self, intrinsic: np.ndarray, extrinsic_coef: np.ndarray, intrinsic_coef: np.ndarray) -> None:
        """Keep one rollout step's intrinsic rewards and both weights, per env."""
        self._rewards.append(np.asarray(intrinsic, dtype=np.float32))
        self._coefficients.append((np.asarray(extrinsic_coef, np.float32), np.asarray(intrinsic_coef, np.float32)))

    def clear(self) -> None:
        """Forget the rollout under way (a new rollout starts)."""
        self._rewards.clear()
        self._coefficients.clear()

    @th.no_grad()
    def _values(self, observations: NumpyObs) -> np.ndarray:
        self.policy.set_training_mode(False)
        return self.policy.predict_values(obs_as_tensor(observations, self.model.device)).flatten().cpu().numpy()

    def combine_and_train(self, last_observations: NumpyObs) -> dict[str, float]:
        """
        At the rollout's end: the intrinsic advantages, the buffer's advantages made ``extrinsic_coef * A_E +
        intrinsic_coef * A_I``, then the critic's training on the intrinsic returns.

        :param last_observations: the observations after the rollout's last step (``model._last_obs``)
        :return: what to log: the critic's mean loss, its explained variance, the mean intrinsic return
        :raises ValueError: if the rollout buffer holds another number of steps than were recorded
        """
        buffer = self.model.rollout_buffer
        if len(self._rewards) != buffer.buffer_size:
            raise ValueError(
                f"the intrinsic critic recorded {len(self._rewards)} steps of a rollout of {buffer.buffer_size}: "
                f"the callback must see every step of the rollout (pass it to learn())"
            )
        n_steps, n_envs = buffer.buffer_size, buffer.n_envs
        observations = _flat_steps(buffer.observations, n_steps * n_envs)
        values = self._values(observations).reshape(n_steps, n_envs)
        last_values = self._values(last_observations)
        rewards = np.stack(self._rewards)
        advantages = intrinsic_advantages(rewards, values, last_values, self.gamma, self.model.gae_lambda)
        returns = advantages + values
        extrinsic_coef = np.stack([pair[0] for pair in self._coefficients])
        intrinsic_coef = np.stack([pair[1] for pair in self._coefficients])
        buffer.advantages = (extrinsic_coef * buffer.advantages + intrinsic_coef * advantages).astype(np.float32)
        losses = self._train(observations, returns.reshape(-1))
        self.clear()
        return {
            "intrinsic_value_loss": float(np.mean(losses)) if losses else float("nan"),
            "intrinsic_explained_variance": float(explained_variance(values.flatten(), returns.flatten())),
            "intrinsic_return_mean": float(returns.mean()),
        }

    def _train(self, observations: NumpyObs, returns: np.ndarray) -> list[float]:
        model = self.model
        update_learning_rate(self.policy.optimizer, model.lr_schedule(model._current_progress_remaining))
        self.policy.set_training_mode(True)
        total = len(returns)
        batch_size = int(getattr(model, "batch_size", None) or total)
        generator = np.random.default_rng(self.n_updates)
        losses = []
        targets = th.as_tensor(returns, device=model.device)
        for _ in range(int(getattr(model, "n_epochs", 1))):
            order = generator.permutation(total)
            for start in range(0, total, batch_size):
                index = order[start : start + batch_size]
                batch = obs_as_tensor(_take(observations, index), model.device)
                loss = F.mse_loss(self.policy.predict_values(batch).flatten(), targets[index])
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), model.max_grad_norm)
                self.policy.optimizer.step()
                losses.append(float(loss.detach()))
                self.n_updates += 1
        self.policy.set_training_mode(False)
        return losses

    def state_dict(self) -> dict[str, Any]:
        """:return: the critic's weights, its optimizer and update count (for :meth:`CuriosityCallback.save`)"""
        return {
            "policy": self.policy.state_dict(),
            "optimizer": self.policy.optimizer.state_dict(),
            "n_updates": self.n_updates,
            "gamma": self.gamma,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` gave."""
        if float(state["gamma"]) != self.gamma:
            raise ValueError(f"the saved intrinsic critic has intrinsic_gamma={state['gamma']}, this one {self.gamma}")
        self.policy.load_state_dict(state["policy"])
        self.policy.optimizer.load_state_dict(state["optimizer"])
        self.n_updates = int(state["n_updates"])


def _flat_steps(observations: NumpyObs, total: int) -> NumpyObs:
    """The rollout buffer's ``(n_steps, n_envs, ...)`` observations as ``(n_steps * n_envs, ...)``."""
    if isinstance(observations, dict):
        return {key: value.reshape(total, *value.shape[2:]) for key, value in observations.items()}
    return observations.reshape(total, *observations.shape[2:])


def _take(observations: NumpyObs, index: np.ndarray) -> NumpyObs:
    if isinstance(observations, dict):
        return {key: value[index] for key, value in observations.items()}
    return observations[index]
