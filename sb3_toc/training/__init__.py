"""
The paper's two-phase training and its run folders: what a run is (:mod:`~sb3_toc.training.spec`), the two
phases (:mod:`~sb3_toc.training.phases`), the run folder's files and checkpoints
(:mod:`~sb3_toc.training.run_folder`), branches of a run's downstream phase (:mod:`~sb3_toc.training.branch`),
evaluating a run (:mod:`~sb3_toc.training.evaluation`) and recording its
videos (:mod:`~sb3_toc.training.video`, imported on its own: it needs imageio).
"""

from sb3_toc.training.branch import branch_name, branch_run, branch_spec
from sb3_toc.training.evaluation import EVALUATION_FILES, evaluate_run, find_model, load_run_spec
from sb3_toc.training.phases import (
    PhaseCheckpointCallback,
    TwoPhaseRun,
    explore_then_adapt,
    relabel_with_task_reward,
    set_adapt_hyperparameters,
)
from sb3_toc.training.run_folder import heatmap_file, is_finished
from sb3_toc.training.spec import ADAPT_SEED_OFFSET, PHASES, TRAIN_METHODS, RunSpec, check_device, run_config

__all__ = [
    "ADAPT_SEED_OFFSET",
    "EVALUATION_FILES",
    "PHASES",
    "TRAIN_METHODS",
    "PhaseCheckpointCallback",
    "RunSpec",
    "TwoPhaseRun",
    "branch_name",
    "branch_run",
    "branch_spec",
    "check_device",
    "evaluate_run",
    "explore_then_adapt",
    "find_model",
    "heatmap_file",
    "is_finished",
    "load_run_spec",
    "relabel_with_task_reward",
    "run_config",
    "set_adapt_hyperparameters",
]
