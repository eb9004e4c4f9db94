"""
The paper's evaluation metrics, computed per episode from the envs' ``info`` dicts, and
:class:`MetricsCallback`, which logs them to TensorBoard and a CSV file and draws heat maps of
the object and hand positions.

Per episode (:meth:`EpisodeMetrics.summary`; names in :data:`METRIC_NAMES`):

- ``success``: 1.0 if ``info["is_success"]`` was true at any step of the episode, else 0.0 (also
  0.0 for an env that never reports ``is_success``);
- ``episode_steps``: the episode length (for tasks that end on success, the paper's "episode steps");
- ``steps_to_success``: 1-based step of the first success, NaN if the episode never succeeded;
- ``touch_interaction``: the variance over the episode's steps of each force/torque component
  (``info["force_torque"]``, newtons), summed over the components (the trace of the covariance);
- ``object_movement``: the variance over the episode's steps of the door angle
  (``info["door_angle"]``, radians) when the env reports one, else of each component of the
  object position (``info["object_position"]``, metres) summed over x, y, z;
- ``object_displacement_mm``: the Euclidean (3-D) distance in millimetres between the object
  position at the episode's last step and at its first step;
- ``touch_contacts``: the number of contact onsets: steps where ``info["contact"]`` is true and
  was false at the previous step (or it is the first step);
- ``object_touch_interaction``: ``touch_interaction`` of the force/torque with the steps that do not
  touch the object (``info["contact"]`` false) set to 0: the part of the touch signal the object
  makes, so that touching the table cannot raise it (a step touching both counts whole);
- ``table_contacts``: the number of onsets of ``info["table_contact"]``, counted as ``touch_contacts``;
- ``task_return``: the sum of the env's own rewards (``info["extrinsic_reward"]`` under
  :class:`~sb3_toc.CuriosityWrapper`, else the reward), and ``trained_return``: the sum of the rewards
  stored for training (during exploration the intrinsic rewards as labelled when the transitions were
  stored; later refreshes are not counted);
- ``reward_object_contact``, ``reward_table_contact``, ``reward_free_motion``: the mean stored reward
  of the episode's steps touching the object (``info["contact"]``), touching the table
  (``info["table_contact"]``), and touching neither: what curiosity pays for (NaN where no step
  was of that kind).

Variances are population variances (``ddof=0``) over the steps that report the signal; a
one-step episode has variance 0. A metric whose info key no step of the episode reported is left
out of the summary (NaN in the CSV), so any Gymnasium env gets at least ``success`` and
``episode_steps``. The callback sees the info of each ``env.step`` only, not the one of
``reset``: the "first step" is the state after the episode's first action.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

from sb3_toc.wrapper import EXTRINSIC_REWARD_KEY

#: Every per-episode metric, in CSV column order.
METRIC_NAMES: tuple[str, ...] = (
    "success",
    "episode_steps",
    "steps_to_success",
    "touch_interaction",
    "object_movement",
    "object_displacement_mm",
    "touch_contacts",
    "object_touch_interaction",
    "table_contacts",
    "task_return",
    "trained_return",
    "reward_object_contact",
    "reward_table_contact",
    "reward_free_motion",
)
#: The CSV columns written before the metrics.
CSV_INDEX_COLUMNS: tuple[str, ...] = ("phase", "timestep", "episode", "env")
#: Every CSV column, in order.
CSV_COLUMNS: tuple[str, ...] = CSV_INDEX_COLUMNS + METRIC_NAMES
#: Names of the heat maps (``<position>_<window>``), as in the TensorBoard tags and the ``.npz`` file.
HEATMAP_NAMES: tuple[str, ...] = ("object_early", "object_late", "hand_early", "hand_late")

_IMAGE_EXCLUDE = ("stdout", "log", "json", "csv")


@dataclass(frozen=True)
class InfoKeys:
    """
    The ``info`` keys the metrics are read from (MiniTouch's names by default).

    :param success: bool, the task is solved at this step
    :param force_torque: the force/torque reading (any number of components; MiniTouch: 6, newtons)
    :param hand_position: the hand position (at least x, y; metres), for the hand heat map
    :param contact: bool, the robot touches the task's object
    :param table_contact: bool, the robot touches the table (or whatever else the env reports there)
    :param object_position: the object position (metres), for movement, displacement and the object heat map
    :param door_angle: a scalar (radians) measured instead of the object position for ``object_movement``
    """

    success: str = "is_success"
    force_torque: str = "force_torque"
    hand_position: str = "ee_position"
    contact: str = "contact"
    table_contact: str = "table_contact"
    object_position: str = "object_position"
    door_angle: str = "door_angle"


def _summed_variance(values: list[np.ndarray]) -> float:
    """:return: the variance over steps of each component, summed over the components"""
    return float(np.var(np.stack(values), axis=0).sum())


class EpisodeMetrics:
    """
    Accumulates one episode's infos and turns them into the metrics of :data:`METRIC_NAMES`
    (definitions in the module docstring).

    .. code-block:: python

        episode = EpisodeMetrics()
        for info in infos_of_one_episode:
            episode.add(info)
        episode.summary()  # {"success": 1.0, "episode_steps": 57.0, ...}

    :param info_keys: the info keys to read (default: MiniTouch's)
    """

    def __init__(self, info_keys: InfoKeys | None = None) -> None:
        self.info_keys = InfoKeys() if info_keys is None else info_keys
        self.reset()

    def reset(self) -> None:
        """Forget the episode so far."""
        self.steps = 0
        self.first_success: int | None = None
        self.contact_onsets: int | None = None
        self.table_onsets: int | None = None
        self._previous = {"contact": False, "table_contact": False}
        self._forces: list[np.ndarray] = []
        self._object_forces: list[np.ndarray] = []
        self._objects: list[np.ndarray] = []
        self._door_angles: list[float] = []
        self._returns = {"task": 0.0, "trained": 0.0}
        self._rewards: dict[str, list[float]] = {"object": [], "table": [], "free": []}
        self._has_rewards = False

    @staticmethod
    def _vector(info: Mapping[str, Any], key: str, previous: list[np.ndarray]) -> np.ndarray:
        value = np.asarray(info[key], dtype=np.float64).reshape(-1)
        if previous and value.shape != previous[0].shape:
            raise ValueError(
                f"info[{key!r}] has {value.size} components at step {len(previous) + 1} of the episode but "
                f"{previous[0].size} before: an env must report the same number of components at every step"
            )
        return value

    def add(self, info: Mapping[str, Any], reward: float | None = None) -> None:
        """
        Add one step.

        :param info: the info dict ``env.step`` returned
        :param reward: the reward stored for training (``None``: unknown, the reward metrics are left out)
        """
        keys = self.info_keys
        self.steps += 1
        if reward is not None:
            self._add_reward(info, float(reward))
        if self.first_success is None and bool(info.get(keys.success, False)):
            self.first_success = self.steps
        if keys.contact in info:
            self.contact_onsets = (self.contact_onsets or 0) + self._onset("contact", info[keys.contact])
        if keys.table_contact in info:
            self.table_onsets = (self.table_onsets or 0) + self._onset("table_contact", info[keys.table_contact])
        if keys.force_torque in info:
            self._forces.append(self._vector(info, keys.force_torque, self._forces))
            if keys.contact in info:
                touching = bool(info[keys.contact])
                self._object_forces.append(self._forces[-1] if touching else np.zeros_like(self._forces[-1]))
        if keys.object_position in info:
            self._objects.append(self._vector(info, keys.object_position, self._objects))
        if keys.door_angle in info:
            self._door_angles.append(float(info[keys.door_angle]))

    def _add_reward(self, info: Mapping[str, Any], reward: float) -> None:
        self._has_rewards = True
        self._returns["trained"] += reward
        self._returns["task"] += float(info.get(EXTRINSIC_REWARD_KEY, reward))
        touching, table = bool(info.get(self.info_keys.contact)), bool(info.get(self.info_keys.table_contact))
        if touching:
            self._rewards["object"].append(reward)
        if table:
            self._rewards["table"].append(reward)
        if not touching and not table:
            self._rewards["free"].append(reward)

    def _onset(self, name: str, value: Any) -> int:
        """:return: 1 if the flag ``name`` turned true at this step, else 0"""
        now = bool(value)
        onset = int(now and not self._previous[name])
        self._previous[name] = now
        return onset

    def summary(self) -> dict[str, float]:
        """
        :return: the episode's metrics, in the order of :data:`METRIC_NAMES`; those whose info key
            no step reported are left out
        :raises ValueError: if no step was added
        """
        if self.steps == 0:
            raise ValueError("the episode has no step: call add(info) for each step before summary()")
        metrics = {
            "success": float(self.first_success is not None),
            "episode_steps": float(self.steps),
            "steps_to_success": math.nan if self.first_success is None else float(self.first_success),
        }
        if self._forces:
            metrics["touch_interaction"] = _summed_variance(self._forces)
        if self._door_angles:
            metrics["object_movement"] = float(np.var(self._door_angles))
        elif self._objects:
            metrics["object_movement"] = _summed_variance(self._objects)
        if self._objects:
            metrics["object_displacement_mm"] = 1000.0 * float(np.linalg.norm(self._objects[-1] - self._objects[0]))
        if self.contact_onsets is not None:
            metrics["touch_contacts"] = float(self.contact_onsets)
        if self._object_forces:
            metrics["object_touch_interaction"] = _summed_variance(self._object_forces)
        if self.table_onsets is not None:
            metrics["table_contacts"] = float(self.table_onsets)
        if self._has_rewards:
            metrics["task_return"], metrics["trained_return"] = self._returns["task"], self._returns["trained"]
            for kind, name in (("object", "object_contact"), ("table", "table_contact"), ("free", "free_motion")):
                values = self._rewards[kind]
                metrics[f"reward_{name}"] = float(np.mean(values)) if values else math.nan
        return metrics


def heatmap_image(counts: np.ndarray, scale: int = 4) -> np.ndarray:
    """
    Render a 2-D histogram as an RGB image without matplotlib: counts are divided by the largest
    count and mapped to a black-red-yellow-white scale; each bin becomes ``scale x scale`` pixels.
    Columns are x (increasing to the right), rows are y (increasing upwards).

    :param counts: histogram of shape ``(x bins, y bins)`` (as ``np.histogram2d(x, y)`` returns)
    :param scale: pixels per bin side (>= 1)
    :return: ``(y bins * scale, x bins * scale, 3)`` uint8 array (HWC)
    """
    counts = np.asarray(counts, dtype=np.float64)
    if counts.ndim != 2:
        raise ValueError(f"counts must be a 2-D histogram (x bins, y bins), got shape {counts.shape}")
    if scale < 1:
        raise ValueError(f"scale must be a positive integer, got {scale}")
    peak = counts.max(initial=0.0)
    level = counts.T[::-1] / peak if peak > 0 else np.zeros_like(counts.T)
    rgb = np.stack([np.clip(3 * level - shift, 0.0, 1.0) for shift in range(3)], axis=-1)
    image = np.round(255 * rgb).astype(np.uint8)
    return np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)


class PositionHeatmap:
    """
    2-D histograms of x-y positions in two windows of steps: "early" (the first ``window`` steps
    added) and "late" (the last ``window`` steps added, kept in a ring buffer of bin indices).
    Positions outside the range are clipped into the border bins; steps without a position (or
    with a NaN one) count in the windows' length but in no bin.

    :param window: steps in each window
    :param bins: bins along x and along y
    :param x_range: (low, high) of x
    :param y_range: (low, high) of y
    """

    def __init__(self, window: int, bins: int, x_range: tuple[float, float], y_range: tuple[float, float]) -> None:
        self.window, self.bins = window, bins
        self.x_edges = np.linspace(*x_range, bins + 1)
        self.y_edges = np.linspace(*y_range, bins + 1)
        self.early = np.zeros((bins, bins), dtype=np.int64)
        self.early_steps = 0
        self._ring = np.full(window, -1, dtype=np.int64)
        self._steps = 0

    def _bin(self, position: Any | None) -> int:
        """:return: the flat bin index of the position's x-y, -1 if there is none"""
        if position is None:
            return -1
        xy = np.asarray(position, dtype=np.float64).reshape(-1)[:2]
        if xy.size < 2 or not np.all(np.isfinite(xy)):
            return -1
        indices = []
        for value, edges in zip(xy, (self.x_edges, self.y_edges)):
            index = math.floor((value - edges[0]) / (edges[-1] - edges[0]) * self.bins)
            indices.append(min(max(index, 0), self.bins - 1))
        return indices[0] * self.bins + indices[1]

    def add(self, position: Any | None) -> None:
        """
        Add one step.

        :param position: the position (x, y, ...) at that step, or ``None`` if the env did not report one
        """
        index = self._bin(position)
        if self.early_steps < self.window:
            self.early_steps += 1
            if index >= 0:
                self.early.flat[index] += 1
        self._ring[self._steps % self.window] = index
        self._steps += 1

    @property
    def early_full(self) -> bool:
        """:return: whether the early window holds ``window`` steps"""
        return self.early_steps == self.window

    @property
    def late_steps(self) -> int:
        """:return: the number of steps in the late window"""
        return min(self._steps, self.window)

    def late(self) -> np.ndarray:
        """:return: the histogram of the last ``window`` steps, shape ``(x bins, y bins)``"""
        indices = self._ring[: self.late_steps]
        counts = np.bincount(indices[indices >= 0], minlength=self.bins * self.bins)
        return counts.reshape(self.bins, self.bins)

    def state_dict(self) -> dict[str, np.ndarray]:
        """:return: what :meth:`load_state_dict` needs to continue both windows"""
        return {
            "early": self.early.copy(),
            "early_steps": np.array(self.early_steps),
            "ring": self._ring.copy(),
            "steps": np.array(self._steps),
        }

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """
        Continue the windows of a heat map saved with :meth:`state_dict`.

        :param state: the saved state, from a heat map with the same ``window`` and ``bins``
        """
        early, ring = np.asarray(state["early"]), np.asarray(state["ring"])
        if early.shape != self.early.shape or ring.shape != self._ring.shape:
            raise ValueError(
                f"the saved heat map has {early.shape[0]} bins and a {ring.size}-step window, this one "
                f"{self.bins} bins and {self.window} steps: use the same heatmap_bins and heatmap_steps"
            )
        self.early, self._ring = early.astype(np.int64), ring.astype(np.int64)
        self.early_steps, self._steps = int(state["early_steps"]), int(state["steps"])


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
        # The rewards about to be stored (a curiosity callback before this one has labelled them).
        rewards = self.locals.get("rewards")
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
