"""Control envs for the Playing puzzle of results/archive/README.md: MiniTouch Playing with a reward that knows nothing.

    sb3-toc train --env Control/PlayingSpikes-v0 --env-module results/archive/control_envs.py --method sac ...

(``--env-module`` takes the file's path; the runs in ``results/archive/playing_pilot`` were made before it did, with
``PYTHONPATH=results ... --env-module control_envs``, which ``run_playing_controls.sh`` keeps so that they resume.)

``Control/PlayingSpikes-v0`` is MiniTouch Playing whose reward is drawn independently of the state and the
action, with the statistics of ToC-Pure's stored intrinsic reward at the end of exploration (results/archive/README.md:
about 0.7% of transitions earn about 7, the others about 0.003): 7.0 with probability 0.007, else 0.003. SAC
trained on it (method ``sac``: the task reward) says whether a rare, large, *meaningless* reward alone drives the
policy to the workspace bounds, as the curiosity policies went there.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import minitouch_envs  # noqa: F401  (registers MiniTouch/Playing-v0)

SPIKE_PROBABILITY = 0.007
SPIKE_REWARD = 7.0
BASE_REWARD = 0.003


class SpikeReward(gym.Wrapper):
    """Replace the reward by an independent draw: ``SPIKE_REWARD`` with ``SPIKE_PROBABILITY``, else ``BASE_REWARD``."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        if seed is not None:
            self._rewards = np.random.default_rng(seed + 7_000_000)
        elif not hasattr(self, "_rewards"):
            self._rewards = np.random.default_rng()
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        observation, _, terminated, truncated, info = self.env.step(action)
        reward = SPIKE_REWARD if self._rewards.random() < SPIKE_PROBABILITY else BASE_REWARD
        return observation, reward, terminated, truncated, info


def _make_spikes(**kwargs: Any) -> gym.Env:
    return SpikeReward(gym.make("MiniTouch/Playing-v0", **kwargs))


if "Control/PlayingSpikes-v0" not in gym.registry:
    gym.register("Control/PlayingSpikes-v0", entry_point=_make_spikes)
