"""Two value heads for on-policy curiosity: the non-episodic intrinsic return's advantages, their mix, the critic."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import obs_as_tensor

from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.envs import PointEnv
from sb3_toc.intrinsic_value import IntrinsicCritic, intrinsic_advantages
from sb3_toc.replay.ledger import EXTRINSIC_REWARD_KEY

SMALL = {"features_dim": 8, "hidden_dims": (8,)}
PPO_KWARGS = {"n_steps": 16, "batch_size": 8, "n_epochs": 2, "policy_kwargs": {"net_arch": [8]}, "seed": 0}


def test_the_intrinsic_advantages_are_not_cut_by_an_episode_end() -> None:
    """By hand: gamma 0.5, lambda 1, one env; the stream goes on through any episode's end."""
    rewards = np.array([[1.0], [2.0], [4.0]], dtype=np.float32)
    values = np.array([[0.5], [1.0], [2.0]], dtype=np.float32)
    last = np.array([8.0], dtype=np.float32)
    advantages = intrinsic_advantages(rewards, values, last, gamma=0.5, gae_lambda=1.0)
    # Returns with lambda 1: r2 + 0.5 * 8 = 8; r1 + 0.5 * 8 = 6; r0 + 0.5 * 6 = 4.
    np.testing.assert_allclose(advantages[:, 0] + values[:, 0], [4.0, 6.0, 8.0])
    # lambda 0: one-step TD errors r_t + gamma V(s_{t+1}) - V(s_t).
    td = intrinsic_advantages(rewards, values, last, gamma=0.5, gae_lambda=0.0)
    np.testing.assert_allclose(td[:, 0], [1.0 + 0.5 - 0.5, 2.0 + 1.0 - 1.0, 4.0 + 4.0 - 2.0])


class Recorder(BaseCallback):
    """After the curiosity callback: each step's stored rewards and the env's own, and the rollouts' advantages."""

    def __init__(self) -> None:
        super().__init__()
        self.stored: list[np.ndarray] = []
        self.extrinsic: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.stored.append(np.array(self.locals["rewards"]))
        self.extrinsic.append(np.array([info[EXTRINSIC_REWARD_KEY] for info in self.locals["infos"]], np.float32))
        return True


def point_envs(module, n_envs: int = 2, **wrapper_kwargs):
    return make_vec_env(lambda: PointEnv(max_steps=1000), n_envs=n_envs, seed=0, wrapper_class=CuriosityWrapper,
                        wrapper_kwargs={"curiosity": module, **wrapper_kwargs})  # fmt: skip


@pytest.mark.parametrize(("mode", "coefficients"), [("intrinsic", (0.0, 1.0)), ("mixed", (2.0, 1.0))])
def test_the_policy_follows_the_weighted_sum_of_both_advantages(monkeypatch, mode: str, coefficients) -> None:
    probe = PointEnv()
    th.manual_seed(0)
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **SMALL)
    extrinsic_coef, intrinsic_coef = coefficients
    env = point_envs(module, reward_mode=mode, extrinsic_coef=extrinsic_coef, intrinsic_coef=intrinsic_coef)
    model = PPO("MlpPolicy", env, **PPO_KWARGS)
    seen: list[dict] = []
    original = IntrinsicCritic.combine_and_train

    def spy(critic: IntrinsicCritic, last_observations):
        buffer = critic.model.rollout_buffer
        seen.append(
            {
                "task_advantages": buffer.advantages.copy(),
                "critic": copy.deepcopy(critic.policy),
                "rewards": np.stack(critic._rewards),
                "observations": buffer.observations.copy(),
                "last": np.array(last_observations),
            }
        )
        logs = original(critic, last_observations)
        seen[-1]["advantages"] = buffer.advantages.copy()
        return logs

    monkeypatch.setattr(IntrinsicCritic, "combine_and_train", spy)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=16)
    recorder = Recorder()
    model.learn(64, callback=CallbackList([callback, recorder]))
    assert callback.critic is not None and not callback.episodic  # RND: two heads, a non-episodic intrinsic return
    # The buffer stores the env's own reward (no time limit in these 32 steps per env, so no bootstrap added).
    np.testing.assert_array_equal(np.concatenate(recorder.stored), np.concatenate(recorder.extrinsic))
    assert len(seen) == 2
    for rollout in seen:
        flat = rollout["observations"].reshape(-1, *rollout["observations"].shape[2:])
        with th.no_grad():
            values = rollout["critic"].predict_values(obs_as_tensor(flat, "cpu")).numpy().reshape(16, 2)
            last = rollout["critic"].predict_values(obs_as_tensor(rollout["last"], "cpu")).numpy().flatten()
        assert np.abs(rollout["rewards"]).sum() > 0
        expected_intrinsic = intrinsic_advantages(rollout["rewards"], values, last, 0.99, model.gae_lambda)
        expected = extrinsic_coef * rollout["task_advantages"] + intrinsic_coef * expected_intrinsic
        np.testing.assert_allclose(rollout["advantages"], expected, rtol=1e-5, atol=1e-6)


def test_the_intrinsic_critic_trains_its_value_path_only_and_the_task_critic_trains_too() -> None:
    probe = PointEnv()
    th.manual_seed(0)
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **SMALL)
    model = PPO("MlpPolicy", point_envs(module), **PPO_KWARGS)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=16)
    model.learn(16, callback=callback)  # builds the critic; one rollout of 16 steps x 2 envs
    critic = callback.critic
    assert isinstance(critic, IntrinsicCritic) and type(critic.policy) is type(model.policy)
    before = copy.deepcopy(critic.policy.state_dict())
    task_before = copy.deepcopy(model.policy.value_net.state_dict())
    model.learn(32, callback=callback, reset_num_timesteps=False)  # one more rollout
    after = critic.policy.state_dict()
    assert critic is callback.critic  # the same model: the same critic
    assert critic.n_updates == 2 * 2 * 4  # 2 rollouts x n_epochs 2 x (32 transitions / batch_size 8)
    assert not th.equal(before["value_net.weight"], after["value_net.weight"])
    assert th.equal(before["action_net.weight"], after["action_net.weight"])  # its actor is never trained
    assert not th.equal(task_before["weight"], model.policy.value_net.state_dict()["weight"])


def test_a2c_takes_two_value_heads_over_the_whole_rollout() -> None:
    probe = PointEnv()
    th.manual_seed(0)
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **SMALL)
    model = A2C("MlpPolicy", point_envs(module), n_steps=8, policy_kwargs={"net_arch": [8]}, seed=0)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=16)
    model.learn(32, callback=callback)  # 2 rollouts of 8 steps x 2 envs: one update each (1 epoch, whole rollout)
    assert callback.critic is not None and callback.critic.n_updates == 2


@pytest.mark.parametrize(("method", "setting", "two_heads"), [("rnd", None, True), ("icm", None, False),
                                                               ("icm", True, True), ("rnd", False, False)])  # fmt: skip
def test_two_value_heads_are_rnds_default(method: str, setting, two_heads: bool) -> None:
    probe = PointEnv()
    module = make_curiosity(method, probe.observation_space, probe.action_space, **SMALL)
    callback = CuriosityCallback(module, learning_starts=16, two_value_heads=setting)
    PPO("MlpPolicy", point_envs(module), **PPO_KWARGS).learn(16, callback=callback)
    assert (callback.critic is not None) is two_heads and callback.episodic is not two_heads


def test_bad_settings_are_refused_in_one_line() -> None:
    probe = PointEnv()
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **SMALL)
    with pytest.raises(ValueError, match=r"two_value_heads must be True, False or None \(for RND\), got 'yes'"):
        CuriosityCallback(module, two_value_heads="yes")
    for gamma in (1.0, -0.1, True):
        with pytest.raises(ValueError, match=r"intrinsic_gamma must be a number in \[0, 1\)"):
            CuriosityCallback(module, intrinsic_gamma=gamma)
    sac = SAC("MlpPolicy", point_envs(module, n_envs=1), buffer_size=100, learning_starts=10, seed=0)
    with pytest.raises(ValueError, match=r"two_value_heads=True is for on-policy models \(PPO, A2C\); SAC"):
        sac.learn(10, callback=CuriosityCallback(module, two_value_heads=True))


def test_the_intrinsic_critic_is_saved_and_loaded_with_the_curiosity_state(tmp_path: Path) -> None:
    probe = PointEnv()
    th.manual_seed(0)
    module = make_curiosity("rnd", probe.observation_space, probe.action_space, **SMALL)
    model = PPO("MlpPolicy", point_envs(module), **PPO_KWARGS)
    callback = CuriosityCallback(module, batch_size=8, learning_starts=16)
    model.learn(32, callback=callback)
    callback.save(str(tmp_path / "curiosity.pt"))
    saved = copy.deepcopy(callback.critic.state_dict())

    twin = copy.deepcopy(module)
    other = PPO("MlpPolicy", point_envs(twin), **PPO_KWARGS)
    restored = CuriosityCallback(twin, batch_size=8, learning_starts=16)
    restored.load(str(tmp_path / "curiosity.pt"))
    restored.init_callback(other)
    restored._init_on_policy()
    assert restored.critic is not None and restored.critic.n_updates == saved["n_updates"] > 0
    for name, value in saved["policy"].items():
        assert th.equal(value, restored.critic.policy.state_dict()[name]), name
    with pytest.raises(ValueError, match=r"intrinsic_gamma=0.99, this one 0.9"):
        mismatched = CuriosityCallback(copy.deepcopy(module), learning_starts=16, intrinsic_gamma=0.9)
        mismatched.load(str(tmp_path / "curiosity.pt"))
        PPO("MlpPolicy", point_envs(mismatched.curiosity), **PPO_KWARGS).learn(16, callback=mismatched)
