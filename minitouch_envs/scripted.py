"""Scripted controllers that solve each task from privileged state: proof that a task is solvable and a demo.

They read object poses from the unwrapped environment, which a learning agent never sees.
"""

from __future__ import annotations

import numpy as np

from minitouch_envs.env import MiniTouchEnv
from minitouch_envs.robot import MAX_MOVE


def _move(env: MiniTouchEnv, target: np.ndarray, fingers: float, yaw: float = 0.0) -> np.ndarray:
    delta = np.clip((np.asarray(target) - env.robot.ee_position) / MAX_MOVE, -1.0, 1.0)
    action = [*delta, fingers] + ([yaw] if env.task.yaw_control else [])
    return np.asarray(action, dtype=np.float32)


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


class PickingController:
    """Hover above the object, descend with open fingers, close, lift."""

    def __init__(self) -> None:
        self.phase = "hover"
        self.closed_steps = 0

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
            self.closed_steps += 1
            if self.closed_steps >= 3:
                self.phase = "lift"
            return _move(env, hand, -1.0)
        return _move(env, [position[0], position[1], env.task.hand_high[2]], -1.0)


class OpeningController:
    """Approach the handle, grasp it, pull it along the door's arc; start over if the handle slips out."""

    def __init__(self) -> None:
        self.phase = "approach"
        self.closed_steps = 0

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
            self.closed_steps += 1
            if self.closed_steps >= 3:
                self.phase = "pull"
            return _move(env, hand, -1.0)
        if np.linalg.norm(hand - handle) > 0.02:
            self.phase, self.closed_steps = "approach", 0
            return _move(env, hand - [0.03, 0, 0], 1.0)
        return _move(env, self._handle(env, angle + 0.12), -1.0)


class PlayingController:
    """Hover above the cube with closed fingers, then press down on it (Playing has no success to reach)."""

    def __call__(self, env: MiniTouchEnv) -> np.ndarray:
        cube = env.task.object.position
        hand = env.robot.ee_position
        if np.linalg.norm(hand[:2] - cube[:2]) > 0.01:
            return _move(env, [cube[0], cube[1], env.task.hand_high[2]], -1.0)
        return _move(env, [cube[0], cube[1], env.task.hand_low[2]], -1.0)


CONTROLLERS = {
    "playing": PlayingController,
    "pushing": PushingController,
    "opening": OpeningController,
    "picking": PickingController,
}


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
        controller = CONTROLLERS[inner.task.__class__.__name__.lower()]()
        steps = 0
        while True:
            _, _, terminated, truncated, info = env.step(controller(inner))
            steps += 1
            if terminated or truncated:
                return {"success": bool(info["is_success"]), "steps": steps, "info": info}
    finally:
        env.close()
