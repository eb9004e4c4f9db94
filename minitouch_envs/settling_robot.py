"""The Panda of MiniTouch v2 and v3: the reference MiniTouch's arm, which settles each action to its target.

:class:`SettlingPanda` keeps :class:`~minitouch_envs.robot.Panda`'s touch reading and frames and replaces its
control: each action sets a target from the hand's measured position and runs physics steps until the hand is there
(or :data:`SETTLE_STEPS` have run), as the reference's loop does (``benchmarks/reference_parity.py`` measures the two
side by side).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from minitouch_envs.robot import (
    ARM_JOINTS,
    EE_LINK,
    FINGER_JOINTS,
    FINGER_LATCH,
    FINGER_TRAVEL,
    MAX_MOVE,
    MAX_YAW_STEP,
    REFERENCE_START_JOINTS,
    YAW_LIMIT,
    GripperCommand,
    Panda,
)
from minitouch_envs.simulator import Simulator

#: The touch sensors of :class:`SettlingPanda` (``touch_sensor=``).
TOUCH_SENSORS = ("joint", "contact")
#: MiniTouch v2 (the reference's arm): motor force of each of the seven arm joints (N m).
SETTLE_ARM_FORCE = 500.0
#: Each v2 action runs physics steps until the end effector is within this distance of its target (m) ...
SETTLE_TOLERANCE = 1e-4
#: ... or this many physics steps have run (the reference's loop; 92-96 physics steps per random action).
SETTLE_STEPS = 100
#: v2 solves inverse kinematics at every physics step of an action, as the reference does. Every 4th step costs about
#: half as much, but the arm then jerks at each new solution: on random Pushing the share of steps reading more than
#: 1 N rose from 0.052 to 0.069 (the reference's: 0.047) with the share touching the cube unchanged (results/parity).
IK_EVERY = 1
REFERENCE_IK_EVERY = 1
#: The reference's fingers (its ``panda.urdf``): ``pybullet_data``'s friction, with ten times the contact stiffness.
V2_FINGER_DYNAMICS = {
    "lateralFriction": 1.0,
    "spinningFriction": 0.1,
    "contactStiffness": 3e5,
    "contactDamping": 1e3,
    "frictionAnchor": 1,
}
#: The largest change of the finger joint target per action (m) in v2: the reference's, from the measured finger.
V2_FINGER_STEP = 0.075


class SettlingPanda(Panda):
    """
    The Panda of MiniTouch v2: the reference MiniTouch's arm, measured beside it (``benchmarks/reference_parity.py``).

    Each action ``(dx, dy, dz, fingers[, turn])`` sets the end-effector target at the hand's *measured* position
    plus ``action[:3]`` times :data:`MAX_MOVE`, clipped to the bounds, and then runs physics steps, solving inverse
    kinematics from the measured joints every ``ik_every`` of them, with :data:`SETTLE_ARM_FORCE` on every arm joint,
    until the hand is within ``settle_tolerance`` (:data:`SETTLE_TOLERANCE`) of the target or :data:`SETTLE_STEPS`
    steps have run. A zero
    action therefore holds the hand (it drifts 0.01-0.02 cm in 200 steps, as the reference's). The fingers' joint
    target is the left finger's measured position plus ``action[3]`` times :data:`V2_FINGER_STEP`; with
    ``discrete_fingers`` the command latches the fingers open (above :data:`FINGER_LATCH`) or closed (below its
    negative), or the other way round with ``positive_closes`` (the reference's sign, v3), and the target moves a
    full step that way every action. The ``turn`` changes the angle the task's
    ``hand_euler`` turns the hand by, by up to ``max_turn_step`` within +-:data:`YAW_LIMIT`.

    The touch (``touch_sensor``) is read at the last physics step of the action: ``"joint"`` (the default, the
    reference's sensor) is the reaction force (x, y, z) of each prismatic finger joint, in the joint's frame: the
    finger's weight in free air (0.98 N), the squeeze and the loads of contact; ``"contact"`` is the sum of the
    contact forces on each finger in the hand frame (exactly 0 in free air), as in MiniTouch v1.

    :param sim: the simulator to load into.
    :param finger_forces: the motor force of the left and the right finger (N; the reference's are unequal).
    :param hand_euler: the hand's roll, pitch and yaw (rad) for a turn angle (rad).
    :param discrete_fingers: the finger command latches the fingers open or closed.
    :param yaw_control: the action has a fifth element that turns the hand.
    :param max_turn_step: the largest turn per action (rad).
    :param touch_sensor: ``"joint"`` or ``"contact"``.
    :param ik_every: physics steps between inverse kinematics solutions (the reference: 1, every step).
    :param settle_tolerance: the distance to the target that ends an action (m; the reference: 1e-4).
    :param positive_closes: with ``discrete_fingers``, a command above the latch closes the fingers (the
        reference's sign) instead of opening them.
    """

    def __init__(
        self,
        sim: Simulator,
        finger_forces: tuple[float, float],
        hand_euler: Callable[[float], Sequence[float]],
        discrete_fingers: bool = False,
        yaw_control: bool = False,
        max_turn_step: float = MAX_YAW_STEP,
        touch_sensor: str = "joint",
        ik_every: int = IK_EVERY,
        settle_tolerance: float = SETTLE_TOLERANCE,
        positive_closes: bool = False,
    ) -> None:
        check_touch_sensor(touch_sensor)
        if not 0.0 < settle_tolerance < MAX_MOVE:
            raise ValueError(f"settle_tolerance={settle_tolerance!r} must be a distance in (0, {MAX_MOVE}) m")
        if isinstance(ik_every, bool) or not isinstance(ik_every, int) or not 1 <= ik_every <= SETTLE_STEPS:
            raise ValueError(f"ik_every={ik_every!r} must be an integer in [1, {SETTLE_STEPS}] (physics steps)")
        super().__init__(
            sim,
            finger_force=finger_forces[0],
            rest_pose=REFERENCE_START_JOINTS,
            discrete_fingers=discrete_fingers,
            yaw_control=yaw_control,
            finger_dynamics=V2_FINGER_DYNAMICS,
            inertia_from_file=False,
        )
        self.finger_forces = (float(finger_forces[0]), float(finger_forces[1]))
        self.hand_euler = hand_euler
        self.max_turn_step = float(max_turn_step)
        self.touch_sensor = touch_sensor
        self.ik_every = ik_every
        self.settle_tolerance = float(settle_tolerance)
        self.positive_closes = bool(positive_closes)
        self.settle_steps = 0
        sim.enable_force_torque_sensors(self.body, FINGER_JOINTS)

    def orientation(self, yaw: float) -> np.ndarray:
        """:return: the hand's world orientation (quaternion) at a turn angle (rad), by the task's ``hand_euler``."""
        return self.sim.quaternion_from_euler(list(self.hand_euler(yaw)))

    def reset_to(self, joints: Sequence[float] | None, position: Sequence[float] | None, turn: float = 0.0) -> None:
        """
        Put the arm at a start instantly, with zero velocities, fingers closed (as the reference's arm starts).

        :param joints: the seven arm joint angles to start at, or ``None`` to solve for ``position``.
        :param position: the end effector's start, when ``joints`` is ``None``: inverse kinematics is solved from
            :data:`REFERENCE_START_JOINTS` until the hand is there (within about 1 mm).
        :param turn: the hand's start turn (rad), the angle of ``hand_euler``.
        """
        if (joints is None) == (position is None):
            raise ValueError("give exactly one of joints= and position= for the start of the arm")
        sim = self.sim
        self.gripper = GripperCommand(opening=1.0, yaw=float(turn))  # latched open: the first action opens them
        sim.reset_joints(self.body, ARM_JOINTS + FINGER_JOINTS, (*REFERENCE_START_JOINTS, 0.0, 0.0))
        if joints is None:
            orientation = self.orientation(self.gripper.yaw)
            for _ in range(8):
                solution = sim.inverse_kinematics(self.body, EE_LINK, position, orientation, iterations=100)[:7]
                sim.reset_joints(self.body, ARM_JOINTS, solution)
            joints = solution
        else:
            sim.reset_joints(self.body, ARM_JOINTS, joints)
        self._arm_targets = np.asarray(joints, dtype=np.float64)
        self._target = self.ee_position
        self._finger_target = 0.0
        self._send_commands()

    def apply_action(
        self, action: np.ndarray, hand_low: np.ndarray, hand_high: np.ndarray, touch_window: int = 1
    ) -> tuple[np.ndarray, set[int]]:
        """
        Carry out one action (see the class) and read the touch at its end.

        :param action: ``(4,)``, or ``(5,)`` with ``yaw_control``, in [-1, 1] (the caller clips it).
        :param hand_low: lower corner of the end effector's bounds (m).
        :param hand_high: upper corner of the end effector's bounds (m).
        :param touch_window: the last physics steps whose readings are averaged (1: the last one; an action that
            settles in fewer steps averages those it ran).
        :return: the six force values of ``touch_sensor`` (N) and the ids of every body that touched the robot in
            the steps read.
        """
        if len(action) != self.action_size:
            raise ValueError(f"action has {len(action)} elements; this Panda expects {self.action_size}")
        if not 1 <= touch_window <= SETTLE_STEPS:
            raise ValueError(f"touch_window={touch_window!r} must be an integer in [1, {SETTLE_STEPS}] (physics steps)")
        sim = self.sim
        target = np.clip(self.ee_position + action[:3] * MAX_MOVE, hand_low, hand_high)
        self._target = target
        gripper = self.gripper
        command = float(action[3])
        if self.discrete_fingers:
            opens = -command if self.positive_closes else command
            if opens > FINGER_LATCH:
                gripper.opening = 1.0
            elif opens < -FINGER_LATCH:
                gripper.opening = 0.0
            command = 1.0 if gripper.opening > 0.5 else -1.0
        finger = float(sim.joint_positions(self.body, FINGER_JOINTS[:1])[0])
        self._finger_target = finger + command * V2_FINGER_STEP
        if not self.discrete_fingers:
            gripper.opening = float(np.clip(self._finger_target / FINGER_TRAVEL, 0.0, 1.0))
        if self.yaw_control:
            gripper.yaw = float(np.clip(gripper.yaw + action[4] * self.max_turn_step, -YAW_LIMIT, YAW_LIMIT))
        orientation = self.orientation(gripper.yaw)

        readings: list[tuple[np.ndarray, set[int]]] = []
        self._send_finger_command()  # the fingers' target holds for the whole action
        tolerance, (x, y, z) = self.settle_tolerance, (float(value) for value in target)
        for substep in range(SETTLE_STEPS):
            if substep % self.ik_every == 0:
                self._arm_targets = sim.inverse_kinematics(self.body, EE_LINK, target, orientation)[:7]
                self._send_arm_command()
            sim.step()
            hand = sim.link_position(self.body, EE_LINK)
            done = math.sqrt((x - hand[0]) ** 2 + (y - hand[1]) ** 2 + (z - hand[2]) ** 2) < tolerance
            if touch_window > 1 or done or substep == SETTLE_STEPS - 1:  # the last steps run, however many
                readings.append(self._read_touch())
                readings = readings[-touch_window:]
            if done:
                break
        self.settle_steps = substep + 1
        forces = np.mean([reading for reading, _ in readings], axis=0)
        return forces, set().union(*(touched for _, touched in readings))

    def _read_touch(self) -> tuple[np.ndarray, set[int]]:
        contact_forces, touched = self.read_contacts()
        if self.touch_sensor == "contact":
            return self.to_hand_frame(contact_forces), touched
        reactions = self.sim.joint_reaction_forces(self.body, FINGER_JOINTS)
        return reactions[:, :3].reshape(6), touched

    def _send_commands(self) -> None:
        self._send_arm_command()
        self._send_finger_command()

    def _send_arm_command(self) -> None:
        self.sim.control_joints(self.body, ARM_JOINTS, self._arm_targets, (SETTLE_ARM_FORCE,) * len(ARM_JOINTS))

    def _send_finger_command(self) -> None:
        target = self._finger_target
        self.sim.control_joints(self.body, FINGER_JOINTS, (target, target), self.finger_forces)


def check_touch_sensor(touch_sensor: str) -> None:
    """:raises ValueError: if ``touch_sensor`` is not one of :data:`TOUCH_SENSORS`, naming it and the accepted ones"""
    if touch_sensor not in TOUCH_SENSORS:
        raise ValueError(f"touch_sensor={touch_sensor!r} is not known; accepted: {', '.join(map(repr, TOUCH_SENSORS))}")
