"""Curiosity for on-policy models (PPO, A2C): the rewards that reach GAE, the module's training, the refusals."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import obs_as_tensor

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.envs import TouchImageEnv

TINY = {"features_dim": 16, "hidden_dims": (16,), "cnn_channels": (4, 8)}
PPO_KWARGS = {"n_steps": 16, "batch_size": 8, "n_epochs": 2, "policy_kwargs": {"net_arch": [8]}, "seed": 0}


class RewardedBy(gym.Wrapper):
    """The env with its reward replaced by a curiosity module's intrinsic reward of each transition."""

    def __init__(self, env: gym.Env, module) -> None:
        super().__init__(env)
        self.module = module

    def reset(self, **kwargs):
        self._observation, info = self.env.reset(**kwargs)
        return self._observation, info

    def step(self, action):
        observation, _, terminated, truncated, info = self.env.step(action)
        batch = (
            obs_as_tensor({key: value[None] for key, value in self._observation.items()}, "cpu"),
            th.as_tensor(np.asarray(action)[None]),
            obs_as_tensor({key: value[None] for key, value in observation.items()}, "cpu"),
        )
        reward = float(self.module.intrinsic_reward(*batch, update_stats=True)[0])
        self._observation = observation
        return observation, reward, terminated, truncated, info


@pytest.mark.parametrize(("method", "features"), [("icm", "random"), ("rnd", None), ("toc", "learned")])
def test_the_curiosity_reward_is_what_reaches_ppos_returns_and_advantages(method: str, features) -> None:
    """PPO + CuriosityCallback (module not training) against SB3's PPO on an env that pays that module's reward."""
    probe = TouchImageEnv(max_steps=100)
    kwargs = TINY if features is None else {**TINY, "features": features}
    th.manual_seed(0)
    module = make_curiosity(method, probe.observation_space, probe.action_space, **kwargs)
    twin = copy.deepcopy(module)
    env = make_vec_env(lambda: TouchImageEnv(max_steps=100), seed=0, wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": module})  # fmt: skip
    model = PPO("MultiInputPolicy", env, **PPO_KWARGS)
    # 2 rollouts, the module unchanged; one critic (RND's default is two: tests/test_sb3_toc_intrinsic_value.py)
    model.learn(32, callback=CuriosityCallback(module, learning_starts=10**9, two_value_heads=False))
    reference_env = make_vec_env(lambda: RewardedBy(TouchImageEnv(max_steps=100), twin), seed=0)
    reference = PPO("MultiInputPolicy", reference_env, **PPO_KWARGS)
    reference.learn(32)
    ours, theirs = model.rollout_buffer, reference.rollout_buffer
    assert np.abs(ours.rewards).sum() > 0
    for name in ("rewards", "returns", "advantages", "values", "actions"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), err_msg=name)
    for (name, value), other in zip(model.policy.state_dict().items(), reference.policy.state_dict().values()):
        assert th.equal(value, other), name  # PPO trained on the same rewards: the same policy


@pytest.mark.parametrize("algorithm", [PPO, A2C])
def test_the_module_trains_on_each_rollout_with_several_envs(algorithm) -> None:
    probe = TouchImageEnv()
    th.manual_seed(0)
    module = make_curiosity("toc", probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(TouchImageEnv, n_envs=2, seed=0, wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": module})  # fmt: skip
    kwargs = PPO_KWARGS if algorithm is PPO else {"n_steps": 16, "policy_kwargs": {"net_arch": [8]}, "seed": 0}
    model = algorithm("MultiInputPolicy", env, **kwargs)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=32)
    before = [parameter.detach().clone() for parameter in module.parameters()]
    model.learn(64, callback=callback)  # 2 rollouts of 16 steps x 2 envs: the second trains
    assert callback.on_policy and callback.episodic
    assert callback.n_updates == (2 * 32) // 8 if algorithm is PPO else callback.n_updates > 0
    assert any(not th.equal(old, new) for old, new in zip(before, module.parameters()))
    assert np.isfinite(model.rollout_buffer.rewards).all() and model.rollout_buffer.rewards.std() > 0
    assert callback.rewards is None  # no replay ledger for on-policy


def test_on_policy_refuses_a_non_episodic_curiosity_with_one_critic() -> None:
    probe = TouchImageEnv()
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(TouchImageEnv, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": module})
    model = PPO("MultiInputPolicy", env, **PPO_KWARGS)
    with pytest.raises(ValueError, match=r"episodic=False .* on PPO needs two_value_heads=True"):
        model.learn(16, callback=CuriosityCallback(module, episodic=False, two_value_heads=False))
    with pytest.raises(ValueError, match=r"episodic=True with two value heads: their intrinsic return is non-episodic"):
        model.learn(16, callback=CuriosityCallback(module, episodic=True))  # RND: two heads by default


def test_ppo_with_discrete_actions() -> None:
    from test_sb3_toc_modules import DiscreteMoves

    probe = DiscreteMoves(TouchImageEnv())
    th.manual_seed(0)
    module = make_curiosity("icm", probe.observation_space, probe.action_space, features="idf", **TINY)
    env = make_vec_env(lambda: DiscreteMoves(TouchImageEnv()), n_envs=2, seed=0, wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": module})  # fmt: skip
    model = PPO("MultiInputPolicy", env, **PPO_KWARGS)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=32)
    model.learn(64, callback=callback)
    assert callback.n_updates == 8 and model.rollout_buffer.rewards.std() > 0  # 2 rollouts of 32: 4 updates each
