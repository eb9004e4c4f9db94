"""
Random Network Distillation (Burda et al., 2018): a predictor network is trained to match a fixed,
randomly initialised target network on the (normalised) next observation; the prediction error
is the reward, high on observations unlike those trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import CuriosityModule, TensorObs
from sb3_toc.curiosity.features import squared_error
from sb3_toc.curiosity.normalizer import RunningMeanStd
from sb3_toc.networks import PAPER_CNN_CHANNELS, is_uint8_image, make_encoder, mlp


class RND(CuriosityModule):
    """
    RND: reward ``||predictor(x') - target(x')||^2`` (per-sample mean over the outputs), where
    ``x'`` is the next observation standardised by running per-element statistics and clipped to
    ``[-obs_clip, obs_clip]``. ``uint8`` images are scaled to [0, 1] first. The statistics are
    updated with each newly collected transition. Works on images and on vectors.

    :param observation_space: the env's observation space (``Box``, or ``Dict`` with ``vision_key``)
    :param action_space: the env's ``Box`` action space (not used by the networks)
    :param vision_key: key of the visual / vector input in a ``Dict`` observation
    :param touch_key: the touch key of a ``Dict`` observation (unused by this method; accepted so that a
        method sweep can share the keys)
    :param features_dim: output size of the target and predictor networks
    :param hidden_dims: hidden widths of the predictor head and of vector encoders
    :param cnn_channels: widths of the four convolutions of image encoders
    :param encoder_class: the encoder to build instead of the default one (a ``torch.nn.Module`` class called as
        ``encoder_class(space, features_dim=features_dim, **encoder_kwargs)``: :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param obs_clip: clip range of the standardised observation
    :param normalize_reward: divide the reward by its running std
    :param intrinsic_scale: factor applied to the reward
    """

    name = "rnd"

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        obs_clip: float = 5.0,
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            vision_key=vision_key,
            touch_key=touch_key,
            normalize_reward=normalize_reward,
            intrinsic_scale=intrinsic_scale,
        )
        if obs_clip <= 0:
            raise ValueError(f"obs_clip must be positive, got {obs_clip}")
        self.obs_clip = obs_clip
        self.scale_input = is_uint8_image(self.vision_space)
        shape = tuple(self.vision_space.shape)
        # The networks see standardised float inputs, not uint8 images.
        standardised = spaces.Box(-obs_clip, obs_clip, shape, np.float32)
        self.obs_rms = RunningMeanStd(shape)
        self.target = make_encoder(standardised, features_dim, cnn_channels, hidden_dims, encoder_class, encoder_kwargs)
        self.target.requires_grad_(False)
        self.predictor = nn.Sequential(
            make_encoder(standardised, features_dim, cnn_channels, hidden_dims, encoder_class, encoder_kwargs),
            mlp(features_dim, features_dim, hidden_dims),
        )

    def _scaled(self, observations: TensorObs) -> th.Tensor:
        x = self.vision(observations).float()
        return x / 255.0 if self.scale_input else x

    def _standardise(self, observations: TensorObs) -> th.Tensor:
        x = (self._scaled(observations) - self.obs_rms.mean_as()) / self.obs_rms.std_as()
        return x.clamp(-self.obs_clip, self.obs_clip)

    def observe(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> None:
        """
        Fold the new next observations into the observation statistics.

        :param observations: batch of ``s_t`` (unused)
        :param actions: batch of ``a_t`` (unused)
        :param next_observations: batch of ``s_{t+1}``
        """
        self.obs_rms.update(self._scaled(next_observations))

    def _errors(self, next_observations: TensorObs) -> th.Tensor:
        x = self._standardise(next_observations)
        with th.no_grad():
            target = self.target(x)
        return squared_error(self.predictor(x), target)

    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        loss = self._errors(next_observations).mean()
        return {"distillation_loss": loss, "loss": loss}

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        return self._errors(next_observations)
