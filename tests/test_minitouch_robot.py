"""The Panda's actions (fingers, yaw, physics steps) and the touch vector: openings and contact forces that respond
to pressing and grasping."""

import gymnasium as gym
import numpy as np
import pytest

import minitouch_envs  # noqa: F401 - registers the ids
from minitouch_envs.robot import EE_LINK, FINGER_LATCH, MAX_FINGER_STEP, MAX_YAW_STEP, YAW_LIMIT, Panda
from minitouch_envs.scripted import PickingController, PlayingController
from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import Task

CENTRE = np.array([0.5, 0.0, 0.15])
LOW, HIGH = np.array([0.35, -0.2, 0.05]), np.array([0.65, 0.2, 0.3])


@pytest.fixture
def sim():
    world = Simulator()
    yield world
    world.close()


def _panda(sim: Simulator, finger_opening: float = 1.0, **kwargs) -> Panda:
    """A Panda alone in the world (nothing to touch), holding its end effector at ``CENTRE``."""
    robot = Panda(sim, finger_force=25.0, rest_pose=Task.rest_pose, **kwargs)
    robot.calibrate(CENTRE)
    robot.reset(CENTRE, finger_opening=finger_opening)
    return robot


def _fingers(command: float, yaw: float | None = None) -> np.ndarray:
    """:return: an action that holds the hand's position and gives ``command`` to the fingers (and the yaw)."""
    return np.array([0.0, 0.0, 0.0, command] + ([] if yaw is None else [yaw]))


def test_discrete_fingers_latch_only_past_the_threshold(sim):
    robot = _panda(sim, finger_opening=0.5, discrete_fingers=True)
    commands = [FINGER_LATCH, -FINGER_LATCH, -FINGER_LATCH - 0.01, 0.3, FINGER_LATCH, FINGER_LATCH + 0.01, -0.3]
    openings = []
    for command in commands:
        robot.apply_action(_fingers(command), LOW, HIGH)
        openings.append(robot.gripper.opening)
    # At the threshold nothing changes; past it the fingers latch shut or open and stay so in between.
    assert openings == [0.5, 0.5, 0.0, 0.0, 0.0, 1.0, 1.0]
    for _ in range(3):
        robot.apply_action(_fingers(-1.0), LOW, HIGH)
    assert np.all(robot.finger_openings < 0.05)  # the motors follow the latch


def test_continuous_fingers_step_by_the_command_within_0_and_1(sim):
    robot = _panda(sim, finger_opening=0.5)
    openings = []
    for command in (0.5, 1.0, -1.0, -1.0, 0.2):
        robot.apply_action(_fingers(command), LOW, HIGH)
        openings.append(robot.gripper.opening)
    expected = [0.5 + 0.5 * MAX_FINGER_STEP, 1.0, 1.0 - MAX_FINGER_STEP, 0.0, 0.2 * MAX_FINGER_STEP]
    assert openings == pytest.approx(expected)


def test_yaw_steps_and_stops_at_the_limit(sim):
    robot = _panda(sim, yaw_control=True)
    yaws = []
    for turn in [1.0] * 10 + [-1.0] * 20:
        robot.apply_action(_fingers(0.0, yaw=turn), LOW, HIGH)
        yaws.append(robot.gripper.yaw)
    assert yaws[0] == pytest.approx(MAX_YAW_STEP)
    assert max(yaws) == YAW_LIMIT and yaws[9] == YAW_LIMIT
    assert min(yaws) == -YAW_LIMIT and yaws[-1] == -YAW_LIMIT
    # The hand has turned to the limit.
    measured = sim.rotation_matrix(sim.link_pose(robot.body, EE_LINK)[1])
    np.testing.assert_allclose(measured, sim.rotation_matrix(robot.orientation(-YAW_LIMIT)), atol=0.02)
    robot.reset(CENTRE, yaw=0.1)
    assert robot.gripper.yaw == 0.1 and robot.gripper.opening == 1.0


def test_without_yaw_control_the_yaw_stays_and_a_fifth_element_is_refused(sim):
    robot = _panda(sim)
    robot.apply_action(_fingers(0.0), LOW, HIGH)
    assert robot.gripper.yaw == 0.0
    with pytest.raises(ValueError, match="expects 4"):
        robot.apply_action(_fingers(0.0, yaw=1.0), LOW, HIGH)
    with pytest.raises(ValueError, match="touch_window"):
        robot.apply_action(_fingers(0.0), LOW, HIGH, touch_window=25)


def test_apply_action_reads_zero_force_in_free_air_and_the_table_when_pressed(sim):
    robot = _panda(sim)
    for action in ([1.0, 1.0, 1.0, -1.0], [-1.0, -1.0, -1.0, 1.0]):  # moving and closing or opening the fingers
        forces, touched = robot.apply_action(np.array(action), LOW, HIGH, touch_window=24)
        assert touched == set() and np.array_equal(forces, np.zeros(6))
    table = sim.create_box([0.8, 0.8, 0.02], [0.5, 0.0, -0.02])
    below_the_table = np.array([*LOW[:2], -0.05])
    for _ in range(8):
        forces, touched = robot.apply_action(np.array([0.0, 0.0, -1.0, 1.0]), below_the_table, HIGH)
    assert touched == {table} and forces.shape == (6,) and np.abs(forces).max() > 1.0
    assert robot.ee_position[2] > 0.0  # held up by the table, not sunk into it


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


TABLE_TASKS = ["MiniTouch/Playing-v0", "MiniTouch/Pushing-v0", "MiniTouch/Picking-v0"]


def _down_pushing_steps(env_id: str, steps: int, seed: int = 0, floor: float | None = None, **kwargs):
    """A random policy that mostly pushes down (with the hand's lowest z set to ``floor``): yields each step's info."""
    env = gym.make(env_id, **kwargs)
    if floor is not None:
        env.unwrapped.task.hand_low = np.array([*env.unwrapped.task.hand_low[:2], floor])
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        action[2] = rng.uniform(-1.0, 0.2)
        _, _, terminated, truncated, info = env.step(action)
        yield info
        if terminated or truncated:
            env.reset()
    env.close()


@pytest.mark.parametrize("env_id", TABLE_TASKS)
def test_the_hand_floor_keeps_the_fingers_off_the_table(env_id):
    """The reference's clearance: at the lowest hand height the fingertips stay above the table top."""
    infos = list(_down_pushing_steps(env_id, 300))
    heights = [info["ee_position"][2] for info in infos]
    low = gym.make(env_id).unwrapped.task.hand_low[2]
    assert min(heights) < low + 0.005  # the policy does reach the floor
    assert not any(info["table_contact"] for info in infos)
    # Every force reading comes from the object.
    assert all(info["contact"] for info in infos if np.any(info["force_torque"] != 0))


def test_touch_is_read_at_the_end_of_the_step():
    """
    With the hand let down to 1 cm (fingertips about 1 mm over the table, where they scrape it in sideways moves),
    a reading over the whole action (touch_window=24) sees contacts that the state the step ends in does not have.
    """
    env_id = "MiniTouch/Playing-v0"
    end = list(_down_pushing_steps(env_id, 200, floor=0.01))
    whole = list(_down_pushing_steps(env_id, 200, floor=0.01, touch_window=24))
    # The same actions: the reading's window does not change the physics, only what is read.
    np.testing.assert_allclose([i["ee_position"] for i in end], [i["ee_position"] for i in whole])
    table_end, table_whole = (sum(i["table_contact"] for i in infos) for infos in (end, whole))
    assert 0 < table_end < table_whole / 2
    # At the end of the step, a force reading always comes with a contact at that moment.
    assert all(i["contact"] or i["table_contact"] for i in end if np.any(i["force_torque"] != 0))
    with pytest.raises(ValueError, match="touch_window"):
        gym.make(env_id, touch_window=0)


def test_pressing_the_table_shows_as_table_contact_not_object_contact():
    env = gym.make("MiniTouch/Playing-v0")
    env.reset(seed=0)
    inner = env.unwrapped
    inner.sim.park(inner.task.object_body)
    inner.task.hand_low = inner.task.hand_low - np.array([0, 0, 0.03])  # let the hand reach the table
    table = []
    for _ in range(12):
        _, _, _, _, info = env.step(np.array([0, 0, -1, 1], dtype=np.float32))
        table.append(info["table_contact"])
        assert not info["contact"]
    assert any(table) and np.any(info["force_torque"] != 0)
