"""What the sb3_toc tests share: tiny network sizes and every (method, features) pair."""

from __future__ import annotations

from typing import Any

from sb3_toc import METHODS

#: Networks small enough for a 2-core CPU test run.
TINY: dict[str, Any] = {"features_dim": 16, "hidden_dims": (32, 32), "cnn_channels": (4, 8, 8, 8)}

#: Every (method, features) pair of :data:`sb3_toc.METHODS`; ``None`` for a method without feature types.
COMBOS = [(name, features) for name, module in METHODS.items() for features in module.feature_types or (None,)]
#: The pairs whose module has weights to train (all but RE3, whose encoder stays random).
TRAINED_COMBOS = [(name, features) for name, features in COMBOS if METHODS[name].trains]
#: The methods that need a touch signal.
TOUCH_METHODS = [name for name, module in METHODS.items() if module.requires_touch]
