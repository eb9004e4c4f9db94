"""
The latent space the curiosity modules predict in: an encoder with the objective that shapes it,
and the forward / inverse dynamics models that live on top of it.

Feature types (the paper's latent-feature ablation, after Burda et al., 2019):

* ``"learned"``: the encoder is trained by the method's own objective (for ToC: touch prediction);
* ``"random"``: the encoder is frozen at its random initialisation;
* ``"idf"``: the encoder is trained by inverse dynamics, predicting ``a_t`` from ``(z_t, z_{t+1})``.

Feature standardisation. Every consumer (the touch decoder, the forward models' inputs and targets,
the inverse model) reads ``z = (enc(x) - mean) / std``: the encoder output standardised per dimension
by running statistics of the training images, like a batch normalisation without affine in inference
mode (Burda et al., 2019, batch-normalise the features of their random networks). Why: with PyTorch's
default initialisation the paper's CNN, frozen at random, maps MiniTouch images (which differ only
where the cube and the hand are) to features whose std across images is about 6e-4 per dimension
against a mean ``|enc(x)|`` of about 5e-3: the part shared by all images dwarfs the part that tells
them apart, and a decoder reading those features learns little more than the mean of its target. A
per-sample layer norm removes the scale but not the shared part (about 1% of its output's second
moment varies across images); the running standardisation removes both (per-dimension std of about 1).

The statistics are fitted to the next observations of the training batches:
:meth:`~sb3_toc.curiosity.base.CuriosityModule.compute_loss` (``update_stats=True``) encodes the next
images of each batch once and folds that output in before computing the losses from it, like the
touch statistics; rewards, of new transitions or recomputed, do not change them. Until
``FEATURE_NORM_MIN_COUNT`` images have been seen the std is 1 (the features are only centred), and
before the first training batch the encoder output is used as it is. A batch with non-finite
features is not folded in. The statistics are constants for the gradient: ``"learned"`` and ``"idf"``
encoders are trained through the standardisation. They are buffers: they follow the module's device
and are saved in its ``state_dict()``. The variance floor ``FEATURE_NORM_EPSILON`` is below the
smallest per-dimension variance of random MiniTouch features (about 5e-11 with the paper's network),
so that every dimension comes out with a std of about 1.

Forward models never train the encoder: their input and target features are detached, so the
features cannot collapse to make the future trivially predictable. They also predict in
layer-normalised standardised feature space (each standardised feature vector normalised over its
dimensions, no learned affine), as Burda et al. (2019) normalise features: learned features (``"idf"``
especially) grow in scale while they train, faster than the cumulative running statistics follow,
and the forward error should measure surprise, not that growth. On random MiniTouch features the
layer norm keeps 99.8% of the standardised features' second moment in the part that varies across
images (against 1% for the layer norm of the raw features).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import REWARD_NORM_MIN_COUNT
from sb3_toc.curiosity.normalizer import RunningMeanStd
from sb3_toc.networks import PAPER_CNN_CHANNELS, make_encoder, mlp

FEATURE_TYPES = ("learned", "random", "idf")
#: Images seen before the running feature std is used (as many readings as for the reward's).
FEATURE_NORM_MIN_COUNT = REWARD_NORM_MIN_COUNT
#: Added to the running feature variance before the square root (see the module docstring).
FEATURE_NORM_EPSILON = 1e-12


def squared_error(prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
    """
    :param prediction: batch ``(B, D)``
    :param target: batch ``(B, D)``
    :return: the per-sample mean squared error ``(B,)``
    """
    return (prediction - target).square().mean(dim=-1)


class LatentFeatures(nn.Module):
    """
    An encoder ``enc(x)`` and the way it is trained; the features ``z`` are its output standardised
    per dimension by running statistics (:attr:`feature_rms`, see the module docstring).

    :param observation_space: space of the encoder input (image or vector)
    :param action_dim: size of the (flattened) action, for the inverse model of ``"idf"`` features
    :param features: ``"learned"``, ``"random"`` or ``"idf"``
    :param features_dim: size of ``z``
    :param hidden_dims: hidden widths of the inverse model and of a vector encoder
    :param cnn_channels: convolution widths of an image encoder
    :param encoder_class: the encoder to build instead of the default one (a ``torch.nn.Module`` class called as
        ``encoder_class(space, features_dim=features_dim, **encoder_kwargs)``: :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param action_groups: for discrete actions, the sizes of their one-hot groups: the inverse model then
        classifies each group (cross-entropy) instead of regressing a continuous action (squared error)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_dim: int,
        *,
        features: str,
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        action_groups: Sequence[int] | None = None,
    ) -> None:
        super().__init__()
        self.action_groups = None if action_groups is None else tuple(int(n) for n in action_groups)
        if features not in FEATURE_TYPES:
            raise ValueError(f"unknown feature type {features!r}: accepted are {FEATURE_TYPES}")
        self.features = features
        self.features_dim = features_dim
        self.encoder = make_encoder(
            observation_space, features_dim, cnn_channels, hidden_dims, encoder_class, encoder_kwargs
        )
        self.inverse_model: nn.Module | None = None
        if features == "random":
            self.encoder.requires_grad_(False)
        elif features == "idf":
            self.inverse_model = mlp(2 * features_dim, action_dim, hidden_dims)
        #: Running per-dimension statistics of the encoder output over the training images.
        self.feature_rms = RunningMeanStd(
            (features_dim,), epsilon=FEATURE_NORM_EPSILON, min_count=FEATURE_NORM_MIN_COUNT
        )

    def encode(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: encoder input batch
        :return: the raw encoder output ``enc(x)`` ``(B, features_dim)``; gradients reach the encoder
            unless it is frozen
        """
        if self.features == "random":
            with th.no_grad():
                return self.encoder(observations)
        return self.encoder(observations)

    def standardize(self, raw: th.Tensor) -> th.Tensor:
        """
        :param raw: encoder output ``(B, features_dim)``
        :return: ``raw`` standardised per dimension by the running statistics (constants for the
            gradient); NaN and inf stay non-finite, for the checks of the losses and rewards
        """
        return (raw - self.feature_rms.mean_as()) / self.feature_rms.std_as()

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: encoder input batch
        :return: the standardised features ``z`` ``(B, features_dim)``; gradients reach the encoder
            unless it is frozen
        """
        return self.standardize(self.encode(observations))

    def training_batches(self, raw: th.Tensor) -> list[tuple[RunningMeanStd, th.Tensor]]:
        """
        :param raw: the raw encoder output (:meth:`encode`) of the images of a training batch the
            statistics are fitted to (the next observations, as for the touch statistics)
        :return: the feature statistics with ``raw`` (detached)
        """
        return [(self.feature_rms, raw.detach())]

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
        :param actions: actions ``a_t`` as the networks read them (:meth:`CuriosityModule.encode_actions`)
        :return: the inverse dynamics loss (scalar) that trains ``"idf"`` features
        """
        if self.inverse_model is None:
            raise RuntimeError(f"{self.features!r} features have no inverse model")
        predicted = self.inverse_model(th.cat([z, next_z], dim=-1))
        if self.action_groups is None:
            return squared_error(predicted, actions).mean()
        # Discrete actions (one-hot groups): the cross-entropy of each group's logits, summed over the groups.
        losses, start = [], 0
        for size in self.action_groups:
            logits, target = predicted[:, start : start + size], actions[:, start : start + size].argmax(dim=-1)
            losses.append(nn.functional.cross_entropy(logits, target))
            start += size
        return th.stack(losses).sum()


class LatentFeatureModule:
    """
    What a curiosity module whose latent features are a :class:`LatentFeatures` (its ``features``) fits its statistics
    with: the raw encoder output of a training batch's next observations, computed once, and the feature statistics
    fitted to it (a mixin before :class:`~sb3_toc.curiosity.base.CuriosityModule`; ICM, Disagreement, E3B and the
    touch methods, which add their touch statistics).
    """

    features: LatentFeatures

    def _training_features(self, next_observations: Any) -> th.Tensor:
        return self.features.encode(self.vision(next_observations))  # type: ignore[attr-defined]

    def _training_batches(
        self, observations: Any, next_observations: Any, next_features: th.Tensor | None
    ) -> list[tuple[RunningMeanStd, th.Tensor]]:
        assert next_features is not None
        return self.features.training_batches(next_features)


def normalize_features(z: th.Tensor) -> th.Tensor:
    """
    :param z: standardised features ``(B, D)``
    :return: the features normalised over their dimensions (layer norm), detached from the encoder
    """
    return F.layer_norm(z.detach(), z.shape[-1:])


class ForwardModel(nn.Module):
    """
    Latent forward dynamics ``z_hat_{t+1} = fdm(z_t, a_t)`` in layer-normalised standardised feature space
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
