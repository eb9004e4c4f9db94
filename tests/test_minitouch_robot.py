"""The Panda's actions (fingers, yaw, physics steps) and the touch vector: openings and contact forces that respond
to pressing and grasping."""

import gymnasium as gym
import numpy as np
import pytest

import minitouch_envs  # noqa: F401 - registers the ids
from minitouch_envs.env import MiniTouchEnv
from minitouch_envs.robot import (
    EE_LINK,
    FINGER_LATCH,
    MAX_FINGER_STEP,
    MAX_LEAD,
    MAX_MOVE,
    MAX_YAW_STEP,
    YAW_LIMIT,
    Panda,
)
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


@pytest.mark.parametrize("task", ["Playing", "Pushing", "Opening", "Picking"])
def test_a_zero_action_holds_the_hand_within_1_cm_for_a_whole_episode(task):
    env = gym.make(f"MiniTouch/{task}-v1")
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for seed in (0, 8):  # Opening seed 8 starts where inverse kinematics needs more than two passes at the reset
        _, info = env.reset(seed=seed)
        start, farthest = np.array(info["ee_position"]), 0.0
        for _ in range(200):
            _, _, terminated, truncated, info = env.step(zero)
            farthest = max(farthest, float(np.linalg.norm(info["ee_position"] - start)))
            if terminated or truncated:
                break
        assert farthest < 0.01, f"{task} seed {seed}: the hand moved {100 * farthest:.2f} cm under zero actions"
    env.close()


def test_v0_keeps_the_measured_controller_whose_hand_drifts_under_zero_actions():
    with pytest.warns(DeprecationWarning, match="out of date"):
        env = gym.make("MiniTouch/Pushing-v0")
    assert env.unwrapped.robot.controller == "measured"
    _, info = env.reset(seed=0)
    start = np.array(info["ee_position"])
    for _ in range(50):
        info = env.step(np.zeros(4, dtype=np.float32))[-1]
    assert np.linalg.norm(info["ee_position"] - start) > 0.01  # results/archive/hand_drift.csv: 2.8 cm after 50 steps
    env.close()


def test_the_target_leads_a_pressing_hand_by_at_most_one_move_and_backs_off_in_one_step(sim):
    robot = _panda(sim)
    table = sim.create_box([0.8, 0.8, 0.02], [0.5, 0.0, -0.02])
    far_below = np.array([*LOW[:2], -1.0])  # the bounds do not stop the target: only the lead bound does
    for _ in range(8):
        _, touched = robot.apply_action(np.array([0.0, 0.0, -1.0, 1.0]), far_below, HIGH)
        assert -MAX_LEAD - 1e-9 <= robot.target[2] - robot.ee_position[2] < 0.0
    assert touched == {table}
    pressed = robot.ee_position.copy()
    forces, touched = robot.apply_action(np.array([0.0, 0.0, 0.0, 1.0]), far_below, HIGH)
    assert touched == {table} and np.abs(forces).max() > 1.0  # a zero action holds the press
    assert np.linalg.norm(robot.ee_position - pressed) < 0.005
    _, touched = robot.apply_action(np.array([0.0, 0.0, 0.5, 1.0]), far_below, HIGH)
    assert touched == set()  # moving up starts from the hand, not from the target under the table
    assert robot.ee_position[2] - pressed[2] > 0.5 * MAX_MOVE * 0.5


def test_free_moves_in_one_direction_per_axis_add_up_to_the_commanded_target(sim):
    robot = _panda(sim)
    moves = [np.array([0.5, 0.0, 0.0, 1.0]), np.array([0.0, -0.5, 0.25, 1.0]), np.array([0.2, -0.2, 0.5, 1.0])]
    for action in moves:
        robot.apply_action(action, LOW, HIGH)
    commanded = CENTRE + MAX_MOVE * np.sum([action[:3] for action in moves], axis=0)
    assert robot.target == pytest.approx(commanded)
    for _ in range(10):  # the arm settles on the target
        robot.apply_action(np.array([0.0, 0.0, 0.0, 1.0]), LOW, HIGH)
    assert np.linalg.norm(robot.ee_position - commanded) < 0.003


def test_an_unknown_controller_is_refused_with_the_accepted_ones(sim):
    with pytest.raises(ValueError, match=r"controller='absolute'.*'target', 'measured'"):
        Panda(sim, finger_force=25.0, rest_pose=Task.rest_pose, controller="absolute")
    with pytest.raises(ValueError, match="controller='absolute'"):
        MiniTouchEnv("pushing", controller="absolute")


def _forces(obs):
    return obs["touch"][5:]


def test_free_motion_reads_no_force():
    env = gym.make("MiniTouch/Picking-v1", object_set="cube")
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
    env = gym.make("MiniTouch/Picking-v1", object_set="cube")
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
    env = gym.make("MiniTouch/Playing-v1")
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
    env = gym.make("MiniTouch/Playing-v1")
    env.reset(seed=0)
    inner = env.unwrapped
    space = env.observation_space["touch"]
    assert np.all(space.high[5:] == inner.task.force_bound) and np.all(space.low[5:] == -inner.task.force_bound)
    inner._forces = np.full(6, 1e4)
    assert np.all(inner._touch()[5:] == inner.task.force_bound)


TABLE_TASKS = ["MiniTouch/Playing-v1", "MiniTouch/Pushing-v1", "MiniTouch/Picking-v1"]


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
    env_id = "MiniTouch/Playing-v1"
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
    env = gym.make("MiniTouch/Playing-v1")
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
