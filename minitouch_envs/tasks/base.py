"""What every MiniTouch task defines: its scene, its bounds, its camera, its reward and its metrics."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from minitouch_envs import assets
from minitouch_envs.simulator import Simulator

#: Height of the table top (m); every task's bounds are measured from it.
TABLE_Z = 0.0
#: The reference's table top lies 2.4 cm below its z = 0, where it bounds the end effector (table URDF at z -0.65,
#: top of its collision box at -0.024): its z bounds, measured from its table top, are 2.4 cm higher than they
#: read. MiniTouch's table top is at ``TABLE_Z``, so it raises the reference's z bounds by this.
REFERENCE_TABLE_DEPTH = 0.024
#: The sparse reward on success.
SUCCESS_REWARD = 25.0


@dataclass(frozen=True)
class Camera:
    """A static camera orbiting a target point (angles in degrees), as in the reference MiniTouch."""

    target: tuple[float, float, float]
    distance: float = 0.7
    yaw: float = 90.0
    pitch: float = -60.0
    fov: float = 60.0
    near: float = 0.05
    far: float = 2.0


@dataclass
class HandStart:
    """Where a task puts the end effector at reset."""

    position: np.ndarray | None
    finger_opening: float = 1.0
    yaw: float = 0.0
    #: MiniTouch v2: the arm's seven joint angles to start at instead of solving for ``position`` (``None``).
    joints: tuple[float, ...] | None = None


@dataclass
class Outcome:
    """The result of one step for the task: reward, success, termination and what the metrics need."""

    reward: float
    success: bool
    terminated: bool
    info: dict = field(default_factory=dict)


class Task(ABC):
    """
    A MiniTouch task. Tasks talk to PyBullet only through the :class:`Simulator`.

    Subclasses set the class attributes below and implement :meth:`build`, :meth:`reset` and :meth:`evaluate`.
    """

    #: Bounds of the end effector, lower and upper corners (m).
    hand_low: np.ndarray
    hand_high: np.ndarray
    #: Squeeze of each finger (N) and the bound the force readings are clipped to (N).
    finger_force: float = 25.0
    force_bound: float = 50.0
    #: Fingers latch open/closed instead of following the command continuously.
    discrete_fingers: bool = False
    #: Whether the action has a fifth element that turns the gripper about the vertical axis.
    yaw_control: bool = False
    #: Roll, pitch of the hand (rad): fingers pointing down unless a task says otherwise.
    hand_roll_pitch: tuple[float, float] = (np.pi, 0.0)
    #: The arm's preferred joint angles for inverse kinematics.
    rest_pose: tuple[float, ...] = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, np.pi / 4)
    #: Whether the observation's touch vector carries the force readings clipped to :attr:`force_bound` (``info``'s
    #: ``force_torque`` always does); the ``-v3`` tasks observe them unclipped, as the reference does.
    clip_observed_touch: bool = True
    #: With :attr:`discrete_fingers`, whether a finger command above the latch closes the fingers (the reference's
    #: sign, ``-v3``) rather than opening them (``-v0`` to ``-v2``).
    positive_closes: bool = False
    #: How the random shapes split into training and test sets (:data:`assets.OBJECT_SPLITS`).
    object_split: str = "v1"
    #: The object set when the env is made without one: the cube, or for Pick-up its shapes.
    default_object_set: str = "cube"
    #: Whether the frames take the reference's look (its textured table; ``-v3``) rather than flat colours.
    reference_look: bool = False

    def __init__(self, object_set: str = "cube") -> None:
        if object_set not in assets.OBJECT_SETS:
            raise ValueError(f"object_set={object_set!r} is not known; accepted: {', '.join(assets.OBJECT_SETS)}")
        self.object_set = object_set

    @property
    def camera(self) -> Camera:
        """:return: the observation camera, aimed at the middle of the hand's x-y bounds on the table."""
        centre = (self.hand_low + self.hand_high) / 2
        return Camera(target=(float(centre[0]), float(centre[1]), TABLE_Z))

    @abstractmethod
    def build(self, sim: Simulator) -> None:
        """Create the task's bodies once, when the environment is made."""

    @property
    def movable_bodies(self) -> tuple[int, ...]:
        """:return: the bodies :meth:`reset` teleports; they are parked apart before every reset."""
        return (self.object_body,)

    @abstractmethod
    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        """Place the task's bodies for a new episode; all randomness from ``rng``. :return: the hand's start."""

    @abstractmethod
    def evaluate(self, sim: Simulator) -> Outcome:
        """:return: reward, success, termination and the metric values after a step."""

    @property
    @abstractmethod
    def object_body(self) -> int:
        """:return: the body whose contact with the robot counts as an interaction."""

    #: The task's part of the state observation (``obs_mode="state"``): one ``(name, low, high)`` per element of
    #: :meth:`object_state`, in order. The default is the pose and velocity of :attr:`object_body`.
    object_state_fields: tuple[tuple[str, float, float], ...] = (
        *((f"object {axis}", -2.0, 2.0) for axis in "xyz"),
        *((f"object quaternion {axis}", -1.0, 1.0) for axis in "xyzw"),
        *((f"object velocity {axis} (m/s)", -10.0, 10.0) for axis in "xyz"),
        *((f"object angular velocity {axis} (rad/s)", -50.0, 50.0) for axis in "xyz"),
    )

    def object_state(self, sim: Simulator) -> np.ndarray:
        """
        :return: what the camera shows of the task's bodies, as numbers (:attr:`object_state_fields`): by default
            the position, orientation quaternion (x, y, z, w), linear and angular velocity of :attr:`object_body`
        """
        position, orientation = sim.base_pose(self.object_body)
        linear, angular = sim.base_velocity(self.object_body)
        return np.concatenate([position, orientation, linear, angular])


def inside(position: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """:return: whether the x, y of ``position`` lie within the x, y of the box ``low``..``high``."""
    return bool(np.all(position[:2] >= low[:2]) and np.all(position[:2] <= high[:2]))
