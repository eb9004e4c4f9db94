"""What the sb3_toc tests share: tiny network sizes and every (method, features) pair."""

from __future__ import annotations

from typing import Any

#: Networks small enough for a 2-core CPU test run.
TINY: dict[str, Any] = {"features_dim": 16, "hidden_dims": (32, 32), "cnn_channels": (4, 8, 8, 8)}

#: Every (method, features) pair; ``None`` is the method's default.
COMBOS = [
    ("toc", "learned"),
    ("toc", "random"),
    ("toc", "idf"),
    ("toc-pure", "learned"),
    ("toc-pure", "random"),
    ("toc-pure", "idf"),
    ("toc-future", "idf"),
    ("toc-future", "random"),
    ("icm", "idf"),
    ("icm", "random"),
    ("rnd", None),
    ("disagreement", "random"),
    ("disagreement", "idf"),
]
