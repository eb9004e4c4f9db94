"""
Network building blocks shared by the curiosity modules.

* :class:`ConvEncoder`: the paper's visual encoder (four strided convolutions and a fully connected
  layer, LeakyReLU everywhere) for SB3-style channel-first ``uint8`` images.
* :class:`SmallConvEncoder`: three 3x3 convolutions for images under :data:`SMALL_IMAGE_SIDE` pixels a side
  (MiniGrid's 7 x 7 x 3 view, Atari-sized thumbnails), too small for the paper's kernels.
* :class:`MlpEncoder`: the same role for flat ``Box`` observations, so that the vision-only baselines
  (ICM, RND, Disagreement) also run on state-vector environments.
* :func:`mlp`: a LeakyReLU multi-layer perceptron (decoders, forward and inverse models).
* :func:`make_encoder`: picks the encoder that fits an observation space, or builds the one a user names
  (``encoder_class`` and ``encoder_kwargs``, as SB3's ``features_extractor_class``), checked by a dummy pass.
* :func:`set_bf16`: runs every :class:`ConvEncoder` of a model under bfloat16 autocast (or back in float32).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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
#: Images with a side under this many pixels get :class:`SmallConvEncoder` by default (SB3's NatureCNN, like the
#: paper's encoder, needs 36 px and more).
SMALL_IMAGE_SIDE = 36
#: Output channels of :class:`SmallConvEncoder`'s three 3x3 convolutions.
SMALL_CNN_CHANNELS = (16, 32, 64)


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


def _refuse_channel_last(observation_space: spaces.Box) -> None:
    if not is_image_space_channels_first(observation_space):
        height, width, depth = observation_space.shape
        raise ValueError(
            f"the image space {observation_space.shape} is channel-last (H, W, C), as Gymnasium's image envs give "
            f"it; these encoders (like SB3's, which transposes such images with VecTransposeImage) read "
            f"channel-first (C, H, W) = {(depth, height, width)}: give the env channel-first images, e.g. "
            f"gymnasium.wrappers.TransformObservation(env, lambda obs: obs.transpose(2, 0, 1), "
            f"<the transposed Box>), and build the module on that env's space"
        )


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
        _refuse_channel_last(observation_space)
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
                f"paper's four), fewer convolutions, or encoder_class=SmallConvEncoder"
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


def _check_image_space(observation_space: spaces.Space, encoder: str) -> None:
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 3:
        raise ValueError(f"{encoder} needs a channel-first image space (C, H, W), got {observation_space}")
    _refuse_channel_last(observation_space)


class SmallConvEncoder(nn.Module):
    """
    An encoder for small channel-first images: three 3x3 convolutions padded by one pixel (``channels`` wide,
    LeakyReLU after each), each of stride 2 while the map it reads is over 7 pixels a side and of stride 1 after
    (a 7 x 7 view stays 7 x 7, a 28 x 28 image ends at 7 x 7, a 35 x 35 one at 5 x 5), then a fully connected layer of
    ``features_dim`` units. Any image of at least 1 x 1 fits. It is what :func:`make_encoder` builds for images with
    a side under :data:`SMALL_IMAGE_SIDE` pixels, where the paper's 8x8/4 first kernel does not fit or keeps
    almost nothing.

    ``uint8`` images are scaled to [0, 1] inside, as SB3's policies scale them (MiniGrid's ``ImgObsWrapper`` view,
    whose cells hold object, colour and state indices, is a ``uint8`` Box and is scaled the same way its policy's
    input is).

    :param observation_space: channel-first image space ``(C, H, W)``
    :param features_dim: size of the latent vector
    :param channels: output channels of the three convolutions
    :param scale_input: divide the input by 255 (``None``: for ``uint8`` image spaces)
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        features_dim: int = 256,
        channels: Sequence[int] = SMALL_CNN_CHANNELS,
        scale_input: bool | None = None,
    ) -> None:
        super().__init__()
        _check_image_space(observation_space, "SmallConvEncoder")
        if len(channels) != len(SMALL_CNN_CHANNELS) or any(int(width) < 1 for width in channels):
            raise ValueError(
                f"SmallConvEncoder needs {len(SMALL_CNN_CHANNELS)} positive channel counts, got {tuple(channels)}"
            )
        if features_dim < 1:
            raise ValueError(f"features_dim must be a positive integer, got {features_dim}")
        self.features_dim = features_dim
        self.scale_input = is_uint8_image(observation_space) if scale_input is None else scale_input
        in_channels, height, width = observation_space.shape
        layers: list[nn.Module] = []
        for out_channels in channels:
            stride = 2 if max(height, width) > 7 else 1
            layers += [nn.Conv2d(in_channels, int(out_channels), 3, stride, padding=1), nn.LeakyReLU()]
            in_channels = int(out_channels)
            height, width = (height - 1) // stride + 1, (width - 1) // stride + 1
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers)
        self.linear = nn.Sequential(nn.Linear(in_channels * height * width, features_dim), nn.LeakyReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: image batch ``(B, C, H, W)``, ``uint8`` or float
        :return: latent features ``(B, features_dim)``
        """
        x = observations.float()
        if self.scale_input:
            x = x / 255.0
        return self.linear(self.cnn(x))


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


def fits_conv_encoder(shape: Sequence[int], channels: Sequence[int] = PAPER_CNN_CHANNELS) -> bool:
    """
    :param shape: a channel-first image shape ``(C, H, W)``
    :param channels: the convolution widths of a :class:`ConvEncoder`
    :return: whether the encoder's convolutions (the paper's kernels and strides, as many as ``channels``) leave a
        map of at least 1 x 1 from an image of that shape
    """
    for side in shape[1:]:
        for kernel, stride in zip(PAPER_CNN_KERNELS[: len(channels)], PAPER_CNN_STRIDES):
            if side < kernel:
                return False
            side = (side - kernel) // stride + 1
    return True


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
