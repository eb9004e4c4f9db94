"""MiniTouch's state observations (``obs_mode="state"``, the ``*State-v2`` ids) and the ``state`` preset."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import minitouch_envs
from sb3_toc import METHODS, CuriosityWrapper, make_curiosity
from sb3_toc.lab.builders import curiosity_kwargs, make_curiosity_callback, make_sac
from sb3_toc.lab.presets import PAPER_PRESET, STATE_PRESET, preset_config, resolve_config

STATE_IDS = ["MiniTouch/PlayingState-v2", "MiniTouch/PushingState-v2", "MiniTouch/OpeningState-v2",
             "MiniTouch/PickingState-v2"]  # fmt: skip


def test_state_ids_registered() -> None:
    assert set(STATE_IDS) <= set(minitouch_envs.STATE_IDS) <= set(minitouch_envs.ENV_IDS)
    assert len(minitouch_envs.STATE_IDS) == 20 and not set(minitouch_envs.STATE_IDS) & set(minitouch_envs.LATEST_IDS)
    for env_id in minitouch_envs.STATE_IDS:
        kwargs = gym.spec(env_id).kwargs
        assert (kwargs["obs_mode"], kwargs["version"]) == ("state", env_id[-2:])
        assert gym.spec(env_id).max_episode_steps == 200
    assert gym.spec("MiniTouch/PickingUnseenTestState-v2").kwargs["object_set"] == "test"


@pytest.mark.parametrize("env_id", STATE_IDS)
def test_state_checkers_pass(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the headless fall-back of render_mode="human"
        check_env(env.unwrapped)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's checker only warns: any warning is a failure here
        sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", STATE_IDS)
def test_state_is_the_scene_and_nothing_is_rendered(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    env = gym.make(env_id)
    inner = env.unwrapped

    def no_camera(*args: object, **kwargs: object) -> None:
        raise AssertionError("obs_mode='state' rendered a camera image")

    monkeypatch.setattr(inner.sim, "render", no_camera)
    space = env.observation_space
    assert set(space.spaces) == {"state", "touch"} and space["state"].dtype == np.float32
    assert space["state"].shape == (len(inner.state_fields),)
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(6):
        state, touch = obs["state"], obs["touch"]
        assert space.contains(obs)
        fields = dict(zip(inner.state_fields, state))
        np.testing.assert_allclose(state[:5], touch[:5], atol=1e-6)  # hand position and finger openings
        if "Opening" in env_id:
            assert fields["door angle (rad)"] == pytest.approx(info["door_angle"], abs=1e-6)
            assert fields["hand turn (rad)"] == pytest.approx(inner.robot.gripper.yaw, abs=1e-6)
        else:
            position = [fields[f"object {axis}"] for axis in "xyz"]
            np.testing.assert_allclose(position, info["object_position"], atol=1e-6)
            quaternion = [fields[f"object quaternion {axis}"] for axis in "xyzw"]
            assert np.linalg.norm(quaternion) == pytest.approx(1.0, abs=1e-5)
        if "Pushing" in env_id:
            np.testing.assert_allclose([fields[f"target {axis}"] for axis in "xyz"], info["goal_position"], atol=1e-6)
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    env.close()


def test_state_and_image_modes_run_the_same_physics() -> None:
    runs = []
    for env_id in ("MiniTouch/Pushing-v2", "MiniTouch/PushingState-v2"):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(1)
        trace = [obs["touch"]]
        for _ in range(15):
            obs, reward, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            trace += [obs["touch"], [reward]]
        runs.append(np.concatenate(trace))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_bad_obs_mode_is_refused() -> None:
    with pytest.raises(ValueError, match=r"obs_mode='pixels' is not known; accepted: 'image', 'state'"):
        gym.make("MiniTouch/Pushing-v2", obs_mode="pixels")


def test_state_preset_is_the_papers_sac_table_on_state() -> None:
    config = preset_config("state")
    assert config["sac"] == preset_config("paper")["sac"]
    assert STATE_PRESET.sac == PAPER_PRESET.sac and STATE_PRESET.callback == PAPER_PRESET.callback
    assert (config["policy"]["input"], config["curiosity"]["vision_key"]) == ("state", "state")
    assert config["policy"]["net_arch"] == [128, 128] and config["torch"]["num_threads"] == 1
    # The pilot's choice (results/state/README.md): alpha stays automatic downstream, the learning rate the paper's.
    assert config["adapt"] == {"ent_coef": "auto", "learning_rate": 3e-5} and PAPER_PRESET.adapt.ent_coef == 0.01


def test_sac_reads_the_state_only() -> None:
    env = make_vec_env("MiniTouch/OpeningState-v2", seed=0)
    model = make_sac(env, resolve_config("state", {"sac.buffer_size": 100}), seed=0, device="cpu")
    assert model.policy.actor.features_extractor.keys == ["state"]
    assert not any(isinstance(module, th.nn.Conv2d) for module in model.policy.modules())
    obs = env.reset()
    action = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(action, model.predict({**obs, "touch": obs["touch"] + 5.0}, deterministic=True)[0])
    assert not np.array_equal(action, model.predict({**obs, "state": obs["state"] + 0.5}, deterministic=True)[0])
    env.close()
    image_env = make_vec_env("MiniTouch/Opening-v2", seed=0)
    with pytest.raises(ValueError, match=r"policy\.input='state' but the observation has no 'state' key"):
        make_sac(image_env, resolve_config("state", {"sac.buffer_size": 100}), device="cpu")
    image_env.close()


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_learns_on_state(method: str) -> None:
    th.manual_seed(0)
    overrides = {
        "sac.buffer_size": 200,
        "sac.learning_starts": 40,
        "sac.batch_size": 16,
        "callback.learning_starts": 40,
        "callback.batch_size": 16,
        "callback.refresh_freq": 30,
        "curiosity.features_dim": 16,
        "curiosity.hidden_dims": [16],
    }
    config = resolve_config("state", overrides)
    probe = gym.make("MiniTouch/PushingState-v2")
    curiosity = make_curiosity(method, probe.observation_space, probe.action_space, **curiosity_kwargs(config))
    probe.close()
    assert not any(isinstance(module, th.nn.Conv2d) for module in curiosity.modules())
    env = make_vec_env(
        "MiniTouch/PushingState-v2", seed=0, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": curiosity}
    )
    model, callback = make_sac(env, config, seed=0, device="cpu"), make_curiosity_callback(curiosity, config)
    before = [p.detach().clone() for p in curiosity.parameters()]
    model.learn(70, callback=callback)
    trains = METHODS[method].trains  # RE3 has nothing to train
    assert model._n_updates == 30 and callback.n_updates == (30 if trains else 0)
    assert any(not th.equal(old, new) for old, new in zip(before, curiosity.parameters())) is trains
    rewards = model.replay_buffer.rewards[:70, 0]
    assert np.isfinite(rewards).all() and rewards.std() > 0
    env.close()
