"""Pick-up: grasp a randomly placed object and lift it 5 cm above the table."""

from __future__ import annotations

import numpy as np

from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import REFERENCE_TABLE_DEPTH, SUCCESS_REWARD, HandStart, Outcome, Task, inside
from minitouch_envs.tasks.objects import ObjectSlot


class Picking(Task):
    """
    Grasp and lift. Success (+25, episode ends): the object's lowest point 5 cm above the table. The episode also
    ends when the object leaves the hand's x-y bounds. Fingers are discretised (latched open or closed).
    """

    # The reference's bounds (z 0-0.15 over its table top at -0.024), but for the floor: the reference's fingertips
    # stop about 12.7 mm above the table over shapes at scale 0.8; ours are at 0.5 (about 2 cm tall), so the
    # clearance is scaled with them (about 8 mm; at the reference's the scripted grasp failed 9 of 12 episodes).
    hand_low = np.array([0.50, -0.20, 0.018])
    hand_high = np.array([0.75, 0.20, 0.15 + REFERENCE_TABLE_DEPTH])
    finger_force = 40.0
    force_bound = 200.0
    discrete_fingers = True
    cube_size = 0.045
    lift_height = 0.05
    default_object_set = "all"

    def build(self, sim: Simulator) -> None:
        self.object = ObjectSlot(sim, self.object_set, self.cube_size, mass=0.2, split=self.object_split)

    @property
    def object_body(self) -> int:
        return self.object.body

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        xy = rng.uniform([0.55, -0.15], [0.70, 0.15])
        self.object.reset(rng, xy)
        hand = rng.uniform(self.hand_low, self.hand_high)
        hand[2] = self.hand_high[2]
        return HandStart(position=hand)

    def evaluate(self, sim: Simulator) -> Outcome:
        position = self.object.position
        height = self.object.bottom
        success = height >= self.lift_height
        out_of_bounds = not inside(position, self.hand_low, self.hand_high)
        info = {"object_position": position, "object_height": height}
        if self.object.object_index is not None:
            info["object_index"] = self.object.object_index
        return Outcome(SUCCESS_REWARD if success else 0.0, success, success or out_of_bounds, info)
