"""
Touch-based Curiosity (ToC) and its variants.

* :class:`ToC`: an image encoder ``z = enc(x)``, a touch decoder ``h_hat = dec(z)`` trained on the
  force/torque part ``h`` of the touch vector, and a latent forward model ``z_hat' = fdm(z, a)``.
  ``L_touch = ||dec(enc(x_{t+1})) - h_{t+1}||^2`` and ``L_fdm = ||fdm(enc(x_t), a_t) - enc(x_{t+1})||^2``
  (per-sample means over the dimensions, the forward target detached); the reward is
  ``(1 - forward_weight) * L_touch + forward_weight * L_fdm``.
* :class:`ToCPure`: ``forward_weight = 0``: touch prediction alone (no forward model is built).
* :class:`ToCFuture`: the cross-modal term replaced by a touch forward model ``h_{t+1} = g(h_t, a_t)``,
  next to the visual forward term (the paper's "touch-based future prediction" ablation).

The touch term is measured on ``s_{t+1}``: the reward of an action is the surprise of what it led to.

How the touch target is chosen and standardised, and what the variants share: :mod:`sb3_toc.curiosity.touch`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.curiosity.base import TensorObs
from sb3_toc.curiosity.features import squared_error
from sb3_toc.curiosity.normalizer import RunningMeanStd
from sb3_toc.curiosity.touch import (
    DEFAULT_FORWARD_WEIGHT,
    DEFAULT_TOUCH_TARGET,
    TOUCH_CLIP,
    TOUCH_NORM_MIN_COUNT,
    TouchCuriosity,
    resolve_touch_target,
    standardize_touch,
    touch_statistics,
)
from sb3_toc.networks import PAPER_CNN_CHANNELS, mlp

__all__ = [
    "DEFAULT_FORWARD_WEIGHT",
    "DEFAULT_TOUCH_TARGET",
    "TOUCH_CLIP",
    "TOUCH_NORM_MIN_COUNT",
    "ToC",
    "ToCFuture",
    "ToCPure",
    "resolve_touch_target",
    "standardize_touch",
]


class ToC(TouchCuriosity):
    """
    Touch-based Curiosity: reward ``(1 - forward_weight) * L_touch + forward_weight * L_fdm``.

    :param observation_space: a ``Dict`` space with an image (``vision_key``) and a touch vector (``touch_key``)
    :param action_space: the env's ``Box`` action space
    :param forward_weight: the paper's ``lambda`` in [0, 1] (``None``: :data:`DEFAULT_FORWARD_WEIGHT`, 0.5)
    :param features: how the encoder is trained: ``"learned"`` (by touch prediction), ``"random"``
        (frozen) or ``"idf"`` (inverse dynamics; the touch decoder then reads detached features)
    :param touch_target: entries of the touch vector the decoder predicts (default: the last 6,
        MiniTouch's force/torque)
    :param vision_key: key of the image
    :param touch_key: key of the touch vector
    :param features_dim: size of ``z`` (256 in the paper)
    :param hidden_dims: hidden widths of the decoder and forward model (two layers of 128 in the paper)
    :param cnn_channels: widths of the four convolutions (the paper's by default)
    :param encoder_class: the encoder to build instead of the default one (a ``torch.nn.Module`` class called as
        ``encoder_class(space, features_dim=features_dim, **encoder_kwargs)``: :func:`~sb3_toc.networks.make_encoder`)
    :param encoder_kwargs: the keyword arguments of ``encoder_class``
    :param normalize_reward: divide the reward by its running std
    :param intrinsic_scale: factor applied to the reward
    :param normalize_touch: predict the touch target standardised by running statistics (see the
        module docstring) rather than in the touch vector's raw units
    """

    name = "toc"
    feature_types = ("learned", "random", "idf")

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        forward_weight: float | None = None,
        features: str = "learned",
        touch_target: slice | Sequence[int] = DEFAULT_TOUCH_TARGET,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
        normalize_touch: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            forward_weight=forward_weight,
            features=features,
            touch_target=touch_target,
            vision_key=vision_key,
            touch_key=touch_key,
            features_dim=features_dim,
            hidden_dims=hidden_dims,
            cnn_channels=cnn_channels,
            encoder_class=encoder_class,
            encoder_kwargs=encoder_kwargs,
            normalize_reward=normalize_reward,
            intrinsic_scale=intrinsic_scale,
            normalize_touch=normalize_touch,
        )
        self.touch_decoder = mlp(features_dim, len(self.touch_indices), hidden_dims)

    def predict_touch(self, observations: TensorObs) -> th.Tensor:
        """
        :param observations: a batch of observations
        :return: the touch target predicted from their images, in the touch vector's units (the
            decoder's standardised prediction mapped back through the running statistics)
        """
        predicted = self.touch_decoder(self.features.for_objective(self.features(self.vision(observations))))
        if self.touch_rms is None:
            return predicted
        return predicted * self.touch_rms.std_as() + self.touch_rms.mean_as()

    def _touch_error(
        self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs, next_z: th.Tensor
    ) -> th.Tensor:
        predicted = self.touch_decoder(self.features.for_objective(next_z))
        return squared_error(predicted, self.touch_target(next_observations))


class ToCPure(ToC):
    """
    ToC-Pure: touch prediction alone (``forward_weight`` fixed at 0, no forward model).
    Parameters as :class:`ToC`, without ``forward_weight``.
    """

    name = "toc-pure"
    fixed_forward_weight = 0.0


class ToCFuture(TouchCuriosity):
    """
    ToC-future: a touch forward model ``g(h_t, a_t)`` predicting the touch target of ``s_{t+1}``
    from the whole touch vector of ``s_t``, plus the visual forward term; reward
    ``(1 - forward_weight) * L_touch_forward + forward_weight * L_fdm``. With ``normalize_touch`` the
    input touch vector is standardised too, by running statistics of the touch vectors of ``s_t``
    (:attr:`touch_input_rms`).

    Its visual features are ``"idf"`` (as ICM's) or ``"random"``: with no cross-modal term there is
    no touch objective to learn them from. Other parameters as :class:`ToC`.
    """

    name = "toc-future"
    feature_types = ("idf", "random")
    touch_loss_name = "touch_forward_loss"

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *,
        forward_weight: float | None = None,
        features: str = "idf",
        touch_target: slice | Sequence[int] = DEFAULT_TOUCH_TARGET,
        vision_key: str = "image",
        touch_key: str = "touch",
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
        cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
        encoder_class: type[nn.Module] | None = None,
        encoder_kwargs: dict[str, Any] | None = None,
        normalize_reward: bool | str = True,
        intrinsic_scale: float = 1.0,
        normalize_touch: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            forward_weight=forward_weight,
            features=features,
            touch_target=touch_target,
            vision_key=vision_key,
            touch_key=touch_key,
            features_dim=features_dim,
            hidden_dims=hidden_dims,
            cnn_channels=cnn_channels,
            encoder_class=encoder_class,
            encoder_kwargs=encoder_kwargs,
            normalize_reward=normalize_reward,
            intrinsic_scale=intrinsic_scale,
            normalize_touch=normalize_touch,
        )
        self.touch_forward_model = mlp(self.touch_dim + self.action_dim, len(self.touch_indices), hidden_dims)
        #: Running per-entry statistics of the input touch vector (``None`` without ``normalize_touch``).
        self.touch_input_rms = touch_statistics((self.touch_dim,), normalize_touch)

    def _training_batches(
        self, observations: TensorObs, next_observations: TensorObs, next_features: th.Tensor | None
    ) -> list[tuple[RunningMeanStd, th.Tensor]]:
        batches = super()._training_batches(observations, next_observations, next_features)
        if self.touch_input_rms is not None:
            batches.append((self.touch_input_rms, self.touch(observations)))
        return batches

    def _touch_error(
        self, observations: TensorObs, actions: th.Tensor, next_observations: TensorObs, next_z: th.Tensor
    ) -> th.Tensor:
        touch = standardize_touch(self.touch(observations), self.touch_input_rms)
        predicted = self.touch_forward_model(th.cat([touch, actions], dim=-1))
        return squared_error(predicted, self.touch_target(next_observations))
