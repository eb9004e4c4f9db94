"""MiniTouch v2: the reference MiniTouch's four tasks, in its world, measured beside it.

The world is the reference's (ServiceNow/MiniTouch, ``src/minitouch/env/panda``): the Panda's base at the origin, a
1.5 x 1 m table whose top is at z = -0.025, the reference's bounds, start poses, object masses, frictions and
success tests in its own coordinates, and its camera. ``benchmarks/reference_parity.py`` plays the same protocol in
both and ``results/parity/`` holds what it printed; the README's deviation table lists what differs and why.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from minitouch_envs import assets
from minitouch_envs.robot import REFERENCE_START_JOINTS
from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import SUCCESS_REWARD, Camera, HandStart, Outcome, Task, inside
from minitouch_envs.tasks.objects import ObjectSlot
from minitouch_envs.tasks.opening import DOOR_JOINT, Opening
from minitouch_envs.tasks.picking import Picking
from minitouch_envs.tasks.playing import Playing
from minitouch_envs.tasks.pushing import Pushing

#: The reference's table: a 1.5 x 1 x 0.05 m box centred at (0.5, 0, -0.05), friction 1.0; its top at -0.025.
TABLE_HALF_EXTENTS = (0.75, 0.5, 0.025)
TABLE_CENTRE = (0.5, 0.0, -0.05)
TABLE_TOP = TABLE_CENTRE[2] + TABLE_HALF_EXTENTS[2]
#: Friction of the table and of the cube (the reference's URDFs say 1.0 on both).
FRICTION = 1.0
#: The reference's cube: 50 kg, friction 1.0 with a friction anchor.
CUBE_MASS = 50.0
CUBE_DYNAMICS = {"lateralFriction": FRICTION, "frictionAnchor": 1}
#: Grayscale-friendly colours close to the reference's frames: a light cube on a mid-grey table.
TABLE_RGBA = (0.62, 0.62, 0.62, 1.0)
CUBE_RGBA = (0.95, 0.95, 0.95, 1.0)
TARGET_RGBA = (0.35, 0.35, 0.35, 1.0)
#: Where the reference's objects are dropped from: base z 0.02 (ours rest on the table instead).
SPAWN_Z = 0.02


def _down(turn: float) -> tuple[float, float, float]:
    """The reference's fixed orientation of Playing, Pushing and Pick-up: fingers down, closing along world x."""
    return (0.0, -np.pi, np.pi / 2)


#: The camera's far plane (m). The reference's is 100 m, but nothing in view is 2 m away; at 100 m TinyRenderer's
#: empty pixels no longer read a depth of 1, which the table backdrop (``Simulator.use_as_backdrop``) relies on.
#: The frames are the same, pixel for pixel (``tests/test_minitouch_env.py``).
FAR = 2.0


def _reference_camera(low: np.ndarray, high: np.ndarray) -> Camera:
    """The reference's camera: yaw 90, pitch -60, 0.7 m from a point 0.2 m below z = 0 over the bounds' centre."""
    centre = (low + high) / 2
    return Camera(target=(float(centre[0]), float(centre[1]), -0.2), near=0.26, far=FAR)


class ReferenceTask(Task):
    """
    What the four v2 tasks share: the reference's world, arm and camera. Each v2 task also derives from its v1 task,
    whose object, metrics and door it keeps where the reference's are the same.
    """

    #: The motor force of the left and the right finger (N).
    finger_forces: tuple[float, float] = (25.0, 20.0)
    #: The largest turn of the hand per action (rad), with ``yaw_control``.
    max_turn_step = 0.1

    def hand_euler(self, turn: float) -> Sequence[float]:
        """:return: the hand's roll, pitch and yaw (rad) at a turn angle (rad)."""
        return _down(turn)

    @property
    def camera(self) -> Camera:
        return _reference_camera(self.hand_low, self.hand_high)


class PlayingV2(ReferenceTask, Playing):
    """Playing on the reference's world: a 5.5 cm, 50 kg cube at random on the table; the hand starts at the
    reference's joint start (end effector at 0.70, -0.03, 0.039). No reward, no termination."""

    hand_low = np.array([0.50, -0.20, 0.0])
    hand_high = np.array([0.75, 0.25, 0.10])
    cube_size = 0.055

    def build(self, sim: Simulator) -> None:
        self.object = _object(sim, self.object_set, self.cube_size, CUBE_MASS, split=self.object_split)

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        xy = rng.uniform(self.hand_low[:2] + 0.05, self.hand_high[:2] - 0.05)
        self.object.reset(rng, xy)
        self.start = self.object.position
        return HandStart(position=None, joints=REFERENCE_START_JOINTS)


class PushingV2(ReferenceTask, Pushing):
    """
    Pushing on the reference's world: a 5 cm, 50 kg cube in a 5 x 5 cm square at (0.30-0.35, 0.00-0.05), the target
    10-20 cm from it at a uniform angle (drawn at the reference's z 0.02, without collision), the hand 12-14 cm
    behind the cube at z 0.02. Success (+25, episode ends): the 3-d distance of the cube's centre to the target
    under 0.077 m (the cube resting on the table sits 0.02 m below the target, so about 7.4 cm in the table plane).
    The episode also ends when the cube leaves the hand's x-y bounds.
    """

    hand_low = np.array([0.10, -0.20, 0.0])
    hand_high = np.array([0.55, 0.25, 0.035])
    cube_size = 0.05
    success_distance = 0.077
    #: The target's colour.
    target_rgba = TARGET_RGBA

    def build(self, sim: Simulator) -> None:
        self.object = _object(sim, self.object_set, self.cube_size, CUBE_MASS, split=self.object_split)
        half = self.cube_size / 2
        self.target = sim.create_box([half] * 3, [0.3, 0.0, SPAWN_Z], rgba=self.target_rgba, collision=False)

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        cube = rng.uniform([0.30, 0.00], [0.35, 0.05])
        angle = rng.uniform(0.0, 2 * np.pi)
        direction = np.array([np.cos(angle), np.sin(angle)])
        self.goal = np.array([*(cube + rng.uniform(0.10, 0.20) * direction), SPAWN_Z])
        hand = cube - rng.uniform(0.12, 0.14) * direction
        sim.set_base_pose(self.target, self.goal)
        self.object.reset(rng, cube)
        return HandStart(position=np.array([hand[0], hand[1], SPAWN_Z]))

    def evaluate(self, sim: Simulator) -> Outcome:
        position = self.object.position
        distance = float(np.linalg.norm(position - self.goal))
        success = distance < self.success_distance
        out_of_bounds = not inside(position, self.hand_low, self.hand_high)
        info = {"object_position": position, "goal_position": self.goal.copy(), "goal_distance": distance}
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success or out_of_bounds, info)


class PickingV2(ReferenceTask, Picking):
    """
    Pick-up on the reference's world: a ``random_urdfs`` shape at scale 0.8 and 10 kg at random in
    (0.55-0.70, -0.15-0.15), continuous fingers of 350 and 400 N, touch clipped at 200 N. Success (+25, episode
    ends): the object's base above z 0.075 (about 10 cm above the table top). The episode also ends when the object
    leaves the hand's x-y bounds.
    """

    hand_low = np.array([0.50, -0.20, 0.0])
    hand_high = np.array([0.75, 0.20, 0.15])
    finger_forces = (350.0, 400.0)
    discrete_fingers = False  # the reference's Pick-up has continuous fingers (v1's latch)
    force_bound = 200.0
    cube_size = 0.05
    object_scale = 0.8
    object_mass = 10.0
    lift_z = 0.075
    default_object_set = "all"

    def build(self, sim: Simulator) -> None:
        self.object = _object(
            sim, self.object_set, self.cube_size, self.object_mass, scale=self.object_scale, split=self.object_split
        )

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        self.object.reset(rng, rng.uniform([0.55, -0.15], [0.70, 0.15]))
        return HandStart(position=None, joints=REFERENCE_START_JOINTS)

    def evaluate(self, sim: Simulator) -> Outcome:
        position = self.object.position
        success = bool(position[2] > self.lift_z)
        out_of_bounds = not inside(position, self.hand_low, self.hand_high)
        info = {"object_position": position, "object_height": self.object.bottom}
        if self.object.object_index is not None:
            info["object_index"] = self.object.object_index
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success or out_of_bounds, info)


class OpeningV2(ReferenceTask, Opening):
    """
    Opening on the reference's world: a 1 m wide cabinet at a fixed place, open at the front but for its left door
    (0.5 x 0.85 m, front at x 0.674, hinged on a vertical axis at (0.712, -0.486)), which opens towards the robot.
    The hand points at the door (fingers level), a fifth action element turns it about its pointing axis by up to
    0.3 rad per step within +-45 degrees, and the fingers are discretised. Success (+25, episode ends): door angle
    above 30 degrees, the paper's (the reference's 0.58 rad is out of reach: within the hand's bounds the door's
    free edge meets the arm at 0.55 rad).

    Two deviations, each reproducing an effect of the reference rather than its accident (README, deviation table):
    its door has no handle in its collision shape and PyBullet's default hinge motor, never disabled, holds it
    with some 190-470 N m (400 N at its edge does not move it, 1,000 N does), so that its arm cannot open it; v2's
    door has a bar handle near its free edge and a hinge that resists with a constant :attr:`hinge_torque`. Its turn
    angle is never reset, so each episode starts at the last one's; v2 draws it uniformly in +-45 degrees at each
    reset.
    """

    hand_low = np.array([0.50, -0.20, 0.10])
    hand_high = np.array([0.75, 0.20, 0.15])
    discrete_fingers = True
    yaw_control = True
    max_turn_step = 0.3
    success_angle = float(np.deg2rad(30.0))
    #: The torque the hinge resists with (N m): random actions do not open the door (0 of 200 episodes,
    #: ``results/parity``), a grasped pull on the handle does.
    hinge_torque = 2.0
    #: The reference's arm joints at the start of Opening (its end effector at 0.599, 0.211, 0.046).
    start_joints = (-0.77, 1.50, 0.98, -2.18, 2.83, 1.66, -0.25)

    def hand_euler(self, turn: float) -> Sequence[float]:
        return (turn, np.pi / 2, 0.0)

    @property
    def camera(self) -> Camera:
        centre = (self.hand_low + self.hand_high) / 2
        return Camera(target=(float(centre[0]), float(centre[1]), 0.05), yaw=0.0, pitch=-89.9, near=0.01, far=FAR)

    def build(self, sim: Simulator) -> None:
        self.cabinet = sim.load_urdf(assets.cabinet_v2_urdf(), fixed_base=True)
        sim.disable_motor(self.cabinet, DOOR_JOINT, friction=self.hinge_torque)

    #: The door's angle and angular velocity (the cabinet never moves).
    object_state_fields = Opening.object_state_fields[:2]

    def object_state(self, sim: Simulator) -> np.ndarray:
        return super().object_state(sim)[:2]

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        sim.reset_joints(self.cabinet, [DOOR_JOINT], [0.0])
        turn = float(rng.uniform(-np.pi / 4, np.pi / 4))
        return HandStart(position=None, yaw=turn, joints=self.start_joints)

    def evaluate(self, sim: Simulator) -> Outcome:
        angle = self.door_angle(sim)
        success = angle > self.success_angle
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success, {"door_angle": angle})


#: The door's hinge (x, y) and, from it with the door closed, its handle bar and its free edge (m), as in the URDF.
HINGE_XY = np.array([0.712, -0.486])
HANDLE_OFFSET = np.array([-0.078, 0.44])
HANDLE_Z = 0.125
EDGE_OFFSET = np.array([-0.013, 0.482])


def door_point(angle: float, offset: np.ndarray) -> np.ndarray:
    """:return: the x-y of a point of the door, given by its ``offset`` from the hinge when closed, at ``angle``."""
    cos, sin = np.cos(angle), np.sin(angle)
    return HINGE_XY + np.array([cos * offset[0] - sin * offset[1], sin * offset[0] + cos * offset[1]])


def _object(
    sim: Simulator, object_set: str, cube_size: float, mass: float, scale: float = 0.8, split: str = "v1"
) -> ObjectSlot:
    return ObjectSlot(
        sim,
        object_set,
        cube_size,
        mass=mass,
        rgba=CUBE_RGBA if object_set == "cube" else (0.1, 0.1, 0.6, 1.0),
        scale=scale,
        table_z=TABLE_TOP,
        cube_dynamics=CUBE_DYNAMICS,
        random_yaw=False,
        split=split,
    )


#: The v2 task classes by name.
TASKS_V2: dict[str, type[Task]] = {
    "playing": PlayingV2,
    "pushing": PushingV2,
    "opening": OpeningV2,
    "picking": PickingV2,
}
