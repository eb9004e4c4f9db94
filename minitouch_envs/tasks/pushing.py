"""Pushing: push a cube to a grey target within 7 cm."""

from __future__ import annotations

import numpy as np

from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import REFERENCE_TABLE_DEPTH, SUCCESS_REWARD, TABLE_Z, HandStart, Outcome, Task, inside
from minitouch_envs.tasks.objects import ObjectSlot


class Pushing(Task):
    """
    Push the cube to the target (a grey cube without collision).

    The cube is placed around the target in polar coordinates (angle 0-360 degrees, distance 10-20 cm); the hand
    starts 12-14 cm behind the cube on the side away from the target. Success (+25, episode ends): cube-target
    distance in the table plane below 7 cm. The episode also ends when the cube leaves the hand's x-y bounds.
    """

    # The reference's x range (0.10-0.55) assumed a robot base further back; ours is shifted to the Panda's reach.
    hand_low = np.array([0.35, -0.25, 0.0 + REFERENCE_TABLE_DEPTH])
    hand_high = np.array([0.75, 0.25, 0.035 + REFERENCE_TABLE_DEPTH])
    cube_size = 0.05
    success_distance = 0.07

    def build(self, sim: Simulator) -> None:
        self.object = ObjectSlot(sim, self.object_set, self.cube_size, mass=0.5, split=self.object_split)
        half = self.cube_size / 2
        grey = (0.75, 0.75, 0.75, 1.0)
        self.target = sim.create_box([half] * 3, [0.55, 0.0, TABLE_Z + half], rgba=grey, collision=False)

    @property
    def object_body(self) -> int:
        return self.object.body

    #: The cube's pose and velocity, then the target's position (the light square the camera shows).
    object_state_fields = (*Task.object_state_fields, *((f"target {axis}", -2.0, 2.0) for axis in "xyz"))

    def object_state(self, sim: Simulator) -> np.ndarray:
        return np.concatenate([super().object_state(sim), self.goal])

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        margin = np.array([0.04, 0.04])
        for _ in range(1000):
            target = rng.uniform([0.47, -0.08], [0.63, 0.08])
            angle = rng.uniform(0.0, 2 * np.pi)
            direction = np.array([np.cos(angle), np.sin(angle)])
            cube = target + rng.uniform(0.10, 0.20) * direction
            hand = cube + rng.uniform(0.12, 0.14) * direction
            low, high = self.hand_low[:2] + margin, self.hand_high[:2] - margin
            if np.all(cube >= low) and np.all(cube <= high) and np.all(hand >= low) and np.all(hand <= high):
                break
        else:  # pragma: no cover - the sampling region makes this practically impossible
            raise RuntimeError("could not place the cube and hand inside the bounds")
        self.goal = np.array([target[0], target[1], TABLE_Z + self.cube_size / 2])
        sim.set_base_pose(self.target, self.goal)
        self.object.reset(rng, cube)
        return HandStart(position=np.array([hand[0], hand[1], self.hand_high[2]]))

    def evaluate(self, sim: Simulator) -> Outcome:
        position = self.object.position
        distance = float(np.linalg.norm(position[:2] - self.goal[:2]))
        success = distance < self.success_distance
        out_of_bounds = not inside(position, self.hand_low, self.hand_high)
        info = {"object_position": position, "goal_position": self.goal.copy(), "goal_distance": distance}
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success or out_of_bounds, info)
