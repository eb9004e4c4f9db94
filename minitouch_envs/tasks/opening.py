"""Opening: find the handle of a cabinet door and open the door by 30 degrees."""

from __future__ import annotations

import numpy as np

from minitouch_envs import assets
from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import SUCCESS_REWARD, TABLE_Z, Camera, HandStart, Outcome, Task

DOOR_JOINT = 0


class Opening(Task):
    """
    A cabinet placed at random within reach; the fingers point at the door, parallel to the ground, and a fifth
    action element turns the gripper about the vertical axis. Fingers are discretised. Success (+25, episode
    ends): door angle of 30 degrees or more.
    """

    hand_low = np.array([0.50, -0.20, 0.10])
    hand_high = np.array([0.75, 0.20, 0.15])
    discrete_fingers = True
    yaw_control = True
    hand_roll_pitch = (0.0, np.pi / 2)
    rest_pose = (0.0, 0.3, 0.0, -2.0, 0.0, 2.3, np.pi / 4)
    success_angle = np.deg2rad(30.0)

    def __init__(self, object_set: str = "cube") -> None:
        if object_set != "cube":
            raise ValueError(f"Opening has a single cabinet; object_set={object_set!r} is not accepted, use 'cube'")
        super().__init__(object_set)

    @property
    def camera(self) -> Camera:
        centre = (self.hand_low + self.hand_high) / 2
        return Camera(target=(float(centre[0]) + 0.1, float(centre[1]), TABLE_Z + 0.05), pitch=-89.9)

    def build(self, sim: Simulator) -> None:
        self.cabinet = sim.load_urdf(assets.cabinet_urdf(), (0.73, 0.0, TABLE_Z), fixed_base=True)
        sim.disable_motor(self.cabinet, DOOR_JOINT, friction=0.2)

    @property
    def object_body(self) -> int:
        return self.cabinet

    @property
    def movable_bodies(self) -> tuple[int, ...]:
        return ()

    def door_angle(self, sim: Simulator) -> float:
        """:return: the door's opening angle (rad)."""
        return float(sim.joint_positions(self.cabinet, [DOOR_JOINT])[0])

    #: The door's angle and angular velocity, then where the cabinet stands (v1 places it at random).
    object_state_fields = (
        ("door angle (rad)", -np.pi, np.pi),
        ("door angular velocity (rad/s)", -50.0, 50.0),
        *((f"cabinet {axis}", -2.0, 2.0) for axis in "xyz"),
    )

    def object_state(self, sim: Simulator) -> np.ndarray:
        positions, velocities = sim.joint_states(self.cabinet, [DOOR_JOINT])
        return np.concatenate([positions, velocities, sim.base_position(self.cabinet)])

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        front = rng.uniform([0.70, -0.08], [0.76, 0.04])
        sim.set_base_pose(self.cabinet, [front[0], front[1], TABLE_Z])
        sim.reset_joints(self.cabinet, [DOOR_JOINT], [0.0])
        hand = rng.uniform(self.hand_low, self.hand_high)
        hand[0] = rng.uniform(0.50, 0.58)
        return HandStart(position=hand)

    def evaluate(self, sim: Simulator) -> Outcome:
        angle = self.door_angle(sim)
        success = angle >= self.success_angle
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success, {"door_angle": angle})
