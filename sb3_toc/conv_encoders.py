"""
The image encoders (channel-first ``uint8`` images, SB3's layout):

* :class:`ConvEncoder`: the paper's visual encoder (four strided convolutions and a fully connected layer, LeakyReLU
  everywhere), or its first convolutions for a lighter one;
* :class:`SmallConvEncoder`: three 3x3 convolutions for images under :data:`SMALL_IMAGE_SIDE` pixels a side
  (MiniGrid's 7 x 7 x 3 view, Atari-sized thumbnails), too small for the paper's kernels;
* :func:`fits_conv_encoder`: whether an image is large enough for a :class:`ConvEncoder`;
* :func:`set_bf16`: runs every :class:`ConvEncoder` of a model under bfloat16 autocast (or back in float32).

:mod:`sb3_toc.networks` chooses among them and the MLP encoder for an observation space (``make_encoder``).
"""

from __future__ import annotations

from collections.abc import Sequence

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
