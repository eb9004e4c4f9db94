"""MiniTouch v3: v2 with the reference's last differences removed (issue 43).

v2 is the reference MiniTouch's benchmark (:mod:`minitouch_envs.tasks.v2`) but for what its agent sees and does; v3
changes only that (and keeps Opening's door, v2's one deliberate difference), so every committed ``-v2`` run reproduces
on ``-v2`` and new runs take ``-v3``:

* **The touch the agent sees**: the reference clips the finger forces in ``info`` only and observes them unclipped (a
  median of about 400 N on contact, up to kilonewtons); v2 clipped both at +-50 N (+-200 N on Pick-up). v3's observation
  carries them unclipped (within the space's bound of 1e6 N, a guard against a blow-up only); ``info["force_torque"]``
  keeps the clipped reading, which the metrics read. ``MiniTouchEnv(touch_clip=True)`` clips the observation again.
* **The fingers' sign**: with discretised fingers (Opening) a finger command above the latch (0.6) closes them and
  one below -0.6 opens them, as in the reference (``panda_haptics.py``: ``action[3] > 1 - grasp_threshold`` grasps);
  v2 had it the other way round. Continuous fingers (Pick-up) keep the reference's sign, which v2 already had:
  positive opens.
* **Pick-up's shapes**: the reference's Pick-up draws from its 100 test shapes, the ``random_urdfs`` folders whose
  name ends in 0 (``grasp.py`` with ``test=True``); v2 drew from all 999. The unseen-objects ids split the shapes on
  the same folders (:func:`minitouch_envs.assets.object_indices`, ``split="reference"``): 200 test shapes (the
  reference's 100 and the folders ending in 5), 800 training ones.
* **The frames' look**: the reference's table (``pybullet_data``'s ``table/table.urdf``, wood-textured, where the
  reference loads it; drawn as a backdrop rendered once,
  :meth:`~minitouch_envs.simulator.Simulator.use_textured_backdrop`), Pushing's target in the reference's light grey and
  Opening's carcass white. At a shared pose the frames are within 1 grey level of the reference's on average and 0.1-7%
  of their pixels differ by more than 20 levels (v2: 25-32 levels darker, 57-82%; ``benchmarks/reference_frames.py``,
  ``results/parity/``).

The world, the physics, the arm and the camera are v2's: with its touch clipped and its finger command negated, a
v3 state id replays a v2 one bit for bit (tested).
"""

from __future__ import annotations

from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import Task
from minitouch_envs.tasks.v2 import OpeningV2, PickingV2, PlayingV2, PushingV2


class _V3:
    """What the v3 tasks change on their v2 task (the module docstring)."""

    clip_observed_touch = False
    positive_closes = True
    object_split = "reference"
    reference_look = True


class PlayingV3(_V3, PlayingV2):
    """v2's Playing (:class:`~minitouch_envs.tasks.v2.PlayingV2`), with v3's touch observation."""


class PushingV3(_V3, PushingV2):
    """v2's Pushing (:class:`~minitouch_envs.tasks.v2.PushingV2`), with v3's touch observation and the reference's
    light grey target (its ``changeVisualShape(..., rgbaColor=[0.7, 0.7, 0.7, 1])``)."""

    target_rgba = (0.7, 0.7, 0.7, 1.0)


class OpeningV3(_V3, OpeningV2):
    """v2's Opening (:class:`~minitouch_envs.tasks.v2.OpeningV2`, v2's openable door), with v3's touch observation
    and the reference's finger sign: a command above 0.6 closes the fingers. The cabinet's carcass is white, as the
    reference's renders from the camera (its top: grey level 240 against v2's 191)."""

    def build(self, sim: Simulator) -> None:
        super().build(sim)
        sim.set_colour(self.cabinet, (1.0, 1.0, 1.0, 1.0))


class PickingV3(_V3, PickingV2):
    """v2's Pick-up (:class:`~minitouch_envs.tasks.v2.PickingV2`) on the reference's 100 shapes, with v3's touch
    observation."""

    default_object_set = "reference"


#: The v3 task classes by name.
TASKS_V3: dict[str, type[Task]] = {
    "playing": PlayingV3,
    "pushing": PushingV3,
    "opening": OpeningV3,
    "picking": PickingV3,
}
