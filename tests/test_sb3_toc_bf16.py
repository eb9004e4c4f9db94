"""bfloat16 autocast of the image encoders (``torch.bf16``): close to float32, off by default, old runs resume."""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from test_sb3_toc_sac import losses_of_one_update  # one update of two models on the same batch

from sb3_toc import SharedEncoderSAC, make_curiosity
from sb3_toc.envs import TouchImageEnv
from sb3_toc.lab.builders import make_sac
from sb3_toc.lab.presets import ADDED_KEYS, resolve_config, with_added_keys
from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS, ConvEncoder, set_bf16

#: The tolerance the ConvEncoder docstring states: a SAC update's (and a curiosity update's) losses in bfloat16 are
#: within 1% of float32's on the same weights and batch.
LOSS_RTOL = 0.01


def relative_error(value: th.Tensor, reference: th.Tensor) -> float:
    return float((value - reference).detach().norm() / reference.detach().norm())


@pytest.mark.parametrize("channels", [LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS])
def test_bf16_encoder_is_close_to_float32_and_keeps_float32_weights(channels) -> None:
    th.manual_seed(0)
    encoder = ConvEncoder(spaces.Box(0, 255, (1, 84, 84), np.uint8), 64, channels)
    reference = copy.deepcopy(encoder)
    assert not encoder.bf16
    assert set_bf16(encoder, True) == 1 and encoder.bf16
    images = th.randint(0, 256, (16, 1, 84, 84), dtype=th.uint8)
    ours, theirs = encoder(images), reference(images)
    assert ours.dtype == th.float32 and ours.shape == theirs.shape
    error = relative_error(ours, theirs)
    assert 0 < error < 0.02  # bfloat16 keeps 8 bits of mantissa: close, and not the float32 computation
    ours.square().sum().backward()
    theirs.square().sum().backward()
    for mine, other in zip(encoder.parameters(), reference.parameters()):
        assert mine.dtype == mine.grad.dtype == th.float32
        assert relative_error(mine.grad, other.grad) < 0.05
    # Switched back, it computes exactly what float32 computes: the weights were never cast.
    assert set_bf16(encoder, False) == 1
    assert th.equal(encoder(images), reference(images))


def test_bf16_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="bf16 must be True or False, got 1"):
        ConvEncoder(spaces.Box(0, 255, (1, 44, 44), np.uint8), 8, (4,), bf16=1)
    with pytest.raises(ValueError, match="enabled must be True or False, got 'yes'"):
        set_bf16(th.nn.Linear(2, 2), "yes")
    assert set_bf16(th.nn.Linear(2, 2), True) == 0
    with pytest.raises(ValueError, match=r"torch\.bf16.*true or false"):
        resolve_config("cpu", {"torch.bf16": 1})


def tiny_config(bf16: bool) -> dict:
    return resolve_config(
        "cpu",
        {
            "torch.bf16": bf16,
            "sac.buffer_size": 300,
            "sac.batch_size": 32,
            "sac.learning_starts": 1_000,
            "policy.cnn_channels": [8, 16],
            "policy.cnn_output_dim": 32,
            "policy.net_arch": [32, 32],
        },
    )


def test_presets_leave_bf16_off_and_make_sac_passes_it_to_the_policy(tmp_path) -> None:
    assert resolve_config("cpu")["torch"]["bf16"] is False
    assert resolve_config("paper")["torch"]["bf16"] is False
    env = make_vec_env(lambda: TouchImageEnv(size=84), n_envs=1, seed=0)
    model = make_sac(env, tiny_config(True), seed=0)
    encoders = [module for module in model.policy.modules() if isinstance(module, ConvEncoder)]
    assert len(encoders) == 2 and all(encoder.bf16 for encoder in encoders)  # the shared encoder and the target's
    model.save(tmp_path / "model")
    loaded = SharedEncoderSAC.load(tmp_path / "model", env=env)
    assert all(module.bf16 for module in loaded.policy.modules() if isinstance(module, ConvEncoder))


def test_sac_update_losses_in_bf16_are_within_the_stated_tolerance_of_float32() -> None:
    env = make_vec_env(lambda: TouchImageEnv(size=84), n_envs=1, seed=0)
    fp32 = make_sac(env, tiny_config(False), seed=0)
    fp32.learn(100)
    bf16 = make_sac(env, tiny_config(True), seed=0)
    fp32_losses, bf16_losses = losses_of_one_update(
        fp32, bf16, ("train/critic_loss", "train/actor_loss"), batch_size=32
    )
    for key, value in bf16_losses.items():
        reference = fp32_losses[key]
        assert value != reference, key  # it did run in bfloat16
        assert value == pytest.approx(reference, rel=LOSS_RTOL), key


@pytest.mark.parametrize("method", ["toc", "icm", "rnd"])
def test_curiosity_losses_and_rewards_in_bf16_are_within_the_stated_tolerance(method: str) -> None:
    env = TouchImageEnv(size=84)
    th.manual_seed(0)
    module = make_curiosity(method, env.observation_space, env.action_space, features_dim=32, cnn_channels=(8, 16))
    reference = copy.deepcopy(module)
    assert set_bf16(module, True) >= 1
    generator = th.Generator().manual_seed(2)
    batch = 32
    observations = {
        "image": th.randint(0, 256, (batch, 1, 84, 84), generator=generator, dtype=th.uint8),
        "touch": th.randn(batch, 11, generator=generator),
    }
    next_observations = {
        "image": th.randint(0, 256, (batch, 1, 84, 84), generator=generator, dtype=th.uint8),
        "touch": th.randn(batch, 11, generator=generator),
    }
    actions = th.rand(batch, *env.action_space.shape, generator=generator) * 2 - 1
    ours = module.compute_loss(observations, actions, next_observations)["loss"]
    theirs = reference.compute_loss(observations, actions, next_observations)["loss"]
    assert ours.item() == pytest.approx(theirs.item(), rel=LOSS_RTOL)
    with th.no_grad():
        rewards = module.intrinsic_reward(observations, actions, next_observations, update_stats=False)
        expected = reference.intrinsic_reward(observations, actions, next_observations, update_stats=False)
    assert rewards.dtype == th.float32 and relative_error(rewards, expected) < 0.05


def test_config_files_written_before_bf16_existed_read_as_bf16_off(tmp_path) -> None:
    resolved = resolve_config("cpu")
    old = {group: dict(values) for group, values in resolved.items()}
    del old["torch"]["bf16"], old["curiosity"]["normalize_reward"]
    del old["curiosity"]["features"], old["curiosity"]["forward_weight"]
    assert with_added_keys(old) == resolved
    assert dict(ADDED_KEYS) == {
        "torch.bf16": False,
        "curiosity.normalize_reward": True,
        "curiosity.features": None,
        "curiosity.forward_weight": None,
    }
    # The two that moved into the preset are read from the run's definition, where older files kept them.
    migrated = with_added_keys(old, {"features": "random", "forward_weight": 0.25})
    assert migrated["curiosity"]["features"] == "random" and migrated["curiosity"]["forward_weight"] == 0.25
    # What is not a resolved configuration is left as it is (config_differences then reports it).
    assert with_added_keys(["not", "a", "config"]) == ["not", "a", "config"]


def run_spec(bf16: bool):
    from test_sb3_toc_training import tiny_spec  # the training tests' runs of a few seconds

    spec = tiny_spec("sac", explore=20, total=40)
    return replace(spec, overrides={**spec.overrides, "torch.bf16": True}) if bf16 else spec


def test_a_run_folder_from_before_bf16_resumes_and_one_with_bf16_on_does_not(tmp_path) -> None:
    pytest.importorskip("minitouch_envs")
    from sb3_toc.lab import TwoPhaseRun

    TwoPhaseRun(run_spec(False), tmp_path / "run").train()
    config_file = tmp_path / "run" / "config.json"
    saved = json.loads(config_file.read_text())
    assert saved["resolved"]["torch"]["bf16"] is False
    del saved["resolved"]["torch"]["bf16"]  # as a run made before the key existed wrote it
    config_file.write_text(json.dumps(saved))
    assert TwoPhaseRun(run_spec(False), tmp_path / "run").config_differences() == []
    assert TwoPhaseRun(run_spec(False), tmp_path / "run").train(resume=True).num_timesteps == 40
    assert TwoPhaseRun(run_spec(True), tmp_path / "run").config_differences() == ["overrides", "resolved"]
