"""The replay side: the frame-once buffer for image observations and the reward ledger of its transitions."""

from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.ledger import NumpyObs, RewardLedger, read_transitions, stored_slots

__all__ = ["FrameOnceDictReplayBuffer", "NumpyObs", "RewardLedger", "read_transitions", "stored_slots"]
