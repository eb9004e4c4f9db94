"""
Network building blocks shared by the curiosity modules.

* :class:`ConvEncoder`: the paper's visual encoder (four strided convolutions and a fully connected
  layer, LeakyReLU everywhere) for SB3-style channel-first ``uint8`` images.
* :class:`MlpEncoder`: the same role for flat ``Box`` observations, so that the vision-only baselines
  (ICM, RND, Disagreement) also run on state-vector environments.
* :func:`mlp`: a LeakyReLU multi-layer perceptron (decoders, forward and inverse models).
* :func:`make_encoder`: picks the encoder that fits an observation space.
* :func:`set_bf16`: runs every :class:`ConvEncoder` of a model under bfloat16 autocast (or back in float32).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from torch import nn

#: Output channels, kernel sizes and strides of the paper's encoder (supplementary "Visual network" table).
PAPER_CNN_CHANNELS = (32, 64, 128, 256)
#: A light encoder for 2-core CPUs: the paper's first two convolutions, half as wide (see the ``cpu`` preset).
LIGHT_CNN_CHANNELS = (16, 32)
PAPER_CNN_KERNELS = (8, 4, 3, 2)
PAPER_CNN_STRIDES = (4, 2, 1, 1)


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


def is_uint8_image(space: spaces.Space) -> bool:
    """
    :param space: an observation space
    :return: whether the space holds SB3-style ``uint8`` images in [0, 255] (scaled by 1/255 by the encoders)
    """
    return isinstance(space, spaces.Box) and is_image_space(space, check_channels=False)


class ConvEncoder(nn.Module):
    """
    The paper's visual encoder: conv 8x8/4 (32), 4x4/2 (64), 3x3/1 (128), 2x2/1 (256), then a fully
    connected layer of ``features_dim`` units, LeakyReLU after every layer. Fewer channel counts
    give a shallower encoder made of the paper's first convolutions (e.g. :data:`LIGHT_CNN_CHANNELS`).

    The input is a channel-first image batch; ``uint8`` images are scaled to [0, 1] inside. The
    flattened size is computed with a dummy pass, so any image large enough for the four
    convolutions works (44 x 44 and up with the paper's kernels).

    The convolutions run in PyTorch's channels-last memory format (weights and activations; the input's values
    and shape are unchanged, only its strides): oneDNN's channels-last kernels compute the same outputs as the
    channel-first ones on this project's CPU (to the last bit for :data:`LIGHT_CNN_CHANNELS`, within 1e-7 for the
    paper's four convolutions: ``tests/test_sb3_toc_modules.py``); whether they are faster is not settled (the
    SAC update's passes 1.01-1.16 times faster in two runs on a loaded machine: ``benchmarks/update_kernels.py``).

    bfloat16 (``bf16=True``, or :func:`set_bf16` on a built model): the convolutions and the fully connected layer
    run under ``torch.autocast`` with bfloat16 on the input's device (CPU or CUDA); weights, their gradients and
    the returned features stay float32, so optimizers and everything after the encoder are unchanged. Off by
    default. A SAC update's losses stay within 1% of float32's (``tests/test_sb3_toc_bf16.py``). On this project's
    CPU (AVX-512 BF16 and AMX) the paper's encoder makes a SAC update's passes about 2 times faster and the light
    encoder not at all (``benchmarks/update_kernels.py``, the README); without bfloat16 units PyTorch emulates it,
    slower than float32.

    :param observation_space: channel-first image space ``(C, H, W)``
    :param features_dim: size of the latent vector ``z`` (256 in the paper)
    :param channels: output channels of the convolutions, one to four of them (the paper's kernels and
        strides are used in order; narrower ones keep tests fast)
    :param scale_input: divide the input by 255 (``None``: for ``uint8`` image spaces; pass ``False``
        where SB3's ``preprocess_obs`` has already scaled the images)
    :param bf16: run the layers under bfloat16 autocast
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        features_dim: int = 256,
        channels: Sequence[int] = PAPER_CNN_CHANNELS,
        scale_input: bool | None = None,
        bf16: bool = False,
    ) -> None:
        super().__init__()
        if not isinstance(bf16, bool):
            raise ValueError(f"bf16 must be True or False, got {bf16!r}")
        self.bf16 = bf16
        if len(observation_space.shape) != 3:
            raise ValueError(
                f"ConvEncoder needs a channel-first image space (C, H, W), got shape {observation_space.shape}"
            )
        if not is_image_space_channels_first(observation_space):
            height, width, depth = observation_space.shape
            raise ValueError(
                f"the image space {observation_space.shape} is channel-last (H, W, C), as Gymnasium's image envs give "
                f"it; these encoders (like SB3's, which transposes such images with VecTransposeImage) read "
                f"channel-first (C, H, W) = {(depth, height, width)}: give the env channel-first images, e.g. "
                f"gymnasium.wrappers.TransformObservation(env, lambda obs: obs.transpose(2, 0, 1), "
                f"<the transposed Box>), and build the module on that env's space"
            )
        kernels = PAPER_CNN_KERNELS[: len(channels)]
        strides = PAPER_CNN_STRIDES[: len(channels)]
        if not 1 <= len(channels) <= len(PAPER_CNN_KERNELS) or any(width < 1 for width in channels):
            raise ValueError(
                f"ConvEncoder needs 1 to {len(PAPER_CNN_KERNELS)} positive channel counts, got {tuple(channels)}"
            )
        self.scale_input = is_uint8_image(observation_space) if scale_input is None else scale_input
        self.features_dim = features_dim
        layers: list[nn.Module] = []
        in_channels = observation_space.shape[0]
        for out_channels, kernel, stride in zip(channels, PAPER_CNN_KERNELS, PAPER_CNN_STRIDES):
            layers += [nn.Conv2d(in_channels, out_channels, kernel, stride), nn.LeakyReLU()]
            in_channels = out_channels
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers).to(memory_format=th.channels_last)
        try:
            with th.no_grad():
                n_flatten = self.cnn(th.zeros(1, *observation_space.shape)).shape[1]
        except RuntimeError as error:
            raise ValueError(
                f"image of shape {observation_space.shape} is too small for the encoder's kernels {kernels} and "
                f"strides {strides} ({len(channels)} convolutions): use larger images (at least 44 x 44 for the "
                f"paper's four) or fewer convolutions"
            ) from error
        self.linear = nn.Sequential(nn.Linear(n_flatten, features_dim), nn.LeakyReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: image batch ``(B, C, H, W)``, ``uint8`` or float
        :return: latent features ``(B, features_dim)``
        """
        x = observations.float()
        if self.scale_input:
            x = x / 255.0
        x = x.contiguous(memory_format=th.channels_last)
        if not self.bf16:
            return self.linear(self.cnn(x))
        with th.autocast(x.device.type, dtype=th.bfloat16):
            features = self.linear(self.cnn(x))
        return features.float()


def set_bf16(model: nn.Module, enabled: bool) -> int:
    """
    Run every :class:`ConvEncoder` inside ``model`` under bfloat16 autocast (``enabled=True``) or in float32.
    Nothing else changes: the weights stay float32 (an encoder switched on and off computes what it computed).

    :param model: any module, e.g. a SAC policy or a curiosity module
    :param enabled: bfloat16 on or off
    :return: how many encoders were switched
    :raises ValueError: if ``enabled`` is not a bool
    """
    if not isinstance(enabled, bool):
        raise ValueError(f"enabled must be True or False, got {enabled!r}")
    encoders = [module for module in model.modules() if isinstance(module, ConvEncoder)]
    for encoder in encoders:
        encoder.bf16 = enabled
    return len(encoders)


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


def make_encoder(
    observation_space: spaces.Space,
    features_dim: int = 256,
    cnn_channels: Sequence[int] = PAPER_CNN_CHANNELS,
    hidden_dims: Sequence[int] = (128, 128),
) -> ConvEncoder | MlpEncoder:
    """
    Build the encoder that fits ``observation_space``: :class:`ConvEncoder` for channel-first images
    (``uint8`` images or any 3-d ``Box``), :class:`MlpEncoder` for other ``Box`` spaces.

    :param observation_space: the space of the encoder's input
    :param features_dim: size of the latent vector
    :param cnn_channels: convolution widths of the image encoder
    :param hidden_dims: hidden widths of the vector encoder
    :return: the encoder
    """
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(f"curiosity encoders accept Box observations (images or vectors), got {observation_space}")
    if is_uint8_image(observation_space) or len(observation_space.shape) == 3:
        return ConvEncoder(observation_space, features_dim, cnn_channels)
    return MlpEncoder(observation_space, features_dim, hidden_dims)
