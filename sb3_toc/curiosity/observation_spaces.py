"""
The observation spaces a curiosity module reads: the keys of a ``Dict`` observation, and the space an SB3 model sees
(channel-last images transposed to channel-first, as ``VecTransposeImage`` does), on which the module builds its
encoders.
"""

from __future__ import annotations

from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage


def observation_keys(observation_space: spaces.Space) -> list[str]:
    """:return: the keys of a ``Dict`` observation space (none for another space)"""
    return list(observation_space.spaces) if isinstance(observation_space, spaces.Dict) else []


def _is_channel_last_image(space: spaces.Space) -> bool:
    return is_image_space(space) and not is_image_space_channels_first(space)  # type: ignore[arg-type]


def model_observation_space(observation_space: spaces.Space) -> spaces.Space:
    """
    :param observation_space: an env's observation space
    :return: the space an SB3 model trained on that env sees: its channel-last ``uint8`` images (the whole space, or
        keys of a ``Dict``) transposed to channel-first as ``VecTransposeImage`` does; else the space itself
    """
    if isinstance(observation_space, spaces.Dict):
        if not any(_is_channel_last_image(space) for space in observation_space.spaces.values()):
            return observation_space
        return spaces.Dict(
            {
                key: VecTransposeImage.transpose_space(space, key) if _is_channel_last_image(space) else space
                for key, space in observation_space.spaces.items()
            }
        )
    if _is_channel_last_image(observation_space):
        return VecTransposeImage.transpose_space(observation_space)  # type: ignore[arg-type]
    return observation_space
