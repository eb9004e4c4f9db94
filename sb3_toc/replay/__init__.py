"""
The replay side: the frame-once buffer for image observations, buffers pickled with their filled slots only, and
the reward's one home (the ledger).
"""

from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.compact import CompactPickleMixin, CompactReplayBuffer
from sb3_toc.replay.ledger import REWARD_MODES, RewardLedger, mix_rewards, reward_coefficients
from sb3_toc.replay.slots import NumpyObs, read_transitions, stored_slots

__all__ = [
    "REWARD_MODES",
    "CompactPickleMixin",
    "CompactReplayBuffer",
    "FrameOnceDictReplayBuffer",
    "NumpyObs",
    "RewardLedger",
    "mix_rewards",
    "read_transitions",
    "reward_coefficients",
    "stored_slots",
]
