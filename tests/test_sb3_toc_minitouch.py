"""sb3_toc on the MiniTouch envs: the default touch target is their force/torque, and learn() keeps rewards fresh."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from curiosity_cases import TINY
from stable_baselines3 import SAC
from stable_baselines3.common.env_util import make_vec_env

from sb3_toc import METHODS, CuriosityCallback, CuriosityWrapper, make_curiosity
from sb3_toc.replay.slots import read_transitions, stored_slots

minitouch_envs = pytest.importorskip("minitouch_envs")


def test_default_touch_target_is_the_force_torque() -> None:
    env = gym.make("MiniTouch/Pushing-v1")
    curiosity = make_curiosity("toc", env.observation_space, env.action_space)
    observation, _ = env.reset(seed=0)
    for _ in range(3):
        observation, _, _, _, info = env.step(env.action_space.sample())
    batch = {key: th.as_tensor(value[None]) for key, value in observation.items()}
    np.testing.assert_array_equal(curiosity.touch_target(batch)[0].numpy(), info["force_torque"])
    env.close()


@pytest.mark.parametrize("method", list(METHODS))
def test_learn_on_minitouch(method: str) -> None:
    probe = gym.make("MiniTouch/Pushing-v1")
    th.manual_seed(0)
    # ToC with the paper's encoder (84 x 84 input), the others with tiny networks.
    kwargs = {} if method == "toc" else TINY
    curiosity = make_curiosity(method, probe.observation_space, probe.action_space, **kwargs)
    probe.close()
    env = make_vec_env(lambda: CuriosityWrapper(gym.make("MiniTouch/Pushing-v1"), curiosity), n_envs=2, seed=0)
    model = SAC(
        "MultiInputPolicy",
        env,
        buffer_size=200,
        learning_starts=10_000,
        policy_kwargs={"net_arch": [32, 32], "features_extractor_kwargs": {"cnn_output_dim": 16}},
        seed=0,
    )
    callback = CuriosityCallback(curiosity, batch_size=16, learning_starts=16, refresh_freq=20)
    model.learn(40, callback=callback)
    assert (callback.n_updates > 0) is curiosity.trains  # RE3 has nothing to train
    buffer = model.replay_buffer
    slots = stored_slots(buffer)
    if not curiosity.refreshable:  # E3B: each reward as labelled at its step, the ledger's intrinsic reward
        np.testing.assert_array_equal(buffer.rewards[slots], callback.rewards.intrinsic[slots])
        assert np.max(np.abs(buffer.rewards[slots])) > 1e-3
        env.close()
        return
    observations, actions, next_observations = read_transitions(buffer, *slots)
    expected = curiosity.intrinsic_reward(
        {k: th.as_tensor(v) for k, v in observations.items()},
        th.as_tensor(actions),
        {k: th.as_tensor(v) for k, v in next_observations.items()},
    )
    rewards = buffer.rewards[slots]
    # Transitions were stored and hold curiosity rewards, not the buffer's zeros: all finite, not all zero, and well
    # above the tolerance of the comparison below.
    assert rewards.size > 0 and np.all(np.isfinite(rewards))
    assert np.max(np.abs(rewards)) > 1e-3
    np.testing.assert_allclose(rewards, expected.numpy(), rtol=1e-5, atol=1e-6)
    assert callback.rewards is not None
    # The sparse task reward (0 until success) is kept aside.
    assert set(np.unique(callback.rewards.extrinsic[slots])) <= {0.0, 25.0}
    env.close()


def test_scripted_pressing_episode_touches_the_cube_not_the_table() -> None:
    """The metrics of a scripted Playing episode that presses the cube: all touch is the cube's, none the table's."""
    from minitouch_envs.scripted import PlayingController
    from sb3_toc.lab import EpisodeMetrics

    env = gym.make("MiniTouch/Playing-v1")
    env.reset(seed=0)
    controller, episode = PlayingController(), EpisodeMetrics()
    for _ in range(40):
        *_, info = env.step(controller(env.unwrapped))
        episode.add(info, reward=0.0)
    env.close()
    metrics = episode.summary()
    assert metrics["touch_contacts"] >= 1 and metrics["table_contacts"] == 0
    assert (
        metrics["object_touch_interaction"] == pytest.approx(metrics["touch_interaction"])
        and metrics["touch_interaction"] > 1.0
    )
    assert metrics["reward_object_contact"] == 0.0 and np.isnan(metrics["reward_table_contact"])
