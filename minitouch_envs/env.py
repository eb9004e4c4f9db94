"""MiniTouchEnv: a Gymnasium environment composed of a simulator, a Panda and one task.

The environment checks each action and hands it to :meth:`Panda.apply_action
<minitouch_envs.robot.Panda.apply_action>`, which moves the hand and the fingers through the action's physics
steps and reads the touch; the environment then has the task evaluate the state and builds the observation and
the info. ``reset`` places the task's bodies and puts the Panda at the task's start.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from minitouch_envs import assets
from minitouch_envs.robot import (
    SUBSTEPS,
    Panda,
    check_controller,
)
from minitouch_envs.settling_robot import (
    IK_EVERY,
    SETTLE_STEPS,
    SETTLE_TOLERANCE,
    SettlingPanda,
    check_touch_sensor,
)
from minitouch_envs.simulator import Simulator
from minitouch_envs.tasks import TASKS, Task
from minitouch_envs.tasks.base import TABLE_Z
from minitouch_envs.tasks.v2 import FRICTION, TABLE_CENTRE, TABLE_HALF_EXTENTS, TASKS_V2, ReferenceTask
from minitouch_envs.tasks.v2 import TABLE_RGBA as TABLE_RGBA_V2
from minitouch_envs.tasks.v3 import TASKS_V3

IMAGE_SIZE = 84
#: Colours are chosen for contrast in grayscale: table mid grey, objects dark, Pushing target light, robot white.
TABLE_RGBA = (0.5, 0.5, 0.5, 1.0)
#: The worlds of the ids: ``"v1"`` (ids ``-v0`` and ``-v1``), ``"v2"`` (the reference MiniTouch's) and ``"v3"`` (v2
#: with the reference's touch observation, finger sign and Pick-up shapes, :mod:`minitouch_envs.tasks.v3`).
VERSIONS = ("v1", "v2", "v3")
#: The bound of the touch space's force entries when the observation is not clipped to the task's (N): a guard
#: against a simulation blow-up only, some 250 times the largest reading the reference's random actions gave (3.9 kN),
#: finite so that the space can be sampled.
UNCLIPPED_FORCE_BOUND = 1e6
#: Where the reference loads ``pybullet_data``'s ``table/table.urdf`` (its top then lies where v2's table box does).
REFERENCE_TABLE_BASE = (0.5, 0.0, -0.65)
#: The task classes of each version.
_VERSION_TASKS = {"v1": TASKS, "v2": TASKS_V2, "v3": TASKS_V3}
#: What ``obs["image"]`` is replaced by: ``"image"`` (the camera) or ``"state"`` (the scene as numbers, no camera).
OBS_MODES = ("image", "state")
#: The hand's part of ``obs["state"]``: ``(name, low offset, high offset)``, the offsets from the hand's bounds.
HAND_STATE_FIELDS = (
    *((f"hand {axis}", -0.1, 0.1) for axis in "xyz"),
    ("left finger opening", 0.0, 1.0),
    ("right finger opening", 0.0, 1.0),
)


def _display_available() -> bool:
    """:return: whether a GUI window can open; warns when ``render_mode="human"`` has to fall back to headless."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        warnings.warn(
            "render_mode='human' needs a display (DISPLAY is not set); the PyBullet GUI is not opened and the "
            "environment runs headless. Use render_mode='rgb_array' to record frames.",
            stacklevel=3,
        )
        return False
    return True


class MiniTouchEnv(gym.Env):
    """
    A MiniTouch task: a Franka Panda at a table, seen by a static grayscale camera, with touch sensing.

    Observation ``Dict(image=Box(0, 255, (1, 84, 84), uint8), touch=Box((11,), float32))``; ``touch`` is the
    end-effector position (3), the two finger openings in 0..1 (2) and the left and the right finger's force reading (3
    + 3, N; clipped to the task's bound up to v2, unclipped on v3 as in the reference), read at the last physics step of
    the action, as the reference does: the touch of the state the step ends in. The reading is the contact force on each
    finger in the hand frame (``version="v1"``, or ``touch_sensor="contact"``), or the reaction force of each finger's
    joint (``touch_sensor="joint"``, v2's default, the reference's sensor: 0.98 N in free air, the finger's weight).

    Action ``Box(-1, 1, (4,))``: end-effector offset (dx, dy, dz, times 6 cm) and the finger command (positive opens;
    with Opening's discretised fingers on v3, positive closes, as in the reference); Opening adds a fifth element that
    turns the gripper about the vertical axis. Out-of-range values are clipped; a wrong shape or a NaN raises
    ``ValueError``; ``step`` before the first ``reset`` raises ``gymnasium.error.ResetNeeded``.

    Register ids are in :data:`minitouch_envs.ENV_IDS`; ``gym.make`` adds the 200-step time limit.

    ``version="v2"`` (the ``-v2`` ids) is the reference MiniTouch's benchmark, measured beside it
    (:mod:`minitouch_envs.tasks.v2`, :class:`~minitouch_envs.settling_robot.SettlingPanda`): its world, objects, contact
    physics, arm (each action settles for up to 100 physics steps), camera and touch sensor. ``version="v3"`` (the
    ``-v3`` ids) is v2 with what the agent sees and does as in the reference: the touch observed unclipped, the
    discretised fingers' sign, Pick-up's 100 shapes (:mod:`minitouch_envs.tasks.v3`).

    :param task: ``"playing"``, ``"pushing"``, ``"opening"`` or ``"picking"``.
    :param object_set: ``"cube"`` (Playing, Pushing, Opening default), or shapes of ``pybullet_data/random_urdfs``:
        ``"all"`` (Pick-up's default up to v2), ``"reference"`` (the reference's Pick-up shapes, 100: v3's default),
        ``"train"`` (800) or ``"test"`` (200), split as :func:`minitouch_envs.assets.object_indices` says per
        version.
    :param render_mode: ``None``, ``"rgb_array"`` (a colour frame of ``render_size`` pixels from the observation
        camera) or ``"human"`` (the PyBullet GUI).
    :param render_size: edge of the ``rgb_array`` frame (pixels).
    :param touch_window: the physics steps at the end of each action whose contact forces are averaged into the
        force reading, and whose contacts set ``info["contact"]`` and ``info["table_contact"]`` (1: the last one,
        as the reference; up to 24, the whole action, for comparison; v2: up to 100).
    :param controller: ``"target"`` (the ``-v1`` ids): each action moves the end-effector target of the last one,
        so a zero action holds the hand; ``"measured"`` (the ``-v0`` ids, kept to reproduce runs made with them):
        each action moves from the hand's measured position, and the hand drifts under zero actions. See
        :class:`~minitouch_envs.robot.Panda`. v1 only (v2's arm settles at each action).
    :param version: ``"v1"`` (the world of the ``-v0`` and ``-v1`` ids), ``"v2"`` or ``"v3"`` (the ``-v2`` and
        ``-v3`` ids).
    :param touch_sensor: v2: ``"joint"`` (the default) or ``"contact"``; v1 reads contacts only.
    :param ik_every: v2: physics steps between inverse kinematics solutions within an action (default 1, the
        reference's; 4 costs about half as much, with spurious force readings, ``results/parity``).
    :param settle_tolerance: v2: the distance of the hand to its target that ends an action (m; the reference's).
        ``results/parity`` compares both settings with the reference.
    :param obs_mode: ``"image"`` (the default) or ``"state"``: ``Dict(state=Box((n,), float32), touch=...)``, no
        camera rendered. ``state`` holds what the image shows, as numbers (names in :attr:`state_fields`): the
        hand's position and both finger openings (as ``touch`` has them), the hand's turn (rad) on tasks with
        ``yaw_control``, then the task's :meth:`~minitouch_envs.tasks.base.Task.object_state`: the object's
        position, orientation quaternion and linear and angular velocity (Playing, Pick-up), and the target's
        position (Pushing); the door's angle and angular velocity and the cabinet's position (Opening). Velocities
        stand in for the motion a stack of frames would show. The ``*State-v2`` and ``*State-v3`` ids select it.
    :param touch_clip: whether the observation's force readings are clipped to the task's bound (``info`` always
        has them clipped); ``None``: the version's choice (clipped up to v2, unclipped on v3). Unclipped, those six
        entries are bounded by :data:`UNCLIPPED_FORCE_BOUND` only.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        task: str = "pushing",
        object_set: str | None = None,
        render_mode: str | None = None,
        render_size: int = 256,
        touch_window: int = 1,
        controller: str = "target",
        version: str = "v1",
        touch_sensor: str | None = None,
        ik_every: int = IK_EVERY,
        settle_tolerance: float = SETTLE_TOLERANCE,
        obs_mode: str = "image",
        touch_clip: bool | None = None,
    ) -> None:
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode={obs_mode!r} is not known; accepted: {', '.join(map(repr, OBS_MODES))}")
        if version not in VERSIONS:
            raise ValueError(f"version={version!r} is not known; accepted: {', '.join(map(repr, VERSIONS))}")
        if touch_clip is not None and not isinstance(touch_clip, bool):
            raise ValueError(f"touch_clip={touch_clip!r} must be True, False or None (the version's choice)")
        tasks = _VERSION_TASKS[version]
        if task not in tasks:
            raise ValueError(f"task={task!r} is not known; accepted: {', '.join(tasks)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not supported; accepted: None, 'rgb_array', 'human'")
        window = SUBSTEPS if version == "v1" else SETTLE_STEPS
        if isinstance(touch_window, bool) or not isinstance(touch_window, int) or not 1 <= touch_window <= window:
            raise ValueError(f"touch_window={touch_window!r} must be an integer in [1, {window}] (physics steps)")
        check_controller(controller)  # before the simulator starts
        if version == "v1" and touch_sensor not in (None, "contact"):
            raise ValueError(f"touch_sensor={touch_sensor!r}: version 'v1' reads contact forces only ('contact')")
        touch_sensor = touch_sensor or ("contact" if version == "v1" else "joint")
        check_touch_sensor(touch_sensor)
        self.version = version
        self.obs_mode = obs_mode
        self.task_name = task
        self.touch_sensor = touch_sensor
        self.touch_window = touch_window
        if object_set is None:
            object_set = tasks[task].default_object_set
        self.task: Task = tasks[task](object_set=object_set)
        self.touch_clip = self.task.clip_observed_touch if touch_clip is None else touch_clip
        self.render_mode = render_mode
        self.render_size = int(render_size)

        gui = render_mode == "human" and _display_available()
        self.sim = Simulator(gui=gui) if version == "v1" else Simulator(gui=gui, solver_iterations=50, gravity=9.8)
        self._needs_reset = True
        self._forces = np.zeros(6)
        camera = self.task.camera
        self._view, self._projection = self.sim.camera_matrices(
            camera.target, camera.distance, camera.yaw, camera.pitch, camera.fov, camera.near, camera.far
        )
        if version == "v1":
            self.table = self.sim.create_box(
                [0.8, 0.8, 0.02], [0.5, 0.0, TABLE_Z - 0.02], rgba=TABLE_RGBA, lateral_friction=0.5
            )
        else:
            self.table = self.sim.create_box(
                TABLE_HALF_EXTENTS, TABLE_CENTRE, rgba=TABLE_RGBA_V2, lateral_friction=FRICTION
            )
        if self.task.reference_look:
            table = str(assets.data_path() / "table" / "table.urdf")  # the reference's table, as it loads it
            self.sim.use_textured_backdrop(self.table, table, REFERENCE_TABLE_BASE, self._view, self._projection)
        else:
            self.sim.use_as_backdrop(self.table, self._view, self._projection)
        if isinstance(self.task, ReferenceTask):
            if controller != "target":
                raise ValueError(
                    f"controller={controller!r}: version {version!r} has the reference's settling arm only"
                )
            self.robot: Panda = SettlingPanda(
                self.sim,
                finger_forces=self.task.finger_forces,
                hand_euler=self.task.hand_euler,
                discrete_fingers=self.task.discrete_fingers,
                yaw_control=self.task.yaw_control,
                max_turn_step=self.task.max_turn_step,
                touch_sensor=touch_sensor,
                ik_every=ik_every,
                settle_tolerance=settle_tolerance,
                positive_closes=self.task.positive_closes,
            )
        else:
            self.robot = Panda(
                self.sim,
                finger_force=self.task.finger_force,
                rest_pose=self.task.rest_pose,
                hand_roll_pitch=self.task.hand_roll_pitch,
                discrete_fingers=self.task.discrete_fingers,
                yaw_control=self.task.yaw_control,
                controller=controller,
            )
            self.robot.calibrate((self.task.hand_low + self.task.hand_high) / 2)
        self.task.build(self.sim)

        bound = self.task.force_bound if self.touch_clip else UNCLIPPED_FORCE_BOUND
        low = np.concatenate([self.task.hand_low - 0.1, np.zeros(2), np.full(6, -bound)]).astype(np.float32)
        high = np.concatenate([self.task.hand_high + 0.1, np.ones(2), np.full(6, bound)]).astype(np.float32)
        touch_space = spaces.Box(low, high, dtype=np.float32)
        if obs_mode == "image":
            vision = spaces.Box(0, 255, (1, IMAGE_SIZE, IMAGE_SIZE), np.uint8)
            self.state_fields: tuple[str, ...] = ()
        else:
            vision = self._state_space()
        self.observation_space = spaces.Dict({obs_mode: vision, "touch": touch_space})
        self.action_space = spaces.Box(-1.0, 1.0, (5 if self.task.yaw_control else 4,), np.float32)

    # ----------------------------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        # Move everything apart and drop the old contacts, so the episode does not depend on the previous one.
        self.robot.go_home()
        for body in self.task.movable_bodies:
            self.sim.park(body)
        self.sim.update_contacts()
        start = self.task.reset(self.sim, self.np_random)
        if isinstance(self.robot, SettlingPanda):
            self.robot.reset_to(start.joints, start.position, start.yaw)
        else:
            self.robot.reset(start.position, start.finger_opening, start.yaw)
        self._forces = np.zeros(6)
        outcome = self.task.evaluate(self.sim)
        self._needs_reset = False
        contacts = {"contact": False, "table_contact": False}
        return self._observation(), self._info(outcome.success, extra={**contacts, **outcome.info})

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step(): the scene has no episode yet")
        action = self._check_action(action)
        task = self.task
        self._forces, touched = self.robot.apply_action(action, task.hand_low, task.hand_high, self.touch_window)

        outcome = task.evaluate(self.sim)
        contacts = {"contact": task.object_body in touched, "table_contact": self.table in touched}
        info = self._info(outcome.success, extra={**contacts, **outcome.info})
        return self._observation(), float(outcome.reward), bool(outcome.terminated), False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            size = self.render_size
            return self.sim.render(size, size, self._view, self._projection)
        return None

    def close(self) -> None:
        self.sim.close()

    # ----------------------------------------------------------------------------------------------- helpers
    def _check_action(self, action: np.ndarray) -> np.ndarray:
        array = np.array(action, dtype=np.float64)  # a copy: the caller's array is never modified
        if array.shape != self.action_space.shape:
            raise ValueError(f"action has shape {array.shape}; this task expects shape {self.action_space.shape}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"action contains NaN or inf: {array}; actions must be finite values in [-1, 1]")
        return np.clip(array, -1.0, 1.0)

    def _force_reading(self) -> np.ndarray:
        """:return: the six finger forces of the last step, clipped to the task's bound (float32)."""
        bound = self.task.force_bound
        return np.clip(self._forces, -bound, bound).astype(np.float32)

    def _touch(self) -> np.ndarray:
        position, openings = self.robot.ee_position, self.robot.finger_openings
        forces = self._force_reading() if self.touch_clip else self._forces
        return np.concatenate([position, openings, forces]).astype(np.float32)

    def _state_space(self) -> spaces.Box:
        """:return: the ``state`` space; sets :attr:`state_fields`, the names of its elements."""
        task = self.task
        fields = [
            (name, float(task.hand_low[i] + low), float(task.hand_high[i] + high)) if i < 3 else (name, low, high)
            for i, (name, low, high) in enumerate(HAND_STATE_FIELDS)
        ]
        if task.yaw_control:
            fields.append(("hand turn (rad)", -np.pi, np.pi))
        fields += list(task.object_state_fields)
        self.state_fields = tuple(name for name, _, _ in fields)
        low = np.array([low for _, low, _ in fields], dtype=np.float32)
        high = np.array([high for _, _, high in fields], dtype=np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    def _state(self) -> np.ndarray:
        parts = [self.robot.ee_position, self.robot.finger_openings]
        if self.task.yaw_control:
            parts.append([self.robot.gripper.yaw])
        parts.append(self.task.object_state(self.sim))
        return np.concatenate(parts).astype(np.float32)

    def _observation(self) -> dict[str, np.ndarray]:
        space = self.observation_space
        touch = np.clip(self._touch(), space["touch"].low, space["touch"].high)
        if self.obs_mode == "state":
            return {"state": np.clip(self._state(), space["state"].low, space["state"].high), "touch": touch}
        image = self.sim.render(IMAGE_SIZE, IMAGE_SIZE, self._view, self._projection, gray=True)
        return {"image": image[None], "touch": touch}

    def _info(self, success: bool, extra: dict) -> dict[str, Any]:
        info = {
            "is_success": bool(success),
            "force_torque": self._force_reading(),
            "ee_position": self.robot.ee_position,
        }
        info.update(extra)
        return info
