"""
The paper's metrics: per episode (:mod:`~sb3_toc.metrics.episode`), heat maps of the object and hand positions
(:mod:`~sb3_toc.metrics.heatmaps`), the callback that logs both (:mod:`~sb3_toc.metrics.callback`), and learning
curves of run folders (:mod:`~sb3_toc.metrics.plotting`, imported on its own: it needs matplotlib to draw).
"""

from sb3_toc.metrics.callback import MetricsCallback
from sb3_toc.metrics.episode import CSV_COLUMNS, CSV_INDEX_COLUMNS, METRIC_NAMES, EpisodeMetrics, InfoKeys
from sb3_toc.metrics.heatmaps import HEATMAP_NAMES, PositionHeatmap, heatmap_image

__all__ = [
    "CSV_COLUMNS",
    "CSV_INDEX_COLUMNS",
    "HEATMAP_NAMES",
    "METRIC_NAMES",
    "EpisodeMetrics",
    "InfoKeys",
    "MetricsCallback",
    "PositionHeatmap",
    "heatmap_image",
]
