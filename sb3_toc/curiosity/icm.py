"""
Intrinsic Curiosity Module (Pathak et al., 2017; Burda et al., 2019): the reward is the error of a
latent forward model, in features learned by inverse dynamics (``"idf"``) or frozen at random.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import CuriosityModule, TensorObs
from sb3_toc.curiosity.features import ForwardModel, LatentFeatureModule, LatentFeatures
from sb3_toc.networks import PAPER_CNN_CHANNELS


class ICM(LatentFeatureModule, CuriosityModule):
    """
    ICM: reward ``||fdm(phi(s_t), a_t) - phi(s_{t+1})||^2`` (per-sample mean over the features).
    The forward model reads detached features; ``"idf"`` features are trained by the inverse model
    only. Works on images (paper CNN) and on vectors (MLP encoder).

    :param observation_space: the env's observation space (``Box``, or ``Dict`` with ``vision_key``)
    :param action_space: the env's ``Box`` action space
    :param features: ``"idf"`` (inverse dynamics) or ``"random"`` (frozen encoder)
    :param vision_key: key of the visual / vector input in a ``Dict`` observation
    :param touch_key: the touch key of a ``Dict`` observation (unused by this method; accepted so that a
        method sweep can share the keys)
    :param features_dim: size of the features
    :param hidden_dims: hidden widths of the forward and inverse models
    :param cnn_channels: widths of the four convolutions of an image encoder
    :param encoder_class: the encoder to build instead of the default one (a ``torch.nn.Module`` class called as
        ``encoder_class(space, features_dim=features_dim, **encoder_kwargs)``: :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param normalize_reward: divide the reward by its running std
    :param intrinsic_scale: factor applied to the reward
    """

    name = "icm"
    feature_types = ("idf", "random")

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        features: str = "idf",
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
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
        self.check_features(features)
        self.features = LatentFeatures(
            self.vision_space,
            self.action_dim,
            features=features,
            features_dim=features_dim,
            hidden_dims=hidden_dims,
            cnn_channels=cnn_channels,
            encoder_class=encoder_class,
            encoder_kwargs=encoder_kwargs,
            action_groups=self.action_groups,
        )
        self.forward_model = ForwardModel(features_dim, self.action_dim, hidden_dims)

    def _losses(
        self,
        observations: TensorObs,
        actions: th.Tensor,
        next_observations: TensorObs,
        next_features: th.Tensor | None,
    ) -> dict[str, th.Tensor]:
        assert next_features is not None
        z = self.features(self.vision(observations))
        next_z = self.features.standardize(next_features)
        losses = {"forward_loss": self.forward_model.error(z, actions, next_z).mean()}
        if self.features.features == "idf":
            losses["inverse_loss"] = self.features.inverse_loss(z, next_z, actions)
        losses["loss"] = th.stack(list(losses.values())).sum()
        return losses

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        z = self.features(self.vision(observations))
        next_z = self.features(self.vision(next_observations))
        return self.forward_model.error(z, actions, next_z)
