"""The PyBullet world of one environment: one client, bodies, stepping and contacts, and the camera it inherits from
:class:`~minitouch_envs.camera.Camera`.

Every MiniTouch environment owns one :class:`Simulator`, so several environments in one process never share a
world. Robots and tasks talk to PyBullet only through this class.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from minitouch_envs import assets
from minitouch_envs.camera import Camera
from minitouch_envs.quiet import quiet_output

with quiet_output():  # PyBullet prints its build time when imported
    import pybullet as p
    from pybullet_utils.bullet_client import BulletClient

#: Physics rate of every MiniTouch simulation (Hz).
PHYSICS_HZ = 240


@functools.cache
def _vertex_rows(points: bytes, scale: float) -> list[list[float]]:
    """
    The vertex lists given to ``createCollisionShape``, one per distinct hull and scale, for the life of the
    process: PyBullet (3.2.7) keeps two references to every row of ``vertices`` it is given and never releases
    them, so fresh lists leaked about 13 KB per shape created (measured over 200 env creations of Pick-up).
    Handing it the same lists again leaks only reference counts; the memory is bounded by the distinct shapes.
    """
    return (np.frombuffer(points, dtype=np.float64).reshape(-1, 3) * scale).tolist()


class Simulator(Camera):
    """
    One PyBullet world.

    :param gui: open the PyBullet GUI (``render_mode="human"``) instead of a headless DIRECT client.
    :param solver_iterations: constraint-solver iterations per physics step (PyBullet's default is 50).
    :param gravity: the gravitational acceleration (m/s^2).
    """

    def __init__(self, gui: bool = False, solver_iterations: int = 25, gravity: float = 9.81) -> None:
        self.gui = gui
        with quiet_output():  # and "argv[0]=" when connecting
            self._client: BulletClient | None = BulletClient(connection_mode=p.GUI if gui else p.DIRECT)
        bc = self._client
        if gui:
            bc.configureDebugVisualizer(bc.COV_ENABLE_GUI, 0)
        bc.setAdditionalSearchPath(str(assets.data_path()))
        bc.setTimeStep(1.0 / PHYSICS_HZ)
        bc.setGravity(0.0, 0.0, -gravity)
        # Bit-exact replays need a deterministic order of overlapping pairs.
        bc.setPhysicsEngineParameter(deterministicOverlappingPairs=1, numSolverIterations=solver_iterations)
        super().__init__()

    @property
    def client(self) -> BulletClient:
        """:return: the PyBullet client; raises if the simulator was closed."""
        if self._client is None:
            raise RuntimeError("the simulator was closed; create a new environment")
        return self._client

    @property
    def _id(self) -> int:
        """:return: the PyBullet client id, for the calls of the settle loop made without ``BulletClient``'s lookup."""
        return self.client._client

    def close(self) -> None:
        """Disconnect from PyBullet. Safe to call more than once."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    # ----------------------------------------------------------------------------------------------- bodies
    def load_urdf(
        self,
        path: str,
        position: Sequence[float] = (0.0, 0.0, 0.0),
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        fixed_base: bool = False,
        scale: float = 1.0,
        inertia_from_file: bool = False,
    ) -> int:
        """
        :param inertia_from_file: use the URDF's inertia tensors instead of computing them from the collision shape.
        :return: the id of a body loaded from a URDF file.
        """
        flags = p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES | (p.URDF_USE_INERTIA_FROM_FILE if inertia_from_file else 0)
        return self.client.loadURDF(
            path, list(position), list(orientation), useFixedBase=fixed_base, globalScaling=scale, flags=flags
        )

    def create_box(
        self,
        half_extents: Sequence[float],
        position: Sequence[float],
        mass: float = 0.0,
        rgba: Sequence[float] = (0.5, 0.5, 0.5, 1.0),
        collision: bool = True,
        lateral_friction: float = 0.5,
    ) -> int:
        """
        Create a box body.

        :param half_extents: half sizes along x, y, z (m).
        :param position: centre of the box.
        :param mass: 0 for a static body.
        :param rgba: colour.
        :param collision: ``False`` for a purely visual marker (such as the Pushing target).
        :param lateral_friction: friction coefficient.
        :return: the body id.
        """
        bc = self.client
        visual = bc.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba))
        shape = bc.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents)) if collision else -1
        body = bc.createMultiBody(
            baseMass=mass, baseCollisionShapeIndex=shape, baseVisualShapeIndex=visual, basePosition=list(position)
        )
        if collision:
            bc.changeDynamics(body, -1, lateralFriction=lateral_friction)
        return body

    def create_mesh_shapes(self, mesh: str, hull: np.ndarray, scale: float, rgba: Sequence[float]) -> tuple[int, int]:
        """
        Create the shapes of a body without the body: a visual shape from an ``.obj`` mesh and a collision shape
        that is the convex hull of ``hull``. Shapes are kept by PyBullet and can be instanced by
        :meth:`create_body` many times.

        :param mesh: the visual mesh file.
        :param hull: points ``(M, 3)`` whose convex hull collides, in the mesh's units.
        :param scale: scale of both.
        :param rgba: colour.
        :return: the collision and the visual shape ids.
        """
        bc = self.client
        points = np.ascontiguousarray(hull, dtype=np.float64)
        collision = bc.createCollisionShape(p.GEOM_MESH, vertices=_vertex_rows(points.tobytes(), float(scale)))
        visual = bc.createVisualShape(p.GEOM_MESH, fileName=mesh, meshScale=[scale] * 3, rgbaColor=list(rgba))
        return collision, visual

    def create_body(self, mass: float, collision: int, visual: int, position: Sequence[float]) -> int:
        """:return: the id of a new single-link body made of existing shapes."""
        return self.client.createMultiBody(
            baseMass=mass, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual, basePosition=list(position)
        )

    def park(self, body: int) -> None:
        """Teleport a body far from the scene, each body to its own spot, until it is placed again."""
        self.set_base_pose(body, [10.0 + 2.0 * body, 10.0, 10.0])

    def remove_body(self, body: int) -> None:
        """Remove a body from the world."""
        self.client.removeBody(body)

    def set_dynamics(self, body: int, link: int = -1, **kwargs: float) -> None:
        """Change dynamics properties (``mass``, ``lateralFriction``, ``jointDamping``, ...) of a link."""
        self.client.changeDynamics(body, link, **kwargs)

    def set_base_pose(
        self, body: int, position: Sequence[float], orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    ) -> None:
        """Teleport a body and zero its velocity."""
        bc = self.client
        bc.resetBasePositionAndOrientation(body, list(position), list(orientation))
        bc.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def base_position(self, body: int) -> np.ndarray:
        """:return: the world position of a body's base."""
        return np.array(self.client.getBasePositionAndOrientation(body)[0])

    def base_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """:return: the world position and the orientation quaternion (x, y, z, w) of a body's base."""
        position, orientation = self.client.getBasePositionAndOrientation(body)
        return np.array(position), np.array(orientation)

    def base_velocity(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """:return: the linear (m/s) and angular (rad/s) velocity of a body's base, world frame."""
        linear, angular = self.client.getBaseVelocity(body)
        return np.array(linear), np.array(angular)

    def aabb(self, body: int, link: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """:return: lower and upper corners of a link's axis-aligned bounding box."""
        low, high = self.client.getAABB(body, link)
        return np.array(low), np.array(high)

    # ----------------------------------------------------------------------------------------------- joints
    def reset_joints(
        self,
        body: int,
        joints: Sequence[int],
        positions: Sequence[float],
        velocities: Sequence[float] | None = None,
    ) -> None:
        """Set joint positions (and velocities, default zero) instantly."""
        bc = self.client
        velocities = [0.0] * len(joints) if velocities is None else velocities
        for joint, position, velocity in zip(joints, positions, velocities):
            bc.resetJointState(body, joint, float(position), float(velocity))

    def joint_states(self, body: int, joints: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """:return: the positions and the velocities of the given joints."""
        states = self.client.getJointStates(body, list(joints))
        return np.array([state[0] for state in states]), np.array([state[1] for state in states])

    def joint_positions(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """:return: the positions of the given joints."""
        return self.joint_states(body, joints)[0]

    def control_joints(
        self,
        body: int,
        joints: Sequence[int],
        targets: Sequence[float],
        forces: Sequence[float],
        position_gain: float = 0.1,
    ) -> None:
        """Drive joints to target positions with position control limited to ``forces``."""
        p.setJointMotorControlArray(
            body,
            list(joints),
            p.POSITION_CONTROL,
            targetPositions=list(targets),
            forces=list(forces),
            positionGains=[position_gain] * len(joints),
            physicsClientId=self._id,
        )

    def disable_motor(self, body: int, joint: int, friction: float = 0.0) -> None:
        """Let a joint move freely, resisted only by ``friction`` (N or Nm)."""
        self.client.setJointMotorControl2(body, joint, p.VELOCITY_CONTROL, targetVelocity=0.0, force=friction)

    def link_position(self, body: int, link: int) -> tuple[float, float, float]:
        """:return: the world position of a link frame, as PyBullet gives it (the fast path of :meth:`link_pose`)."""
        return p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self._id)[4]

    def link_pose(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """:return: world position and orientation (quaternion) of a link frame."""
        state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self._id)
        return np.array(state[4]), np.array(state[5])

    def inverse_kinematics(
        self,
        body: int,
        link: int,
        position: Sequence[float],
        orientation: Sequence[float],
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        rest: Sequence[float] | None = None,
        iterations: int = 20,
    ) -> np.ndarray:
        """
        Solve inverse kinematics from the body's current joint positions.

        :param lower: lower joint limits of every movable joint; with ``upper`` and ``rest``, null-space IK that
            prefers the ``rest`` pose. Without them (``None``), PyBullet's plain damped least squares, as the
            reference MiniTouch calls it.
        :return: joint positions (all movable joints) that put ``link`` at the given pose.
        """
        limits = (lower, upper, rest)
        if any(limit is None for limit in limits) and any(limit is not None for limit in limits):
            raise ValueError("give all of lower, upper and rest (null-space IK) or none of them (plain IK)")
        if lower is None:
            solution = p.calculateInverseKinematics(
                body,
                link,
                list(position),
                list(orientation),
                maxNumIterations=iterations,
                residualThreshold=1e-4,
                physicsClientId=self._id,
            )
            return np.array(solution)
        ranges = [hi - lo for lo, hi in zip(lower, upper)]
        solution = self.client.calculateInverseKinematics(
            body,
            link,
            list(position),
            list(orientation),
            lowerLimits=list(lower),
            upperLimits=list(upper),
            jointRanges=ranges,
            restPoses=list(rest),
            maxNumIterations=iterations,
            residualThreshold=1e-4,
        )
        return np.array(solution)

    def enable_force_torque_sensors(self, body: int, joints: Sequence[int]) -> None:
        """Have PyBullet compute the reaction force and torque of the given joints at every physics step."""
        for joint in joints:
            self.client.enableJointForceTorqueSensor(body, joint, True)

    def joint_reaction_forces(self, body: int, joints: Sequence[int]) -> np.ndarray:
        """
        :return: ``(len(joints), 6)``: the reaction force (N) and torque (N m) of each joint in its joint frame after
            the last physics step (zero unless :meth:`enable_force_torque_sensors` was called for it).
        """
        return np.array([state[2] for state in self.client.getJointStates(body, list(joints))], dtype=np.float64)

    # ----------------------------------------------------------------------------------------------- physics
    def step(self) -> None:
        """Advance the physics by one step of ``1 / PHYSICS_HZ`` seconds."""
        p.stepSimulation(physicsClientId=self._id)

    def update_contacts(self) -> None:
        """
        Recompute overlapping pairs and contact points without advancing time.

        Contact points persist between physics steps and warm-start the solver. After teleporting bodies apart,
        this drops the contacts of the previous episode, so that an episode replays bit-exactly whatever came
        before it (``restoreState`` keeps them and does not).
        """
        self.client.performCollisionDetection()

    def contact_forces(self, body: int) -> list[tuple[int, int, np.ndarray]]:
        """
        Contact forces acting on a body after the last physics step.

        :param body: the body.
        :return: one ``(link, other_body, force)`` per contact point, where ``force`` (N, world frame) is the normal
            force along the contact normal plus both friction forces acting on ``link``.
        """
        contacts = []
        for point in self.client.getContactPoints(bodyA=body):
            # contactNormalOnB points from B to A, so normal force * normal is the push on A.
            normal, friction1, friction2 = np.asarray(point[7]), np.asarray(point[11]), np.asarray(point[13])
            force = point[9] * normal + point[10] * friction1 + point[12] * friction2
            contacts.append((point[3], point[2], force))
        return contacts

    # ----------------------------------------------------------------------------------------------- math
    def quaternion_from_euler(self, euler: Sequence[float]) -> np.ndarray:
        """:return: the quaternion (x, y, z, w) of roll, pitch, yaw angles (rad)."""
        return np.array(self.client.getQuaternionFromEuler(list(euler)))

    def rotation_matrix(self, quaternion: Sequence[float]) -> np.ndarray:
        """:return: the 3 x 3 rotation matrix of a quaternion."""
        return np.array(self.client.getMatrixFromQuaternion(list(quaternion))).reshape(3, 3)

    def set_colour(self, body: int, rgba: Sequence[float], link: int = -1) -> None:
        """Give every visual shape of a body's link (-1: the base) the colour ``rgba``."""
        self.client.changeVisualShape(body, link, rgbaColor=list(rgba))
