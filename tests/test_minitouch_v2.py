"""MiniTouch v2, the reference MiniTouch's benchmark: its world, arm, touch sensor, success tests and our side of the
parity protocol (``benchmarks/reference_parity.py``), which runs here without the reference."""

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import minitouch_envs
from minitouch_envs.scripted import run_episode
from minitouch_envs.settling_robot import (
    REFERENCE_IK_EVERY,
    SETTLE_ARM_FORCE,
    SETTLE_STEPS,
    SettlingPanda,
)
from minitouch_envs.tasks.base import SUCCESS_REWARD
from minitouch_envs.tasks.v2 import CUBE_MASS, DOOR_JOINT, TABLE_TOP

V2_IDS = ["MiniTouch/Playing-v2", "MiniTouch/Pushing-v2", "MiniTouch/Opening-v2", "MiniTouch/Picking-v2"]
ARM = list(range(7))


def _zero(env: gym.Env) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=np.float32)


def test_v2_ids_name_their_version():
    assert set(V2_IDS) <= set(minitouch_envs.ENV_IDS) and not set(V2_IDS) & set(minitouch_envs.LATEST_IDS)
    for name in ("Playing", "Pushing", "Picking"):
        for variant in ("", "Unseen", "UnseenTest"):
            assert gym.spec(f"MiniTouch/{name}{variant}-v2").kwargs["version"] == "v2"
    env = gym.make("MiniTouch/PickingUnseenTest-v2")
    assert env.unwrapped.task.object_set == "test" and env.unwrapped.version == "v2"
    env.close()


def test_the_world_is_the_references():
    env = gym.make("MiniTouch/Playing-v2")
    _, info = env.reset(seed=0)
    inner = env.unwrapped
    sim = inner.sim
    # The reference's table top (its URDF: a 5 cm box centred at z -0.05), hand start and cube.
    assert TABLE_TOP == pytest.approx(-0.025)
    np.testing.assert_allclose(info["ee_position"], [0.70, -0.03, 0.039], atol=2e-3)
    assert sim.client.getDynamicsInfo(inner.task.object_body, -1)[0] == pytest.approx(CUBE_MASS)
    assert inner.task.object.position[2] == pytest.approx(TABLE_TOP + 0.0275, abs=1e-3)  # resting on the table
    robot = inner.robot
    assert isinstance(robot, SettlingPanda) and robot.finger_forces == (25.0, 20.0)
    assert sim.client.getDynamicsInfo(robot.body, 9)[9] == pytest.approx(3e5)  # the fingers' contact stiffness
    env.close()
    opening = gym.make("MiniTouch/Opening-v2")
    _, info = opening.reset(seed=0)
    np.testing.assert_allclose(info["ee_position"], [0.599, 0.211, 0.046], atol=2e-3)
    assert opening.unwrapped.robot.finger_forces == (25.0, 20.0)
    opening.close()
    picking = gym.make("MiniTouch/Picking-v2")
    assert picking.unwrapped.robot.finger_forces == (350.0, 400.0)
    assert picking.observation_space["touch"].high[-1] == 200.0
    picking.close()


@pytest.mark.parametrize("env_id", V2_IDS)
def test_the_joint_sensor_reads_the_fingers_weight_in_free_air_and_the_contact_sensor_nothing(env_id):
    joint, contact = gym.make(env_id), gym.make(env_id, touch_sensor="contact")
    readings = {}
    for name, env in (("joint", joint), ("contact", contact)):
        env.reset(seed=0)
        env.step(np.array([0, 0, 1, 0, 0][: env.action_space.shape[0]], dtype=np.float32))  # away from the object
        for _ in range(3):  # then still: the reading of a hand at rest
            obs, _, _, _, info = env.step(_zero(env))
        assert not info["contact"]
        np.testing.assert_array_equal(obs["touch"][5:], info["force_torque"])
        readings[name] = info["force_torque"].reshape(2, 3)
        env.close()
    np.testing.assert_allclose(np.linalg.norm(readings["joint"], axis=1), [0.98, 0.98], atol=0.05)
    np.testing.assert_array_equal(readings["contact"], 0.0)


def test_pressing_the_heavy_cube_reads_force_on_the_joints():
    env = gym.make("MiniTouch/Playing-v2")
    env.reset(seed=3)
    inner = env.unwrapped
    cube = inner.task.object.position
    readings, touched = [], []
    for step in range(12):  # above the cube, then down onto it
        target = [cube[0], cube[1], 0.09 if step < 6 else 0.0]
        action = np.clip((np.asarray(target) - inner.robot.ee_position) / 0.06, -1, 1)
        _, _, _, _, info = env.step(np.array([*action, -1.0], dtype=np.float32))
        readings.append(np.linalg.norm(info["force_torque"].reshape(2, 3), axis=1).max())
        touched.append(info["contact"])
    assert any(touched[6:]) and max(readings[6:]) > 5.0, (readings, touched)
    np.testing.assert_allclose(inner.task.object.position[:2], cube[:2], atol=5e-3)  # 50 kg: it hardly moves
    env.close()


@pytest.mark.parametrize("env_id", V2_IDS)
def test_zero_actions_hold_the_hand(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    start = None
    for step in range(40):
        env.step(_zero(env))
        if step == 4:  # Opening starts below its bounds and rises to them first
            start = env.unwrapped.robot.ee_position
    assert np.linalg.norm(env.unwrapped.robot.ee_position - start) < 1e-3
    env.close()


def test_an_action_settles_within_its_physics_steps():
    env = gym.make("MiniTouch/Pushing-v2", ik_every=REFERENCE_IK_EVERY)
    env.reset(seed=0)
    robot = env.unwrapped.robot
    env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    assert robot.settle_steps > 20  # a 6 cm move takes time
    target = robot.target
    env.step(_zero(env))
    assert 1 <= robot.settle_steps <= SETTLE_STEPS
    assert np.linalg.norm(robot.ee_position - target) < 2e-3
    env.close()


def test_a_touch_window_averages_the_last_steps_of_an_action_that_settles_early():
    env = gym.make("MiniTouch/Pushing-v2", touch_window=10)
    env.reset(seed=0)
    robot = env.unwrapped.robot
    for dz in (0.05, 0.1):
        env.step(np.array([0.0, 0.0, dz, 0.0], dtype=np.float32))
    calls = []
    read = robot._read_touch
    robot._read_touch = lambda: calls.append(robot.settle_steps) or read()
    env.step(np.array([0.0, 0.0, 0.2, 0.0], dtype=np.float32))  # from here a 1.2 cm move settles in 90 steps
    assert robot.settle_steps <= SETTLE_STEPS - 10  # it ends before the last ten steps of the budget
    assert len(calls) >= 10  # every step is read, and the last ten are averaged
    env.close()


@pytest.mark.parametrize(("offset", "success"), [(0.0, True), (0.07, True), (0.076, False), (0.09, False)])
def test_pushing_succeeds_on_the_3d_distance_to_the_raised_target(offset, success):
    env = gym.make("MiniTouch/Pushing-v2")
    env.reset(seed=0)
    inner = env.unwrapped
    goal = inner.task.goal
    resting = TABLE_TOP + inner.task.cube_size / 2
    inner.sim.set_base_pose(inner.task.object_body, [goal[0] + offset, goal[1], resting])
    _, reward, terminated, _, info = env.step(_zero(env))
    # The target is drawn at the reference's z 0.02, 0.019 m above the resting cube: 0.076 in the plane is 0.078 in 3-d.
    assert goal[2] - resting == pytest.approx(0.02 - (-0.025 + 0.025), abs=1e-9)
    assert info["is_success"] == success and terminated == success
    assert reward == (SUCCESS_REWARD if success else 0.0)


def test_picking_succeeds_when_the_object_base_is_above_0_075():
    env = gym.make("MiniTouch/Picking-v2")
    env.reset(seed=0)
    inner = env.unwrapped
    x, y, _ = inner.task.object.position
    for z, success in ((0.07, False), (0.08, True)):  # the rule on the state, before the shape falls again
        inner.sim.set_base_pose(inner.task.object_body, [x, y, z])
        outcome = inner.task.evaluate(inner.sim)
        assert outcome.success == success and outcome.terminated == success
        assert outcome.reward == (SUCCESS_REWARD if success else 0.0)
    env.close()


def test_opening_resists_then_succeeds_at_30_degrees_and_resets():
    env = gym.make("MiniTouch/Opening-v2")
    env.reset(seed=0)
    inner = env.unwrapped
    sim, cabinet = inner.sim, inner.task.cabinet
    for _ in range(60):  # 1 N at the handle (0.44 N m) does not overcome the hinge's 2 N m
        sim.client.applyExternalForce(cabinet, DOOR_JOINT, [-1.0, 0, 0], [0.634, -0.046, 0.125], sim.client.WORLD_FRAME)
        sim.step()
    assert inner.task.door_angle(sim) < 1e-3
    sim.reset_joints(cabinet, [DOOR_JOINT], [np.deg2rad(29.0)])
    _, _, terminated, _, info = env.step(_zero(env))
    assert not info["is_success"] and not terminated
    sim.reset_joints(cabinet, [DOOR_JOINT], [np.deg2rad(31.0)])
    _, reward, terminated, _, info = env.step(_zero(env))
    assert info["is_success"] and terminated and reward == SUCCESS_REWARD
    env.reset(seed=1)
    assert inner.task.door_angle(sim) == 0.0
    assert abs(inner.robot.gripper.yaw) <= np.pi / 4
    env.close()


def test_bad_arguments_name_the_value_and_what_is_accepted():
    with pytest.raises(ValueError, match=r"touch_sensor='strain'.*'joint', 'contact'"):
        gym.make("MiniTouch/Pushing-v2", touch_sensor="strain")
    with pytest.raises(ValueError, match="touch_sensor='joint': version 'v1'"):
        gym.make("MiniTouch/Pushing-v1", touch_sensor="joint")
    with pytest.raises(ValueError, match="controller='measured': version 'v2'"):
        gym.make("MiniTouch/Pushing-v2", controller="measured")
    with pytest.raises(ValueError, match="version='v4'"):
        gym.make("MiniTouch/Pushing-v1", version="v4")
    with pytest.raises(ValueError, match=r"ik_every=0"):
        gym.make("MiniTouch/Pushing-v2", ik_every=0)
    with pytest.raises(ValueError, match=r"settle_tolerance=0\.5"):
        gym.make("MiniTouch/Pushing-v2", settle_tolerance=0.5)
    with pytest.raises(ValueError, match=r"touch_window=101 must be an integer in \[1, 100\]"):
        gym.make("MiniTouch/Pushing-v2", touch_window=101)


def test_arm_motors_are_the_references():
    env = gym.make("MiniTouch/Pushing-v2")
    env.reset(seed=0)
    robot = env.unwrapped.robot
    assert SETTLE_ARM_FORCE == 500.0
    env.step(np.array([1.0, 1.0, 0.0, 0.0], dtype=np.float32))
    applied = [state[3] for state in env.unwrapped.sim.client.getJointStates(robot.body, ARM)]
    assert max(abs(torque) for torque in applied) <= SETTLE_ARM_FORCE + 1e-6
    env.close()


@pytest.mark.parametrize(
    ("env_id", "seeds", "needed"),
    [
        ("MiniTouch/Pushing-v2", [0, 1, 2, 3], 4),
        ("MiniTouch/Pushing-v2", [6, 8, 9], 3),  # pushes that jammed before the controller lined up again when stuck
        ("MiniTouch/Opening-v2", [0, 1], 2),
        ("MiniTouch/Picking-v2", [0], 1),
    ],
)
def test_scripted_controllers_solve_v2(env_id, seeds, needed):
    results = [run_episode(env_id, seed) for seed in seeds]
    assert sum(r["success"] for r in results) >= needed, [(r["success"], r["steps"]) for r in results]


def test_a_stuck_push_lines_up_again():
    from minitouch_envs.scripted import ReferencePushingController

    controller = ReferencePushingController()
    hand, cube = np.array([0.30, 0.00]), np.array([0.30, 0.04])
    still = [controller._stuck(hand, cube) for _ in range(controller.STUCK_STEPS + 1)]
    assert still == [False] * controller.STUCK_STEPS + [True]
    moving = ReferencePushingController()
    step = np.array([0.0, 0.001])
    steps = [moving._stuck(hand + i * step, cube + i * step) for i in range(10)]
    assert not any(steps)  # 1 mm a step: 5 mm over the window


def _parity_module():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_parity.py"
    spec = importlib.util.spec_from_file_location("reference_parity", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_our_side_of_the_parity_protocol_runs_without_the_reference():
    parity = _parity_module()
    side = parity.OurSide("pushing", "v2", {})
    figures = parity.play(side, episodes=2, seed=0)
    side.close()
    assert figures["episodes"] == 2 and 2 <= figures["steps"] <= 400
    assert 0.0 <= figures["touching_share"] <= 1.0 and 0.0 <= figures["force_share"] <= 1.0
    # In free air the joint sensor reads the fingers' weight (0.98 N), so the median reading is about that.
    assert figures["force_quantiles"][0] == pytest.approx(0.98, abs=0.05)
    assert figures["hold_drift_cm_median"] < 0.1 and figures["steps_per_second"] > 0
    text = parity.table({"reference": {"pushing": figures}, "ours_v2": {"pushing": figures}})
    assert "pushing (reference)" in text and "pushing (ours_v2)" in text
    assert f"{figures['successes']}/2 = " in text
