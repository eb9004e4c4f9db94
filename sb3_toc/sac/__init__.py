"""SAC with one critic-trained image encoder shared by the actor: the algorithm, its policy and feature extractor."""

from sb3_toc.sac.algorithm import SharedEncoderSAC
from sb3_toc.sac.policies import ImageTouchExtractor, SharedEncoderSACPolicy

__all__ = ["ImageTouchExtractor", "SharedEncoderSAC", "SharedEncoderSACPolicy"]
