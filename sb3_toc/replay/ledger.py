"""
The replay-buffer side of curiosity: reading stored transitions by slot, and :class:`RewardLedger`,
the per-slot record of the rewards each stored transition was labelled with.

A slot is a pair ``(pos, env)`` of indices into the SB3 buffer's arrays (``buffer.rewards[pos, env]``).
Only :func:`read_transitions` knows how a buffer lays out observations; a buffer with another
layout (e.g. one storing each frame once) plugs in by defining
``transitions(batch_inds, env_inds) -> (observations, actions, next_observations)`` (numpy arrays
or dicts of them), which is used instead.
"""

from __future__ import annotations

from typing import Any, Union

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

NumpyObs = Union[np.ndarray, dict[str, np.ndarray]]


def read_transitions(
    buffer: ReplayBuffer, batch_inds: np.ndarray, env_inds: np.ndarray
) -> tuple[NumpyObs, np.ndarray, NumpyObs]:
    """
    Read stored transitions by slot, unnormalised (as stored).

    :param buffer: an SB3 ``ReplayBuffer`` / ``DictReplayBuffer`` (``optimize_memory_usage`` included)
        or any buffer with a ``transitions(batch_inds, env_inds)`` method
    :param batch_inds: positions in the buffer
    :param env_inds: env indices, same length
    :return: observations, buffer actions and next observations of those slots
    """
    custom = getattr(buffer, "transitions", None)
    if callable(custom):
        return custom(batch_inds, env_inds)
    if isinstance(buffer, DictReplayBuffer):
        observations = {key: value[batch_inds, env_inds] for key, value in buffer.observations.items()}
        next_observations = {key: value[batch_inds, env_inds] for key, value in buffer.next_observations.items()}
    elif isinstance(buffer, ReplayBuffer):
        observations = buffer.observations[batch_inds, env_inds]
        if buffer.optimize_memory_usage:
            next_observations = buffer.observations[(batch_inds + 1) % buffer.buffer_size, env_inds]
        else:
            next_observations = buffer.next_observations[batch_inds, env_inds]
    else:
        raise TypeError(
            f"cannot read transitions from a {type(buffer).__name__}: use an SB3 ReplayBuffer / DictReplayBuffer "
            f"or give the buffer a transitions(batch_inds, env_inds) method"
        )
    return observations, buffer.actions[batch_inds, env_inds], next_observations


def stored_slots(buffer: ReplayBuffer) -> tuple[np.ndarray, np.ndarray]:
    """
    :param buffer: a replay buffer
    :return: ``(batch_inds, env_inds)`` of every stored transition, oldest position first
    """
    flat = np.arange(buffer.size() * buffer.n_envs)
    return flat // buffer.n_envs, flat % buffer.n_envs


class RewardLedger:
    """
    Per-slot rewards of a replay buffer's transitions, aligned with its ``(pos, env)`` slots.

    For every stored transition it keeps the env's own reward (``extrinsic``), the latest
    intrinsic reward computed for it (``intrinsic``) and the coefficients it was stored with, so
    that the buffer's reward is always ``extrinsic_coef * extrinsic + intrinsic_coef * intrinsic``,
    and whether the episode truly terminated there (``terminated``: a non-episodic exploration stores
    terminations as time-outs, and :meth:`relabel` restores them).
    Relabelling the buffer for a new phase is one call, e.g. with the task reward only:

    .. code-block:: python

        ledger.relabel(model.replay_buffer, extrinsic_coef=1.0, intrinsic_coef=0.0)

    :param buffer_size: the buffer's ``buffer_size``
    :param n_envs: the buffer's ``n_envs``
    """

    ARRAYS = ("extrinsic", "intrinsic", "extrinsic_coef", "intrinsic_coef", "terminated")

    def __init__(self, buffer_size: int, n_envs: int) -> None:
        self.buffer_size = buffer_size
        self.n_envs = n_envs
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
        Record the rewards of the transitions about to be added at ``buffer.pos`` (one per env).

        :param buffer: the replay buffer, before its ``add()``
        :param extrinsic: the env rewards ``(n_envs,)``
        :param intrinsic: the intrinsic rewards ``(n_envs,)``
        :param extrinsic_coef: weight of the extrinsic rewards ``(n_envs,)``
        :param intrinsic_coef: weight of the intrinsic rewards ``(n_envs,)``
        :param terminated: whether each episode truly terminated with this transition ``(n_envs,)`` (``None``: no)
        :return: the reward to store, ``extrinsic_coef * extrinsic + intrinsic_coef * intrinsic``
        """
        pos = buffer.pos
        self.terminated[pos] = False if terminated is None else terminated
        self.extrinsic[pos] = extrinsic
        self.intrinsic[pos] = intrinsic
        self.extrinsic_coef[pos] = extrinsic_coef
        self.intrinsic_coef[pos] = intrinsic_coef
        return self.extrinsic_coef[pos] * self.extrinsic[pos] + self.intrinsic_coef[pos] * self.intrinsic[pos]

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
        self.intrinsic[batch_inds, env_inds] = intrinsic
        buffer.rewards[batch_inds, env_inds] = (
            self.extrinsic_coef[batch_inds, env_inds] * self.extrinsic[batch_inds, env_inds]
            + self.intrinsic_coef[batch_inds, env_inds] * intrinsic
        )

    def relabel(
        self,
        buffer: ReplayBuffer,
        extrinsic_coef: float = 1.0,
        intrinsic_coef: float = 0.0,
        restore_terminations: bool = True,
    ) -> None:
        """
        Give every stored transition the reward ``extrinsic_coef * extrinsic + intrinsic_coef * intrinsic``
        (by default the env's own reward), and keep these coefficients for later rewrites.

        :param buffer: the replay buffer this ledger describes
        :param extrinsic_coef: new weight of the extrinsic rewards
        :param intrinsic_coef: new weight of the intrinsic rewards
        :param restore_terminations: make the true terminations that a non-episodic exploration stored as
            time-outs terminations again (``buffer.timeouts`` cleared there), as the task reward needs
        """
        self.check_shape(buffer)
        batch_inds, env_inds = stored_slots(buffer)
        self.extrinsic_coef[batch_inds, env_inds] = extrinsic_coef
        self.intrinsic_coef[batch_inds, env_inds] = intrinsic_coef
        self.rewrite_intrinsic(buffer, batch_inds, env_inds, self.intrinsic[batch_inds, env_inds])
        if restore_terminations:
            ended = self.terminated[batch_inds, env_inds]
            buffer.timeouts[batch_inds[ended], env_inds[ended]] = 0.0

    def store_terminations_as_timeouts(self, buffer: ReplayBuffer) -> None:
        """
        Mark every stored true termination as a time-out in ``buffer.timeouts`` (SAC then bootstraps through it):
        what a non-episodic exploration stores, for a switch back to an intrinsic-only reward.

        :param buffer: the replay buffer this ledger describes
        """
        self.check_shape(buffer)
        batch_inds, env_inds = stored_slots(buffer)
        ended = self.terminated[batch_inds, env_inds]
        buffer.timeouts[batch_inds[ended], env_inds[ended]] = 1.0

    def state_dict(self, buffer: ReplayBuffer) -> dict[str, Any]:
        """
        :param buffer: the replay buffer this ledger describes, whose fill state is saved with it
        :return: the arrays (as tensors, for ``torch.load(weights_only=True)``) and the fill state
        """
        self.check_shape(buffer)
        self.pos, self.full = buffer.pos, buffer.full
        state: dict[str, Any] = {name: th.from_numpy(getattr(self, name).copy()) for name in self.ARRAYS}
        state.update(buffer_size=self.buffer_size, n_envs=self.n_envs, pos=self.pos, full=self.full)
        return state

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> RewardLedger:
        """
        :param state: what :meth:`state_dict` returned
        :return: the ledger
        """
        ledger = cls(int(state["buffer_size"]), int(state["n_envs"]))
        for name in cls.ARRAYS:
            if name in state:  # ledgers saved before "terminated" existed have none
                getattr(ledger, name)[...] = state[name].numpy()
        ledger.pos, ledger.full = int(state["pos"]), bool(state["full"])
        return ledger
