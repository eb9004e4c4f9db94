"""
sb3_toc: Touch-based Curiosity (ToC) and the curiosity baselines it is compared with (ICM, RND,
Disagreement, ToC-Pure, ToC-future) as a Stable-Baselines3 plugin.

.. code-block:: python

    from stable_baselines3 import SAC
    from sb3_toc import CuriosityWrapper, CuriosityCallback, make_curiosity

    curiosity = make_curiosity("toc", env.observation_space, env.action_space, forward_weight=0.5)
    env = CuriosityWrapper(env, curiosity, vision_key="image", touch_key="touch")
    model = SAC("MultiInputPolicy", env, buffer_size=10_000)
    model.learn(2_000, callback=CuriosityCallback(curiosity))
"""

import sys

from sb3_toc.callback import CuriosityCallback, load_reward_ledger
from sb3_toc.curiosity import METHODS, CuriosityModule, make_curiosity
from sb3_toc.metrics.callback import MetricsCallback
from sb3_toc.presets import PRESETS
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.ledger import RewardLedger
from sb3_toc.sac.algorithm import SharedEncoderSAC
from sb3_toc.sac.policies import ImageTouchExtractor, SharedEncoderSACPolicy
from sb3_toc.training.evaluation import evaluate_run
from sb3_toc.training.phases import explore_then_adapt
from sb3_toc.training.sweep import sweep
from sb3_toc.wrapper import CuriosityWrapper

__version__ = "0.1.0"

# Run folders written before the package layout name two moved modules in their pickles (the policy and
# buffer classes in model.zip, the buffer in replay_buffer.pkl): keep those names importable so that such
# runs still load, resume and evaluate.
for _old, _new in (
    ("sb3_toc.buffers", sys.modules["sb3_toc.replay.buffer"]),
    ("sb3_toc.policies", sys.modules["sb3_toc.sac.policies"]),
):
    sys.modules.setdefault(_old, _new)

__all__ = [
    "METHODS",
    "PRESETS",
    "CuriosityCallback",
    "CuriosityModule",
    "CuriosityWrapper",
    "FrameOnceDictReplayBuffer",
    "ImageTouchExtractor",
    "MetricsCallback",
    "RewardLedger",
    "SharedEncoderSAC",
    "SharedEncoderSACPolicy",
    "__version__",
    "evaluate_run",
    "explore_then_adapt",
    "load_reward_ledger",
    "make_curiosity",
    "sweep",
]
