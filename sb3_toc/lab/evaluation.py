"""Evaluating a finished (or checkpointed) run folder: its model, its definition, and its success rate."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_toc.lab.algorithms import algorithm
from sb3_toc.lab.report import wilson_interval
from sb3_toc.lab.run_folder import (
    CHECKPOINT,
    CONFIG_FILE,
    MODEL_FILE,
    RunFolderError,
    final_model,
    load_file,
    read_json,
)
from sb3_toc.lab.run_folder import EVALUATION_FILES as EVALUATION_FILES  # where it lived before: still importable
from sb3_toc.lab.spec import ADDED_FIELDS, RunSpec, check_device, with_added_fields

#: The seed of the first evaluation episode (episode ``i`` is reset with ``FIRST_EPISODE_SEED + i``): seeds the
#: training's episodes do not use.
FIRST_EPISODE_SEED = 1_000_000


def load_model(path: str | Path, device: str = "auto", algo: str = "sac") -> BaseAlgorithm:
    """
    :param path: a saved model (``final/model.zip``, ``switch/model.zip``, ...)
    :param device: where the policy runs
    :param algo: the run's algorithm (:func:`run_algo`)
    :return: the model
    :raises RunFolderError: if the file is damaged
    """
    cls = algorithm(algo).cls
    return load_file(path, lambda file: cls.load(file, device=device), "the run's model is damaged")


def run_algo(run_dir: str | Path) -> str:
    """:return: the algorithm a run folder's ``config.json`` names (``"sac"`` for one written before it named one)"""
    config_file = Path(run_dir) / CONFIG_FILE
    saved = with_added_fields(read_json(config_file) if config_file.exists() else {})
    return str(saved["algo"]) if isinstance(saved, dict) else ADDED_FIELDS["algo"]


def episode_steps(model: BaseAlgorithm, env: gym.Env, seed: int, deterministic: bool) -> Iterator[tuple[float, Any]]:
    """
    Play one episode of ``model``'s policy, reset with ``seed``.

    :param deterministic: use the policy's mean action
    :return: per step, the env's reward and ``info``
    """
    observation, _ = env.reset(seed=seed)
    done = False
    while not done:
        action, _ = model.predict(observation, deterministic=deterministic)
        observation, reward, terminated, truncated, info = env.step(action)
        yield float(reward), info
        done = terminated or truncated


def find_model(run_dir: str | Path) -> Path:
    """
    :param run_dir: a run folder
    :return: its final model, else its latest checkpoint's model
    :raises FileNotFoundError: if it has neither
    """
    run_dir = Path(run_dir)
    for candidate in (final_model(run_dir), run_dir / CHECKPOINT / MODEL_FILE):
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"{run_dir} holds no model (looked for final/{MODEL_FILE} and checkpoint/{MODEL_FILE})")


def load_run_spec(run_dir: str | Path) -> RunSpec:
    """
    :param run_dir: a run folder
    :return: the definition of the run, from its ``config.json``
    """
    config_file = Path(run_dir) / CONFIG_FILE
    if not config_file.exists():
        raise FileNotFoundError(f"{config_file} does not exist: is {run_dir} a run folder of sb3-toc train?")
    saved = read_json(config_file)
    if not isinstance(saved, dict):
        raise RunFolderError(f"{config_file} must hold a JSON object, got {type(saved).__name__}: restore it")
    known = {item.name for item in fields(RunSpec)}
    unknown = sorted(set(saved) - known - {"resolved"})
    if unknown:
        raise RunFolderError(
            f"{config_file} holds keys a run definition does not have ({unknown}; it has {sorted(known)}): written by "
            f"another version of sb3-toc, or edited; restore it"
        )
    try:
        spec = RunSpec(**{key: value for key, value in saved.items() if key != "resolved"})
        spec.check()
        return spec
    except (TypeError, ValueError) as error:
        raise RunFolderError(
            f"{config_file} is not a run definition this version reads ({error}): restore it"
        ) from error


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 10,
    seed: int = FIRST_EPISODE_SEED,
    deterministic: bool = True,
    device: str = "auto",
    env_fn: Callable[[], gym.Env] | None = None,
) -> dict[str, float]:
    """
    Evaluate a run's policy (final model, else latest checkpoint) on the task.

    :param run_dir: the run folder
    :param episodes: episodes to run
    :param seed: seed of the first episode (episode ``i`` is reset with ``seed + i``)
    :param deterministic: use the policy's mean action
    :param device: where the policy runs
    :param env_fn: builds the env (``None``: from ``config.json``; needed for runs on a user's env function)
    :return: ``success_rate`` with its 95% Wilson interval (``success_rate_low``, ``success_rate_high``),
        ``mean_episode_steps`` (all episodes), ``mean_steps_to_success`` (the step of the
        first success, over successful episodes; NaN if none), ``mean_return`` (task reward), ``episodes`` and
        ``reports_success`` (1.0 when some step's ``info`` held ``"is_success"``, else 0.0: an env that never says
        whether it succeeded, such as Pendulum, has no success rate, and the four success figures are NaN)
    """
    if episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes}")
    check_device(device)
    make_env = env_fn or load_run_spec(run_dir).make_env
    model = load_model(find_model(run_dir), device, run_algo(run_dir))
    env = make_env()
    successes, lengths, success_lengths, returns = [], [], [], []
    reports_success = False
    try:
        for index in range(episodes):
            length, total, first_success = 0, 0.0, None
            for reward, info in episode_steps(model, env, seed + index, deterministic):
                length += 1
                total += reward
                reports_success = reports_success or "is_success" in info
                if first_success is None and info.get("is_success", False):
                    first_success = length
            successes.append(first_success is not None)
            lengths.append(length)
            returns.append(total)
            if first_success is not None:
                success_lengths.append(first_success)
    finally:
        env.close()
    low, high = wilson_interval(int(np.sum(successes)), episodes)
    nan = float("nan")
    return {
        "episodes": float(episodes),
        "success_rate": float(np.mean(successes)) if reports_success else nan,
        "success_rate_low": low if reports_success else nan,
        "success_rate_high": high if reports_success else nan,
        "mean_episode_steps": float(np.mean(lengths)),
        "mean_steps_to_success": float(np.mean(success_lengths)) if success_lengths else nan,
        "mean_return": float(np.mean(returns)),
        "reports_success": float(reports_success),
    }
