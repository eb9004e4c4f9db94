"""CuriosityWrapper: space checks, the extrinsic reward in info, reward modes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from curiosity_cases import TINY
from gymnasium.utils.env_checker import check_env

from sb3_toc import CuriosityWrapper, make_curiosity
from sb3_toc.envs import PointEnv, TouchImageEnv


def wrap(env: TouchImageEnv | PointEnv, method: str = "toc", **kwargs) -> CuriosityWrapper:
    curiosity = make_curiosity(method, env.observation_space, env.action_space, **TINY)
    return CuriosityWrapper(env, curiosity, **kwargs)


def test_passes_the_gymnasium_env_checker() -> None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(different from the unwrapped|infinity)")
        check_env(wrap(TouchImageEnv(), vision_key="image", touch_key="touch"), skip_render_check=True)


@pytest.mark.parametrize(
    ("mode", "coefs", "expected_factor"),
    [("intrinsic", {}, 0.0), ("extrinsic", {}, 1.0), ("mixed", {"extrinsic_coef": 0.5, "intrinsic_coef": 2.0}, 0.5)],
)
def test_records_the_env_reward_and_weights_it_by_mode(mode: str, coefs: dict, expected_factor: float) -> None:
    inner, reference = TouchImageEnv(), TouchImageEnv()
    env = wrap(inner, reward_mode=mode, **coefs)
    observation, _ = env.reset(seed=3)
    expected_observation, _ = reference.reset(seed=3)
    action = np.array([0.5, -0.2, 0.0, 1.0], dtype=np.float32)
    observation, reward, *_, info = env.step(action)
    expected_observation, expected_reward, *_ = reference.step(action)
    np.testing.assert_array_equal(observation["image"], expected_observation["image"])
    np.testing.assert_array_equal(observation["touch"], expected_observation["touch"])
    assert info["extrinsic_reward"] == pytest.approx(expected_reward)
    assert reward == pytest.approx(expected_factor * expected_reward)
    assert (info["extrinsic_coef"], info["intrinsic_coef"]) == (env.extrinsic_coef, env.intrinsic_coef)
    assert info["is_success"] is False


def test_set_reward_mode_switches_phases() -> None:
    env = wrap(TouchImageEnv())
    assert (env.reward_mode, env.extrinsic_coef, env.intrinsic_coef) == ("intrinsic", 0.0, 1.0)
    env.set_reward_mode("extrinsic")
    assert (env.reward_mode, env.extrinsic_coef, env.intrinsic_coef) == ("extrinsic", 1.0, 0.0)
    env.set_reward_mode("mixed", extrinsic_coef=1.0, intrinsic_coef=0.1)
    assert (env.extrinsic_coef, env.intrinsic_coef) == (1.0, 0.1)
    with pytest.raises(ValueError, match=r"unknown reward_mode 'task': accepted are \('intrinsic', 'extrinsic', 'mix"):
        env.set_reward_mode("task")


def test_rejects_a_module_built_for_other_spaces() -> None:
    point = PointEnv()
    curiosity = make_curiosity("icm", point.observation_space, point.action_space, **TINY)
    with pytest.raises(ValueError, match=r"observation space .* is not the curiosity module's"):
        CuriosityWrapper(TouchImageEnv(), curiosity)


def test_rejects_keys_missing_from_the_observation_or_the_module() -> None:
    with pytest.raises(ValueError, match=r"touch_key 'force' is not in the observation, whose keys are \['image', 'to"):
        wrap(TouchImageEnv(), touch_key="force")
    env = TouchImageEnv()
    curiosity = make_curiosity("icm", env.observation_space, env.action_space, vision_key="touch", **TINY)
    with pytest.raises(ValueError, match="vision_key 'image' differs from the curiosity module's 'touch'"):
        CuriosityWrapper(env, curiosity, vision_key="image")


def test_works_on_a_plain_box_env() -> None:
    env = wrap(PointEnv(), method="rnd", reward_mode="extrinsic")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert reward == info["extrinsic_reward"] < 0


class RewardOf(TouchImageEnv):
    def __init__(self, reward: float) -> None:
        super().__init__()
        self.fixed = reward

    def step(self, action):
        observation, _, terminated, truncated, info = super().step(action)
        return observation, self.fixed, terminated, truncated, info


@pytest.mark.parametrize("mode", ["intrinsic", "extrinsic", "mixed"])
@pytest.mark.parametrize("reward", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_env_reward_raises_in_every_mode(mode: str, reward: float) -> None:
    env = wrap(RewardOf(reward), reward_mode=mode)
    env.reset(seed=0)
    with pytest.raises(FloatingPointError, match="non-finite reward"):
        env.step(env.action_space.sample())


@pytest.mark.parametrize(
    "coefs", [{"extrinsic_coef": float("nan")}, {"intrinsic_coef": float("inf")}, {"intrinsic_coef": "1"}]
)
def test_rejects_non_finite_coefficients(coefs: dict) -> None:
    with pytest.raises(ValueError, match="must be a finite number"):
        wrap(TouchImageEnv(), reward_mode="mixed", **coefs)


def test_builds_its_module_from_a_method_name() -> None:
    env = CuriosityWrapper(TouchImageEnv(), "toc", curiosity_kwargs={**TINY, "forward_weight": 0.3})
    assert env.curiosity.name == "toc" and env.curiosity.forward_weight == 0.3
    assert env.curiosity.observation_space == env.observation_space
    with pytest.raises(ValueError, match="curiosity_kwargs apply to a curiosity given by name"):
        CuriosityWrapper(TouchImageEnv(), env.curiosity, curiosity_kwargs={"forward_weight": 0.3})
    with pytest.raises(ValueError, match="unknown curiosity method 'tocc'"):
        CuriosityWrapper(TouchImageEnv(), "tocc")


def run_episode(env: CuriosityWrapper) -> None:
    env.reset(seed=0)
    env.action_space.seed(0)
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            return


def test_warns_once_when_no_callback_adds_the_curiosity_reward() -> None:
    import gymnasium as gym

    env = wrap(gym.wrappers.TimeLimit(TouchImageEnv(), 5))
    with pytest.warns(RuntimeWarning, match=r"without a CuriosityCallback: the rewards it returns are 0 x the task"):
        run_episode(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run_episode(env)  # once
        quiet = wrap(gym.wrappers.TimeLimit(TouchImageEnv(), 5), reward_mode="extrinsic")
        run_episode(quiet)  # nothing to add in extrinsic mode
        attached = wrap(gym.wrappers.TimeLimit(TouchImageEnv(), 5))
        attached.attach_callback()
        run_episode(attached)


@pytest.mark.parametrize("vec_env", ["dummy", "subproc"])
def test_the_callback_tells_every_wrapper_it_adds_the_reward(vec_env: str) -> None:
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from sb3_toc import CuriosityCallback

    probe = TouchImageEnv()
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(
        lambda: gym.wrappers.TimeLimit(TouchImageEnv(), 5),
        n_envs=2,
        wrapper_class=CuriosityWrapper,
        wrapper_kwargs={"curiosity": curiosity},
        vec_env_cls=DummyVecEnv if vec_env == "dummy" else SubprocVecEnv,
    )
    assert env.get_attr("_callback_attached") == [False, False]
    model = SAC("MultiInputPolicy", env, buffer_size=100, learning_starts=50, policy_kwargs={"net_arch": [8]})
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*without a CuriosityCallback")
        model.learn(20, callback=CuriosityCallback(curiosity, learning_starts=50))  # 2 x 10 steps: 4 episode ends
    assert env.get_attr("_callback_attached") == [True, True]
    env.close()
