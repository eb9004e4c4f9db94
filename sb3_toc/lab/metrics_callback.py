"""MetricsCallback: the per-episode metrics and heat maps of every env, to TensorBoard, a CSV file and an npz file."""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

from sb3_toc.callback import TRAINED_REWARD_KEY
from sb3_toc.lab.episode_metrics import CSV_COLUMNS, METRIC_NAMES, EpisodeMetrics, InfoKeys
from sb3_toc.lab.heatmaps import HEATMAP_NAMES, PositionHeatmap, heatmap_image
from sb3_toc.wrapper import INTRINSIC_COEF_KEY

_IMAGE_EXCLUDE = ("stdout", "log", "json", "csv")


class MetricsCallback(BaseCallback):
    """
    Log the paper's per-episode metrics (:data:`METRIC_NAMES`, defined in the module docstring)
    of every env of the VecEnv, and heat maps of the object and hand x-y positions.

    .. code-block:: python

        model.learn(100_000, callback=MetricsCallback("explore", csv_path="runs/toc_0/metrics.csv"))

    - TensorBoard: ``<prefix>/<metric>`` (mean over the last ``log_window`` finished episodes that
      have the metric; ``steps_to_success`` over the successful ones), ``<prefix>/episodes``, and
      the images ``<prefix>/heatmap_<object|hand>_<early|late>`` (early ones when the early window
      fills and at the end of training, late ones at the end of training; a heat map with no
      position is not logged). The callback dumps the logger at the end of training.
    - CSV (``csv_path``): one row per finished episode with the columns :data:`CSV_COLUMNS`
      (``phase`` is the prefix, ``timestep`` the model's ``num_timesteps``, ``episode`` a 0-based
      count of the episodes finished in this phase, ``env`` the VecEnv index), missing metrics as
      ``nan``. An existing file is appended to (a resumed run continues it, episode numbers too);
      the header is written once; a last row cut short (no newline: a kill while writing) is
      dropped with a warning.
    - Heat maps: histograms over the first ``heatmap_steps`` env steps the callback sees (counting
      each env's step) and over the last ``heatmap_steps`` before the end of training; positions
      outside ``heatmap_range`` are clipped into the border bins. At the end of training the
      counts (``object_early``, ..., see :data:`HEATMAP_NAMES`), ``x_edges``, ``y_edges``,
      ``early_steps`` and ``late_steps`` are saved with ``np.savez`` to ``heatmap_path``, with the
      windows' state (``<object|hand>_state_<name>``): a callback given an existing
      ``heatmap_path`` continues its windows, so a resumed run keeps the early window of its start.

    :param prefix: the phase: TensorBoard group and CSV ``phase`` column (e.g. ``"explore"``, ``"adapt"``)
    :param csv_path: CSV file to append one row per episode to (``None``: no CSV)
    :param log_window: number of recent episodes the TensorBoard values average over
    :param info_keys: the info keys to read (default: MiniTouch's)
    :param heatmap_steps: env steps in each heat-map window (``None``: no heat maps)
    :param heatmap_bins: bins along x and along y
    :param heatmap_range: ``((x_low, x_high), (y_low, y_high))`` in metres
    :param heatmap_scale: image pixels per bin side
    :param heatmap_path: ``.npz`` file for the raw histograms (``None``: not saved)
    :param verbose: verbosity level
    """

    def __init__(
        self,
        prefix: str = "explore",
        csv_path: str | Path | None = None,
        log_window: int = 100,
        info_keys: InfoKeys | None = None,
        heatmap_steps: int | None = 10_000,
        heatmap_bins: int = 32,
        heatmap_range: Sequence[Sequence[float]] = ((0.0, 1.0), (-0.5, 0.5)),
        heatmap_scale: int = 4,
        heatmap_path: str | Path | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if not isinstance(prefix, str) or not prefix.strip():
            raise ValueError(f"prefix must be a non-empty string such as 'explore' or 'adapt', got {prefix!r}")
        positive = {"log_window": log_window, "heatmap_bins": heatmap_bins, "heatmap_scale": heatmap_scale}
        for name, value in positive.items():
            if value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value}")
        if heatmap_steps is not None and heatmap_steps < 1:
            raise ValueError(f"heatmap_steps must be a positive integer or None (no heat maps), got {heatmap_steps}")
        ranges = [tuple(float(bound) for bound in pair) for pair in heatmap_range]
        if len(ranges) != 2 or any(
            len(pair) != 2 or not np.isfinite(pair).all() or pair[0] >= pair[1] for pair in ranges
        ):
            raise ValueError(
                f"heatmap_range must be ((x_low, x_high), (y_low, y_high)) and finite low < high, got {heatmap_range!r}"
            )
        if heatmap_path is not None and heatmap_steps is None:
            raise ValueError("heatmap_path needs heat maps: give heatmap_steps a positive value, or heatmap_path=None")
        if heatmap_path is not None and Path(heatmap_path).suffix != ".npz":
            raise ValueError(f"heatmap_path must end with .npz (np.savez's format), got {str(heatmap_path)!r}")
        self.prefix = prefix
        self.csv_path = None if csv_path is None else Path(csv_path)
        self.info_keys = InfoKeys() if info_keys is None else info_keys
        self.heatmap_scale = heatmap_scale
        self.heatmap_path = None if heatmap_path is None else Path(heatmap_path)
        #: The heat maps of the object and hand positions (``None`` without heat maps).
        self.heatmaps: dict[str, PositionHeatmap] | None = None
        if heatmap_steps is not None:
            self.heatmaps = {
                name: PositionHeatmap(heatmap_steps, heatmap_bins, ranges[0], ranges[1]) for name in ("object", "hand")
            }
        #: The metrics of the last ``log_window`` finished episodes.
        self.recent: deque[dict[str, float]] = deque(maxlen=log_window)
        self.n_episodes = 0
        self._episodes: list[EpisodeMetrics] = []
        self._files_ready = False
        self._early_logged = False
        self._last_timestep: int | None = None

    def _init_callback(self) -> None:
        n_envs = self.training_env.num_envs
        if len(self._episodes) != n_envs:
            self._episodes = [EpisodeMetrics(self.info_keys) for _ in range(n_envs)]
        if self._files_ready:
            return
        if self.csv_path is not None:
            self._prepare_csv(self.csv_path)
        if self.heatmaps is not None and self.heatmap_path is not None and self.heatmap_path.exists():
            self._restore_heatmaps(self.heatmap_path)
        self._files_ready = True

    def _prepare_csv(self, path: Path) -> None:
        """
        Write the header of a new file, or check the one of an existing file and continue its episode
        count. A last line without its newline (a row cut short by a kill) is dropped, with a warning.
        """
        text = path.read_bytes() if path.exists() else b""
        if text and not text.endswith(b"\n"):
            cut = text.rfind(b"\n") + 1
            warnings.warn(f"{path}: dropping an incomplete last row {text[cut:][:80]!r}", stacklevel=2)
            with path.open("r+b") as file:
                file.truncate(cut)
            text = text[:cut]
        if not text:
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("w", newline="") as file:
                csv.writer(file).writerow(CSV_COLUMNS)
            return
        header, *rows = csv.reader(io.StringIO(text.decode(), newline=""))
        if tuple(header) != CSV_COLUMNS:
            raise ValueError(
                f"{path} has the columns {header}, not the metrics columns {list(CSV_COLUMNS)}: give another csv_path"
            )
        bad = next(
            (line for line, row in enumerate(rows, 2) if len(row) != len(CSV_COLUMNS) or not row[2].isdigit()),
            None,
        )
        if bad is not None:
            raise ValueError(
                f"{path} line {bad} is not a row of the {len(CSV_COLUMNS)} metrics columns with an episode number: "
                f"repair or remove it"
            )
        episodes = [int(row[2]) for row in rows if row[0] == self.prefix]
        self.n_episodes = max(self.n_episodes, max(episodes, default=-1) + 1)

    def _restore_heatmaps(self, path: Path) -> None:
        """Continue the heat-map windows saved in ``path`` by an earlier callback."""
        assert self.heatmaps is not None
        with np.load(path) as saved:
            for name, heatmap in self.heatmaps.items():
                edges_match = all(
                    key in saved and np.array_equal(saved[key], getattr(heatmap, key)) for key in ("x_edges", "y_edges")
                )
                if not edges_match:
                    raise ValueError(
                        f"{path} holds heat maps of another heatmap_range or heatmap_bins than this callback's "
                        f"(x edges {heatmap.x_edges[[0, -1]]}, y edges {heatmap.y_edges[[0, -1]]}, "
                        f"{heatmap.bins} bins): give another heatmap_path"
                    )
                prefix = f"{name}_state_"
                heatmap.load_state_dict(
                    {key[len(prefix) :]: saved[key] for key in saved.files if key.startswith(prefix)}
                )
        self._early_logged = self.heatmaps["hand"].early_full

    def _on_training_start(self) -> None:
        # learn() resets the envs when it restarts the timestep count (or on a new model): drop partial episodes.
        if self.model.num_timesteps != self._last_timestep:
            for episode in self._episodes:
                episode.reset()

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals["infos"]
        dones: np.ndarray = self.locals["dones"]
        # The rewards about to be stored, which a CuriosityCallback labels in place and marks in the infos. Under a
        # CuriosityWrapper without that mark, this callback ran first and would read rewards not yet labelled.
        rewards = self.locals.get("rewards")
        if infos and INTRINSIC_COEF_KEY in infos[0] and TRAINED_REWARD_KEY not in infos[0]:
            raise ValueError(
                "MetricsCallback runs before the CuriosityCallback that labels the rewards (or without one): put "
                "the CuriosityCallback first in the callback list, e.g. CallbackList([curiosity_callback, metrics])"
            )
        rows = []
        for index, (info, done) in enumerate(zip(infos, dones)):
            episode = self._episodes[index]
            episode.add(info, None if rewards is None else float(rewards[index]))
            if self.heatmaps is not None:
                self.heatmaps["object"].add(info.get(self.info_keys.object_position))
                self.heatmaps["hand"].add(info.get(self.info_keys.hand_position))
            if done:
                metrics = episode.summary()
                episode.reset()
                self.recent.append(metrics)
                rows.append([self.prefix, self.num_timesteps, self.n_episodes, index])
                rows[-1].extend(metrics.get(name, math.nan) for name in METRIC_NAMES)
                self.n_episodes += 1
        if rows:
            self._log_recent()
            if self.csv_path is not None:
                with self.csv_path.open("a", newline="") as file:
                    csv.writer(file).writerows(rows)
        if self.heatmaps is not None and not self._early_logged and self.heatmaps["hand"].early_full:
            self._log_heatmaps(("early",))
            self._early_logged = True
        self._last_timestep = self.num_timesteps
        return True

    def _log_recent(self) -> None:
        """Record the mean of each metric over the recent episodes that have it."""
        self.logger.record(f"{self.prefix}/episodes", self.n_episodes)
        for name in METRIC_NAMES:
            values = [metrics[name] for metrics in self.recent if not math.isnan(metrics.get(name, math.nan))]
            if values:
                self.logger.record(f"{self.prefix}/{name}", float(np.mean(values)))

    def heatmap_counts(self) -> dict[str, np.ndarray]:
        """
        :return: the histograms named in :data:`HEATMAP_NAMES`, each of shape ``(x bins, y bins)``
        :raises ValueError: if the callback was made with ``heatmap_steps=None``
        """
        if self.heatmaps is None:
            raise ValueError("this MetricsCallback has no heat maps (heatmap_steps=None)")
        counts = {}
        for position, heatmap in self.heatmaps.items():
            counts[f"{position}_early"] = heatmap.early.copy()
            counts[f"{position}_late"] = heatmap.late()
        return {name: counts[name] for name in HEATMAP_NAMES}

    def _log_heatmaps(self, windows: tuple[str, ...]) -> None:
        for name, counts in self.heatmap_counts().items():
            if name.endswith(windows) and counts.sum() > 0:
                image = Image(heatmap_image(counts, self.heatmap_scale), "HWC")
                self.logger.record(f"{self.prefix}/heatmap_{name}", image, exclude=_IMAGE_EXCLUDE)

    def save_heatmaps(self, path: str | Path) -> None:
        """
        Write the heat maps (counts, edges, window sizes) and the windows' state to an ``.npz`` file that
        a callback given it as ``heatmap_path`` continues from (done at the end of training; a checkpoint
        calls it too).

        :param path: the file
        :raises ValueError: if the callback was made with ``heatmap_steps=None``
        """
        if self.heatmaps is None:
            raise ValueError("this MetricsCallback has no heat maps (heatmap_steps=None)")
        hand = self.heatmaps["hand"]
        states = {
            f"{name}_state_{key}": value
            for name, heatmap in self.heatmaps.items()
            for key, value in heatmap.state_dict().items()
        }
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as file:
            np.savez(
                file,
                x_edges=hand.x_edges,
                y_edges=hand.y_edges,
                early_steps=hand.early_steps,
                late_steps=hand.late_steps,
                **self.heatmap_counts(),
                **states,
            )

    def _on_training_end(self) -> None:
        if self.heatmaps is not None:
            self._log_heatmaps(("early", "late"))
            if self.heatmap_path is not None:
                self.save_heatmaps(self.heatmap_path)
        self.logger.dump(self.num_timesteps)
