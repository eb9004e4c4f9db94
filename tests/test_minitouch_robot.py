"""The touch vector: finger openings and contact forces that respond to pressing and grasping."""

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401 - registers the ids
from minitouch_envs.scripted import PickingController, PlayingController


def _forces(obs):
    return obs["touch"][5:]


def test_free_motion_reads_no_force():
    env = gym.make("MiniTouch/Picking-v0", object_set="cube")
    env.reset(seed=0)
    inner = env.unwrapped
    far = -0.15 if inner.task.object.position[1] > 0 else 0.15
    peak = 0.0
    for step in range(20):
        target = np.array([0.6, far, 0.12 + 0.02 * np.sin(step)])
        action = np.clip((target - inner.robot.ee_position) / 0.06, -1, 1)
        obs, *_ = env.step(np.array([*action, 1.0 if step % 4 < 2 else -1.0], dtype=np.float32))
        peak = max(peak, np.abs(_forces(obs)).max())
    assert peak < 0.5


def test_grasp_squeezes_far_beyond_free_motion():
    env = gym.make("MiniTouch/Picking-v0", object_set="cube")
    obs, _ = env.reset(seed=1)
    controller = PickingController()
    squeezes, openings = [], []
    for _ in range(40):
        obs, _, terminated, _, info = env.step(controller(env.unwrapped))
        if controller.phase == "lift":
            squeezes.append(_forces(obs))
            openings.append(obs["touch"][3:5])
        if terminated:
            break
    assert info["is_success"] and squeezes
    squeeze = np.mean(squeezes, axis=0)
    # The squeeze is along the hand's y axis, opposite on the two fingers, near the commanded 40 N.
    assert squeeze[1] > 10.0 and squeeze[4] < -10.0
    assert np.all(np.abs(squeeze) <= 200.0)
    assert 0.2 < np.mean(openings) < 0.9  # fingers rest on the 4.5 cm cube, neither open nor shut
    assert info["contact"]


def test_pressing_on_the_cube_shows_on_the_finger_axis():
    env = gym.make("MiniTouch/Playing-v0")
    env.reset(seed=0)
    controller = PlayingController()
    peak_press, contacts = 0.0, 0
    for _ in range(30):
        obs, _, _, _, info = env.step(controller(env.unwrapped))
        contacts += info["contact"]
        forces = _forces(obs)
        peak_press = max(peak_press, abs(forces[2]) + abs(forces[5]))
    assert contacts > 0
    assert peak_press > 5.0


def test_forces_are_clipped_to_the_task_bound():
    env = gym.make("MiniTouch/Playing-v0")
    env.reset(seed=0)
    inner = env.unwrapped
    space = env.observation_space["touch"]
    assert np.all(space.high[5:] == inner.task.force_bound) and np.all(space.low[5:] == -inner.task.force_bound)
    inner._forces = np.full(6, 1e4)
    assert np.all(inner._touch()[5:] == inner.task.force_bound)
