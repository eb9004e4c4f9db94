"""RE3 (k-NN state entropy in a frozen random embedding) and E3B (elliptical episodic bonus): rewards by hand."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.envs import PointEnv

SPACE = spaces.Box(-np.inf, np.inf, (2,), np.float32)
ACTIONS = spaces.Box(-1, 1, (1,), np.float32)


class Pass(nn.Module):
    """An encoder that gives the observation itself: the embeddings are the points, so distances are by hand."""

    def __init__(self, observation_space: spaces.Box, features_dim: int) -> None:
        super().__init__()
        assert features_dim == observation_space.shape[0]

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations.float()


def points(*xs: float) -> th.Tensor:
    return th.tensor([[x, 0.0] for x in xs])


def raw(method: str, **kwargs):
    return make_curiosity(method, SPACE, ACTIONS, features_dim=2, encoder_class=Pass, normalize_reward=False, **kwargs)


def reward(module, next_points: th.Tensor, new: bool = False) -> th.Tensor:
    actions = th.zeros(len(next_points), 1)
    return module.intrinsic_reward(next_points, actions, next_points, update_stats=new)


# -- RE3 ---------------------------------------------------------------------------------------------------------------


def test_re3_rewards_the_distance_to_the_kth_other_nearest_visited_state() -> None:
    module = raw("re3", neighbours=3)
    assert not any(parameter.requires_grad for parameter in module.parameters())
    new = reward(module, points(0, 1, 2, 3, 10), new=True)  # in the memory first, then measured
    # 0: its others at 1, 2, 3, 10: the third nearest is 3; 2: at 1, 1, 2, 8: 2; 10: at 7, 8, 9, 10: 9.
    np.testing.assert_allclose(new.numpy(), np.log1p([3.0, 2.0, 2.0, 3.0, 9.0]), rtol=1e-6)
    # A state not in the memory: its own distance is not among them, so the (k+1)-th, here the 4th nearest.
    np.testing.assert_allclose(reward(module, points(20)).numpy(), np.log1p([19.0]), rtol=1e-6)
    # Revisits lower the reward of a state: three more at 10 make its 3rd other neighbour 10 itself.
    reward(module, points(10, 10, 10), new=True)
    assert reward(module, points(10))[0].item() == 0.0


def test_re3_keeps_the_last_memory_size_states_and_saves_them() -> None:
    module = raw("re3", neighbours=1, memory_size=3)
    reward(module, points(0, 1, 2, 3, 4), new=True)
    assert int(module.memory_count) == 5
    assert sorted(module.memory[:, 0].tolist()) == [2.0, 3.0, 4.0]  # the oldest went first
    twin = raw("re3", neighbours=1, memory_size=3)
    twin.load_state_dict(module.state_dict())
    th.testing.assert_close(reward(twin, points(7)), reward(module, points(7)))
    assert math.isclose(reward(module, points(7))[0].item(), math.log1p(4.0), rel_tol=1e-6)  # 2nd nearest: 3


def test_re3_refuses_bad_settings() -> None:
    with pytest.raises(ValueError, match="neighbours must be a positive integer, got 0"):
        raw("re3", neighbours=0)
    with pytest.raises(ValueError, match=r"memory_size \(3\) must be larger than neighbours \(3\)"):
        raw("re3", neighbours=3, memory_size=3)


def test_re3_with_sac_trains_nothing_and_refreshes_its_rewards() -> None:
    probe = PointEnv()
    module = make_curiosity("re3", probe.observation_space, probe.action_space, features_dim=8, hidden_dims=(8,))
    env = make_vec_env(PointEnv, seed=0, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": module})
    model = SAC("MlpPolicy", env, buffer_size=200, learning_starts=20, policy_kwargs={"net_arch": [8]}, seed=0)
    callback = CuriosityCallback(module, learning_starts=10**6, refresh_freq=25)  # no warning: nothing to train
    model.learn(60, callback=callback)
    assert callback.optimizer is None and callback.n_updates == 0
    assert int(module.memory_count) == 60
    stored = model.replay_buffer.rewards[:60, 0]
    # At learn()'s end every stored reward was recomputed against the memory of all 60 states.
    batch = model.replay_buffer
    recomputed = module.intrinsic_reward(
        th.as_tensor(batch.observations[:60, 0]), th.as_tensor(batch.actions[:60, 0]),
        th.as_tensor(batch.next_observations[:60, 0]),
    )  # fmt: skip
    np.testing.assert_allclose(stored, recomputed.numpy(), rtol=1e-5)
    assert stored.std() > 0


# -- E3B ---------------------------------------------------------------------------------------------------------------


def test_e3b_bonus_is_the_ellipse_norm_and_shrinks_with_each_revisit() -> None:
    module = raw("e3b", ridge=0.5)
    phi = points(1.0)  # |phi|^2 = 1
    first = reward(module, phi, new=True)[0].item()
    assert math.isclose(first, 1.0 / 0.5, rel_tol=1e-6)  # phi^T (lambda I)^-1 phi
    second = reward(module, phi, new=True)[0].item()
    assert math.isclose(second, first / (1 + first), rel_tol=1e-5)  # after C = lambda I + phi phi^T
    third = reward(module, phi, new=True)[0].item()
    assert third < second
    # An orthogonal direction is as new as the first state was.
    assert math.isclose(reward(module, th.tensor([[0.0, 1.0]]), new=True)[0].item(), 2.0, rel_tol=1e-5)


def test_e3b_keeps_one_ellipse_per_env_and_resets_it_at_the_episode_end() -> None:
    module = raw("e3b", ridge=1.0)
    same = th.tensor([[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(reward(module, same, new=True).numpy(), [1.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(reward(module, same, new=True).numpy(), [0.5, 0.5], rtol=1e-5)
    module.episode_ends(np.array([True, False]))  # env 0's episode ended: its ellipse starts again
    np.testing.assert_allclose(reward(module, same, new=True).numpy(), [1.0, 1 / 3], rtol=1e-5)
    # Transitions that are not new are measured against the envs' ellipses, one row per env, and nothing changes.
    before = module.inverse_covariance.clone()
    np.testing.assert_allclose(reward(module, same).numpy(), [0.5, 0.25], rtol=1e-5)
    assert th.equal(before, module.inverse_covariance)
    with pytest.raises(ValueError, match=r"episodic: .* \(2 envs\), one row per env; got a batch of 3"):
        reward(module, points(0, 1, 2))
    with pytest.raises(ValueError, match="E3B keeps 2 envs' ellipses, got 3 done flags"):
        module.episode_ends(np.array([True, False, True]))


def test_e3b_ellipses_are_saved_with_the_module() -> None:
    module = raw("e3b", ridge=1.0)
    reward(module, th.tensor([[1.0, 0.0], [0.0, 2.0]]), new=True)
    twin = raw("e3b", ridge=1.0)
    twin.load_state_dict(copy.deepcopy(module.state_dict()))
    th.testing.assert_close(twin.inverse_covariance, module.inverse_covariance)
    th.testing.assert_close(reward(twin, points(1, 1)), reward(module, points(1, 1)))


def test_e3b_with_sac_keeps_its_rewards_as_labelled_and_is_told_each_episode_end(monkeypatch) -> None:
    probe = PointEnv(max_steps=7)
    module = make_curiosity("e3b", probe.observation_space, probe.action_space, features_dim=8, hidden_dims=(8,))
    env = make_vec_env(lambda: PointEnv(max_steps=7), n_envs=2, seed=0, wrapper_class=CuriosityWrapper,
                       wrapper_kwargs={"curiosity": module})  # fmt: skip
    ends: list[np.ndarray] = []
    original = type(module).episode_ends
    monkeypatch.setattr(
        type(module), "episode_ends", lambda self, dones: (ends.append(dones.copy()), original(self, dones))
    )
    model = SAC("MlpPolicy", env, buffer_size=200, learning_starts=20, policy_kwargs={"net_arch": [8]}, seed=0)
    callback = CuriosityCallback(module, learning_starts=20, batch_size=8, refresh_freq=10)
    model.learn(60, callback=callback)
    assert callback.n_updates > 0
    assert len(ends) == 30 and all(done.shape == (2,) for done in ends)  # 60 steps of 2 envs: one call per step
    assert sum(int(done.sum()) for done in ends) >= 8  # episodes of at most 7 steps ended, and were said to end
    stored = model.replay_buffer.rewards[:30]
    np.testing.assert_array_equal(stored, callback.rewards.intrinsic[:30])  # as labelled: never refreshed
    with pytest.raises(ValueError, match=r"e3b's rewards depend on the episode .* cannot be refreshed"):
        callback.refresh_rewards()


def test_e3b_trains_its_inverse_dynamics_with_ppo() -> None:
    probe = PointEnv()
    th.manual_seed(0)
    module = make_curiosity("e3b", probe.observation_space, probe.action_space, features_dim=8, hidden_dims=(8,))
    env = make_vec_env(PointEnv, n_envs=2, seed=0, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": module})
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=8, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=0)
    before = [parameter.detach().clone() for parameter in module.parameters()]
    callback = CuriosityCallback(module, batch_size=8, learning_starts=16)
    model.learn(64, callback=callback)
    assert callback.n_updates > 0 and "inverse_loss" in module.last_loss_values
    assert any(not th.equal(old, new) for old, new in zip(before, module.parameters()))
    assert module.inverse_covariance is not None and module.inverse_covariance.shape == (2, 8, 8)
