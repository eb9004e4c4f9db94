"""
Reading a replay buffer's stored transitions by slot.

A slot is a pair ``(pos, env)`` of indices into the SB3 buffer's arrays (``buffer.rewards[pos, env]``).
Only :func:`read_transitions` knows how a buffer lays out observations; a buffer with another
layout (e.g. one storing each frame once) plugs in by defining
``transitions(batch_inds, env_inds) -> (observations, actions, next_observations)`` (numpy arrays
or dicts of them), which is used instead.
"""

from __future__ import annotations

from typing import Union

import numpy as np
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
