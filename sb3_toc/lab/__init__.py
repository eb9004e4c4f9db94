"""
The experiment framework above the plugin: everything that turns ``sb3_toc``'s curiosity into the paper's
experiments. The plugin (``sb3_toc`` without ``lab``) never imports it.

- what a run is (:mod:`~sb3_toc.lab.spec`), the algorithm it trains (:mod:`~sb3_toc.lab.algorithms`), its settings
  (:mod:`~sb3_toc.lab.presets`, each group's fields in :mod:`~sb3_toc.lab.schema`, checked as
  :mod:`~sb3_toc.lab.settings` declares), what they build
  (:mod:`~sb3_toc.lab.builders`) and the memory it will allocate (:mod:`~sb3_toc.lab.memory`);
- the two phases (:mod:`~sb3_toc.lab.two_phase`; the run's class :mod:`~sb3_toc.lab.phases`), the run folder's
  files and checkpoints
  (:mod:`~sb3_toc.lab.run_folder`), branches of a run's downstream phase (:mod:`~sb3_toc.lab.branch`),
  where a run came from (:mod:`~sb3_toc.lab.provenance`);
- the paper's metrics per episode (:mod:`~sb3_toc.lab.episode_metrics`), heat maps
  (:mod:`~sb3_toc.lab.heatmaps`) and the callback that logs both (:mod:`~sb3_toc.lab.metrics_callback`);
- evaluating a run (:mod:`~sb3_toc.lab.evaluation`), grids of runs (:mod:`~sb3_toc.lab.sweep`; their files
  :mod:`~sb3_toc.lab.grid_file` and what they ask Ray for :mod:`~sb3_toc.lab.resources`), reports and
  learning curves over run folders (:mod:`~sb3_toc.lab.run_reader`, :mod:`~sb3_toc.lab.report` with
  :mod:`~sb3_toc.lab.stats`, :mod:`~sb3_toc.lab.plotting`: matplotlib to draw), videos (:mod:`~sb3_toc.lab.video`,
  imported on its own: it needs imageio), and the ``sb3-toc`` command line (:mod:`~sb3_toc.lab.cli`).
"""

from sb3_toc.lab.branch import branch_name, branch_run, branch_spec
from sb3_toc.lab.episode_metrics import CSV_COLUMNS, CSV_INDEX_COLUMNS, METRIC_NAMES, EpisodeMetrics, InfoKeys
from sb3_toc.lab.evaluation import evaluate_run, find_model, load_run_spec
from sb3_toc.lab.heatmaps import HEATMAP_NAMES, PositionHeatmap, heatmap_image
from sb3_toc.lab.metrics_callback import MetricsCallback
from sb3_toc.lab.phases import (
    PhaseCheckpointCallback,
    RunStopped,
    TwoPhaseRun,
    relabel_with_task_reward,
    set_adapt_hyperparameters,
)
from sb3_toc.lab.presets import PRESETS
from sb3_toc.lab.run_folder import EVALUATION_FILES, PHASES, RunFolder, heatmap_file, is_finished, request_stop
from sb3_toc.lab.spec import ADAPT_SEED_OFFSET, TRAIN_METHODS, RunSpec, check_device, run_config
from sb3_toc.lab.sweep import sweep
from sb3_toc.lab.two_phase import explore_then_adapt

__all__ = [
    "ADAPT_SEED_OFFSET",
    "CSV_COLUMNS",
    "CSV_INDEX_COLUMNS",
    "EVALUATION_FILES",
    "HEATMAP_NAMES",
    "METRIC_NAMES",
    "PHASES",
    "PRESETS",
    "TRAIN_METHODS",
    "EpisodeMetrics",
    "InfoKeys",
    "MetricsCallback",
    "PhaseCheckpointCallback",
    "PositionHeatmap",
    "RunFolder",
    "RunSpec",
    "RunStopped",
    "TwoPhaseRun",
    "branch_name",
    "branch_run",
    "branch_spec",
    "check_device",
    "evaluate_run",
    "explore_then_adapt",
    "find_model",
    "heatmap_file",
    "heatmap_image",
    "is_finished",
    "load_run_spec",
    "relabel_with_task_reward",
    "request_stop",
    "run_config",
    "set_adapt_hyperparameters",
    "sweep",
]
