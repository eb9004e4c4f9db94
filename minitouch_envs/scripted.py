"""Scripted controllers that solve each task from privileged state: proof that a task is solvable and a demo.

They read object poses from the unwrapped environment, which a learning agent never sees.
"""

from __future__ import annotations

import numpy as np

from minitouch_envs.env import MiniTouchEnv
from minitouch_envs.robot import FINGER_TRAVEL, MAX_MOVE
from minitouch_envs.tasks.v2 import EDGE_OFFSET, HANDLE_OFFSET, HANDLE_Z, door_point


def _move(env: MiniTouchEnv, target: np.ndarray, fingers: float, yaw: float = 0.0, speed: float = 1.0) -> np.ndarray:
    """:return: the action towards ``target``, ``fingers`` +1 to open and -1 to close (turned to v3's sign)."""
    delta = np.clip((np.asarray(target) - env.robot.ee_position) / MAX_MOVE, -speed, speed)
    if env.robot.positive_closes and env.robot.discrete_fingers:
        fingers = -fingers  # v3's discretised fingers: the reference's sign
    action = [*delta, fingers] + ([yaw] if env.task.yaw_control else [])
    return np.asarray(action, dtype=np.float32)


#: Close for at least this many steps, and then until the fingers stop closing, or at most :data:`MAX_CLOSE_STEPS`.
MIN_CLOSE_STEPS = 3
MAX_CLOSE_STEPS = 25


class _Grasping:
    """A controller that closes its fingers on something: it counts the closing steps and watches the fingers."""

    def __init__(self) -> None:
        self.closed_steps = 0
        self._openings: np.ndarray | None = None

    def _closed(self, env: MiniTouchEnv) -> bool:
        """
        Count one more closing step. :return: whether the grasp has closed: after :data:`MIN_CLOSE_STEPS` steps,
        once the fingers moved less than 0.5 mm in the last step (or after :data:`MAX_CLOSE_STEPS`). v1 closes the
        fingers within one action; v2's arm ends an action once the hand has settled, so a still hand closes its
        fingers by a few millimetres an action, as the reference's does.
        """
        self.closed_steps += 1
        openings, previous = env.robot.finger_openings, self._openings
        self._openings = openings
        if self.closed_steps < MIN_CLOSE_STEPS:
            return False
        still = previous is not None and float(np.max(np.abs(openings - previous))) * FINGER_TRAVEL < 0.0005
        return still or self.closed_steps >= MAX_CLOSE_STEPS


class PushingController:
    """Go behind the cube on the line from the target, then push along that line."""

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        cube = env.task.object.position
        goal = env.task.goal
        direction = (goal[:2] - cube[:2]) / max(np.linalg.norm(goal[:2] - cube[:2]), 1e-6)
        hand = env.robot.ee_position
        behind = cube[:2] - direction * 0.05
        height = env.task.hand_low[2] + 0.005
        if np.linalg.norm(hand[:2] - behind) > 0.02:
            return _move(env, [behind[0], behind[1], height], -1.0)
        ahead = cube[:2] + direction * 0.04
        return _move(env, [ahead[0], ahead[1], height], -1.0)


class PickingController(_Grasping):
    """Hover above the object, descend with open fingers, close, lift."""

    def __init__(self) -> None:
        super().__init__()
        self.phase = "hover"

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        obj = env.task.object
        position = obj.position
        low, high = env.sim.aabb(obj.body)
        centre = (low + high) / 2
        hand = env.robot.ee_position
        grasp_z = max(env.task.hand_low[2], min(centre[2], 0.02))
        if self.phase == "hover":
            if np.linalg.norm(hand[:2] - centre[:2]) < 0.01:
                self.phase = "descend"
            return _move(env, [centre[0], centre[1], 0.10], 1.0)
        if self.phase == "descend":
            if hand[2] - grasp_z < 0.01:
                self.phase = "close"
            return _move(env, [centre[0], centre[1], grasp_z], 1.0)
        if self.phase == "close":
            if self._closed(env):
                self.phase = "lift"
            return _move(env, hand, -1.0)
        return _move(env, [position[0], position[1], env.task.hand_high[2]], -1.0)


class OpeningController(_Grasping):
    """Approach the handle, grasp it, pull it along the door's arc; start over if the handle slips out."""

    def __init__(self) -> None:
        super().__init__()
        self.phase = "approach"

    @staticmethod
    def _handle(env: MiniTouchEnv, angle: float) -> np.ndarray:
        sim, cabinet = env.sim, env.task.cabinet
        base = sim.base_position(cabinet)
        hinge = base + np.array([0.0, -0.12, 0.13])
        offset = np.array([-0.055, 0.20])
        cos, sin = np.cos(angle), np.sin(angle)
        rotated = np.array([cos * offset[0] - sin * offset[1], sin * offset[0] + cos * offset[1]])
        return np.array([hinge[0] + rotated[0], hinge[1] + rotated[1], hinge[2]])

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        angle = env.task.door_angle(env.sim)
        handle = self._handle(env, angle)
        hand = env.robot.ee_position
        if self.phase == "approach":
            if np.linalg.norm(hand - (handle - [0.06, 0, 0])) < 0.01:
                self.phase = "insert"
            return _move(env, handle - [0.06, 0, 0], 1.0)
        if self.phase == "insert":
            if np.linalg.norm(hand - handle) < 0.008:
                self.phase = "close"
            return _move(env, handle, 1.0)
        if self.phase == "close":
            if self._closed(env):
                self.phase = "pull"
            return _move(env, hand, -1.0)
        if np.linalg.norm(hand - handle) > 0.02:
            self.phase, self.closed_steps = "approach", 0
            return _move(env, hand - [0.03, 0, 0], 1.0)
        return _move(env, self._handle(env, angle + 0.12), -1.0)


class ReferencePickingController(PickingController):
    """
    Pick-up on v2: the hand starts low (z 0.039) among the objects, so it first rises straight up; then hover,
    descend to the hand's floor with open fingers, close until the fingers stop, and lift at half speed (the object
    weighs 10 kg). Shapes wider than the open gripper (8 cm) along x, where the fingers close, cannot be grasped.
    """

    def __init__(self) -> None:
        super().__init__()
        self.phase = "rise"

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        hand = env.robot.ee_position
        if self.phase == "rise":
            if hand[2] > 0.09:
                self.phase = "hover"
            return _move(env, [hand[0], hand[1], 0.10], 1.0)
        if self.phase == "lift":
            position = env.task.object.position
            return _move(env, [position[0], position[1], env.task.hand_high[2]], -1.0, speed=0.5)
        return super().__call__(env)


class ReferencePushingController:
    """
    Pushing on v2: a 50 kg cube that friction holds with some 490 N and that tips over when pushed above half its
    height. The hand closes its fingers along world x, and the backs of the closed fingers are sloped, so a push along
    x with them wedges under the cube. The cube therefore goes in two legs. Along y, with the flat sides of the closed
    fingers: line up 8 cm behind the cube at the hand's lowest height (round the cube when the hand is on its far
    side) and push, until the cube is within 2 cm of the target's y. Then along x, with the flat pad of an open finger:
    come from the side with the cube between the open fingers (the palm clears it) and push. A leg lines up again when
    the cube slips off the hand. Pushes go at full speed: the arm's force grows with how far its target leads it. A
    push that has moved neither hand nor cube by :attr:`STUCK_DISTANCE` in :attr:`STUCK_STEPS` steps (the hand wedged
    on the cube's edge, or the cube held against the hand's bounds) lines up again.
    """

    #: A push is stuck when hand and cube each moved less than this (m) over the last :attr:`STUCK_STEPS` steps.
    STUCK_DISTANCE = 0.002
    STUCK_STEPS = 5

    def __init__(self) -> None:
        self.phase = "align"
        self.leg = "y"
        self._pushes: list[np.ndarray] = []

    def _stuck(self, hand: np.ndarray, cube: np.ndarray) -> bool:
        """Record one push step. :return: whether the last :attr:`STUCK_STEPS` pushes moved neither hand nor cube."""
        self._pushes = [*self._pushes[-self.STUCK_STEPS :], np.concatenate([hand, cube])]
        if len(self._pushes) <= self.STUCK_STEPS:
            return False
        moved = np.abs(self._pushes[-1] - self._pushes[0])
        return bool(np.linalg.norm(moved[:2]) < self.STUCK_DISTANCE and np.linalg.norm(moved[2:]) < self.STUCK_DISTANCE)

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        cube, goal = env.task.object.position[:2], env.task.goal[:2]
        hand = env.robot.ee_position[:2]
        height = env.task.hand_low[2]
        leg = "y" if abs(goal[1] - cube[1]) > 0.02 else "x"
        if leg != self.leg:
            self.leg, self.phase, self._pushes = leg, "align", []
        axis = 1 if leg == "y" else 0
        push = np.zeros(2)
        push[axis] = np.sign(goal[axis] - cube[axis]) or 1.0
        across = 1 - axis
        if leg == "y":
            behind = cube - push * 0.08
            if self.phase == "align":
                if np.linalg.norm(hand - behind) < 0.01:
                    self.phase = "push"
                if np.dot(hand - cube, push) > -0.05 and abs(hand[across] - cube[across]) < 0.09:  # go round
                    side = np.zeros(2)
                    side[across] = 1.0 if hand[across] >= cube[across] else -1.0
                    return _move(env, [*(cube + side * 0.09 - push * 0.06), height], -1.0)
                return _move(env, [*behind, height], -1.0)
            passed = np.dot(hand - cube, push) > -0.02  # the hand slid past the cube
            off = abs(hand[across] - cube[across]) > 0.02 or np.linalg.norm(hand - cube) > 0.1
            if self._stuck(hand, cube) or passed or off:
                self.phase, self._pushes = "align", []
            return _move(env, [*(cube + push * 0.04), height], -1.0)
        side = np.zeros(2)
        side[across] = 1.0 if hand[across] >= cube[across] else -1.0
        beside = cube + side * 0.08
        if self.phase == "align":
            if np.linalg.norm(hand - beside) < 0.01 and np.all(env.robot.finger_openings > 0.9):
                self.phase = "enter"
            return _move(env, [*beside, height + 0.01], 1.0)
        if self.phase == "enter":
            if abs(hand[across] - cube[across]) < 0.01:
                self.phase = "push"
            return _move(env, [cube[0], cube[1], height], 1.0, speed=0.5)
        off = abs(hand[across] - cube[across]) > 0.02 or abs(hand[axis] - cube[axis]) > 0.05
        if self._stuck(hand, cube) or off:
            self.phase, self._pushes = "align", []
        target = cube + push * 0.04
        target[across] = cube[across]
        return _move(env, [*target, height], 1.0)


class ReferenceOpeningController(_Grasping):
    """
    Opening on v2 (the reference's cabinet): turn the hand level, grasp the handle bar and pull it along the door's
    arc until the hand's bounds stop it (about 0.3 rad), let go, then go round the door's free edge and sweep it open
    towards the robot.
    """

    def __init__(self) -> None:
        super().__init__()
        self.phase = "approach"

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        angle = env.task.door_angle(env.sim)
        hand = env.robot.ee_position
        turn = float(np.clip(-env.robot.gripper.yaw / env.task.max_turn_step, -1.0, 1.0))
        handle = np.array([*door_point(angle, HANDLE_OFFSET), HANDLE_Z])
        low = env.task.hand_low
        if self.phase == "approach":
            if np.linalg.norm(hand - (handle - [0.06, 0, 0])) < 0.01 and abs(env.robot.gripper.yaw) < 0.05:
                self.phase = "insert"
            return _move(env, handle - [0.06, 0, 0], 1.0, turn)
        if self.phase == "insert":
            if np.linalg.norm(hand - handle) < 0.008:
                self.phase = "close"
            return _move(env, handle, 1.0, turn)
        if self.phase == "close":
            if self._closed(env):
                self.phase = "pull"
            return _move(env, hand, -1.0, turn)
        if self.phase == "pull":
            ahead = np.array([*door_point(angle + 0.12, HANDLE_OFFSET), HANDLE_Z])
            if ahead[0] < low[0] + 0.01 or np.linalg.norm(hand - handle) > 0.03:
                self.phase = "release"
            return _move(env, ahead, -1.0, turn, speed=0.3)
        edge = door_point(angle, EDGE_OFFSET)
        if self.phase == "release":
            if hand[0] < low[0] + 0.015 and np.all(env.robot.finger_openings > 0.9):
                # The handle slipped before the door opened: grasp it again.
                self.phase, self.closed_steps = ("round", 0) if angle > 0.15 else ("approach", 0)
            return _move(env, [low[0], hand[1], HANDLE_Z], 1.0, turn)
        if angle < 0.1:  # the door swung back before the sweep: start over
            self.phase, self.closed_steps = "approach", 0
            return _move(env, [low[0], hand[1], HANDLE_Z], 1.0, turn)
        # The hand is 20 cm wide across its fingers: it passes the free edge 12 cm beyond it, fingers closed.
        if self.phase == "round":
            beyond = np.array([low[0], edge[1] + 0.12, HANDLE_Z])
            if np.linalg.norm(hand[:2] - beyond[:2]) < 0.015:
                self.phase = "enter"
            return _move(env, beyond, -1.0, turn)
        if self.phase == "enter":
            inside = np.array([edge[0] + 0.05, edge[1] + 0.12, HANDLE_Z])
            if np.linalg.norm(hand[:2] - inside[:2]) < 0.015:
                self.phase = "sweep"
            return _move(env, inside, -1.0, turn, speed=0.5)
        return _move(env, [low[0] + 0.02, low[1] + 0.05, HANDLE_Z], -1.0, turn, speed=0.5)


class PlayingController:
    """Hover above the cube with closed fingers, then press down on it (Playing has no success to reach)."""

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        cube = env.task.object.position
        hand = env.robot.ee_position
        if np.linalg.norm(hand[:2] - cube[:2]) > 0.01:
            return _move(env, [cube[0], cube[1], env.task.hand_high[2]], -1.0)
        return _move(env, [cube[0], cube[1], env.task.hand_low[2]], -1.0)


#: The scripted controllers of the v2 tasks that differ from v1's.
V2_CONTROLLERS = {
    "pushing": ReferencePushingController,
    "opening": ReferenceOpeningController,
    "picking": ReferencePickingController,
}
CONTROLLERS = {
    "playing": PlayingController,
    "pushing": PushingController,
    "opening": OpeningController,
    "picking": PickingController,
}


def controller_for(env: MiniTouchEnv) -> object:
    """:return: a new scripted controller for the task and version of ``env`` (the unwrapped environment)."""
    controllers = {**CONTROLLERS, **V2_CONTROLLERS} if env.version != "v1" else CONTROLLERS
    return controllers[env.task_name]()


def run_episode(env_id: str, seed: int, **kwargs: object) -> dict:
    """
    Run one episode of a task's scripted controller.

    :param env_id: a MiniTouch id.
    :param seed: the reset seed.
    :param kwargs: passed to ``gymnasium.make``.
    :return: ``success`` (bool), ``steps`` and the last ``info``.
    """
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    try:
        _, info = env.reset(seed=seed)
        inner: MiniTouchEnv = env.unwrapped
        controller = controller_for(inner)
        steps = 0
        while True:
            _, _, terminated, truncated, info = env.step(controller(inner))
            steps += 1
            if terminated or truncated:
                return {"success": bool(info["is_success"]), "steps": steps, "info": info}
    finally:
        env.close()
