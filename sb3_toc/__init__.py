"""
sb3_toc: Touch-based Curiosity (ToC) and the curiosity baselines it is compared with (ICM, RND,
Disagreement, ToC-Pure, ToC-future), and RE3 and E3B, as a Stable-Baselines3 plugin.

.. code-block:: python

    from stable_baselines3 import SAC
    from sb3_toc import CuriosityWrapper, CuriosityCallback, make_curiosity

    curiosity = make_curiosity("toc", env.observation_space, env.action_space, forward_weight=0.5)
    env = CuriosityWrapper(env, curiosity, vision_key="image", touch_key="touch")
    model = SAC("MultiInputPolicy", env, buffer_size=10_000)
    model.learn(2_000, callback=CuriosityCallback(curiosity))
"""

import sys
import warnings
from typing import Any

from sb3_toc.callback import CuriosityCallback, load_reward_ledger
from sb3_toc.curiosity import METHODS, CuriosityModule, make_curiosity
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.compact import CompactReplayBuffer
from sb3_toc.replay.ledger import RewardLedger
from sb3_toc.sac.algorithm import SharedEncoderSAC
from sb3_toc.sac.policies import ImageTouchExtractor, SharedEncoderSACPolicy
from sb3_toc.version import __version__
from sb3_toc.wrapper import CuriosityWrapper

# Run folders written before the package layout name two moved modules in their pickles (the policy and
# buffer classes in model.zip, the buffer in replay_buffer.pkl): keep those names importable so that such
# runs still load, resume and evaluate.
for _old, _new in (
    ("sb3_toc.buffers", sys.modules["sb3_toc.replay.buffer"]),
    ("sb3_toc.policies", sys.modules["sb3_toc.sac.policies"]),
):
    sys.modules.setdefault(_old, _new)

#: Names this package exported before the experiment framework moved to :mod:`sb3_toc.lab` (0.2.0): still
#: importable from here, with a DeprecationWarning, and imported only when asked for.
MOVED_TO_LAB = ("MetricsCallback", "PRESETS", "evaluate_run", "explore_then_adapt", "sweep")


def __getattr__(name: str) -> Any:
    if name in MOVED_TO_LAB:
        warnings.warn(
            f"sb3_toc.{name} moved to sb3_toc.lab.{name} in sb3_toc 0.2.0; import it from sb3_toc.lab",
            DeprecationWarning,
            stacklevel=2,
        )
        import sb3_toc.lab

        return getattr(sb3_toc.lab, name)
    raise AttributeError(f"module 'sb3_toc' has no attribute {name!r}")


__all__ = [
    "METHODS",
    "CompactReplayBuffer",
    "CuriosityCallback",
    "CuriosityModule",
    "CuriosityWrapper",
    "FrameOnceDictReplayBuffer",
    "ImageTouchExtractor",
    "RewardLedger",
    "SharedEncoderSAC",
    "SharedEncoderSACPolicy",
    "__version__",
    "load_reward_ledger",
    "make_curiosity",
]
