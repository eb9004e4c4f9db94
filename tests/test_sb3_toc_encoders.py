"""Any observation size: the encoder each space gets by default, an encoder the user names, and MiniGrid's view."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_toc import METHODS, CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.envs import TouchImageEnv
from sb3_toc.networks import (
    SMALL_IMAGE_SIDE,
    ConvEncoder,
    MlpEncoder,
    SmallConvEncoder,
    fits_conv_encoder,
    make_encoder,
)


def image(*shape: int) -> spaces.Box:
    return spaces.Box(0, 255, shape, np.uint8)


class Pooled(nn.Module):
    """A user's encoder: a mean over the image's pixels per channel, then a linear layer."""

    def __init__(self, observation_space: spaces.Box, features_dim: int, bias: bool = True) -> None:
        super().__init__()
        self.linear = nn.Linear(observation_space.shape[0], features_dim, bias=bias)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(observations.float().mean(dim=(2, 3)))


class Flat(nn.Module):
    """An encoder that forgets to map to features_dim."""

    def __init__(self, observation_space: spaces.Box, features_dim: int) -> None:
        super().__init__()
        self.scale = nn.Parameter(th.ones(1))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations.float().flatten(1) * self.scale


class Broken(Flat):
    """An encoder whose forward fails."""

    def forward(self, observations: th.Tensor) -> th.Tensor:
        raise RuntimeError("no pixels")


# -- the default encoder of each space ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "expected"),
    [
        ((3, 7, 7), SmallConvEncoder),  # MiniGrid's view, channel-first as SB3 gives it
        ((1, 28, 28), SmallConvEncoder),
        ((3, 35, 35), SmallConvEncoder),
        ((1, 36, 36), SmallConvEncoder),  # 36-43 px: too small for the paper's four convolutions
        ((1, 43, 43), SmallConvEncoder),
        ((1, 44, 44), ConvEncoder),
        ((1, 84, 84), ConvEncoder),
        ((3, 64, 20), SmallConvEncoder),  # the shorter side decides
    ],
)
def test_the_default_image_encoder_fits_the_image(shape: tuple[int, ...], expected: type) -> None:
    encoder = make_encoder(image(*shape), features_dim=32)
    assert type(encoder) is expected
    features = encoder(th.randint(0, 256, (3, *shape), dtype=th.uint8))
    assert features.shape == (3, 32) and features.dtype == th.float32 and th.isfinite(features).all()


def test_widths_a_caller_chose_are_kept_where_they_fit() -> None:
    assert type(make_encoder(image(1, 20, 20), cnn_channels=(4, 8))) is ConvEncoder
    assert type(make_encoder(image(1, 19, 19), cnn_channels=(4, 8))) is SmallConvEncoder  # (19 - 8) // 4 + 1 < 4
    assert fits_conv_encoder((1, 20, 20), (4, 8)) and not fits_conv_encoder((1, 19, 19), (4, 8))
    assert fits_conv_encoder((1, 44, 44)) and not fits_conv_encoder((1, 43, 43))
    assert SMALL_IMAGE_SIDE == 36
    assert type(make_encoder(spaces.Box(-1, 1, (5,)))) is MlpEncoder


@pytest.mark.parametrize(("side", "last"), [(3, 3), (7, 7), (8, 4), (14, 7), (28, 7), (35, 5)])
def test_the_small_encoder_halves_the_map_while_it_is_over_seven_pixels(side: int, last: int) -> None:
    encoder = SmallConvEncoder(image(3, side, side), features_dim=8)
    strides = [layer.stride for layer in encoder.cnn if isinstance(layer, nn.Conv2d)]
    assert len(strides) == 3
    maps = encoder.cnn[:-1](th.zeros(1, 3, side, side))
    assert maps.shape == (1, 64, last, last)
    assert encoder.linear[0].in_features == 64 * last * last


def test_the_small_encoder_scales_uint8_images_and_refuses_bad_widths() -> None:
    encoder = SmallConvEncoder(image(3, 7, 7), features_dim=8)
    full = th.full((2, 3, 7, 7), 255, dtype=th.uint8)
    th.testing.assert_close(encoder(full), encoder.linear(encoder.cnn(th.ones(2, 3, 7, 7))))
    as_floats = SmallConvEncoder(spaces.Box(0.0, 1.0, (3, 7, 7)), features_dim=8)
    assert not as_floats.scale_input
    with pytest.raises(ValueError, match=r"3 positive channel counts, got \(4, 8\)"):
        SmallConvEncoder(image(3, 7, 7), channels=(4, 8))
    with pytest.raises(ValueError, match=r"channel-first image space \(C, H, W\)"):
        SmallConvEncoder(spaces.Box(0, 1, (49,)))
    with pytest.raises(ValueError, match=r"channel-last \(H, W, C\)"):
        SmallConvEncoder(image(7, 7, 3))


# -- an encoder the user names ----------------------------------------------------------------------------------------


def test_a_named_encoder_is_built_with_the_space_features_dim_and_its_kwargs() -> None:
    encoder = make_encoder(image(3, 7, 7), 12, encoder_class=Pooled, encoder_kwargs={"bias": False})
    assert isinstance(encoder, Pooled) and encoder.linear.out_features == 12 and encoder.linear.bias is None


def test_a_named_encoder_that_does_not_fit_is_refused_before_training() -> None:
    with pytest.raises(ValueError, match=r"encoder Flat maps a batch of 2 observations .* to \(2, 147\).*\(2, 12\)"):
        make_encoder(image(3, 7, 7), 12, encoder_class=Flat)
    with pytest.raises(
        ValueError, match=r"encoder Broken fails on a batch .*\(3, 7, 7\), uint8\) \(RuntimeError: no pixels"
    ):
        make_encoder(image(3, 7, 7), 12, encoder_class=Broken)
    with pytest.raises(ValueError, match=r"image of shape \(3, 7, 7\) is too small"):  # its own refusal, as it is
        make_encoder(image(3, 7, 7), 12, encoder_class=ConvEncoder)
    with pytest.raises(ValueError, match=r"must be a torch.nn.Module subclass, got 'ConvEncoder'"):
        make_encoder(image(3, 7, 7), 12, encoder_class="ConvEncoder")
    with pytest.raises(ValueError, match=r"encoder_kwargs=\{'bias': False\} is given without the encoder_class"):
        make_encoder(image(3, 7, 7), 12, encoder_kwargs={"bias": False})
    with pytest.raises(ValueError, match=r"encoder_kwargs gives features_dim=8: give the module's features_dim"):
        make_encoder(image(3, 7, 7), 12, encoder_class=Pooled, encoder_kwargs={"features_dim": 8})


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_takes_an_encoder(method: str) -> None:
    env = TouchImageEnv()
    module = make_curiosity(
        method, env.observation_space, env.action_space, features_dim=8, hidden_dims=(8,), encoder_class=Pooled
    )
    encoders = [layer for layer in module.modules() if isinstance(layer, Pooled)]
    assert encoders and not any(isinstance(layer, (ConvEncoder, SmallConvEncoder)) for layer in module.modules())
    observation, _ = env.reset(seed=0)
    following, *_ = env.step(env.action_space.sample())
    batch = [{key: th.as_tensor(value[None]) for key, value in obs.items()} for obs in (observation, following)]
    action = th.as_tensor(env.action_space.sample()[None])
    losses = module.compute_loss(batch[0], action, batch[1])
    assert th.isfinite(losses["loss"])
    assert th.isfinite(module.intrinsic_reward(batch[0], action, batch[1], update_stats=True)).all()


# -- MiniGrid's image view ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["icm", "rnd"])
def test_minigrid_image_observations_train_with_ppo_and_no_arguments_beyond_the_method(method: str) -> None:
    minigrid = pytest.importorskip("minigrid")
    from minigrid.wrappers import ImgObsWrapper

    def make() -> gym.Env:
        return ImgObsWrapper(gym.make("MiniGrid-Empty-5x5-v0"))

    assert minigrid is not None and make().observation_space.shape == (7, 7, 3)  # channel-last uint8, 7 px a side
    probe = make()
    th.manual_seed(0)
    module = make_curiosity(method, probe.observation_space, probe.action_space)
    assert any(isinstance(layer, SmallConvEncoder) for layer in module.modules())
    env = make_vec_env(make, n_envs=2, seed=0, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": module})
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, policy_kwargs={"net_arch": [16]})
    callback = CuriosityCallback(module, batch_size=32, learning_starts=64)
    before = [parameter.detach().clone() for parameter in module.parameters() if parameter.requires_grad]
    model.learn(192, callback=callback)
    assert callback.n_updates >= 2
    after = [parameter for parameter in module.parameters() if parameter.requires_grad]
    assert any(not th.equal(old, new) for old, new in zip(before, after))
    # The policy follows the curiosity: in the buffer's rewards (ICM: one return), or in the advantages of RND's
    # non-episodic intrinsic critic (two value heads, its default), the buffer then holding the task's reward.
    assert (callback.critic is not None) is (method == "rnd")
    advantages = model.rollout_buffer.advantages
    assert np.isfinite(advantages).all() and advantages.std() > 0
    if method == "icm":
        assert model.rollout_buffer.rewards.std() > 0
