"""
A replay buffer for Dict observations that stores each image frame once.

SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` keeps ``observations[key]`` and
``next_observations[key]`` for every key, so every image frame is stored twice. For image-dominated
observations (MiniTouch: a ``(1, 84, 84)`` uint8 image and an 11-d float32 touch vector) that doubles
the memory: 1M transitions take about 14 GB instead of 7 GB.

:class:`FrameOnceDictReplayBuffer` stores the image frames of ``observations`` only and derives the
next frame of a transition from the slot that follows it. It samples exactly what ``DictReplayBuffer``
samples for the same transitions and the same ``np.random`` state.

.. code-block:: python

    from stable_baselines3 import SAC
    from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer

    model = SAC("MultiInputPolicy", env, buffer_size=1_000_000, replay_buffer_class=FrameOnceDictReplayBuffer)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_toc.replay.compact import CompactPickleMixin, warn_if_short_of_memory


def is_frame_space(space: spaces.Space) -> bool:
    """
    :param space: an observation (sub)space
    :return: whether this buffer stores it once per frame: a 3-d uint8 ``Box`` (any channel order; unlike SB3's
        ``is_image_space``, which also checks the channels and accepts normalised float images)
    """
    return isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


class FrameOnceDictReplayBuffer(CompactPickleMixin, DictReplayBuffer):
    """
    Dict replay buffer that stores each image frame once.

    For an image key, the next frame of the transition in slot ``(pos, env)`` is the frame of the
    following slot ``((pos + 1) % buffer_size, env)``, except in two cases:

    - where it is not (the episode ended, so ``next_obs`` is the terminal observation and the
      following slot holds the reset observation; or the transitions were not fed consecutively),
      the next frames are kept in ``next_frames[(pos, env)]``, flagged in ``has_next_frame``, and
      removed when the slot is overwritten;
    - for the newest position ``pos - 1`` the following slot is not written yet (after wrap-around
      it holds the oldest transition): its next frames are ``pending_next[key][env]``, compared with
      the next ``add``'s observation to decide whether they go to ``next_frames``.

    Non-image keys keep ``observations`` and ``next_observations`` arrays as in ``DictReplayBuffer``;
    ``next_observations`` has no image keys. Stored transitions of any layout are read with
    :meth:`transitions`.

    ``rewards`` holds what SAC trains on, as SB3's buffers do; the env's own reward of each transition and
    the relabelling for a new phase belong to the curiosity callback's
    :class:`~sb3_toc.replay.ledger.RewardLedger`.

    Pickled (``model.save_replay_buffer``), it holds its filled slots only
    (:class:`~sb3_toc.replay.compact.CompactPickleMixin`): the first ``pos`` rows (every row once ``full``) of
    ``observations``, ``next_observations``, ``actions``, ``rewards``, ``dones``, ``timeouts`` and
    ``has_next_frame``, at the dtypes of the spaces, with ``next_frames`` and ``pending_next`` whole; unpickled,
    these arrays have ``buffer_size`` rows again. 800 transitions of MiniTouch state observations in a 1M-slot
    buffer pickle to 0.15 MB (185 bytes a slot), not 185 MB. Pickles of the whole arrays, written before, still
    load.

    :param buffer_size: Max number of element in the buffer
    :param observation_space: Observation space (a ``spaces.Dict``)
    :param action_space: Action space
    :param device: PyTorch device
    :param n_envs: Number of parallel environments
    :param optimize_memory_usage: not supported (must be ``False``): this buffer is the memory-efficient
        variant for Dict observations
    :param handle_timeout_termination: Handle timeout termination (due to timelimit)
        separately and treat the task as infinite horizon task.
    :param image_keys: the keys whose frames are stored once; by default every 3-d uint8 ``Box`` key
    """

    SLOT_ARRAYS: ClassVar[tuple[str, ...]] = (*CompactPickleMixin.SLOT_ARRAYS, "has_next_frame")

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        image_keys: Sequence[str] | None = None,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(
                f"FrameOnceDictReplayBuffer needs a spaces.Dict observation space, got {observation_space}: "
                f"use ReplayBuffer for other spaces"
            )
        if optimize_memory_usage:
            raise ValueError(
                "FrameOnceDictReplayBuffer does not support optimize_memory_usage=True: it already stores each "
                "image frame once (DictReplayBuffer does not support it either); pass optimize_memory_usage=False"
            )
        # BaseBuffer.__init__ only: DictReplayBuffer.__init__ would allocate every next observation.
        super(ReplayBuffer, self).__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.image_keys = self._check_image_keys(observation_space, image_keys)

        shape = (self.buffer_size, self.n_envs)
        self.observations = {
            key: np.zeros((*shape, *obs_shape), dtype=observation_space[key].dtype)
            for key, obs_shape in self.obs_shape.items()
        }
        self.next_observations = {
            key: np.zeros((*shape, *obs_shape), dtype=observation_space[key].dtype)
            for key, obs_shape in self.obs_shape.items()
            if key not in self.image_keys
        }
        self.actions = np.zeros((*shape, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype))
        self.rewards = np.zeros(shape, dtype=np.float32)
        self.dones = np.zeros(shape, dtype=np.float32)
        self.timeouts = np.zeros(shape, dtype=np.float32)

        self.has_next_frame = np.zeros(shape, dtype=bool)
        self.next_frames: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        self.pending_next = {
            key: np.zeros((self.n_envs, *self.obs_shape[key]), dtype=observation_space[key].dtype)
            for key in self.image_keys
        }

        warn_if_short_of_memory(self.nbytes())

    @staticmethod
    def _check_image_keys(observation_space: spaces.Dict, image_keys: Sequence[str] | None) -> tuple[str, ...]:
        """
        :param observation_space: the Dict observation space
        :param image_keys: the requested image keys, or ``None`` for every 3-d uint8 ``Box`` key
        :return: the image keys
        :raises ValueError: if a key is missing from the space or is not a 3-d uint8 ``Box``
        """
        images = [key for key, space in observation_space.spaces.items() if is_frame_space(space)]
        if image_keys is None:
            return tuple(images)
        if isinstance(image_keys, str):
            raise ValueError(
                f"image_keys must be a sequence of keys, got the string {image_keys!r}: use [{image_keys!r}]"
            )
        for key in image_keys:
            if key not in observation_space.spaces:
                raise ValueError(
                    f"image key {key!r} is not in the observation space; its keys are {list(observation_space.spaces)}"
                )
            if not is_frame_space(observation_space[key]):
                raise ValueError(
                    f"image key {key!r} is {observation_space[key]}, not an image (a 3-d uint8 Box); "
                    f"the image keys of this observation space are {images}"
                )
        return tuple(dict.fromkeys(image_keys))

    def nbytes(self) -> int:
        """
        :return: the bytes held by the buffer's arrays and side storage (allocated lazily by the OS)
        """
        arrays = [
            *self.observations.values(),
            *self.next_observations.values(),
            *self.pending_next.values(),
            self.actions,
            self.rewards,
            self.dones,
            self.timeouts,
            self.has_next_frame,
        ]
        side = sum(frame.nbytes for frames in self.next_frames.values() for frame in frames.values())
        return sum(array.nbytes for array in arrays) + side

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        Add one transition per env at ``pos``.

        :param obs: observations ``{key: (n_envs, *shape)}``
        :param next_obs: next observations (the terminal observation where ``done``)
        :param action: actions ``(n_envs, *action_shape)``
        :param reward: rewards ``(n_envs,)``
        :param done: episode ends ``(n_envs,)``, truncations included
        :param infos: one info dict per env (``"TimeLimit.truncated"``)
        """
        obs = {key: self._reshape_obs(key, value) for key, value in obs.items()}
        next_obs = {key: self._reshape_obs(key, value) for key, value in next_obs.items()}
        pos = self.pos
        if self.size() > 0:
            self._settle_pending((pos - 1) % self.buffer_size, obs)
        # Slot pos is overwritten: its kept next frames are stale.
        for env in np.flatnonzero(self.has_next_frame[pos]):
            del self.next_frames[(pos, int(env))]
        self.has_next_frame[pos] = False

        for key, array in self.observations.items():
            array[pos] = obs[key]
        for key, array in self.next_observations.items():
            array[pos] = next_obs[key]
        for key, array in self.pending_next.items():
            array[...] = next_obs[key]
        self.actions[pos] = np.asarray(action).reshape((self.n_envs, self.action_dim))
        self.rewards[pos] = np.asarray(reward)
        self.dones[pos] = np.asarray(done)
        if self.handle_timeout_termination:
            self.timeouts[pos] = [info.get("TimeLimit.truncated", False) for info in infos]

        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def _reshape_obs(self, key: str, value: np.ndarray) -> np.ndarray:
        """
        :param key: an observation key
        :param value: its batch of ``n_envs`` observations
        :return: a copy shaped ``(n_envs, *obs_shape[key])`` (discrete observations come flat)
        """
        return np.array(value).reshape((self.n_envs, *self.obs_shape[key]))

    def _settle_pending(self, newest: int, obs: dict[str, np.ndarray]) -> None:
        """
        Keep the pending next frames of slot ``newest`` in ``next_frames`` for the envs where they are
        not the frames about to be stored in the following slot.

        :param newest: the newest position, whose next frames are pending
        :param obs: the observations about to be stored at ``(newest + 1) % buffer_size``
        """
        for env in range(self.n_envs):
            if any(not np.array_equal(self.pending_next[key][env], obs[key][env]) for key in self.image_keys):
                self.next_frames[(newest, env)] = {key: self.pending_next[key][env].copy() for key in self.image_keys}
                self.has_next_frame[newest, env] = True

    def _next_images(self, batch_inds: np.ndarray, env_inds: np.ndarray) -> dict[str, np.ndarray]:
        """
        :param batch_inds: positions of stored slots
        :param env_inds: env indices, same length
        :return: the next frames of these slots, for every image key
        """
        following = (batch_inds + 1) % self.buffer_size
        images = {key: self.observations[key][following, env_inds] for key in self.image_keys}
        newest = batch_inds == (self.pos - 1) % self.buffer_size
        for key in self.image_keys:
            images[key][newest] = self.pending_next[key][env_inds[newest]]
        # The newest slot's flag is always clear: it is only set when the following slot is written.
        for i in np.flatnonzero(self.has_next_frame[batch_inds, env_inds]):
            frames = self.next_frames[(int(batch_inds[i]), int(env_inds[i]))]
            for key in self.image_keys:
                images[key][i] = frames[key]
        return images

    def transitions(
        self, batch_inds: np.ndarray, env_inds: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
        """
        Read stored transitions by slot, unnormalised (as stored); used by :func:`sb3_toc.replay.read_transitions`.

        :param batch_inds: positions of stored slots
        :param env_inds: env indices, same length
        :return: observations, buffer actions and next observations of these slots (copies)
        """
        batch_inds, env_inds = np.asarray(batch_inds), np.asarray(env_inds)
        observations = {key: array[batch_inds, env_inds] for key, array in self.observations.items()}
        next_images = self._next_images(batch_inds, env_inds)
        next_observations = {
            key: next_images[key] if key in next_images else self.next_observations[key][batch_inds, env_inds]
            for key in self.observations
        }
        return observations, self.actions[batch_inds, env_inds], next_observations

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env: VecNormalize | None = None,
    ) -> DictReplayBufferSamples:
        """
        :param batch_inds: positions to sample (env indices are drawn here, as in ``DictReplayBuffer``)
        :param env: associated VecEnv to normalize the observations/rewards when sampling
        :return: the samples, as ``DictReplayBuffer`` returns them
        """
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        observations, actions, next_observations = self.transitions(batch_inds, env_indices)
        obs_ = self._normalize_obs(observations, env)
        next_obs_ = self._normalize_obs(next_observations, env)
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        return DictReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in obs_.items()},
            actions=self.to_torch(actions),
            next_observations={key: self.to_torch(value) for key, value in next_obs_.items()},
            dones=self.to_torch(dones).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
        )

    def reset(self) -> None:
        """Reset the buffer (and forget the kept next frames)."""
        super().reset()
        self.next_frames.clear()
        self.has_next_frame[...] = False
