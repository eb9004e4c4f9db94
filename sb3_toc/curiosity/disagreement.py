"""
Self-supervised exploration via disagreement (Pathak et al., 2019): an ensemble of latent forward
models; the reward is the variance of their predictions, which stays high where they have not
been trained and falls where the dynamics are learned, even if they are stochastic.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import CuriosityModule, TensorObs
from sb3_toc.curiosity.features import ForwardModel, LatentFeatureModule, LatentFeatures, normalize_features
from sb3_toc.networks import PAPER_CNN_CHANNELS


class Disagreement(LatentFeatureModule, CuriosityModule):
    """
    Disagreement: ``ensemble_size`` forward models ``fdm_k(phi(s_t), a_t)``, each trained to predict
    ``phi(s_{t+1})`` from its own initialisation; reward: the variance across the ensemble,
    averaged over the feature dimensions. Works on images and on vectors.

    :param observation_space: the env's observation space (``Box``, or ``Dict`` with ``vision_key``)
    :param action_space: the env's ``Box`` action space
    :param features: ``"random"`` (frozen encoder, as in the paper's code) or ``"idf"``
    :param ensemble_size: number of forward models (5 in the paper)
    :param vision_key: key of the visual / vector input in a ``Dict`` observation
    :param touch_key: the touch key of a ``Dict`` observation (unused by this method; accepted so that a
        method sweep can share the keys)
    :param features_dim: size of the features
    :param hidden_dims: hidden widths of the forward (and inverse) models
    :param cnn_channels: widths of the four convolutions of an image encoder
    :param encoder_class: the encoder to build instead of the default one (a ``torch.nn.Module`` class called as
        ``encoder_class(space, features_dim=features_dim, **encoder_kwargs)``: :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param normalize_reward: divide the reward by its running std
    :param intrinsic_scale: factor applied to the reward
    """

    name = "disagreement"
    feature_types = ("random", "idf")

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        features: str = "random",
        ensemble_size: int = 5,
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
        if ensemble_size < 2:
            raise ValueError(f"ensemble_size must be at least 2 to measure disagreement, got {ensemble_size}")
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
        self.forward_models = nn.ModuleList(
            ForwardModel(features_dim, self.action_dim, hidden_dims) for _ in range(ensemble_size)
        )

    def _predict(self, z: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """:return: the ensemble's predictions ``(ensemble_size, B, features_dim)``"""
        return th.stack([model(z, actions) for model in self.forward_models])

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
        errors = (self._predict(z, actions) - normalize_features(next_z)).square().mean(dim=(1, 2))
        # Each model minimises its own error: the sum trains them independently.
        losses = {"forward_loss": errors.mean(), "ensemble_loss": errors.sum()}
        if self.features.features == "idf":
            losses["inverse_loss"] = self.features.inverse_loss(z, next_z, actions)
        losses["loss"] = losses["ensemble_loss"] + losses.get("inverse_loss", 0.0)
        return losses

    def _surprise(self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs) -> th.Tensor:
        z = self.features(self.vision(observations))
        return self._predict(z, actions).var(dim=0, unbiased=False).mean(dim=-1)
