"""
The latent space the curiosity modules predict in: an encoder with the objective that shapes it,
and the forward / inverse dynamics models that live on top of it.

Feature types (the paper's latent-feature ablation, after Burda et al., 2019):

* ``"learned"``: the encoder is trained by the method's own objective (for ToC: touch prediction);
* ``"random"``: the encoder is frozen at its random initialisation;
* ``"idf"``: the encoder is trained by inverse dynamics, predicting ``a_t`` from ``(z_t, z_{t+1})``.

Forward models never train the encoder: their input and target features are detached, so the
features cannot collapse to make the future trivially predictable. They also predict in
layer-normalised feature space (each feature vector standardised over its dimensions, no learned
affine), as Burda et al. (2019) normalise features: learned features (``"idf"`` especially) grow in
scale while they train, and the forward error should measure surprise, not that growth.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from sb3_toc.networks import PAPER_CNN_CHANNELS, make_encoder, mlp

FEATURE_TYPES = ("learned", "random", "idf")


def squared_error(prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
    """
    :param prediction: batch ``(B, D)``
    :param target: batch ``(B, D)``
    :return: the per-sample mean squared error ``(B,)``
    """
    return (prediction - target).square().mean(dim=-1)


class LatentFeatures(nn.Module):
    """
    An encoder ``z = enc(x)`` and the way it is trained.

    :param observation_space: space of the encoder input (image or vector)
    :param action_dim: size of the (flattened) action, for the inverse model of ``"idf"`` features
    :param features: ``"learned"``, ``"random"`` or ``"idf"``
    :param features_dim: size of ``z``
    :param hidden_dims: hidden widths of the inverse model and of a vector encoder
    :param cnn_channels: convolution widths of an image encoder
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_dim: int,
        features: str,
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
    ) -> None:
        super().__init__()
        if features not in FEATURE_TYPES:
            raise ValueError(f"unknown feature type {features!r}: accepted are {FEATURE_TYPES}")
        self.features = features
        self.features_dim = features_dim
        self.encoder = make_encoder(observation_space, features_dim, cnn_channels, hidden_dims)
        self.inverse_model: nn.Module | None = None
        if features == "random":
            self.encoder.requires_grad_(False)
        elif features == "idf":
            self.inverse_model = mlp(2 * features_dim, action_dim, hidden_dims)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: encoder input batch
        :return: features ``(B, features_dim)``; gradients reach the encoder unless it is frozen
        """
        if self.features == "random":
            with th.no_grad():
                return self.encoder(observations)
        return self.encoder(observations)

    def for_objective(self, z: th.Tensor) -> th.Tensor:
        """
        Features as seen by the method's own objective (e.g. the touch decoder): attached to the
        encoder only for ``"learned"`` features.

        :param z: features from :meth:`forward`
        :return: ``z``, detached unless the features are learned by this objective
        """
        return z if self.features == "learned" else z.detach()

    def inverse_loss(self, z: th.Tensor, next_z: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param z: features of ``x_t``
        :param next_z: features of ``x_{t+1}``
        :param actions: flattened actions ``a_t`` (SB3 buffer actions, scaled to [-1, 1])
        :return: the inverse dynamics loss (scalar) that trains ``"idf"`` features
        """
        if self.inverse_model is None:
            raise RuntimeError(f"{self.features!r} features have no inverse model")
        predicted = self.inverse_model(th.cat([z, next_z], dim=-1))
        return squared_error(predicted, actions).mean()


def normalize_features(z: th.Tensor) -> th.Tensor:
    """
    :param z: features ``(B, D)``
    :return: the features standardised over their dimensions, detached from the encoder
    """
    return F.layer_norm(z.detach(), z.shape[-1:])


class ForwardModel(nn.Module):
    """
    Latent forward dynamics ``z_hat_{t+1} = fdm(z_t, a_t)`` in layer-normalised feature space
    (:func:`normalize_features`). It does not train the encoder: both its input and its target
    are detached.

    :param features_dim: size of ``z``
    :param action_dim: size of the flattened action
    :param hidden_dims: hidden widths (two layers of 128 in the paper)
    """

    def __init__(self, features_dim: int, action_dim: int, hidden_dims: Sequence[int] = (128, 128)) -> None:
        super().__init__()
        self.net = mlp(features_dim + action_dim, features_dim, hidden_dims)

    def forward(self, z: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param z: features of ``x_t`` (detached and normalised here)
        :param actions: flattened actions ``a_t``
        :return: the predicted normalised features of ``x_{t+1}``
        """
        return self.net(th.cat([normalize_features(z), actions], dim=-1))

    def error(self, z: th.Tensor, actions: th.Tensor, next_z: th.Tensor) -> th.Tensor:
        """
        :param z: features of ``x_t``
        :param actions: flattened actions ``a_t``
        :param next_z: features of ``x_{t+1}`` (the target, detached and normalised here)
        :return: per-sample squared prediction error ``(B,)``
        """
        return squared_error(self(z, actions), normalize_features(next_z))
