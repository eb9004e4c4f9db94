"""The Franka Panda: end-effector control through inverse kinematics, finger control and the touch vector.

The Panda turns one action into motion: :meth:`Panda.apply_action` moves the end-effector target, updates the
finger opening and the yaw it holds, runs the physics steps of the action and reads the touch. The environment
checks the action, evaluates the task and builds the observation and the info. This is the arm of MiniTouch v0 and
v1; v2 and v3 use :class:`~minitouch_envs.settling_robot.SettlingPanda`, which subclasses it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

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

#: Largest end-effector move per step along each axis (m), as in the reference.
MAX_MOVE = 0.06
#: How far the end-effector target may lead the measured hand along each axis (m) with the ``"target"``
#: controller: while an object or the table blocks the hand, further moves into it do not wind the target up
#: beyond this, so the hand presses no harder than one full move would.
MAX_LEAD = MAX_MOVE
#: With the ``"target"`` controller, an axis whose target leads the hand by more than this (m; an object or the
#: table blocks it) and whose action points back starts its move from the hand, so backing off from a press takes
#: effect at once. Smaller leads (the arm's lag, about 7 mm at the end of a full move, and the 1 mm by which inverse
#: kinematics misses) stay in the target, so they do not add up.
BACK_OFF_LEAD = 0.01
#: The ways an action's offset is applied (:class:`Panda`'s ``controller``).
CONTROLLERS = ("target", "measured")
#: Inverse kinematics passes at a reset with the ``"target"`` controller (each from the previous solution; the
#: hand starts within about 2.5 mm of the task's start) and the ``"measured"`` one (up to 16 mm away).
RESET_PASSES = {"target": 8, "measured": 2}

#: Largest change of the finger opening (0..1) per step of continuous fingers: the reference's 0.075 m of the
#: 0.08 m gap.
MAX_FINGER_STEP = 0.075 / 0.08
#: Discretised fingers: a command above this opens the gripper, below its negative closes it, else no change.
FINGER_LATCH = 0.6
#: Largest yaw change per step (rad) and the yaw range (rad) of the Opening task.
MAX_YAW_STEP = 0.1
YAW_LIMIT = np.pi / 4
#: Physics steps per action (0.1 s at 240 Hz) and how many times inverse kinematics is solved within them.
SUBSTEPS = 24
IK_UPDATES = 2

#: The reference's arm joints at the start of Playing, Pushing and Pick-up (its end effector at 0.70, -0.03, 0.039).
REFERENCE_START_JOINTS = (-0.028, 0.853, -0.016, -1.547, 0.017, 2.4, 2.305)

_LOWER = (-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671, 0.0, 0.0)
_UPPER = (2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671, FINGER_TRAVEL, FINGER_TRAVEL)
_ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: The fingers' contact dynamics of MiniTouch v0 and v1 (``pybullet_data``'s URDF says 1.0 and 0.1).
V1_FINGER_DYNAMICS = {"lateralFriction": 1.5, "spinningFriction": 0.05}


def check_controller(controller: str) -> None:
    """:raises ValueError: if ``controller`` is not one of :data:`CONTROLLERS`, naming it and the accepted ones"""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller={controller!r} is not known; accepted: {', '.join(map(repr, CONTROLLERS))}")


@dataclass
class GripperCommand:
    """The finger opening (0 closed .. 1 open) and the hand's yaw (rad) that the Panda holds between actions."""

    opening: float = 1.0
    yaw: float = 0.0


class Panda:
    """
    A fixed-base Franka Panda driven in end-effector space.

    Each action is ``(dx, dy, dz, fingers)``, plus ``yaw`` with ``yaw_control``, all in [-1, 1]; see
    :meth:`apply_action`. The commanded opening and yaw are in :attr:`gripper`, set by :meth:`reset`.

    :param sim: the simulator to load into.
    :param finger_force: the squeeze of each finger (N); both fingers get the same force, so a grasp does not
        push the object sideways.
    :param rest_pose: the arm's seven joint angles that inverse kinematics prefers (null space).
    :param hand_roll_pitch: roll and pitch of the hand (rad); the yaw is the gripper's.
    :param discrete_fingers: the finger command latches the fingers open or closed (past :data:`FINGER_LATCH`)
        instead of changing the opening by up to :data:`MAX_FINGER_STEP`.
    :param yaw_control: the action has a fifth element that turns the hand about the vertical axis.
    :param finger_dynamics: the fingers' contact dynamics (``changeDynamics`` keywords); default
        :data:`V1_FINGER_DYNAMICS`.
    :param inertia_from_file: take the links' inertia from the URDF instead of computing it from their collision shapes.
    :param controller: what an action's offset is added to. ``"target"`` (the default): the end-effector target
        of the previous action, so a zero action holds the hand where it was sent; the target leads the measured
        hand by at most :data:`MAX_LEAD` per axis. ``"measured"``: the hand's measured position, as MiniTouch
        v0 does; the inverse kinematics misses each target by about 1 mm towards the rest pose and the
        controller lags, and a zero action re-aims at wherever the hand is, so the misses add up (the hand drifts
        5-8 cm per 200 steps of zero actions, ``results/archive/hand_drift.py``).
    """

    def __init__(
        self,
        sim: Simulator,
        finger_force: float,
        rest_pose: Sequence[float],
        hand_roll_pitch: tuple[float, float] = (np.pi, 0.0),
        discrete_fingers: bool = False,
        yaw_control: bool = False,
        controller: str = "target",
        finger_dynamics: dict[str, float] | None = None,
        inertia_from_file: bool = True,
    ) -> None:
        if len(rest_pose) != len(ARM_JOINTS):
            raise ValueError(f"rest_pose needs {len(ARM_JOINTS)} joint angles, got {len(rest_pose)}")
        check_controller(controller)
        self.controller = controller
        self.sim = sim
        self.finger_force = float(finger_force)
        self.hand_roll_pitch = hand_roll_pitch
        self.discrete_fingers = discrete_fingers
        #: With ``discrete_fingers``: whether a command above the latch closes the fingers (v3's
        #: :class:`SettlingPanda`; v0 and v1 open them).
        self.positive_closes = False
        self.yaw_control = yaw_control
        self.action_size = 5 if yaw_control else 4
        self.gripper = GripperCommand()
        self.rest_pose = (*(float(q) for q in rest_pose), FINGER_TRAVEL, FINGER_TRAVEL)
        self.body = sim.load_urdf(assets.lowpoly_panda_urdf(), fixed_base=True, inertia_from_file=inertia_from_file)
        for link in FINGER_LINKS:
            sim.set_dynamics(self.body, link, **(V1_FINGER_DYNAMICS if finger_dynamics is None else finger_dynamics))
        self._arm_targets = np.array(self.rest_pose[:7])
        self._finger_target = FINGER_TRAVEL
        self._target = np.zeros(3)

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

    @property
    def target(self) -> np.ndarray:
        """:return: the end-effector target of the last action or reset (world position, a copy)."""
        return self._target.copy()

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

    def reset(self, position: Sequence[float], finger_opening: float = 1.0, yaw: float = 0.0) -> None:
        """
        Put the end effector at a pose instantly, with zero velocities, and hold it there; the next actions start
        from this opening and yaw.

        :param position: world position of the end effector.
        :param finger_opening: finger opening in 0..1.
        :param yaw: the hand's yaw (rad).
        """
        sim = self.sim
        self.gripper = GripperCommand(opening=float(finger_opening), yaw=float(yaw))
        fingers = float(np.clip(self.gripper.opening, 0.0, 1.0)) * FINGER_TRAVEL
        sim.reset_joints(self.body, ARM_JOINTS + FINGER_JOINTS, (*self.rest_pose[:7], fingers, fingers))
        passes = RESET_PASSES[self.controller]
        self._arm_targets = self._solve_exactly(position, self.orientation(self.gripper.yaw), passes=passes)
        self._target = np.array(position, dtype=np.float64)
        self._finger_target = fingers
        self._send_commands()
        self._finger_target = fingers
        self._send_commands()

    def calibrate(self, position: Sequence[float]) -> None:
        """
        Replace the rest pose by the joint angles that hold the end effector at a position (the task's centre) with
        the hand at yaw 0.

        Inverse kinematics starting near the workspace converges in a few iterations, which keeps resets fast.
        """
        self.sim.reset_joints(self.body, ARM_JOINTS, self.rest_pose[:7])
        solution = self._solve_exactly(position, self.orientation(0.0), passes=10)
        self.rest_pose = (*solution, FINGER_TRAVEL, FINGER_TRAVEL)
        self._arm_targets = np.array(self.rest_pose[:7])

    def _solve_exactly(self, position: Sequence[float], orientation: Sequence[float], passes: int) -> np.ndarray:
        """Solve inverse kinematics ``passes`` times, moving the arm to each solution. :return: the arm joints."""
        for _ in range(passes):
            solution = self.sim.inverse_kinematics(
                self.body, EE_LINK, position, orientation, _LOWER, _UPPER, self.rest_pose, iterations=30
            )[:7]
            self.sim.reset_joints(self.body, ARM_JOINTS, solution)
        return solution

    def orientation(self, yaw: float) -> np.ndarray:
        """:return: the hand's world orientation (quaternion) at its roll and pitch and the given yaw (rad)."""
        roll, pitch = self.hand_roll_pitch
        return self.sim.quaternion_from_euler([roll, pitch, yaw])

    def apply_action(
        self, action: np.ndarray, hand_low: np.ndarray, hand_high: np.ndarray, touch_window: int = 1
    ) -> tuple[np.ndarray, set[int]]:
        """
        Carry out one action: :data:`SUBSTEPS` physics steps towards a new end-effector target.

        The target is the last target (``controller="target"``; an axis that moves back from a target leading
        the hand by more than :data:`BACK_OFF_LEAD` starts from the hand, and the target stays within
        :data:`MAX_LEAD` of it) or the end effector's measured position (``"measured"``), plus ``action[:3]``
        times :data:`MAX_MOVE`, clipped to the hand bounds. ``action[3]`` changes :attr:`gripper`'s opening
        (latched with ``discrete_fingers``), ``action[4]`` its yaw (``yaw_control``: by up to :data:`MAX_YAW_STEP`,
        within +-:data:`YAW_LIMIT`). Inverse kinematics is solved :data:`IK_UPDATES` times during the action;
        contacts are read over its last ``touch_window`` steps.

        :param action: ``(4,)``, or ``(5,)`` with ``yaw_control``, in [-1, 1] (the caller clips it).
        :param hand_low: lower corner of the end effector's bounds (m).
        :param hand_high: upper corner of the end effector's bounds (m).
        :param touch_window: the physics steps at the end of the action that are read, 1 .. :data:`SUBSTEPS`.
        :return: the finger forces averaged over those steps in the hand frame, ``(6,)`` as :meth:`to_hand_frame`
            (N), and the ids of every body that touched the robot in them.
        """
        if len(action) != self.action_size:
            raise ValueError(f"action has {len(action)} elements; this Panda expects {self.action_size}")
        if not 1 <= touch_window <= SUBSTEPS:
            raise ValueError(f"touch_window={touch_window!r} must be an integer in [1, {SUBSTEPS}] (physics steps)")
        hand = self.ee_position
        if self.controller == "target":
            lead = self._target - hand
            backs_off = (action[:3] * lead < 0) & (np.abs(lead) > BACK_OFF_LEAD)
            start = np.where(backs_off, hand, self._target)
            target = np.clip(start + action[:3] * MAX_MOVE, hand - MAX_LEAD, hand + MAX_LEAD)
        else:
            target = hand + action[:3] * MAX_MOVE
        target = np.clip(target, hand_low, hand_high)
        self._target = target
        gripper = self.gripper
        if self.discrete_fingers:
            if action[3] > FINGER_LATCH:
                gripper.opening = 1.0
            elif action[3] < -FINGER_LATCH:
                gripper.opening = 0.0
        else:
            gripper.opening = float(np.clip(gripper.opening + action[3] * MAX_FINGER_STEP, 0.0, 1.0))
        if self.yaw_control:
            gripper.yaw = float(np.clip(gripper.yaw + action[4] * MAX_YAW_STEP, -YAW_LIMIT, YAW_LIMIT))
        orientation = self.orientation(gripper.yaw)

        forces = np.zeros((2, 3))
        touched: set[int] = set()
        for substep in range(SUBSTEPS):
            if substep % (SUBSTEPS // IK_UPDATES) == 0:
                self.command(target, orientation, gripper.opening)
            self.sim.step()
            if substep >= SUBSTEPS - touch_window:  # the touch of the state the action ends in
                step_forces, step_touched = self.read_contacts()
                forces += step_forces
                touched |= step_touched
        return self.to_hand_frame(forces / touch_window), touched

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
