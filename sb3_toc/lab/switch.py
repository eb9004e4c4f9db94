"""
What changes at the switch from exploration to the downstream phase, on a reloaded model: the stored
transitions get their task reward back (:func:`relabel_with_task_reward`) and the entropy coefficient and learning
rate the preset's ``adapt`` values (:func:`set_adapt_hyperparameters`, which sets SAC's private fields). Also the
check that a reloaded replay buffer holds finite numbers (:func:`non_finite_arrays`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_toc.lab.run_folder import RunFolderError, load_file
from sb3_toc.replay.ledger import RewardLedger


def non_finite_arrays(buffer: ReplayBuffer) -> list[str]:
    """:return: the names of a replay buffer's float arrays that hold NaN or inf in its filled slots"""
    filled = buffer.buffer_size if buffer.full else buffer.pos
    bad = []
    for name in ("observations", "next_observations", "actions", "rewards"):
        arrays = getattr(buffer, name, None)
        items = arrays.items() if isinstance(arrays, dict) else [("", arrays)]
        for key, array in items:
            if isinstance(array, np.ndarray) and np.issubdtype(array.dtype, np.floating):
                if not np.isfinite(array[:filled]).all():
                    bad.append(f"{name}[{key!r}]" if key else name)
    return bad


def relabel_with_task_reward(model: OffPolicyAlgorithm, curiosity_file: Path) -> None:
    """
    Give every stored transition its extrinsic (task) reward, from the reward ledger saved with the
    curiosity state (nothing to do after a ``"sac"`` exploration, whose rewards are the task's).

    :param model: the reloaded model with its reloaded replay buffer
    :param curiosity_file: the curiosity state saved at the switch
    """
    if not curiosity_file.exists():
        return
    ledger = load_file(
        curiosity_file,
        lambda path: RewardLedger.from_file(str(path)),
        "the switch files are damaged: start the run again",
    )
    if ledger is None:
        stored = model.replay_buffer.size() * model.replay_buffer.n_envs  # type: ignore[union-attr]
        if stored:
            raise RunFolderError(
                f"{curiosity_file} holds no reward ledger, but the replay buffer holds {stored} transitions whose "
                f"task rewards it should give: the switch files are inconsistent; start the run again"
            )
        return
    ledger.relabel(model.replay_buffer)  # type: ignore[arg-type]  # the one switch, as the callback's set_reward_mode


def set_adapt_hyperparameters(model: BaseAlgorithm, ent_coef: float | str, learning_rate: float) -> None:
    """
    Set the downstream phase's entropy coefficient (SAC's) and learning rate.

    :param model: the model (any SB3 algorithm; a fixed ``ent_coef`` only for SAC)
    :param ent_coef: a fixed coefficient (float), or ``"auto"`` to keep tuning it from its current value
    :param learning_rate: the new (constant) learning rate of the actor, critics and entropy coefficient
    :raises ValueError: for a non-positive value or another string than ``"auto"``, or a fixed coefficient for another
        algorithm than SAC
    """
    if ent_coef != "auto" and (isinstance(ent_coef, str) or not float(ent_coef) > 0):
        raise ValueError(f"adapt ent_coef must be a positive number or 'auto', got {ent_coef!r}")
    if ent_coef != "auto" and not isinstance(model, SAC):
        raise ValueError(f"adapt ent_coef={ent_coef!r} is SAC's entropy coefficient; {type(model).__name__} has none")
    if not float(learning_rate) > 0:
        raise ValueError(f"adapt learning_rate must be positive, got {learning_rate!r}")
    if ent_coef != "auto":
        model.ent_coef = float(ent_coef)
        model.ent_coef_optimizer = None
        model.log_ent_coef = None
        model.ent_coef_tensor = th.tensor(float(ent_coef), device=model.device)
    model.learning_rate = float(learning_rate)
    model._setup_lr_schedule()
