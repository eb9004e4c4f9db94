"""
The reward's one home.

What an agent trains on is :func:`mix_rewards` of the env's (task) reward and the intrinsic reward, with the weights
of a reward mode (:func:`reward_coefficients`); :class:`RewardLedger` keeps, for every transition of a replay
buffer, both rewards, the weights and whether the episode truly terminated there, and :meth:`RewardLedger.relabel` is
the one switch to other weights, with the one termination rule (:meth:`RewardLedger.stores_as_timeout`). The
:class:`~sb3_toc.CuriosityWrapper` (the env's side), the :class:`~sb3_toc.CuriosityCallback` (the buffer's side) and
the two-phase run's switch all use these.

A slot is a pair ``(pos, env)`` of indices into the buffer's arrays; :mod:`sb3_toc.replay.slots` reads the
transitions stored there (``read_transitions`` and ``stored_slots`` still import from here).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_toc.replay.slots import NumpyObs, read_transitions, stored_slots

#: ``info`` key of the env's own (task) reward, which :class:`~sb3_toc.CuriosityWrapper` records.
EXTRINSIC_REWARD_KEY = "extrinsic_reward"
#: ``info`` keys of the weights of the extrinsic and intrinsic rewards for this step.
EXTRINSIC_COEF_KEY = "extrinsic_coef"
INTRINSIC_COEF_KEY = "intrinsic_coef"
#: The info key under which :class:`~sb3_toc.CuriosityCallback` leaves each step's reward as it is stored for training
#: (the mix of the env's and the intrinsic reward), for the callbacks after it (``sb3_toc.lab.MetricsCallback``).
TRAINED_REWARD_KEY = "trained_reward"
#: The info keys under which :class:`~sb3_toc.CuriosityCallback` leaves, at the last step of an episode, the
#: episode's return of the env's reward and of the reward stored for training (the one place they are summed).
EPISODE_TASK_RETURN_KEY = "episode_task_return"
EPISODE_TRAINED_RETURN_KEY = "episode_trained_return"

REWARD_MODES = ("intrinsic", "extrinsic", "mixed")

__all__ = [
    "EPISODE_TASK_RETURN_KEY",
    "EPISODE_TRAINED_RETURN_KEY",
    "EXTRINSIC_COEF_KEY",
    "EXTRINSIC_REWARD_KEY",
    "INTRINSIC_COEF_KEY",
    "REWARD_MODES",
    "TRAINED_REWARD_KEY",
    "NumpyObs",
    "RewardLedger",
    "mix_rewards",
    "read_transitions",
    "reward_coefficients",
    "stored_slots",
]


def reward_coefficients(
    reward_mode: str, extrinsic_coef: float = 1.0, intrinsic_coef: float = 1.0
) -> tuple[float, float]:
    """
    :param reward_mode: ``"intrinsic"`` (weights 0 and 1), ``"extrinsic"`` (weights 1 and 0) or ``"mixed"``
        (the weights given)
    :param extrinsic_coef: weight of the env's reward in ``"mixed"`` mode
    :param intrinsic_coef: weight of the intrinsic reward in ``"mixed"`` mode
    :return: the mode's ``(extrinsic_coef, intrinsic_coef)``
    :raises ValueError: for an unknown mode or a weight that is not a finite number
    """
    for name, value in (("extrinsic_coef", extrinsic_coef), ("intrinsic_coef", intrinsic_coef)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if reward_mode == "intrinsic":
        return 0.0, 1.0
    if reward_mode == "extrinsic":
        return 1.0, 0.0
    if reward_mode != "mixed":
        raise ValueError(f"unknown reward_mode {reward_mode!r}: accepted are {REWARD_MODES}")
    return float(extrinsic_coef), float(intrinsic_coef)


def mix_rewards(extrinsic: Any, intrinsic: Any, extrinsic_coef: Any, intrinsic_coef: Any) -> Any:
    """
    :return: the reward an agent trains on, ``extrinsic_coef * extrinsic + intrinsic_coef * intrinsic`` (numbers or
        arrays, elementwise)
    """
    return extrinsic_coef * extrinsic + intrinsic_coef * intrinsic


class RewardLedger:
    """
    Per-slot rewards of a replay buffer's transitions, aligned with its ``(pos, env)`` slots.

    For every stored transition it keeps the env's own reward (``extrinsic``), the latest
    intrinsic reward computed for it (``intrinsic``) and the coefficients it was stored with, so
    that the buffer's reward is always ``mix_rewards(extrinsic, intrinsic, extrinsic_coef, intrinsic_coef)``,
    and whether the episode truly terminated there (``terminated``).

    **The one termination rule** (:meth:`stores_as_timeout`): a non-episodic ledger (``episodic=False``, RND's
    intrinsic return) stores a true termination as a time-out while the reward it is stored with has no task part
    (extrinsic weight 0), so SAC bootstraps through it and ending an episode does not forfeit the curiosity to come;
    a reward with a task part ends there. :meth:`record` applies it to new transitions and :meth:`relabel`, the one
    switch to other weights, to the stored ones. E.g. the task reward only, as the downstream phase needs:

    .. code-block:: python

        ledger.relabel(model.replay_buffer, extrinsic_coef=1.0, intrinsic_coef=0.0)

    :param buffer_size: the buffer's ``buffer_size``
    :param n_envs: the buffer's ``n_envs``
    :param episodic: ``True``: terminations always stay terminations; ``False``: the rule above
    """

    ARRAYS = ("extrinsic", "intrinsic", "extrinsic_coef", "intrinsic_coef", "terminated")

    def __init__(self, buffer_size: int, n_envs: int, episodic: bool = False) -> None:
        self.buffer_size = buffer_size
        self.n_envs = n_envs
        self.episodic = bool(episodic)
        self.extrinsic = np.zeros((buffer_size, n_envs), dtype=np.float32)
        self.intrinsic = np.zeros((buffer_size, n_envs), dtype=np.float32)
        self.extrinsic_coef = np.zeros((buffer_size, n_envs), dtype=np.float32)
        self.intrinsic_coef = np.zeros((buffer_size, n_envs), dtype=np.float32)
        self.terminated = np.zeros((buffer_size, n_envs), dtype=bool)
        # Buffer position and fill state saved with the ledger (checked against the buffer on load).
        self.pos = 0
        self.full = False

    def check_shape(self, buffer: ReplayBuffer) -> None:
        """
        :param buffer: a replay buffer
        :raises ValueError: if its ``(buffer_size, n_envs)`` is not the ledger's
        """
        if (buffer.buffer_size, buffer.n_envs) != (self.buffer_size, self.n_envs):
            raise ValueError(
                f"the reward ledger is for a buffer of (buffer_size, n_envs) = {(self.buffer_size, self.n_envs)}, "
                f"got one of {(buffer.buffer_size, buffer.n_envs)}"
            )

    def check_aligned(self, buffer: ReplayBuffer) -> None:
        """
        :param buffer: the replay buffer this ledger was saved with, reloaded
        :raises ValueError: if the buffer's shape or fill state is not the one saved with the ledger
        """
        mine = (self.buffer_size, self.n_envs, self.pos, self.full)
        theirs = (buffer.buffer_size, buffer.n_envs, buffer.pos, buffer.full)
        if mine != theirs:
            raise ValueError(
                f"the reward ledger (buffer_size, n_envs, pos, full) = {mine} does not match the replay buffer's "
                f"{theirs}: load the replay buffer saved together with the curiosity state (model.load_replay_buffer)"
            )

    def stores_as_timeout(self, terminated: np.ndarray, extrinsic_coef: np.ndarray | float) -> np.ndarray:
        """
        The one termination rule.

        :param terminated: whether each transition truly ended its episode
        :param extrinsic_coef: the extrinsic weight each is stored with
        :return: which of them are stored as time-outs: true terminations whose reward has no task part, unless the
            ledger is episodic
        """
        terminated = np.asarray(terminated, dtype=bool)
        if self.episodic:
            return np.zeros_like(terminated)
        return terminated & (np.asarray(extrinsic_coef) == 0)

    def record(
        self,
        buffer: ReplayBuffer,
        extrinsic: np.ndarray,
        intrinsic: np.ndarray,
        extrinsic_coef: np.ndarray,
        intrinsic_coef: np.ndarray,
        terminated: np.ndarray | None = None,
    ) -> np.ndarray:
        """
        Record the rewards of the transitions about to be added at ``buffer.pos`` (one per env). Which of them
        are to be stored as time-outs is :meth:`stores_as_timeout` of ``terminated`` and ``extrinsic_coef``.

        :param buffer: the replay buffer, before its ``add()``
        :param extrinsic: the env rewards ``(n_envs,)``
        :param intrinsic: the intrinsic rewards ``(n_envs,)``
        :param extrinsic_coef: weight of the extrinsic rewards ``(n_envs,)``
        :param intrinsic_coef: weight of the intrinsic rewards ``(n_envs,)``
        :param terminated: whether each episode truly terminated with this transition ``(n_envs,)`` (``None``: no)
        :return: the reward to store, ``mix_rewards(extrinsic, intrinsic, extrinsic_coef, intrinsic_coef)``
        """
        pos = buffer.pos
        self.terminated[pos] = False if terminated is None else terminated
        self.extrinsic[pos] = extrinsic
        self.intrinsic[pos] = intrinsic
        self.extrinsic_coef[pos] = extrinsic_coef
        self.intrinsic_coef[pos] = intrinsic_coef
        return mix_rewards(self.extrinsic[pos], self.intrinsic[pos], self.extrinsic_coef[pos], self.intrinsic_coef[pos])

    def rewrite_intrinsic(
        self, buffer: ReplayBuffer, batch_inds: np.ndarray, env_inds: np.ndarray, intrinsic: np.ndarray
    ) -> None:
        """
        Replace the intrinsic rewards of stored slots and rewrite their rewards in the buffer.

        :param buffer: the replay buffer
        :param batch_inds: positions of the slots
        :param env_inds: env indices of the slots
        :param intrinsic: their new intrinsic rewards
        """
        slots = (batch_inds, env_inds)
        self.intrinsic[slots] = intrinsic
        buffer.rewards[slots] = mix_rewards(
            self.extrinsic[slots], intrinsic, self.extrinsic_coef[slots], self.intrinsic_coef[slots]
        )

    def relabel(self, buffer: ReplayBuffer, extrinsic_coef: float = 1.0, intrinsic_coef: float = 0.0) -> None:
        """
        The one switch: give every stored transition the reward ``mix_rewards(extrinsic, intrinsic, extrinsic_coef,
        intrinsic_coef)`` (by default the env's own reward), keep these weights for later rewrites, and store its
        true terminations by the rule (:meth:`stores_as_timeout`): a weight with a task part makes them terminations
        again (``buffer.timeouts`` cleared there); an intrinsic-only one, in a non-episodic ledger, time-outs.

        :param buffer: the replay buffer this ledger describes
        :param extrinsic_coef: new weight of the extrinsic rewards
        :param intrinsic_coef: new weight of the intrinsic rewards
        :raises ValueError: for a weight that is not a finite number, or a buffer of another shape (nothing changed)
        """
        reward_coefficients("mixed", extrinsic_coef, intrinsic_coef)  # checks the weights
        self.check_shape(buffer)
        batch_inds, env_inds = stored_slots(buffer)
        self.extrinsic_coef[batch_inds, env_inds] = extrinsic_coef
        self.intrinsic_coef[batch_inds, env_inds] = intrinsic_coef
        self.rewrite_intrinsic(buffer, batch_inds, env_inds, self.intrinsic[batch_inds, env_inds])
        ended = self.terminated[batch_inds, env_inds]
        as_timeout = self.stores_as_timeout(ended, extrinsic_coef)
        buffer.timeouts[batch_inds[ended], env_inds[ended]] = as_timeout[ended].astype(buffer.timeouts.dtype)

    def state_dict(self, buffer: ReplayBuffer) -> dict[str, Any]:
        """
        :param buffer: the replay buffer this ledger describes, whose fill state is saved with it
        :return: the arrays' filled rows (the first ``pos``, every row once ``full``; as tensors, for
            ``torch.load(weights_only=True)``), the fill state and the rule
        """
        self.check_shape(buffer)
        self.pos, self.full = buffer.pos, buffer.full
        rows = self.buffer_size if self.full else self.pos
        state: dict[str, Any] = {name: th.from_numpy(getattr(self, name)[:rows].copy()) for name in self.ARRAYS}
        state.update(
            buffer_size=self.buffer_size, n_envs=self.n_envs, pos=self.pos, full=self.full, episodic=self.episodic
        )
        return state

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> RewardLedger:
        """
        :param state: what :meth:`state_dict` returned (or, from before, the arrays' ``buffer_size`` rows)
        :return: the ledger (one saved before ``episodic`` was saved is non-episodic, as every such ledger was)
        """
        ledger = cls(int(state["buffer_size"]), int(state["n_envs"]), bool(state.get("episodic", False)))
        for name in cls.ARRAYS:
            if name in state:  # ledgers saved before "terminated" existed have none
                array = state[name].numpy()
                getattr(ledger, name)[: len(array)] = array
        ledger.pos, ledger.full = int(state["pos"]), bool(state["full"])
        return ledger

    @classmethod
    def from_file(cls, path: str) -> RewardLedger | None:
        """
        Read the ledger from a file written by :meth:`CuriosityCallback.save <sb3_toc.CuriosityCallback.save>`,
        without the module (e.g. to relabel a reloaded replay buffer with the task reward).

        :param path: the companion file
        :return: the ledger, or ``None`` if the callback had not been trained when saved
        """
        checkpoint = th.load(path, map_location="cpu", weights_only=True)
        return None if checkpoint["rewards"] is None else cls.from_state_dict(checkpoint["rewards"])
