"""Intrinsic reward modules: ToC and its variants, ICM, RND, Disagreement, RE3 and E3B."""

from sb3_toc.curiosity.base import CuriosityModule
from sb3_toc.curiosity.disagreement import Disagreement
from sb3_toc.curiosity.e3b import E3B
from sb3_toc.curiosity.factory import METHODS, make_curiosity
from sb3_toc.curiosity.features import FEATURE_TYPES
from sb3_toc.curiosity.icm import ICM
from sb3_toc.curiosity.re3 import RE3
from sb3_toc.curiosity.rnd import RND
from sb3_toc.curiosity.toc import ToC, ToCFuture, ToCPure

__all__ = [
    "E3B",
    "FEATURE_TYPES",
    "ICM",
    "METHODS",
    "RE3",
    "RND",
    "CuriosityModule",
    "Disagreement",
    "ToC",
    "ToCFuture",
    "ToCPure",
    "make_curiosity",
]
