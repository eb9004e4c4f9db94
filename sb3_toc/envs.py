"""
Small synthetic environments to check curiosity on, in the spirit of SB3's ``common.envs``: they
run in microseconds, and the touch signal of :class:`TouchImageEnv` is a known function of its image.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def touch_force(position: np.ndarray) -> np.ndarray:
    """The 'force/torque' a :class:`TouchImageEnv` reports: a fixed function of the square's position."""
    x, y = position
    return np.array([np.sin(3 * x), np.cos(3 * y), x * y, x - y, x**2, y**2], dtype=np.float32)


class TouchImageEnv(gym.Env):
    """
    A bright square moves on a dark ``(1, size, size)`` image. The 11-d touch vector is laid out as
    MiniTouch's: position (3), finger openings (2), force/torque (6), where the force/torque is
    :func:`touch_force` of the square's position, i.e. a known function of the image.
    The reward is the square's x position; episodes are truncated after ``max_steps``.

    :param size: image height and width (at least 44 for the paper's encoder)
    :param max_steps: episode length
    :param square: side of the square in pixels
    :param nan_reward_at: the env step (counted over the env's life, from 1) whose reward is NaN (``None``: never),
        to test that training stops on it
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, size: int = 44, max_steps: int = 10, square: int = 8, nan_reward_at: int | None = None) -> None:
        self.size, self.max_steps, self.square = size, max_steps, square
        self.nan_reward_at = nan_reward_at
        self._life_steps = 0
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (1, size, size), np.uint8),
                "touch": spaces.Box(-np.inf, np.inf, (11,), np.float32),
            }
        )
        self.action_space = spaces.Box(-1, 1, (4,), np.float32)
        self._position = np.zeros(2)
        self._fingers = np.zeros(2)
        self._steps = 0

    def render_observation(self, position: np.ndarray, fingers: np.ndarray) -> dict[str, np.ndarray]:
        """
        :param position: the square's position in [0, 1]^2 (row, column)
        :param fingers: the two finger openings in [0, 1]
        :return: the observation an env in that state shows
        """
        image = np.zeros((1, self.size, self.size), dtype=np.uint8)
        row, col = (position * (self.size - self.square)).astype(int)
        image[0, row : row + self.square, col : col + self.square] = 255
        touch = np.concatenate([position, [0.0], fingers, touch_force(position)]).astype(np.float32)
        return {"image": image, "touch": touch}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Start an episode at a random position (from ``np_random``)."""
        super().reset(seed=seed)
        self._position = self.np_random.uniform(0.1, 0.9, size=2)
        self._fingers = np.full(2, 0.5)
        self._steps = 0
        return self.render_observation(self._position, self._fingers), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        """Move by the clipped action."""
        action = np.clip(action, -1, 1)
        self._position = np.clip(self._position + 0.15 * action[:2], 0.0, 1.0)
        self._fingers = np.full(2, (action[3] + 1) / 2)
        self._steps += 1
        self._life_steps += 1
        observation = self.render_observation(self._position, self._fingers)
        reward = math.nan if self._life_steps == self.nan_reward_at else float(self._position[0])
        return observation, reward, False, self._steps >= self.max_steps, {"is_success": False}


class PointEnv(gym.Env):
    """
    A point on a plane: observation (x, y, vx, vy), 2-d action; reward -||(x, y)||; terminates when
    the point is further than 3 from the origin, truncates after ``max_steps``.

    :param max_steps: episode length
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, max_steps: int = 10) -> None:
        self.max_steps = max_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.action_space = spaces.Box(-1, 1, (2,), np.float32)
        self._state = np.zeros(4)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Start an episode at a random position (from ``np_random``)."""
        super().reset(seed=seed)
        self._state = np.concatenate([self.np_random.uniform(-1, 1, size=2), np.zeros(2)])
        self._steps = 0
        return self._state.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        """Move by the clipped action."""
        velocity = 0.5 * self._state[2:] + 0.2 * np.clip(action, -1, 1)
        self._state = np.concatenate([self._state[:2] + velocity, velocity])
        self._steps += 1
        distance = float(np.linalg.norm(self._state[:2]))
        terminated = distance > 3.0
        return self._state.astype(np.float32), -distance, terminated, self._steps >= self.max_steps, {}


#: The ids :mod:`sb3_toc.envs` registers with Gymnasium when imported (``--env-module sb3_toc.envs``).
ENV_IDS = ("sb3_toc/TouchImage-v0", "sb3_toc/Point-v0")
for _env_id, _entry_point in zip(ENV_IDS, (TouchImageEnv, PointEnv)):
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=_entry_point)
