"""
Network building blocks shared by the curiosity modules.

* the image encoders, in :mod:`sb3_toc.conv_encoders` (and importable from here): :class:`ConvEncoder`, the
  paper's visual encoder, and :class:`SmallConvEncoder` for images too small for its kernels.
* :class:`MlpEncoder`: the same role for flat ``Box`` observations, so that the vision-only baselines
  (ICM, RND, Disagreement) also run on state-vector environments.
* :func:`mlp`: a LeakyReLU multi-layer perceptron (decoders, forward and inverse models).
* :func:`make_encoder`: picks the encoder that fits an observation space, or builds the one a user names
  (``encoder_class`` and ``encoder_kwargs``, as SB3's ``features_extractor_class``), checked by a dummy pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_toc.conv_encoders import (  # noqa: F401  (names this module gave before conv_encoders)
    LIGHT_CNN_CHANNELS,
    PAPER_CNN_CHANNELS,
    PAPER_CNN_KERNELS,
    PAPER_CNN_STRIDES,
    SMALL_CNN_CHANNELS,
    SMALL_IMAGE_SIDE,
    ConvEncoder,
    SmallConvEncoder,
    _refuse_channel_last,
    fits_conv_encoder,
    is_uint8_image,
    set_bf16,
)


def mlp(
    input_dim: int,
    output_dim: int,
    hidden_dims: Sequence[int] = (128, 128),
    output_activation: bool = False,
) -> nn.Sequential:
    """
    Build a fully connected network with LeakyReLU activations.

    :param input_dim: size of the input vector
    :param output_dim: size of the output vector
    :param hidden_dims: width of each hidden layer (the paper uses two layers of 128)
    :param output_activation: whether a LeakyReLU also follows the last linear layer
    :return: the network
    """
    if input_dim < 1 or output_dim < 1 or any(width < 1 for width in hidden_dims):
        raise ValueError(
            f"mlp sizes must be positive integers, got input_dim={input_dim}, output_dim={output_dim}, "
            f"hidden_dims={tuple(hidden_dims)}"
        )
    layers: list[nn.Module] = []
    last_dim = input_dim
    for width in hidden_dims:
        layers += [nn.Linear(last_dim, width), nn.LeakyReLU()]
        last_dim = width
    layers.append(nn.Linear(last_dim, output_dim))
    if output_activation:
        layers.append(nn.LeakyReLU())
    return nn.Sequential(*layers)


def fused_adam_kwargs(optimizer_class: type[th.optim.Optimizer], optimizer_kwargs: dict | None = None) -> dict:
    """
    The keyword arguments of an optimizer, with PyTorch's fused Adam kernel chosen for ``Adam`` and ``AdamW``
    unless the caller chose an implementation (``fused`` or ``foreach``). The fused step updates every
    parameter in one kernel instead of a Python loop over tensors (on the cpu preset's SAC critic 0.75 ms against
    2.29 ms, 1 thread: ``benchmarks/update_kernels.py``) and computes the same update to within float32 rounding.

    :param optimizer_class: the optimizer's class
    :param optimizer_kwargs: its other keyword arguments (``None``: none)
    :return: a new dict of keyword arguments
    """
    kwargs = dict(optimizer_kwargs or {})
    if optimizer_class in (th.optim.Adam, th.optim.AdamW) and not {"fused", "foreach"} & kwargs.keys():
        kwargs["fused"] = True
    return kwargs


class MlpEncoder(nn.Module):
    """
    Encoder for flat vector observations: an MLP with LeakyReLU after every layer.

    :param observation_space: a ``Box`` space (flattened if it has several dimensions)
    :param features_dim: size of the latent vector
    :param hidden_dims: widths of the hidden layers
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        features_dim: int = 256,
        hidden_dims: Sequence[int] = (128, 128),
    ) -> None:
        super().__init__()
        self.features_dim = features_dim
        self.net = nn.Sequential(
            nn.Flatten(),
            mlp(int(np.prod(observation_space.shape)), features_dim, hidden_dims, output_activation=True),
        )

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: batch ``(B, *shape)``
        :return: latent features ``(B, features_dim)``
        """
        return self.net(observations.float())


def _default_image_encoder(shape: Sequence[int], cnn_channels: Sequence[int]) -> str:
    small = min(shape[1:]) < SMALL_IMAGE_SIDE and tuple(cnn_channels) == PAPER_CNN_CHANNELS
    return "small" if small or not fits_conv_encoder(shape, cnn_channels) else "paper"


def make_encoder(
    observation_space: spaces.Space,
    features_dim: int = 256,
    cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
    hidden_dims: Sequence[int] = (128, 128),
    encoder_class: type[nn.Module] | None = None,
    encoder_kwargs: dict[str, Any] | None = None,
) -> nn.Module:
    """
    Build the encoder that fits ``observation_space``, or the one the caller names.

    By default: :class:`SmallConvEncoder` for channel-first images (``uint8`` images or any 3-d ``Box``) with a side
    under :data:`SMALL_IMAGE_SIDE` pixels, or too small for the convolutions of ``cnn_channels``
    (:func:`fits_conv_encoder`); :class:`ConvEncoder` (``cnn_channels`` wide) for the others, and for small images
    that ``cnn_channels`` other than the paper's (the default) fit: widths a caller chose are kept where they fit;
    :class:`MlpEncoder` (``hidden_dims`` wide) for other ``Box`` spaces. With ``encoder_class``, as SB3's
    ``features_extractor_class``: ``encoder_class(observation_space, features_dim=features_dim, **encoder_kwargs)``,
    any ``nn.Module`` whose forward maps a batch of the space's observations to ``(B, features_dim)`` floats (checked
    here on a sample batch, so that a mismatch is named before training).

    :param observation_space: the space of the encoder's input
    :param features_dim: size of the latent vector
    :param cnn_channels: convolution widths of the paper-style image encoder
    :param hidden_dims: hidden widths of the vector encoder
    :param encoder_class: the encoder to build instead of the default one
    :param encoder_kwargs: its keyword arguments beyond the space and ``features_dim`` (only with ``encoder_class``)
    :return: the encoder
    :raises ValueError: for a space no encoder takes, ``encoder_kwargs`` without ``encoder_class``, or an encoder
        that fails on, or gives the wrong shape for, a sample batch
    """
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(f"curiosity encoders accept Box observations (images or vectors), got {observation_space}")
    if encoder_class is None:
        if encoder_kwargs:
            raise ValueError(f"encoder_kwargs={encoder_kwargs!r} is given without the encoder_class it is for")
        if is_uint8_image(observation_space) or len(observation_space.shape) == 3:
            _refuse_channel_last(observation_space)
            if _default_image_encoder(observation_space.shape, cnn_channels) == "small":
                return SmallConvEncoder(observation_space, features_dim)
            return ConvEncoder(observation_space, features_dim, cnn_channels)
        return MlpEncoder(observation_space, features_dim, hidden_dims)
    if not (isinstance(encoder_class, type) and issubclass(encoder_class, nn.Module)):
        raise ValueError(f"encoder_class must be a torch.nn.Module subclass, got {encoder_class!r}")
    kwargs = dict(encoder_kwargs or {})
    if "features_dim" in kwargs:
        raise ValueError(
            f"encoder_kwargs gives features_dim={kwargs['features_dim']!r}: give the module's features_dim instead "
            f"(the encoder is built with it)"
        )
    encoder = encoder_class(observation_space, features_dim=features_dim, **kwargs)
    check_encoder(encoder, observation_space, features_dim)
    return encoder


def check_encoder(encoder: nn.Module, observation_space: spaces.Box, features_dim: int) -> None:
    """
    Run ``encoder`` on a batch of two samples of ``observation_space`` and check what it gives.

    :param encoder: the encoder
    :param observation_space: the space of its input
    :param features_dim: the size its output should have
    :raises ValueError: if it fails on the batch, or its output is not a float tensor ``(2, features_dim)``
    """
    name = type(encoder).__name__
    sample = np.stack([observation_space.sample() for _ in range(2)])
    batch = th.as_tensor(sample).to(next(encoder.parameters(), th.zeros(0)).device)
    try:
        with th.no_grad():
            output = encoder(batch)
    except Exception as error:
        raise ValueError(
            f"the encoder {name} fails on a batch of the observation space {observation_space} "
            f"({type(error).__name__}: {error})"
        ) from error
    if not isinstance(output, th.Tensor) or not output.is_floating_point() or tuple(output.shape) != (2, features_dim):
        got = tuple(output.shape) if isinstance(output, th.Tensor) else type(output).__name__
        raise ValueError(
            f"the encoder {name} maps a batch of 2 observations of {observation_space} to {got}: a curiosity encoder "
            f"must give float features (batch, features_dim) = (2, {features_dim})"
        )
