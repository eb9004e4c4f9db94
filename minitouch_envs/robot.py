"""The Franka Panda: end-effector control through inverse kinematics, finger control and the touch vector."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from minitouch_envs import assets
from minitouch_envs.simulator import Simulator

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
FINGER_LINKS = (9, 10)
HAND_LINK = 8
#: The point between the fingertips: the "end effector" of every MiniTouch task.
EE_LINK = 11
#: Travel of one finger joint (m); the opening in the touch vector is the joint position over this.
FINGER_TRAVEL = 0.04

_LOWER = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671, 0.0, 0.0)
_UPPER = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671, FINGER_TRAVEL, FINGER_TRAVEL)
_ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


class Panda:
    """
    A fixed-base Franka Panda driven in end-effector space.

    :param sim: the simulator to load into.
    :param finger_force: the squeeze of each finger (N); both fingers get the same force, so a grasp does not
        push the object sideways.
    :param rest_pose: the arm's seven joint angles that inverse kinematics prefers (null space).
    """

    def __init__(self, sim: Simulator, finger_force: float, rest_pose: Sequence[float]) -> None:
        if len(rest_pose) != len(ARM_JOINTS):
            raise ValueError(f"rest_pose needs {len(ARM_JOINTS)} joint angles, got {len(rest_pose)}")
        self.sim = sim
        self.finger_force = float(finger_force)
        self.rest_pose = (*(float(q) for q in rest_pose), FINGER_TRAVEL, FINGER_TRAVEL)
        self.body = sim.load_urdf(assets.lowpoly_panda_urdf(), fixed_base=True, inertia_from_file=True)
        for link in FINGER_LINKS:
            sim.set_dynamics(self.body, link, lateralFriction=1.5, spinningFriction=0.05)
        self._arm_targets = np.array(self.rest_pose[:7])
        self._finger_target = FINGER_TRAVEL

    # ----------------------------------------------------------------------------------------------- state
    @property
    def ee_position(self) -> np.ndarray:
        """:return: world position of the point between the fingertips."""
        return self.sim.link_pose(self.body, EE_LINK)[0]

    @property
    def finger_openings(self) -> np.ndarray:
        """:return: each finger's opening in 0 (closed) .. 1 (open)."""
        positions = self.sim.joint_positions(self.body, FINGER_JOINTS)
        return np.clip(positions / FINGER_TRAVEL, 0.0, 1.0)

    def read_contacts(self) -> tuple[np.ndarray, set[int]]:
        """
        Read the robot's contacts from the last physics step.

        :return: the contact forces on the left and right finger in world coordinates, shape ``(2, 3)`` (N), and
            the ids of every body touching any link of the robot.
        """
        forces = np.zeros((2, 3))
        touched = set()
        for link, other, force in self.sim.contact_forces(self.body):
            touched.add(other)
            if link in FINGER_LINKS:
                forces[FINGER_LINKS.index(link)] += force
        return forces, touched

    def to_hand_frame(self, forces: np.ndarray) -> np.ndarray:
        """
        Express per-finger world-frame forces in the hand frame.

        :param forces: ``(2, 3)`` forces from :meth:`read_contacts`.
        :return: ``(6,)``: left finger x, y, z, then right finger x, y, z (N). The hand frame's z axis points along
            the fingers and its y axis along the closing direction, so a squeeze shows on y with opposite signs.
        """
        rotation = self.sim.rotation_matrix(self.sim.link_pose(self.body, HAND_LINK)[1])
        return (forces @ rotation).reshape(6)

    # ----------------------------------------------------------------------------------------------- control
    def go_home(self) -> None:
        """Put the arm at its rest pose with open fingers instantly (no inverse kinematics)."""
        self.sim.reset_joints(self.body, ARM_JOINTS + FINGER_JOINTS, self.rest_pose)

    def reset(self, position: Sequence[float], orientation: Sequence[float], finger_opening: float) -> None:
        """
        Put the end effector at a pose instantly, with zero velocities, and hold it there.

        :param position: world position of the end effector.
        :param orientation: world orientation of the hand (quaternion).
        :param finger_opening: finger opening in 0..1.
        """
        sim = self.sim
        fingers = float(np.clip(finger_opening, 0.0, 1.0)) * FINGER_TRAVEL
        sim.reset_joints(self.body, ARM_JOINTS + FINGER_JOINTS, (*self.rest_pose[:7], fingers, fingers))
        self._arm_targets = self._solve_exactly(position, orientation, passes=2)
        self._finger_target = fingers
        self._send_commands()
        self._finger_target = fingers
        self._send_commands()

    def calibrate(self, position: Sequence[float], orientation: Sequence[float]) -> None:
        """
        Replace the rest pose by the joint angles that hold the end effector at a pose (the task's centre).

        Inverse kinematics starting near the workspace converges in a few iterations, which keeps resets fast.
        """
        self.sim.reset_joints(self.body, ARM_JOINTS, self.rest_pose[:7])
        self.rest_pose = (*self._solve_exactly(position, orientation, passes=10), FINGER_TRAVEL, FINGER_TRAVEL)
        self._arm_targets = np.array(self.rest_pose[:7])

    def _solve_exactly(self, position: Sequence[float], orientation: Sequence[float], passes: int) -> np.ndarray:
        """Solve inverse kinematics ``passes`` times, moving the arm to each solution. :return: the arm joints."""
        for _ in range(passes):
            solution = self.sim.inverse_kinematics(
                self.body, EE_LINK, position, orientation, _LOWER, _UPPER, self.rest_pose, iterations=30
            )[:7]
            self.sim.reset_joints(self.body, ARM_JOINTS, solution)
        return solution

    def command(self, position: Sequence[float], orientation: Sequence[float], finger_opening: float) -> None:
        """
        Set a new end-effector target; the motors drive to it during the following physics steps.

        :param position: target world position of the end effector.
        :param orientation: target hand orientation (quaternion).
        :param finger_opening: target finger opening in 0..1.
        """
        # Inverse kinematics is solved from the last commanded joints, not the measured ones: while an object blocks
        # the hand, solutions found from the strained arm drift (the wrist turns), and the arm jumps when released.
        sim, joints = self.sim, ARM_JOINTS
        measured, velocities = sim.joint_states(self.body, joints)
        sim.reset_joints(self.body, joints, self._arm_targets)
        solution = sim.inverse_kinematics(
            self.body, EE_LINK, position, orientation, _LOWER, _UPPER, self.rest_pose, iterations=20
        )
        sim.reset_joints(self.body, joints, measured, velocities)
        self._arm_targets = solution[:7]
        self._finger_target = float(np.clip(finger_opening, 0.0, 1.0)) * FINGER_TRAVEL
        self._send_commands()

    def _send_commands(self) -> None:
        sim = self.sim
        sim.control_joints(self.body, ARM_JOINTS, self._arm_targets, _ARM_FORCES)
        target = self._finger_target
        sim.control_joints(self.body, FINGER_JOINTS, (target, target), (self.finger_force, self.finger_force))
