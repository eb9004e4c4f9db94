"""Episode metrics (exact values), heat maps, and MetricsCallback inside SAC.learn: CSV, TensorBoard, resume, errors."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_toc.lab import (
    CSV_COLUMNS,
    HEATMAP_NAMES,
    METRIC_NAMES,
    EpisodeMetrics,
    InfoKeys,
    MetricsCallback,
    PositionHeatmap,
    heatmap_image,
)
from sb3_toc.lab.report import wilson_interval

EPISODE_LENGTHS = (4, 6)  # env 0 and env 1 of the VecEnv


class ScriptedInfoEnv(gym.Env):
    """
    Episodes of ``max_steps`` steps whose infos depend only on the step ``t`` (1-based), not on the
    action: force (t, 0, ..., 0), object (0.05 t, 0, 0.02), hand (0.5, 0.1 t - 0.3, 0.1), contact at
    steps 1 and 3, success at step 2.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, max_steps: int) -> None:
        self.max_steps = max_steps
        self.observation_space = spaces.Box(-1, 1, (1,), np.float32)
        self.action_space = spaces.Box(-1, 1, (1,), np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        t = self._t
        info = {
            "is_success": t == 2,
            "force_torque": np.array([t, 0, 0, 0, 0, 0], np.float32),
            "object_position": np.array([0.05 * t, 0.0, 0.02]),
            "ee_position": np.array([0.5, 0.1 * t - 0.3, 0.1]),
            "contact": t in (1, 3),
            "table_contact": t == 2,
        }
        return np.zeros(1, np.float32), 0.0, False, t >= self.max_steps, info


def expected_metrics(length: int) -> dict[str, float]:
    """The metrics of one ScriptedInfoEnv episode, computed by hand."""
    steps = np.arange(1, length + 1)
    return {
        "success": 1.0,
        "episode_steps": float(length),
        "steps_to_success": 2.0,
        "touch_interaction": float(np.var(steps)),
        "object_movement": float(np.var(0.05 * steps)),
        "object_displacement_mm": 50.0 * (length - 1),
        "touch_contacts": 2.0,
        "object_touch_interaction": float(np.var(np.where(np.isin(steps, (1, 3)), steps, 0))),
        "table_contacts": float(length >= 2),
        "task_return": 0.0,
        "trained_return": 0.0,
        "reward_object_contact": 0.0,
        "reward_table_contact": 0.0,
        "reward_free_motion": 0.0,
    }


def run_sac(
    tmp_path: Path, timesteps: int, callback: MetricsCallback, model: SAC | None = None, **learn_kwargs: Any
) -> SAC:
    """SAC on the two scripted envs, without gradient steps (learning_starts above the run length)."""
    if model is None:
        env = DummyVecEnv([lambda length=length: Monitor(ScriptedInfoEnv(length)) for length in EPISODE_LENGTHS])
        model = SAC("MlpPolicy", env, learning_starts=1_000, buffer_size=200, policy_kwargs={"net_arch": [16, 16]})
        model.set_logger(configure(str(tmp_path / "tb"), ["tensorboard"]))
    model.learn(timesteps, callback=callback, **learn_kwargs)
    return model


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as file:
        reader = csv.DictReader(file)
        return list(reader.fieldnames or []), list(reader)


# ------------------------------------------------------------------------------------------- episode metrics
def test_episode_metrics_exact_values() -> None:
    forces = [[1, 0, 0, 0, 0, 2], [2, 0, 0, 0, 0, 4], [3, 0, 0, 0, 0, 6], [4, 0, 0, 0, 0, 8]]
    objects = [[0.10, 0.0, 0.0], [0.10, 0.0, 0.0], [0.13, 0.04, 0.0], [0.13, 0.04, 0.0]]
    episode = EpisodeMetrics()
    contacts, tables = [True, False, True, True], [False, True, True, False]
    rewards, task_rewards = [1.0, 2.0, 4.0, 8.0], [0.0, 0.0, 25.0, 0.0]
    steps = zip(forces, objects, contacts, tables, [0, 0, 1, 0], rewards, task_rewards)
    for force, position, contact, table, success, reward, task in steps:
        info = {"is_success": bool(success), "force_torque": force, "object_position": position}
        episode.add({**info, "contact": contact, "table_contact": table, "extrinsic_reward": task}, reward)
    metrics = episode.summary()
    assert list(metrics) == list(METRIC_NAMES)
    assert metrics["success"] == 1.0
    assert metrics["episode_steps"] == 4.0
    assert metrics["steps_to_success"] == 3.0
    assert metrics["touch_interaction"] == pytest.approx(1.25 + 5.0)  # var(1..4) + var(2, 4, 6, 8)
    assert metrics["object_movement"] == pytest.approx(0.015**2 + 0.02**2)
    assert metrics["object_displacement_mm"] == pytest.approx(50.0)  # (0.03, 0.04, 0) m
    assert metrics["touch_contacts"] == 2.0  # onsets at steps 1 and 3
    # The force of step 2 (no object contact) counts as 0: var(1, 0, 3, 4) + var(2, 0, 6, 8).
    assert metrics["object_touch_interaction"] == pytest.approx(2.5 + 10.0)
    assert metrics["table_contacts"] == 1.0
    assert (metrics["task_return"], metrics["trained_return"]) == (25.0, 15.0)
    assert metrics["reward_object_contact"] == pytest.approx((1.0 + 4.0 + 8.0) / 3)
    assert metrics["reward_table_contact"] == pytest.approx((2.0 + 4.0) / 2)
    assert math.isnan(metrics["reward_free_motion"])  # every step touched something


@pytest.mark.parametrize(
    ("contacts", "onsets"), [([False, True, True, False], 1), ([True, True, True], 1), ([True, False] * 3, 3)]
)
def test_touch_contacts_count_onsets(contacts: list[bool], onsets: int) -> None:
    episode = EpisodeMetrics()
    for contact in contacts:
        episode.add({"contact": contact})
    assert episode.summary()["touch_contacts"] == onsets


def test_missing_keys_leave_metrics_out() -> None:
    episode = EpisodeMetrics()
    for _ in range(3):
        episode.add({})
    metrics = episode.summary()
    assert set(metrics) == {"success", "episode_steps", "steps_to_success"}
    assert (metrics["success"], metrics["episode_steps"]) == (0.0, 3.0)
    assert math.isnan(metrics["steps_to_success"])


def test_door_angle_gives_object_movement_and_custom_keys() -> None:
    episode = EpisodeMetrics(InfoKeys(door_angle="hinge", success="solved"))
    for angle in (0.0, 0.1, 0.3):
        episode.add({"hinge": angle, "solved": angle > 0.2, "door_angle": 99.0})
    metrics = episode.summary()
    assert metrics["object_movement"] == pytest.approx(np.var([0.0, 0.1, 0.3]))
    assert metrics["steps_to_success"] == 3.0
    assert "object_displacement_mm" not in metrics
    episode.reset()
    with pytest.raises(ValueError, match="no step"):
        episode.summary()


def test_force_with_changing_size_raises() -> None:
    episode = EpisodeMetrics()
    episode.add({"force_torque": np.zeros(6)})
    with pytest.raises(ValueError, match="3 components at step 2"):
        episode.add({"force_torque": np.zeros(3)})


# -------------------------------------------------------------------------------------------------- heat maps
def test_position_heatmap_windows_and_clipping() -> None:
    heatmap = PositionHeatmap(window=3, bins=4, x_range=(0.0, 1.0), y_range=(-0.5, 0.5))
    positions = [[0.1, -0.4, 0.0], [5.0, 5.0, 0.0], None, [0.6, 0.1, 0.0], [-1.0, 0.0, 0.0]]
    for position in positions:
        heatmap.add(position)
    assert heatmap.early_full and heatmap.early_steps == 3
    expected_early = np.zeros((4, 4), np.int64)
    expected_early[0, 0] = 1  # (0.1, -0.4)
    expected_early[3, 3] = 1  # (5, 5) clipped into the corner bin; the step without a position counts in no bin
    np.testing.assert_array_equal(heatmap.early, expected_early)
    expected_late = np.zeros((4, 4), np.int64)
    expected_late[2, 2] = 1  # (0.6, 0.1)
    expected_late[0, 2] = 1  # (-1, 0) clipped to x bin 0
    np.testing.assert_array_equal(heatmap.late(), expected_late)


def test_position_heatmap_bins_like_histogram2d() -> None:
    points = np.random.default_rng(0).uniform([0.0, -0.5], [1.0, 0.5], size=(200, 2))
    heatmap = PositionHeatmap(window=200, bins=8, x_range=(0.0, 1.0), y_range=(-0.5, 0.5))
    for point in points:
        heatmap.add(point)
    reference, _, _ = np.histogram2d(points[:, 0], points[:, 1], bins=[heatmap.x_edges, heatmap.y_edges])
    np.testing.assert_array_equal(heatmap.early, reference)
    np.testing.assert_array_equal(heatmap.late(), reference)


def test_heatmap_image_orientation_and_scale() -> None:
    counts = np.zeros((4, 2))
    counts[3, 0] = 10  # largest x, smallest y: bottom-right
    counts[0, 1] = 5  # smallest x, largest y: top-left
    image = heatmap_image(counts, scale=3)
    assert image.shape == (6, 12, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image[3:, 9:], 255)  # white peak, 3 x 3 pixels
    assert tuple(image[0, 0]) == (255, 128, 0)  # half the peak: orange on the hot scale
    assert image[0, 3:].max() == 0 and image[3:, :9].max() == 0
    assert heatmap_image(np.zeros((2, 2))).max() == 0
    with pytest.raises(ValueError, match="2-D"):
        heatmap_image(np.zeros(4))


# ------------------------------------------------------------------------------------------------- callback
def test_callback_in_sac_writes_csv_tensorboard_and_heatmaps(tmp_path: Path) -> None:
    csv_path, heatmap_path = tmp_path / "run" / "metrics.csv", tmp_path / "run" / "heatmaps.npz"
    callback = MetricsCallback("explore", csv_path=csv_path, heatmap_steps=10, heatmap_path=heatmap_path)
    run_sac(tmp_path, 24, callback)  # 12 steps of each env: env 0 ends 3 episodes, env 1 two

    columns, rows = read_csv(csv_path)
    assert columns == list(CSV_COLUMNS)
    index = [(row["phase"], int(row["timestep"]), int(row["episode"]), int(row["env"])) for row in rows]
    # (timestep, episode, env): env 0 ends episodes at its steps 4, 8, 12, env 1 at 6, 12; 2 timesteps per step
    assert index == [("explore", *entry) for entry in [(8, 0, 0), (12, 1, 1), (16, 2, 0), (24, 3, 0), (24, 4, 1)]]
    for row in rows:
        expected = expected_metrics(EPISODE_LENGTHS[int(row["env"])])
        assert {name: float(row[name]) for name in METRIC_NAMES} == pytest.approx(expected)

    events = EventAccumulator(str(tmp_path / "tb"), size_guidance={"scalars": 0, "images": 0})
    events.Reload()
    assert {f"explore/{name}" for name in METRIC_NAMES} <= set(events.Tags()["scalars"])
    assert set(events.Tags()["images"]) == {f"explore/heatmap_{name}" for name in HEATMAP_NAMES}
    last = events.Scalars("explore/touch_interaction")[-1]
    assert last.step == 24
    assert last.value == pytest.approx((3 * np.var(np.arange(1, 5)) + 2 * np.var(np.arange(1, 7))) / 5)
    image = events.Images("explore/heatmap_hand_late")[-1]
    assert (image.width, image.height) == (32 * 4, 32 * 4)

    saved = np.load(heatmap_path)
    counts = callback.heatmap_counts()
    for name in HEATMAP_NAMES:
        assert saved[name].sum() == 10  # every step of each window has an object and a hand position
        np.testing.assert_array_equal(saved[name], counts[name])
    assert (int(saved["early_steps"]), int(saved["late_steps"])) == (10, 10)
    # The early window is the first 5 steps of each env: t = 1, 2, 3, 4, 1 (env 0) and 1..5 (env 1).
    early = hand_histogram([1, 2, 3, 4, 1, 1, 2, 3, 4, 5], (saved["x_edges"], saved["y_edges"]))
    np.testing.assert_array_equal(saved["hand_early"], early)


def test_resumed_run_appends_to_the_csv(tmp_path: Path) -> None:
    csv_path = tmp_path / "metrics.csv"
    model = run_sac(tmp_path, 24, MetricsCallback("explore", csv_path=csv_path, heatmap_steps=None))
    run_sac(tmp_path, 12, MetricsCallback("explore", csv_path=csv_path), model=model, reset_num_timesteps=False)
    run_sac(tmp_path, 12, MetricsCallback("adapt", csv_path=csv_path), model=model, reset_num_timesteps=False)
    lines = csv_path.read_text().splitlines()
    assert sum(line.startswith("phase,") for line in lines) == 1
    _, rows = read_csv(csv_path)
    explore = [(int(row["timestep"]), int(row["episode"])) for row in rows if row["phase"] == "explore"]
    adapt = [(int(row["timestep"]), int(row["episode"])) for row in rows if row["phase"] == "adapt"]
    assert explore[5:] == [(32, 5), (36, 6)]  # episodes continue after the first run's 0..4
    assert adapt == [(40, 0), (48, 1), (48, 2)]


def hand_histogram(steps: list[int], edges: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The histogram of ScriptedInfoEnv's hand at the given steps t of its episodes."""
    hand_y = [0.1 * t - 0.3 for t in steps]
    return np.histogram2d(np.full(len(steps), 0.5), hand_y, bins=list(edges))[0]


def test_resumed_run_continues_the_heatmap_windows(tmp_path: Path) -> None:
    heatmap_path = tmp_path / "heatmaps.npz"
    model = run_sac(tmp_path, 24, MetricsCallback(heatmap_steps=10, heatmap_path=heatmap_path))
    first = dict(np.load(heatmap_path))
    resumed = MetricsCallback(heatmap_steps=10, heatmap_path=heatmap_path)
    run_sac(tmp_path, 12, resumed, model=model, reset_num_timesteps=False)
    saved = np.load(heatmap_path)
    np.testing.assert_array_equal(saved["hand_early"], first["hand_early"])  # the early window of the first run
    # The late window is the last 5 steps of each env (steps 14..18 of the whole run): env 0, then env 1.
    late = hand_histogram([2, 3, 4, 1, 2, 2, 3, 4, 5, 6], (saved["x_edges"], saved["y_edges"]))
    np.testing.assert_array_equal(saved["hand_late"], late)
    with pytest.raises(ValueError, match="another heatmap_range or heatmap_bins"):
        run_sac(tmp_path, 2, MetricsCallback(heatmap_steps=10, heatmap_bins=8, heatmap_path=heatmap_path))
    with pytest.raises(ValueError, match="same heatmap_bins and heatmap_steps"):
        run_sac(tmp_path, 2, MetricsCallback(heatmap_steps=20, heatmap_path=heatmap_path))


def test_restarted_learn_drops_partial_episodes(tmp_path: Path) -> None:
    callback = MetricsCallback("explore", heatmap_steps=None)
    model = run_sac(tmp_path, 20, callback)  # env 0 stops 2 steps into an episode, env 1 4 steps in
    run_sac(tmp_path, 12, callback, model=model, reset_num_timesteps=True)  # resets the envs
    assert [metrics["episode_steps"] for metrics in callback.recent] == [4, 6, 4, 4, 6]


def test_existing_csv_with_other_columns_raises(tmp_path: Path) -> None:
    csv_path = tmp_path / "metrics.csv"
    csv_path.write_text("step,reward\n1,0.5\n")
    with pytest.raises(ValueError, match="not the metrics columns"):
        run_sac(tmp_path, 2, MetricsCallback(csv_path=csv_path))


def test_a_row_cut_short_is_dropped_and_a_broken_row_refused(tmp_path: Path) -> None:
    csv_path = tmp_path / "metrics.csv"
    model = run_sac(tmp_path, 24, MetricsCallback("explore", csv_path=csv_path, heatmap_steps=None))
    complete = csv_path.read_text()
    with csv_path.open("a") as file:
        file.write("explore,40,5,0,0.0")  # a kill while writing a row
    with pytest.warns(UserWarning, match="dropping an incomplete last row"):
        run_sac(tmp_path, 12, MetricsCallback("explore", csv_path=csv_path), model=model, reset_num_timesteps=False)
    assert csv_path.read_text().startswith(complete)
    _, rows = read_csv(csv_path)
    assert all(None not in row.values() and len(row) == len(CSV_COLUMNS) for row in rows)
    assert [int(row["episode"]) for row in rows] == list(range(len(rows)))
    csv_path.write_text(complete + "explore,40,five,0,0,0,0,0,0,0,0\n")
    with pytest.raises(ValueError, match=r"metrics\.csv line \d+ is not a row"):
        run_sac(tmp_path, 2, MetricsCallback(csv_path=csv_path))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"prefix": ""}, "prefix"),
        ({"log_window": 0}, "log_window"),
        ({"heatmap_bins": 0}, "heatmap_bins"),
        ({"heatmap_scale": 0}, "heatmap_scale"),
        ({"heatmap_steps": 0}, "heatmap_steps"),
        ({"heatmap_range": ((1.0, 0.0), (-0.5, 0.5))}, "heatmap_range"),
        ({"heatmap_range": ((0.0, 1.0),)}, "heatmap_range"),
        ({"heatmap_range": ((0.0, np.inf), (-0.5, 0.5))}, "heatmap_range"),
        ({"heatmap_steps": None, "heatmap_path": "h.npz"}, "heatmap_path"),
        ({"heatmap_path": "heatmaps.npy"}, "must end with .npz"),
    ],
)
def test_bad_arguments_raise(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MetricsCallback(**kwargs)


def test_heatmap_counts_without_heatmaps_raises() -> None:
    with pytest.raises(ValueError, match="no heat maps"):
        MetricsCallback(heatmap_steps=None).heatmap_counts()


# ---------------------------------------------------------------------------------------------- MiniTouch
@pytest.mark.parametrize("env_id", ["MiniTouch/Playing-v1", "MiniTouch/Opening-v1"])
def test_metrics_of_minitouch_infos(env_id: str) -> None:
    pytest.importorskip("minitouch_envs")
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    episode, infos = EpisodeMetrics(), []
    for _ in range(5):
        info = env.step(env.action_space.sample())[4]
        episode.add(info)
        infos.append(info)
    env.close()
    metrics = episode.summary()
    forces = np.array([info["force_torque"] for info in infos], dtype=np.float64)
    assert metrics["episode_steps"] == 5.0
    assert metrics["touch_interaction"] == pytest.approx(np.var(forces, axis=0).sum())
    assert metrics["touch_contacts"] == sum(
        info["contact"] and (index == 0 or not infos[index - 1]["contact"]) for index, info in enumerate(infos)
    )
    if env_id.startswith("MiniTouch/Opening"):
        assert metrics["object_movement"] == pytest.approx(np.var([info["door_angle"] for info in infos]))
        assert "object_displacement_mm" not in metrics
    else:
        objects = np.array([info["object_position"] for info in infos])
        assert metrics["object_movement"] == pytest.approx(np.var(objects, axis=0).sum())
        assert metrics["object_displacement_mm"] == pytest.approx(1000 * np.linalg.norm(objects[-1] - objects[0]))


def test_wilson_interval() -> None:
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    low, high = wilson_interval(0, 20)
    assert low == 0.0 and high == pytest.approx(0.1611, abs=1e-4)
    assert wilson_interval(20, 20)[1] == 1.0 and wilson_interval(20, 20)[0] == pytest.approx(1 - 0.1611, abs=1e-4)
    assert wilson_interval(5, 10, confidence=0.5)[1] < 0.7634
    for bad in ((1, 0), (3, 2), (-1, 5)):
        with pytest.raises(ValueError, match="successes"):
            wilson_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=1.0)


def test_metrics_after_the_curiosity_callback_read_the_stored_rewards_and_before_it_refuse(tmp_path: Path) -> None:
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_toc import CuriosityCallback, CuriosityWrapper, make_curiosity
    from sb3_toc.envs import PointEnv

    def setup() -> tuple[SAC, CuriosityCallback]:
        probe = PointEnv(max_steps=10)
        curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, features_dim=8)
        env = make_vec_env(lambda: PointEnv(max_steps=10), wrapper_class=CuriosityWrapper,
                           wrapper_kwargs={"curiosity": curiosity})  # fmt: skip
        model = SAC("MlpPolicy", env, learning_starts=1_000, buffer_size=1_000, policy_kwargs={"net_arch": [8]}, seed=0)
        return model, CuriosityCallback(curiosity, learning_starts=1_000, refresh_freq=None)  # the module never trains

    model, curiosity_callback = setup()
    metrics = MetricsCallback("explore", csv_path=str(tmp_path / "metrics.csv"), heatmap_steps=None)
    model.learn(30, callback=CallbackList([curiosity_callback, metrics]))
    _, rows = read_csv(tmp_path / "metrics.csv")
    stored = model.replay_buffer.rewards[:30, 0]
    np.testing.assert_allclose(
        [float(row["trained_return"]) for row in rows], stored.reshape(3, 10).sum(axis=1), rtol=1e-5
    )
    model, curiosity_callback = setup()
    with pytest.raises(ValueError, match="MetricsCallback runs before the CuriosityCallback that labels the rewards"):
        model.learn(30, callback=CallbackList([MetricsCallback("explore", heatmap_steps=None), curiosity_callback]))
