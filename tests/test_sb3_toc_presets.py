"""The cpu and paper presets: resolving overrides, and learn() end to end on a MiniTouch env."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import CompactReplayBuffer, FrameOnceDictReplayBuffer, SharedEncoderSAC, make_curiosity
from sb3_toc.envs import PointEnv
from sb3_toc.lab.builders import curiosity_kwargs, make_curiosity_callback, make_sac
from sb3_toc.lab.presets import (
    CPU_PRESET,
    PAPER_PRESET,
    PRESETS,
    apply_torch_settings,
    check_config,
    preset_config,
    resolve_config,
)
from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS
from sb3_toc.wrapper import CuriosityWrapper

minitouch_envs = pytest.importorskip("minitouch_envs")


def test_paper_preset_has_the_papers_sac_table() -> None:
    config = preset_config("paper")
    sac = config["sac"]
    assert (sac["learning_rate"], sac["batch_size"], sac["reward_scale"], sac["buffer_size"], sac["gamma"]) == (
        3e-5,
        128,
        100.0,
        1_000_000,
        0.99,
    )
    assert config["policy"]["net_arch"] == [128, 128]
    assert tuple(config["policy"]["cnn_channels"]) == PAPER_CNN_CHANNELS
    assert tuple(preset_config("cpu")["policy"]["cnn_channels"]) == LIGHT_CNN_CHANNELS


def test_resolve_config_overrides_a_copy() -> None:
    config = resolve_config("cpu", {"sac.batch_size": 32, "callback.refresh_freq": None})
    assert config["sac"]["batch_size"] == 32
    assert config["callback"]["refresh_freq"] is None
    assert PRESETS["cpu"]["sac"]["batch_size"] == 64


@pytest.mark.parametrize(
    ("name", "overrides", "match"),
    [
        ("gpu", None, "unknown preset 'gpu'"),
        ("cpu", {"sac.batchsize": 1}, "unknown configuration key 'sac.batchsize'"),
        ("cpu", {"optimizer.lr": 1}, "accepted are"),
    ],
)
def test_resolve_config_rejects_unknown_names(name, overrides, match) -> None:
    with pytest.raises(ValueError, match=match):
        resolve_config(name, overrides)


def test_torch_threads() -> None:
    threads = th.get_num_threads()
    try:
        assert apply_torch_settings(resolve_config("cpu", {"torch.num_threads": 1})) == 1
        with pytest.raises(ValueError, match="num_threads"):
            apply_torch_settings(resolve_config("cpu", {"torch.num_threads": 0}))
    finally:
        th.set_num_threads(threads)


def make_run(preset: str, env_id: str, overrides: dict):
    config = resolve_config(preset, overrides)
    probe = gym.make(env_id)
    curiosity = make_curiosity("toc", probe.observation_space, probe.action_space, **curiosity_kwargs(config))
    probe.close()
    env = make_vec_env(env_id, seed=0, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": curiosity})
    return make_sac(env, config, seed=0), make_curiosity_callback(curiosity, config), curiosity


def test_cpu_preset_learns_on_minitouch() -> None:
    th.manual_seed(0)
    overrides = {
        "sac.buffer_size": 1_000,
        "sac.learning_starts": 100,
        "callback.learning_starts": 100,
        "callback.refresh_freq": 100,
    }
    model, callback, _ = make_run("cpu", "MiniTouch/Playing-v1", overrides)
    assert isinstance(model, SharedEncoderSAC)
    assert isinstance(model.replay_buffer, FrameOnceDictReplayBuffer)
    encoder = model.policy.encoder.encoders["image"][0]
    assert [layer.out_channels for layer in encoder.cnn if isinstance(layer, th.nn.Conv2d)] == list(LIGHT_CNN_CHANNELS)
    before = {name: p.detach().clone() for name, p in model.policy.state_dict().items()}
    model.learn(300, callback=callback)
    # SAC: one gradient step per 2 env steps after learning_starts; curiosity: one per 4.
    assert model._n_updates == (300 - 100) // 2
    assert callback.n_updates == pytest.approx((300 - 100) / 4, abs=2)
    changed = [not th.equal(before[name], value) for name, value in model.policy.state_dict().items()]
    assert sum(changed) > len(changed) // 2
    rewards = model.replay_buffer.rewards[:300, 0]
    assert np.isfinite(rewards).all() and rewards.std() > 0
    assert callback.rewards is not None
    np.testing.assert_array_equal(callback.rewards.extrinsic[:300, 0], 0.0)  # Playing has no task reward


def test_paper_preset_builds_the_paper_networks_and_learns() -> None:
    th.manual_seed(0)
    overrides = {
        "sac.buffer_size": 200,
        "sac.learning_starts": 130,
        "callback.learning_starts": 130,
        "callback.refresh_freq": None,
    }
    model, callback, _ = make_run("paper", "MiniTouch/Pushing-v1", overrides)
    encoder = model.policy.encoder.encoders["image"][0]
    assert [layer.out_channels for layer in encoder.cnn if isinstance(layer, th.nn.Conv2d)] == list(PAPER_CNN_CHANNELS)
    assert model.reward_scale == 100.0
    model.learn(133, callback=callback)
    assert model._n_updates == 3 and callback.n_updates == 3


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"sac.gamma": 2}, r"sac\.gamma=2: accepted is a number in \[0, 1\]"),
        ({"sac.buffer_size": 0}, r"sac\.buffer_size=0: accepted is an integer"),
        ({"sac.batch_size": "abc"}, r"sac\.batch_size='abc'"),
        ({"sac.batch_size": 64.5}, r"sac\.batch_size=64\.5"),
        ({"sac.train_freq": True}, r"sac\.train_freq=True"),
        ({"sac.tau": 0}, r"sac\.tau=0: accepted is a number in \(0, 1\]"),
        ({"sac.learning_rate": float("nan")}, r"sac\.learning_rate=nan"),
        ({"sac.ent_coef": "automatic"}, r"'auto' or 'auto_<positive number>'"),
        ({"sac.ent_coef": "auto_-1"}, r"sac\.ent_coef='auto_-1'"),
        ({"callback.learning_rate": "fast"}, r"callback\.learning_rate='fast'"),
        ({"callback.refresh_freq": 0}, r"callback\.refresh_freq=0: accepted is an integer in \[1, 1e\+10\] or null"),
        # Every value has a bound: beyond it a typo, or a run no machine holds.
        (
            {"sac.buffer_size": 99999999999999},
            r"sac\.buffer_size=99999999999999: accepted is an integer in \[1, 1e\+09\]",
        ),
        ({"policy.cnn_channels": [16, 99999999]}, r"accepted is a list of 1 to 4 integers in \[1, 4096\]"),
        ({"policy.net_arch": [128, 10**6]}, r"accepted is a list of 1 to 100 integers in \[1, 65536\]"),
        ({"sac.learning_rate": 2.0}, r"sac\.learning_rate=2\.0: accepted is a number in \(0, 1\]"),
        ({"sac.gradient_steps": 10**6}, r"accepted is an integer in \[1, 10000\]"),
        ({"torch.num_threads": 10**5}, r"accepted is an integer in \[1, 1024\] or null"),
        ({"curiosity.intrinsic_coef": 1e300}, r"accepted is a number in \[-1e\+06, 1e\+06\]"),
        ({"policy.cnn_channels": [16, 32, 64, 128, 256]}, r"a list of 1 to 4 integers in \[1, 4096\]"),
        ({"policy.net_arch": [128, -1]}, r"policy\.net_arch"),
        ({"adapt.ent_coef": "fixed"}, r"adapt\.ent_coef='fixed': accepted is a number in \(0, 1e\+06\] or 'auto'"),
        ({"adapt.learning_rate": 0}, r"adapt\.learning_rate=0"),
        ({"torch.num_threads": 0}, r"torch\.num_threads=0"),
    ],
)
def test_resolve_config_rejects_bad_values(overrides, match) -> None:
    with pytest.raises(ValueError, match=match):
        resolve_config("cpu", overrides)


@pytest.mark.parametrize(
    "overrides",
    [
        {"sac.ent_coef": "auto_0.1"},
        {"sac.ent_coef": 0.2},
        {"sac.learning_rate": 1},
        {"sac.gamma": 1.0},
        {"callback.refresh_freq": None},
        {"callback.gradient_steps": 0},
        {"torch.num_threads": 1},
        {"adapt.ent_coef": "auto"},
    ],
)
def test_resolve_config_accepts_good_values(overrides) -> None:
    config = resolve_config("cpu", overrides)
    ((dotted, value),) = overrides.items()
    group, key = dotted.split(".")
    assert config[group][key] == value


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_value_has_a_check(name) -> None:
    check_config(preset_config(name))  # a key without a check would raise KeyError


@pytest.mark.parametrize(("name", "typed"), [("cpu", CPU_PRESET), ("paper", PAPER_PRESET)])
def test_the_typed_presets_are_the_presets(name, typed) -> None:
    assert typed.to_config() == preset_config(name)
    assert typed.sac.batch_size == PRESETS[name]["sac"]["batch_size"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        typed.sac.batch_size = 1  # type: ignore[misc]
    assert (
        CPU_PRESET.policy.cnn_channels == LIGHT_CNN_CHANNELS and PAPER_PRESET.policy.cnn_channels == PAPER_CNN_CHANNELS
    )


@pytest.mark.parametrize(("policy_input", "reads_touch"), [("image", False), ("image+touch", True)])
def test_policy_input_chooses_what_sac_reads(policy_input: str, reads_touch: bool) -> None:
    from sb3_toc.envs import TouchImageEnv

    env = make_vec_env(TouchImageEnv)
    config = resolve_config("cpu", {"policy.input": policy_input, "sac.buffer_size": 100})
    model = make_sac(env, config, seed=0, device="cpu")
    observation = env.reset()
    changed = {**observation, "touch": observation["touch"] + 5.0}
    same = np.array_equal(
        model.predict(observation, deterministic=True)[0], model.predict(changed, deterministic=True)[0]
    )
    assert same != reads_touch
    assert model.policy.actor.features_extractor.keys == (["image"] if policy_input == "image" else ["image", "touch"])


def test_policy_input_image_needs_an_image() -> None:
    from sb3_toc.envs import PointEnv

    config = resolve_config("cpu", {"sac.buffer_size": 100})
    make_sac(make_vec_env(PointEnv), config, device="cpu")  # a Box observation is read whole
    space = gym.spaces.Dict({"state": PointEnv().observation_space})
    dict_env = make_vec_env(lambda: gym.wrappers.TransformObservation(PointEnv(), lambda x: {"state": x}, space))
    with pytest.raises(ValueError, match=r"policy\.input='image' but the observation has no image key"):
        make_sac(dict_env, config, device="cpu")
    with pytest.raises(ValueError, match=r"policy\.input='touch'"):
        resolve_config("cpu", {"policy.input": "touch"})


def test_make_sac_uses_buffers_that_pickle_their_filled_slots_only() -> None:
    config = resolve_config("cpu", {"sac.buffer_size": 100})
    assert type(make_sac(make_vec_env(PointEnv), config, device="cpu").replay_buffer) is CompactReplayBuffer
    space = gym.spaces.Dict({"state": PointEnv().observation_space})
    dict_env = make_vec_env(lambda: gym.wrappers.TransformObservation(PointEnv(), lambda x: {"state": x}, space))
    config = resolve_config("state", {"sac.buffer_size": 100})
    assert type(make_sac(dict_env, config, device="cpu").replay_buffer) is FrameOnceDictReplayBuffer


def test_the_reward_normaliser_is_a_curiosity_setting() -> None:
    assert resolve_config("cpu")["curiosity"]["normalize_reward"] is True  # what every earlier run had
    config = resolve_config("state", {"curiosity.normalize_reward": "rms"})
    assert curiosity_kwargs(config)["normalize_reward"] == "rms"
    env = PointEnv()
    module = make_curiosity("rnd", env.observation_space, env.action_space, **curiosity_kwargs(config))
    assert module.normalize_reward == "rms"
    with pytest.raises(ValueError, match=r"curiosity\.normalize_reward='mad': accepted is true \(as 'std'\)"):
        resolve_config("cpu", {"curiosity.normalize_reward": "mad"})


def test_the_settings_groups_check_their_own_values() -> None:
    with pytest.raises(ValueError, match=r"bad configuration value sac\.batch_size=0: accepted is an integer in \[1"):
        dataclasses.replace(CPU_PRESET.sac, batch_size=0)
    with pytest.raises(
        ValueError, match=r"bad configuration value adapt\.ent_coef='x': accepted is a number in \(0, 1e\+06\]"
    ):
        dataclasses.replace(PAPER_PRESET.adapt, ent_coef="x")
    config = preset_config("cpu")
    config["sac"]["nonsense"] = 1
    with pytest.raises(ValueError, match=r"unknown configuration keys \['sac\.nonsense'\]"):
        check_config(config)
    with pytest.raises(ValueError, match=r"unknown configuration group 'optimizer'"):
        check_config({"optimizer": {}})
