"""
What one step of SB3's collection loop gives :class:`~sb3_toc.CuriosityCallback`, read and marked: the rewards and
weights the :class:`~sb3_toc.CuriosityWrapper` put in the infos (:func:`step_rewards`), the true next observations
(:func:`true_next_observations`), the marks left for the callbacks after it (:func:`mark_trained_rewards`), the
episode returns, summed in one place (:class:`EpisodeReturns`), and the on-policy rollout's transitions, which the
module trains on at the rollout's end (:class:`RolloutTransitions`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import obs_as_tensor

from sb3_toc.replay.ledger import (
    EPISODE_TASK_RETURN_KEY,
    EPISODE_TRAINED_RETURN_KEY,
    EXTRINSIC_COEF_KEY,
    EXTRINSIC_REWARD_KEY,
    INTRINSIC_COEF_KEY,
    TRAINED_REWARD_KEY,
)
from sb3_toc.replay.slots import NumpyObs

Infos = list[dict[str, Any]]


def step_rewards(infos: Infos) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    :param infos: a step's infos, from envs wrapped in :class:`~sb3_toc.CuriosityWrapper`
    :return: per env the env's reward and both weights, as float32 arrays
    :raises ValueError: naming the envs whose infos lack the wrapper's keys
    """
    missing = [index for index, info in enumerate(infos) if INTRINSIC_COEF_KEY not in info]
    if missing:
        raise ValueError(f"the infos of envs {missing} lack {INTRINSIC_COEF_KEY!r}: wrap them in CuriosityWrapper")
    extrinsic, extrinsic_coef, intrinsic_coef = (
        np.array([info[key] for info in infos], dtype=np.float32)
        for key in (EXTRINSIC_REWARD_KEY, EXTRINSIC_COEF_KEY, INTRINSIC_COEF_KEY)
    )
    return extrinsic, extrinsic_coef, intrinsic_coef


def true_terminations(dones: np.ndarray, infos: Infos) -> np.ndarray:
    """:return: per env whether its episode truly terminated (done, and not a time limit, which VecEnvs mark)"""
    return np.array([bool(done) and not info.get("TimeLimit.truncated", False) for done, info in zip(dones, infos)])


def true_next_observations(new_obs: NumpyObs, dones: np.ndarray, infos: Infos) -> NumpyObs:
    """:return: ``new_obs`` with the terminal observation of every env whose episode ended (as SB3 stores it)"""
    next_observations = copy_obs(new_obs)
    for index, done in enumerate(dones):
        terminal = infos[index].get("terminal_observation")
        if not done or terminal is None:
            continue
        if isinstance(next_observations, dict):
            for key, value in next_observations.items():
                value[index] = terminal[key]
        else:
            next_observations[index] = terminal
    return next_observations


def mark_trained_rewards(infos: Infos, rewards: np.ndarray) -> None:
    """Leave each env's reward as stored for training in its info (:data:`sb3_toc.replay.ledger.TRAINED_REWARD_KEY`)."""
    for info, reward in zip(infos, rewards):
        info[TRAINED_REWARD_KEY] = float(reward)


def copy_obs(observations: NumpyObs) -> NumpyObs:
    """:return: a copy of an observation array, or of a dict of them"""
    if isinstance(observations, dict):
        return {key: np.array(value) for key, value in observations.items()}
    return np.array(observations)


class RecentValues:
    """
    The last ``window`` values of a stream in a ring buffer, for their mean and std: a deque's ``np.mean`` copies it
    into an array at every call, which per env step costs more than the curiosity reward it summarises.

    :param window: how many of the latest values are kept
    """

    def __init__(self, window: int) -> None:
        if window < 1:
            raise ValueError(f"window must be a positive integer, got {window}")
        self._values = np.zeros(window, dtype=np.float64)
        self._next = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def extend(self, values: np.ndarray) -> None:
        """:param values: new values, oldest first (only the last ``window`` of them matter)"""
        window = len(self._values)
        values = np.asarray(values, dtype=np.float64).reshape(-1)[-window:]
        positions = (self._next + np.arange(len(values))) % window
        self._values[positions] = values
        self._next = (self._next + len(values)) % window
        self._count = min(self._count + len(values), window)

    def mean(self) -> float:
        """:return: the mean of the kept values (NaN if none)"""
        return float(self._values[: self._count].mean()) if self._count else float("nan")

    def std(self) -> float:
        """:return: the standard deviation of the kept values (NaN if none)"""
        return float(self._values[: self._count].std()) if self._count else float("nan")


class EpisodeReturns:
    """
    The returns of the episodes under way, per env, of the task reward (the env's, as the wrapper recorded it) and of
    the reward trained on, whatever Monitor records; and those of the last ``window`` finished episodes.
    """

    KINDS = ("task", "trained")

    def __init__(self, window: int = 100) -> None:
        self._running: np.ndarray | None = None
        #: Per kind, the returns of the last ``window`` finished episodes.
        self.recent: dict[str, deque[float]] = {kind: deque(maxlen=window) for kind in self.KINDS}

    def restart(self) -> None:
        """Forget the episodes under way (the envs were reset)."""
        self._running = None

    def add(self, infos: Infos, trained: np.ndarray, dones: np.ndarray) -> bool:
        """
        Add one step; at an episode's end, leave its returns in its last info (:data:`EPISODE_TASK_RETURN_KEY`,
        :data:`EPISODE_TRAINED_RETURN_KEY`) and start the env's next one.

        :param infos: the step's infos, with the env's reward
        :param trained: the rewards stored for training
        :param dones: which episodes ended
        :return: whether an episode ended
        """
        if self._running is None or len(self._running) != len(dones):
            self._running = np.zeros((len(dones), 2))
        extrinsic = np.array([info[EXTRINSIC_REWARD_KEY] for info in infos], dtype=np.float64)
        self._running += np.stack([extrinsic, trained.astype(np.float64)], axis=1)
        ended = np.flatnonzero(dones)
        for index in ended:
            task, trained_return = (float(value) for value in self._running[index])
            infos[index][EPISODE_TASK_RETURN_KEY] = task
            infos[index][EPISODE_TRAINED_RETURN_KEY] = trained_return
            self.recent["task"].append(task)
            self.recent["trained"].append(trained_return)
            self._running[index] = 0.0
        return len(ended) > 0


class RolloutTransitions:
    """An on-policy rollout's transitions, kept step by step, and the shuffled minibatches the module trains on."""

    def __init__(self) -> None:
        self._steps: list[tuple[NumpyObs, np.ndarray, NumpyObs]] = []
        #: Transitions collected over every rollout so far (for ``learning_starts``).
        self.collected = 0

    def clear(self) -> None:
        """Forget the rollout's transitions (a new rollout starts)."""
        self._steps = []

    def add(self, observations: NumpyObs, actions: np.ndarray, next_observations: NumpyObs) -> None:
        """Keep one step's ``(n_envs, ...)`` transitions."""
        self._steps.append((observations, actions, next_observations))

    def take(self) -> tuple[NumpyObs, np.ndarray, NumpyObs] | None:
        """
        :return: the rollout's transitions stacked over its steps (``None`` if it has none), which are forgotten and
            counted in :attr:`collected`
        """
        if not self._steps:
            return None
        observations, actions, next_observations = (_stack_obs([step[i] for step in self._steps]) for i in range(3))
        self._steps = []
        self.collected += len(actions)
        return observations, actions, next_observations

    @staticmethod
    def minibatches(
        transitions: tuple[NumpyObs, np.ndarray, NumpyObs], device: th.device, passes: int, batch_size: int, seed: int
    ) -> Iterator[tuple[Any, th.Tensor, Any]]:
        """:return: ``passes`` shuffles of the transitions (as tensors on ``device``), each cut into minibatches"""
        observations, actions, next_observations = transitions
        tensors = (obs_as_tensor(observations, device), th.as_tensor(actions, device=device),
                   obs_as_tensor(next_observations, device))  # fmt: skip
        count = len(actions)
        generator = th.Generator().manual_seed(seed)
        for _ in range(passes):
            order = th.randperm(count, generator=generator).to(device)
            for start in range(0, count, batch_size):
                rows = order[start : start + batch_size]
                yield tuple(_index_obs(tensor, rows) for tensor in tensors)  # type: ignore[misc]


def _stack_obs(steps: list[Any]) -> Any:
    """Concatenate per-step ``(n_envs, ...)`` arrays (or dicts of them) into ``(steps * n_envs, ...)``."""
    if isinstance(steps[0], dict):
        return {key: np.concatenate([step[key] for step in steps]) for key in steps[0]}
    return np.concatenate(steps)


def _index_obs(tensors: Any, rows: th.Tensor) -> Any:
    return {key: value[rows] for key, value in tensors.items()} if isinstance(tensors, dict) else tensors[rows]
