"""
What :class:`~sb3_toc.lab.TwoPhaseRun` saves and reads back: its checkpoints (the model, the replay buffer of an
off-policy algorithm, the curiosity state, the heat maps and the counters ``state.json`` records), the random state
of an exact resume, and whether a run folder holds this run's configuration. A mixin of the run, reading its
settings and state.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

import sb3_toc.lab.exact_resume as exact_resume
from sb3_toc.callback import CuriosityCallback
from sb3_toc.lab.algorithms import Algorithm
from sb3_toc.lab.metrics_callback import MetricsCallback
from sb3_toc.lab.presets import with_added_keys
from sb3_toc.lab.run_folder import (
    BUFFER_FILE,
    CONFIG_FILE,
    CURIOSITY_FILE,
    MODEL_FILE,
    RANDOM_STATE_FILE,
    STATE_FILE,
    RunFolder,
    RunFolderError,
    heatmap_file,
    load_file,
    read_json,
)
from sb3_toc.lab.spec import RunSpec, with_added_fields
from sb3_toc.lab.switch import non_finite_arrays


class RunResume:
    """The files half of :class:`~sb3_toc.lab.TwoPhaseRun` (see the module docstring)."""

    spec: RunSpec
    config: dict[str, Any]
    algorithm: Algorithm
    folder: RunFolder
    device: str
    keep_checkpoint: bool
    model: BaseAlgorithm | None
    env: VecEnv | None
    curiosity_callback: CuriosityCallback | None
    metrics_callback: MetricsCallback | None
    _pending_random_state: tuple[dict[str, Any], Path] | None
    path: Callable[..., Path]
    replay_buffer: bool

    def config_differences(self) -> list[str]:
        """
        :return: the keys in which the run folder's ``config.json`` differs from this run's configuration (``[]``
            when it is the same run)
        :raises RunFolderError: if ``config.json`` cannot be read
        """
        saved = with_added_fields(read_json(self.path(CONFIG_FILE)))
        if isinstance(saved, dict) and "resolved" in saved:
            saved = {**saved, "resolved": with_added_keys(saved["resolved"], saved)}
        if saved == json.loads(json.dumps(self.config)):
            return []
        saved = saved if isinstance(saved, dict) else {}
        return sorted(key for key in {*saved, *self.config} if saved.get(key) != self.config.get(key))

    def checkpoint_state(self) -> dict[str, Any] | None:
        """:return: the latest checkpoint's ``state.json`` (phase, step counter, ...), ``None`` if there is none"""
        return self.folder.checkpoint_state()

    def save_checkpoint(self, phase: str, exact: bool = False) -> bool:
        """
        Write the latest checkpoint of ``phase`` (see :mod:`sb3_toc.lab.run_folder`).

        :param exact: an episode has just ended (its reset done, nothing of the next one stepped): record the
            random generators and the env's reset too, for a resume that trains what the uninterrupted run trains
            (``random_state.json``; not written where the env cannot replay its reset)
        :return: whether the checkpoint holds ``random_state.json``
        """
        model, metrics = self.model, self.metrics_callback
        assert model is not None and self.env is not None
        random_state = exact_resume.capture(model, self.env) if exact else None

        def write_files(folder: Path) -> None:
            if random_state is not None:
                (folder / RANDOM_STATE_FILE).write_text(json.dumps(random_state))
            model.save(folder / MODEL_FILE)
            if self.replay_buffer:
                model.save_replay_buffer(folder / BUFFER_FILE)  # type: ignore[attr-defined]
            if phase == "explore" and self.curiosity_callback is not None:
                self.curiosity_callback.save(str(folder / CURIOSITY_FILE))
            if metrics is not None and metrics.heatmaps is not None:
                metrics.save_heatmaps(folder / heatmap_file(phase))

        state = {
            "phase": phase,
            "num_timesteps": model.num_timesteps,
            "metrics_rows": self.folder.metrics_rows(),
            **self._counters(model),
        }
        self.folder.write_checkpoint(write_files, state)
        return random_state is not None

    def _counters(self, model: BaseAlgorithm) -> dict[str, Any]:
        """:return: the replay buffer's position and the update count a checkpoint records (on-policy: the count)"""
        counters: dict[str, Any] = {}
        buffer = getattr(model, "replay_buffer", None)
        if self.replay_buffer:
            assert buffer is not None
            counters = {"buffer_pos": int(buffer.pos), "buffer_full": bool(buffer.full)}
        return {**counters, "n_updates": int(model._n_updates)}  # type: ignore[attr-defined]

    def _read_random_state(self, checkpoint: Path, state: Mapping[str, Any]) -> None:
        """Keep a checkpoint's ``random_state.json`` for :meth:`restore_random_state`; warn if it has none."""
        self._pending_random_state = None
        if RANDOM_STATE_FILE not in state.get("files", {}):
            end = self.spec.explore_steps if state["phase"] == "explore" else self.spec.total_steps
            if state["num_timesteps"] < end:
                warnings.warn(
                    f"resuming from {checkpoint} (step {state['num_timesteps']}), which holds no {RANDOM_STATE_FILE} "
                    f"(several envs, no episode end within the wait, or an earlier version): the steps from here are "
                    f"reproducible but not the uninterrupted run's",
                    stacklevel=2,
                )
            return
        path = checkpoint / RANDOM_STATE_FILE
        saved = read_json(path)
        try:
            exact_resume.check(saved, str(path))
        except ValueError as error:
            raise RunFolderError(f"{error}: remove {checkpoint} to resume from the stage before") from error
        self._pending_random_state = (saved, path)

    def restore_random_state(self, env: VecEnv) -> None:
        """
        Called when ``learn()`` starts: on a segment resumed from a checkpoint with ``random_state.json``, replay
        the env's reset and put the random generators back (:func:`sb3_toc.lab.exact_resume.restore`).
        """
        if self._pending_random_state is None:
            return
        saved, path = self._pending_random_state
        self._pending_random_state = None
        assert self.model is not None
        exact_resume.restore(self.model, env, saved, str(path))

    def drop_checkpoint(self) -> None:
        """Remove a finished run's ``checkpoint/`` (and what a kill between its renames left) unless it is kept."""
        if not self.keep_checkpoint:
            self.folder.drop_checkpoint()

    def _load_model(self, source: Path, state: Mapping[str, Any]) -> BaseAlgorithm:
        """Load the model and replay buffer of a checkpoint (or the switch) into the current envs."""
        remedy = f"the checkpoint {source} is damaged; remove it to resume from the stage before"
        model = load_file(
            source / MODEL_FILE,
            lambda path: self.algorithm.cls.load(path, env=self.env, device=self.device),
            remedy,
        )
        if model.num_timesteps != state["num_timesteps"]:
            raise RunFolderError(
                f"{source / MODEL_FILE} is at step {model.num_timesteps} but {source / STATE_FILE} says "
                f"{state['num_timesteps']}: {remedy}"
            )
        if self.replay_buffer:
            load_file(source / BUFFER_FILE, model.load_replay_buffer, remedy)  # type: ignore[attr-defined]
            bad = non_finite_arrays(model.replay_buffer)  # type: ignore[attr-defined]
            if bad:
                raise RunFolderError(f"{source / BUFFER_FILE} holds NaN or inf in {', '.join(bad)}: {remedy}")
        loaded = self._counters(model)
        # Checkpoints written before these counters were recorded lack them; every newer one is checked.
        differing = [
            f"{key} {loaded[key]} (state: {state[key]})" for key in loaded if state.get(key, loaded[key]) != loaded[key]
        ]
        if differing:
            raise RunFolderError(
                f"{source} does not hold the state {source / STATE_FILE} records: {', '.join(differing)}: {remedy}"
            )
        return model
