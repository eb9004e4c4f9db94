"""The movable object of Playing, Pushing and Pick-up: a cube, or one of the 1,000 random shapes."""

from __future__ import annotations

import numpy as np

from minitouch_envs import assets
from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks.base import TABLE_Z

#: Scale of the ``random_urdfs`` shapes. At the reference's 0.8 the median shape is about 8 cm wide, as wide as
#: the open gripper; at 0.5 the median is about 5 cm, so most shapes can be grasped.
RANDOM_OBJECT_SCALE = 0.5


class ObjectSlot:
    """
    Holds the task's one movable object and swaps it between episodes.

    With ``object_set="cube"`` the cube is built once. Otherwise each reset samples an index of the set from the
    episode's generator and puts that shape in place of the previous one. The shapes of each object (its visual
    mesh and a simplified collision hull from package data, see :mod:`minitouch_envs.hulls`) are made the first
    time it is drawn and kept, so a swap costs about 0.3-0.8 ms instead of a URDF load (about 2 ms).

    :param sim: the simulator.
    :param object_set: ``"cube"``, ``"train"``, ``"test"``, ``"all"`` or ``"reference"`` (see
        :func:`assets.object_indices`).
    :param cube_size: edge of the cube (m).
    :param mass: mass of the object (kg).
    :param rgba: colour of the object.
    :param scale: scale of the ``random_urdfs`` shapes.
    :param table_z: height of the table top the object rests on (m).
    :param cube_dynamics: ``changeDynamics`` keywords of the cube.
    :param random_yaw: turn the object about z at random at each reset (else it keeps its model's orientation).
    :param split: how the shapes split into training and test sets (:data:`assets.OBJECT_SPLITS`).
    """

    def __init__(
        self,
        sim: Simulator,
        object_set: str,
        cube_size: float,
        mass: float,
        rgba: tuple[float, float, float, float] = (0.1, 0.1, 0.6, 1.0),
        scale: float = RANDOM_OBJECT_SCALE,
        table_z: float = TABLE_Z,
        cube_dynamics: dict[str, float] | None = None,
        random_yaw: bool = True,
        split: str = "v1",
    ) -> None:
        self.sim = sim
        self.scale = scale
        self.table_z = table_z
        self.random_yaw = random_yaw
        self.object_set = object_set
        self.mass = mass
        self.rgba = rgba
        self.indices = None if object_set == "cube" else assets.object_indices(object_set, split)
        self.object_index: int | None = None
        self._shapes: dict[int, tuple[int, int]] = {}
        if self.indices is None:
            half = cube_size / 2
            self.body = sim.create_box([half] * 3, [0.0, 0.0, -1.0], mass=mass, rgba=rgba, lateral_friction=0.6)
            if cube_dynamics:
                sim.set_dynamics(self.body, -1, **cube_dynamics)
        else:
            self.body = self._load(self.indices[0])

    def _load(self, index: int) -> int:
        if index not in self._shapes:
            mesh, scale = assets.random_object_mesh(index)
            hull = assets.random_object_hull(index)
            self._shapes[index] = self.sim.create_mesh_shapes(mesh, hull, scale * self.scale, self.rgba)
        collision, visual = self._shapes[index]
        body = self.sim.create_body(self.mass, collision, visual, (0.0, 0.0, -1.0))
        self.sim.set_dynamics(body, -1, lateralFriction=1.0)
        self.object_index = index
        return body

    def reset(self, rng: np.random.Generator, xy: np.ndarray) -> None:
        """Sample the object (random shapes), turn it about z at random (``random_yaw``) and rest it on the table at
        ``xy``."""
        if self.indices is not None:
            index = int(self.indices[rng.integers(len(self.indices))])
            if index != self.object_index:
                self.sim.remove_body(self.body)
                self.body = self._load(index)
        yaw = float(rng.uniform(-np.pi, np.pi)) if self.random_yaw else 0.0
        orientation = self.sim.quaternion_from_euler([0.0, 0.0, yaw])
        self.sim.set_base_pose(self.body, [xy[0], xy[1], 1.0], orientation)
        low, _ = self.sim.aabb(self.body)
        self.sim.set_base_pose(self.body, [xy[0], xy[1], 1.0 - low[2] + self.table_z + 1e-4], orientation)

    @property
    def position(self) -> np.ndarray:
        """:return: world position of the object's base."""
        return self.sim.base_position(self.body)

    @property
    def bottom(self) -> float:
        """:return: height of the object's lowest point above the table (m)."""
        return float(self.sim.aabb(self.body)[0][2] - self.table_z)
