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
  stored; later refreshes are not counted). A :class:`~sb3_toc.CuriosityCallback` sums both, and leaves them in
  the episode's last info, where they are read; only without one are they summed here;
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

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_toc.replay.ledger import EPISODE_TASK_RETURN_KEY, EPISODE_TRAINED_RETURN_KEY, EXTRINSIC_REWARD_KEY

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
#: The values each bounded metric can take (a rate in [0, 1]; counts, lengths, variances and distances from 0 up): a
#: plot's band around a mean is drawn within them. The returns and the mean stored rewards take any sign.
METRIC_BOUNDS: dict[str, tuple[float, float]] = {
    "success": (0.0, 1.0),
    **{
        name: (0.0, math.inf)
        for name in (
            "episode_steps",
            "steps_to_success",
            "touch_interaction",
            "object_movement",
            "object_displacement_mm",
            "touch_contacts",
            "object_touch_interaction",
            "table_contacts",
        )
    },
}
#: The CSV columns written before the metrics.
CSV_INDEX_COLUMNS: tuple[str, ...] = ("phase", "timestep", "episode", "env")
#: Every CSV column, in order.
CSV_COLUMNS: tuple[str, ...] = CSV_INDEX_COLUMNS + METRIC_NAMES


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
        if EPISODE_TRAINED_RETURN_KEY in info:  # the episode's last step, whose returns CuriosityCallback summed
            self._returns = {"task": info[EPISODE_TASK_RETURN_KEY], "trained": info[EPISODE_TRAINED_RETURN_KEY]}
        else:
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
