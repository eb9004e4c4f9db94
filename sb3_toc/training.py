"""
The paper's two-phase training: :func:`explore_then_adapt`.

1. **Exploration** (``explore_steps``, the paper's ``stop-curiosity``): SAC trains on the intrinsic
   reward alone (:class:`~sb3_toc.CuriosityWrapper` in ``"intrinsic"`` mode and
   :class:`~sb3_toc.CuriosityCallback`); the task reward of every transition is recorded in the
   reward ledger, never used. With ``method="sac"`` there is no curiosity and both phases train on
   the task reward.
2. **Switch**: the SAC model (actor, critics, targets, entropy coefficient, optimizers), the replay
   buffer and the curiosity state are saved to ``<run_dir>/switch/``.
3. **Downstream adaptation** (up to ``total_steps``): the model and the buffer are reloaded from those
   files, every stored transition is relabelled with its extrinsic (task) reward, the entropy
   coefficient and the learning rate are set to the preset's ``adapt`` values (the two
   hyper-parameters the paper changes between the phases), and SAC trains on the task reward; the
   timestep count goes on from the switch.

The run folder::

    config.json          the resolved configuration (also in TensorBoard as text)
    tb/                  TensorBoard logs (train/, curiosity/, explore/, adapt/ tags)
    metrics.csv          one row per finished episode, both phases (see sb3_toc.metrics)
    heatmaps_<phase>.npz object and hand x-y histograms, early and late in each phase
    checkpoint/          the latest checkpoint (model, replay buffer, curiosity state, step counter)
    switch/              the model, buffer and curiosity state at the end of exploration
    final/model.zip      the model at the end of training

Checkpoints are written every ``checkpoint_freq`` steps (into a temporary folder renamed over the
previous one, so a run killed while writing keeps its last complete checkpoint). ``resume=True``
continues from the latest checkpoint and loses only the steps since it; without it a run folder
that already holds a run is refused.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv

from sb3_toc.callback import CuriosityCallback, load_reward_ledger
from sb3_toc.curiosity import METHODS, CuriosityModule, make_curiosity
from sb3_toc.metrics import MetricsCallback
from sb3_toc.presets import (
    Config,
    apply_torch_settings,
    curiosity_kwargs,
    make_curiosity_callback,
    make_sac,
    resolve_config,
)
from sb3_toc.sac import SharedEncoderSAC
from sb3_toc.wrapper import CuriosityWrapper

#: ``method`` values: plain SAC or one of the curiosity methods.
TRAIN_METHODS = ("sac", *METHODS)
PHASES = ("explore", "adapt")
CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
BUFFER_FILE = "replay_buffer.pkl"
CURIOSITY_FILE = "curiosity.pt"
STATE_FILE = "state.json"


@dataclass
class RunSpec:
    """
    What defines a run (written to ``config.json`` with the resolved preset).

    :param env: a Gymnasium env id (or, through the Python API, a name for a user's env factory)
    :param method: ``"sac"`` or a curiosity method (:data:`sb3_toc.METHODS`)
    :param explore_steps: env steps of the exploration phase
    :param total_steps: env steps of both phases together
    :param seed: the seed of the model and the envs
    :param preset: ``"cpu"`` or ``"paper"`` (:mod:`sb3_toc.presets`)
    :param overrides: ``"group.key"`` -> value changes to the preset
    :param features: the curiosity features (``None``: the method's default)
    :param forward_weight: ToC's lambda (``None``: the method's default)
    :param n_envs: envs stepped together (a ``DummyVecEnv``)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param env_module: a module to import before ``gym.make`` (one that registers ``env``, e.g. ``"minitouch_envs"``)
    """

    env: str
    method: str = "toc"
    explore_steps: int = 50_000
    total_steps: int = 100_000
    seed: int = 0
    preset: str = "cpu"
    overrides: dict[str, Any] = field(default_factory=dict)
    features: str | None = None
    forward_weight: float | None = None
    n_envs: int = 1
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_module: str | None = None

    def make_env(self) -> gym.Env:
        """:return: a new env: ``gym.make(env, **env_kwargs)`` after importing ``env_module``"""
        if self.env_module:
            importlib.import_module(self.env_module)
        return gym.make(self.env, **self.env_kwargs)

    def check(self) -> None:
        """:raises ValueError: for a bad value, naming it and what is accepted"""
        if self.method not in TRAIN_METHODS:
            raise ValueError(f"unknown method {self.method!r}: accepted are {list(TRAIN_METHODS)}")
        if not 0 <= self.explore_steps <= self.total_steps or self.total_steps < 1:
            raise ValueError(
                f"need 0 <= explore_steps <= total_steps and total_steps >= 1, got explore_steps={self.explore_steps}, "
                f"total_steps={self.total_steps}"
            )
        if self.n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {self.n_envs}")
        if self.method == "sac" and (self.features is not None or self.forward_weight is not None):
            raise ValueError("method 'sac' has no curiosity: drop features / forward_weight")


def run_config(spec: RunSpec) -> dict[str, Any]:
    """:return: what ``config.json`` holds: the run's definition and its resolved preset"""
    spec.check()
    return {**asdict(spec), "resolved": resolve_config(spec.preset, spec.overrides)}


def _curiosity_arguments(spec: RunSpec, config: Config) -> dict[str, Any]:
    kwargs = curiosity_kwargs(config)
    if spec.forward_weight is not None:
        kwargs["forward_weight"] = spec.forward_weight
    return kwargs


class CheckpointCallback(BaseCallback):
    """
    Save the model, its replay buffer, the curiosity state and the step counter to
    ``<run_dir>/checkpoint`` every ``save_freq`` env steps and when training ends.

    :param run: the run being trained (owns the files)
    :param phase: ``"explore"`` or ``"adapt"``
    :param save_freq: env steps between checkpoints
    """

    def __init__(self, run: TwoPhaseRun, phase: str, save_freq: int) -> None:
        super().__init__()
        self.run, self.phase, self.save_freq = run, phase, save_freq
        self.last_save = 0

    def _on_training_start(self) -> None:
        self.last_save = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last_save >= self.save_freq:
            self.run.save_checkpoint(self.phase)
            self.last_save = self.num_timesteps
        return True


class TwoPhaseRun:
    """
    One run of :func:`explore_then_adapt` in a run folder (see the module docstring). Built by
    :func:`explore_then_adapt`; exposed for tests and for the command line.

    :param spec: the run's definition
    :param run_dir: the run folder
    :param env_fn: builds one env (``None``: ``gym.make(spec.env, **spec.env_kwargs)``)
    :param device: ``"auto"``, ``"cpu"`` or ``"cuda"``
    :param checkpoint_freq: env steps between checkpoints
    :param progress_bar: show SB3's progress bar (tqdm / rich)
    :param verbose: SB3 verbosity
    :param metrics_kwargs: extra arguments of :class:`~sb3_toc.metrics.MetricsCallback` (e.g. the heat-map range)
    """

    def __init__(
        self,
        spec: RunSpec,
        run_dir: str | Path,
        env_fn: Callable[[], gym.Env] | None = None,
        device: str = "auto",
        checkpoint_freq: int = 10_000,
        progress_bar: bool = False,
        verbose: int = 0,
        metrics_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        if checkpoint_freq < 1:
            raise ValueError(f"checkpoint_freq must be a positive integer, got {checkpoint_freq}")
        self.spec = spec
        self.config = run_config(spec)
        self.resolved: Config = self.config["resolved"]
        self.run_dir = Path(run_dir)
        self.env_fn = env_fn or spec.make_env
        self.device = device
        self.checkpoint_freq = checkpoint_freq
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.metrics_kwargs = dict(metrics_kwargs or {})
        self.model: SharedEncoderSAC | None = None
        self.curiosity_callback: CuriosityCallback | None = None
        self.env: VecEnv | None = None

    # -- files -------------------------------------------------------------------------------------

    def path(self, *parts: str) -> Path:
        """:return: a path inside the run folder"""
        return self.run_dir.joinpath(*parts)

    @property
    def uses_curiosity(self) -> bool:
        """:return: whether the exploration phase trains on a curiosity reward"""
        return self.spec.method != "sac"

    def checkpoint_state(self) -> dict[str, Any] | None:
        """:return: the latest checkpoint's phase and step counter, ``None`` if there is none"""
        state = self.path("checkpoint", STATE_FILE)
        return json.loads(state.read_text()) if state.exists() else None

    def _save_files(self, folder: Path, phase: str) -> None:
        """Write model, buffer, curiosity state and counters into ``folder`` (replacing it atomically)."""
        assert self.model is not None
        partial = folder.with_name(folder.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir(parents=True)
        self.model.save(partial / MODEL_FILE)
        self.model.save_replay_buffer(partial / BUFFER_FILE)
        if phase == "explore" and self.curiosity_callback is not None:
            self.curiosity_callback.save(str(partial / CURIOSITY_FILE))
        (partial / STATE_FILE).write_text(json.dumps({"phase": phase, "num_timesteps": self.model.num_timesteps}))
        old = folder.with_name(folder.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        if folder.exists():
            folder.rename(old)
        partial.rename(folder)
        shutil.rmtree(old, ignore_errors=True)

    def _link_switch_files(self) -> None:
        """
        Make ``switch/`` the checkpoint just written at the end of exploration: hard links to its files
        (the model, buffer and curiosity state are not serialised twice; the links outlive the checkpoint's
        later replacement), or copies where the file system has no hard links.
        """
        switch = self.path("switch")
        shutil.rmtree(switch, ignore_errors=True)
        shutil.copytree(self.path("checkpoint"), switch, copy_function=_link_or_copy)

    def save_checkpoint(self, phase: str) -> None:
        """Write the latest checkpoint of ``phase``."""
        self._save_files(self.path("checkpoint"), phase)

    # -- building ----------------------------------------------------------------------------------

    def _make_env(self, phase: str, curiosity: CuriosityModule | None) -> VecEnv:
        wrapper = CuriosityWrapper if phase == "explore" and curiosity is not None else None
        seed = self.spec.seed if phase == "explore" else self.spec.seed + 10_000
        return make_vec_env(
            self.env_fn,
            n_envs=self.spec.n_envs,
            seed=seed,
            wrapper_class=wrapper,
            wrapper_kwargs={"curiosity": curiosity} if wrapper is not None else None,
        )

    def _make_curiosity(self) -> CuriosityModule:
        probe = self.env_fn()
        try:
            return make_curiosity(
                self.spec.method,
                probe.observation_space,
                probe.action_space,
                features=self.spec.features,
                **_curiosity_arguments(self.spec, self.resolved),
            )
        finally:
            probe.close()

    def _attach_logger(self) -> None:
        assert self.model is not None
        self.model.set_logger(configure(str(self.path("tb")), ["tensorboard"] + (["stdout"] if self.verbose else [])))

    def _metrics(self, phase: str) -> MetricsCallback:
        return MetricsCallback(
            prefix=phase,
            csv_path=str(self.path("metrics.csv")),
            heatmap_path=str(self.path(f"heatmaps_{phase}.npz")),
            **self.metrics_kwargs,
        )

    def _learn(self, phase: str, until: int, callbacks: list[BaseCallback]) -> None:
        assert self.model is not None
        steps = until - self.model.num_timesteps
        callbacks = [*callbacks, self._metrics(phase), CheckpointCallback(self, phase, self.checkpoint_freq)]
        if steps > 0:
            self.model.learn(
                steps, callback=CallbackList(callbacks), reset_num_timesteps=False, progress_bar=self.progress_bar
            )
        self.save_checkpoint(phase)

    def _log_config(self) -> None:
        assert self.model is not None
        rows = [f"| {key} | {value} |" for key, value in self.config.items() if key != "resolved"]
        rows += [
            f"| {group}.{key} | {value} |" for group, values in self.resolved.items() for key, value in values.items()
        ]
        table = "| parameter | value |\n| --- | --- |\n" + "\n".join(rows)
        self.model.logger.record("config", table, exclude=("stdout", "log", "json", "csv"))
        self.model.logger.dump(self.model.num_timesteps)

    # -- phases ------------------------------------------------------------------------------------

    def explore(self, resume_from: Path | None = None) -> None:
        """Train the exploration phase up to ``explore_steps`` and save the switch files."""
        curiosity = self._make_curiosity() if self.uses_curiosity else None
        self.env = self._make_env("explore", curiosity)
        if resume_from is None:
            self.model = make_sac(self.env, self.resolved, seed=self.spec.seed, device=self.device)
        else:
            self.model = SharedEncoderSAC.load(resume_from / MODEL_FILE, env=self.env, device=self.device)
            self.model.load_replay_buffer(resume_from / BUFFER_FILE)
        self._attach_logger()
        if resume_from is None:
            self._log_config()
        callbacks: list[BaseCallback] = []
        if curiosity is not None:
            self.curiosity_callback = make_curiosity_callback(curiosity, self.resolved)
            if resume_from is not None:
                self.curiosity_callback.load(str(resume_from / CURIOSITY_FILE))
            callbacks.append(self.curiosity_callback)
        self._learn("explore", self.spec.explore_steps, callbacks)
        self._link_switch_files()
        self.env.close()

    def adapt(self, resume_from: Path | None = None) -> SharedEncoderSAC:
        """
        Reload the switch files (or, resuming, the latest downstream checkpoint), relabel the buffer
        with the task reward, switch the entropy coefficient and learning rate, train to ``total_steps``.
        """
        self.env = self._make_env("adapt", None)
        source = resume_from or self.path("switch")
        self.model = SharedEncoderSAC.load(source / MODEL_FILE, env=self.env, device=self.device)
        self.model.load_replay_buffer(source / BUFFER_FILE)
        self._attach_logger()
        if resume_from is None:
            relabel_with_task_reward(self.model, self.path("switch", CURIOSITY_FILE))
            set_adapt_hyperparameters(self.model, **self.resolved["adapt"])
        self._learn("adapt", self.spec.total_steps, [])
        self.path("final").mkdir(exist_ok=True)
        self.model.save(self.path("final", MODEL_FILE))
        self.env.close()
        return self.model

    def train(self, resume: bool = False) -> SharedEncoderSAC:
        """
        Run both phases, or with ``resume`` go on from the latest checkpoint.

        :raises FileExistsError: if the run folder already holds a run and ``resume`` is false
        :raises ValueError: if resuming a run folder whose configuration differs from this run's
        """
        apply_torch_settings(self.resolved)
        config_file = self.path(CONFIG_FILE)
        if not resume:
            if config_file.exists():
                raise FileExistsError(
                    f"{self.run_dir} already holds a run: pass resume=True (--resume) to continue it, or choose "
                    f"another run folder"
                )
            self.run_dir.mkdir(parents=True, exist_ok=True)
            config_file.write_text(json.dumps(self.config, indent=2, sort_keys=True))
            self.explore()
            return self.adapt()
        if not config_file.exists():
            raise FileNotFoundError(f"nothing to resume: {config_file} does not exist")
        saved = json.loads(config_file.read_text())
        if saved != json.loads(json.dumps(self.config)):
            differing = sorted(key for key in {*saved, *self.config} if saved.get(key) != self.config.get(key))
            raise ValueError(
                f"{self.run_dir} was started with another configuration (differing: {differing}); resume it with "
                f"the arguments in {config_file}"
            )
        state = self.checkpoint_state()
        if self.path("final", MODEL_FILE).exists():
            self.model = SharedEncoderSAC.load(self.path("final", MODEL_FILE), device=self.device)
            return self.model
        if state is None:
            self.explore()
            return self.adapt()
        if state["phase"] == "explore":
            self.explore(resume_from=self.path("checkpoint"))
            return self.adapt()
        return self.adapt(resume_from=self.path("checkpoint"))


def _link_or_copy(source: str, destination: str) -> None:
    try:
        os.link(source, destination)
    except OSError:
        shutil.copy2(source, destination)


def relabel_with_task_reward(model: SharedEncoderSAC, curiosity_file: Path) -> None:
    """
    Give every stored transition its extrinsic (task) reward, from the reward ledger saved with the
    curiosity state (nothing to do after a ``"sac"`` exploration, whose rewards are the task's).

    :param model: the reloaded model with its reloaded replay buffer
    :param curiosity_file: the curiosity state saved at the switch
    """
    if not curiosity_file.exists():
        return
    ledger = load_reward_ledger(str(curiosity_file))
    if ledger is not None:
        ledger.relabel(model.replay_buffer)  # type: ignore[arg-type]


def set_adapt_hyperparameters(model: SharedEncoderSAC, ent_coef: float | str, learning_rate: float) -> None:
    """
    Set the downstream phase's entropy coefficient and learning rate.

    :param model: the model
    :param ent_coef: a fixed coefficient (float), or ``"auto"`` to keep tuning it from its current value
    :param learning_rate: the new (constant) learning rate of the actor, critics and entropy coefficient
    :raises ValueError: for a non-positive value or another string than ``"auto"``
    """
    if ent_coef != "auto" and (isinstance(ent_coef, str) or not float(ent_coef) > 0):
        raise ValueError(f"adapt ent_coef must be a positive number or 'auto', got {ent_coef!r}")
    if not float(learning_rate) > 0:
        raise ValueError(f"adapt learning_rate must be positive, got {learning_rate!r}")
    if ent_coef != "auto":
        model.ent_coef = float(ent_coef)
        model.ent_coef_optimizer = None
        model.log_ent_coef = None
        model.ent_coef_tensor = th.tensor(float(ent_coef), device=model.device)
    model.learning_rate = float(learning_rate)
    model._setup_lr_schedule()


def explore_then_adapt(
    env: str | Callable[[], gym.Env],
    run_dir: str | Path,
    method: str = "toc",
    explore_steps: int = 50_000,
    total_steps: int = 100_000,
    seed: int = 0,
    preset: str = "cpu",
    overrides: Mapping[str, Any] | None = None,
    features: str | None = None,
    forward_weight: float | None = None,
    n_envs: int = 1,
    device: str = "auto",
    checkpoint_freq: int = 10_000,
    resume: bool = False,
    progress_bar: bool = False,
    env_name: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    env_module: str | None = None,
    metrics_kwargs: Mapping[str, Any] | None = None,
    verbose: int = 0,
) -> SharedEncoderSAC:
    """
    Explore with the intrinsic reward, then adapt to the task reward (see the module docstring).

    .. code-block:: python

        model = explore_then_adapt("MiniTouch/Pushing-v0", "runs/pushing_toc_0", method="toc",
                                   explore_steps=50_000, total_steps=100_000)

    :param env: a Gymnasium env id, or a function that builds the env (then give ``env_name``)
    :param run_dir: the run folder (refused if it holds a run, unless ``resume``)
    :param method: ``"sac"``, ``"toc"``, ``"toc-pure"``, ``"toc-future"``, ``"icm"``, ``"rnd"``, ``"disagreement"``
    :param explore_steps: env steps of the exploration phase
    :param total_steps: env steps of both phases
    :param seed: the seed
    :param preset: ``"cpu"`` or ``"paper"``
    :param overrides: ``"group.key"`` -> value changes to the preset (:func:`sb3_toc.presets.resolve_config`)
    :param features: ``"learned"``, ``"random"`` or ``"idf"`` (``None``: the method's default)
    :param forward_weight: ToC's lambda
    :param n_envs: envs stepped together
    :param device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``
    :param checkpoint_freq: env steps between checkpoints
    :param resume: continue the run in ``run_dir`` from its latest checkpoint
    :param progress_bar: show a progress bar
    :param env_name: the name written to ``config.json`` for an env given as a function
    :param env_kwargs: keyword arguments of ``gym.make`` (env ids only)
    :param env_module: a module to import before ``gym.make`` (one that registers the env id)
    :param metrics_kwargs: extra arguments of :class:`~sb3_toc.metrics.MetricsCallback`
    :param verbose: SB3 verbosity
    :return: the trained model
    """
    if callable(env):
        if env_kwargs or env_module:
            raise ValueError("env_kwargs and env_module apply to env ids: give your env function what it needs")
        name, env_fn = env_name or getattr(env, "__name__", "custom"), env
    else:
        name, env_fn = env, None
    spec = RunSpec(
        env=name,
        method=method,
        explore_steps=explore_steps,
        total_steps=total_steps,
        seed=seed,
        preset=preset,
        overrides=dict(overrides or {}),
        features=features,
        forward_weight=forward_weight,
        n_envs=n_envs,
        env_kwargs=dict(env_kwargs or {}),
        env_module=env_module,
    )
    run = TwoPhaseRun(
        spec,
        run_dir,
        env_fn=env_fn,
        device=device,
        checkpoint_freq=checkpoint_freq,
        progress_bar=progress_bar,
        verbose=verbose,
        metrics_kwargs=metrics_kwargs,
    )
    return run.train(resume=resume)


def find_model(run_dir: str | Path) -> Path:
    """
    :param run_dir: a run folder
    :return: its final model, else its latest checkpoint's model
    :raises FileNotFoundError: if it has neither
    """
    run_dir = Path(run_dir)
    for candidate in (run_dir / "final" / MODEL_FILE, run_dir / "checkpoint" / MODEL_FILE):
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
    saved = json.loads(config_file.read_text())
    return RunSpec(**{key: value for key, value in saved.items() if key != "resolved"})


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 10,
    seed: int = 1_000_000,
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
    :return: ``success_rate``, ``mean_episode_steps`` (all episodes), ``mean_steps_to_success`` (the step of the
        first success, over successful episodes; NaN if none), ``mean_return`` (task reward) and ``episodes``
    """
    if episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes}")
    env = (env_fn or load_run_spec(run_dir).make_env)()
    model = SharedEncoderSAC.load(find_model(run_dir), device=device)
    successes, lengths, success_lengths, returns = [], [], [], []
    try:
        for index in range(episodes):
            observation, _ = env.reset(seed=seed + index)
            done, length, total, first_success = False, 0, 0.0, None
            while not done:
                action, _ = model.predict(observation, deterministic=deterministic)
                observation, reward, terminated, truncated, info = env.step(action)
                length += 1
                total += float(reward)
                if first_success is None and info.get("is_success", False):
                    first_success = length
                done = terminated or truncated
            successes.append(first_success is not None)
            lengths.append(length)
            returns.append(total)
            if first_success is not None:
                success_lengths.append(first_success)
    finally:
        env.close()
    return {
        "episodes": float(episodes),
        "success_rate": float(np.mean(successes)),
        "mean_episode_steps": float(np.mean(lengths)),
        "mean_steps_to_success": float(np.mean(success_lengths)) if success_lengths else float("nan"),
        "mean_return": float(np.mean(returns)),
    }
