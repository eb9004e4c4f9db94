import gymnasium as gym
import numpy as np
import pytest

import minitouch_envs  # noqa: F401 - registers the ids
from minitouch_envs.scripted import run_episode
from minitouch_envs.tasks.base import SUCCESS_REWARD


@pytest.mark.parametrize(
    "env_id", ["MiniTouch/Pushing-v1", "MiniTouch/Opening-v1", "MiniTouch/Picking-v1", "MiniTouch/PickingUnseenTest-v1"]
)
def test_scripted_controller_solves_most_episodes(env_id):
    results = [run_episode(env_id, seed) for seed in range(8)]
    successes = [r for r in results if r["success"]]
    assert len(successes) >= 6, [r["steps"] for r in results]
    assert all(r["steps"] < 200 for r in successes)


def _zero(env):
    return np.zeros(env.action_space.shape, dtype=np.float32)


@pytest.mark.parametrize(("offset", "success"), [(0.02, True), (0.068, True), (0.072, False), (0.09, False)])
def test_pushing_succeeds_within_7_cm_and_ends(offset, success):
    env = gym.make("MiniTouch/Pushing-v1")
    env.reset(seed=0)
    inner = env.unwrapped
    goal = inner.task.goal
    inner.sim.set_base_pose(inner.task.object_body, [goal[0] + offset, goal[1], goal[2]])
    _, reward, terminated, truncated, info = env.step(_zero(env))
    assert info["is_success"] == success and terminated == success and not truncated
    assert reward == (SUCCESS_REWARD if success else 0.0)
    assert (info["goal_distance"] < 0.07) == success


@pytest.mark.parametrize("env_id", ["MiniTouch/Pushing-v1", "MiniTouch/Picking-v1"])
def test_leaving_the_bounds_ends_the_episode_without_reward(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    inner = env.unwrapped
    inner.sim.set_base_pose(inner.task.object_body, [0.6, inner.task.hand_high[1] + 0.1, 0.03])
    _, reward, terminated, _, info = env.step(_zero(env))
    assert terminated and reward == 0.0 and not info["is_success"]


def test_opening_succeeds_at_30_degrees():
    env = gym.make("MiniTouch/Opening-v1")
    env.reset(seed=0)
    inner = env.unwrapped
    inner.sim.reset_joints(inner.task.cabinet, [0], [np.deg2rad(25.0)])
    _, reward, terminated, _, info = env.step(_zero(env))
    assert reward == 0.0 and not terminated and info["door_angle"] == pytest.approx(np.deg2rad(25.0), abs=0.01)
    inner.sim.reset_joints(inner.task.cabinet, [0], [np.deg2rad(31.0)])
    _, reward, terminated, _, info = env.step(_zero(env))
    assert reward == SUCCESS_REWARD and terminated and info["is_success"]


def test_picking_lift_threshold():
    env = gym.make("MiniTouch/Picking-v1", object_set="cube")
    env.reset(seed=0)
    assert env.unwrapped.task.evaluate(env.unwrapped.sim).success is False
    result = run_episode("MiniTouch/Picking-v1", seed=0, object_set="cube")
    assert result["success"] and result["info"]["object_height"] >= 0.05


def test_playing_never_rewards_or_terminates():
    env = gym.make("MiniTouch/Playing-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        _, reward, terminated, _, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        assert reward == 0.0 and not terminated and not info["is_success"]
    assert "object_displacement" in info


def test_pushing_placement_matches_the_paper():
    env = gym.make("MiniTouch/Pushing-v1")
    for seed in range(20):
        _, info = env.reset(seed=seed)
        distance = np.linalg.norm(info["object_position"][:2] - info["goal_position"][:2])
        assert 0.10 - 1e-3 <= distance <= 0.20 + 1e-3


def test_hand_stays_in_bounds():
    env = gym.make("MiniTouch/Picking-v1")
    env.reset(seed=0)
    low, high = env.unwrapped.task.hand_low, env.unwrapped.task.hand_high
    for action in ([1, 1, 1, 0], [-1, -1, -1, 0]):
        for _ in range(15):
            env.step(np.array(action, dtype=np.float32))
        position = env.unwrapped.robot.ee_position
        assert np.all(position >= low - 0.02) and np.all(position <= high + 0.02)


def test_pick_up_hands_pybullet_the_same_vertex_lists_for_a_shape():
    """PyBullet keeps references to the vertex rows it is given: new lists per env would leak (see simulator)."""
    from minitouch_envs import simulator

    gym.make("MiniTouch/Picking-v1").close()  # the shape drawn at construction
    for _ in range(2):
        env = gym.make("MiniTouch/Picking-v1")
        env.reset(seed=7)
        before = simulator._vertex_rows.cache_info()
        env.close()
    again = gym.make("MiniTouch/Picking-v1")
    again.reset(seed=7)
    after = simulator._vertex_rows.cache_info()
    again.close()
    assert after.currsize == before.currsize and after.hits > before.hits
