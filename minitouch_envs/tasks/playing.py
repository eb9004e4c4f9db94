"""Playing: a cube somewhere on the table; no task reward, only interaction to measure."""

from __future__ import annotations

import numpy as np

from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import REFERENCE_TABLE_DEPTH, HandStart, Outcome, Task
from minitouch_envs.tasks.objects import ObjectSlot


class Playing(Task):
    """The paper's toy task: the agent should find and interact with a cube placed at random each episode."""

    # The reference's bounds (z 0-0.10 over its table top at -0.024: fingertips about 1.3 cm above the table).
    hand_low = np.array([0.50, -0.20, 0.0 + REFERENCE_TABLE_DEPTH])
    hand_high = np.array([0.75, 0.25, 0.10 + REFERENCE_TABLE_DEPTH])
    cube_size = 0.055  # the reference's cube scaled by 1.1

    def build(self, sim: Simulator) -> None:
        self.object = ObjectSlot(sim, self.object_set, self.cube_size, mass=0.5, split=self.object_split)

    @property
    def object_body(self) -> int:
        return self.object.body

    def reset(self, sim: Simulator, rng: np.random.Generator) -> HandStart:
        margin = 0.03
        xy = rng.uniform(self.hand_low[:2] + margin, self.hand_high[:2] - margin)
        self.object.reset(rng, xy)
        self.start = self.object.position
        hand = rng.uniform(self.hand_low, self.hand_high)
        hand[2] = self.hand_high[2]
        return HandStart(position=hand)

    def evaluate(self, sim: Simulator) -> Outcome:
        position = self.object.position
        displacement = float(np.linalg.norm(position[:2] - self.start[:2]))
        return Outcome(0.0, False, False, {"object_position": position, "object_displacement": displacement})
