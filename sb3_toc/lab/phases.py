"""
The paper's two-phase training: :func:`explore_then_adapt`.

The paper trains SAC (the default, ``algo="sac"``); TD3, PPO, A2C, DQN and QR-DQN run the same phases
(:mod:`sb3_toc.lab.algorithms` says what differs for on-policy ones: no replay buffer to relabel).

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
    versions.jsonl       the code that trained it: a line per start and resume, each with its checksum
    tb/                  TensorBoard logs (train/, curiosity/, explore/, adapt/ tags)
    metrics.csv          one row per finished episode, both phases (see sb3_toc.lab)
    heatmaps_<phase>.npz object and hand x-y histograms, early and late in each phase
    checkpoint/          the latest checkpoint (model, replay buffer, curiosity state, heat maps, state.json)
    switch/              the checkpoint at the end of exploration (hard links)
    final/model.zip      the model at the end of training
    STOP                 a stop request (sb3-toc stop), if one was made

The process training the run holds an OS lock on the folder itself (``RunLock``).

A finished run's ``checkpoint/`` is its final model again plus the replay buffer at the end (its filled slots only:
0.7 GB per run once the cpu preset's 100k slots are filled), which nothing reads once ``final/model.zip`` exists
(resuming a finished run returns the final model; branches start from ``switch/``). ``keep_checkpoint=False``
removes it when the run finishes.

Checkpoints are written every ``checkpoint_freq`` steps (with one env, at the first episode end from then on)
and at the end of each phase, atomically (:mod:`sb3_toc.lab.run_folder`). ``resume=True`` continues from the
latest checkpoint: the steps since it are trained again, and the ``metrics.csv`` rows and TensorBoard events they
had written are dropped, so that the metrics stay one timeline. A run killed after the exploration resumes in the
downstream phase from the switch files, exactly as the uninterrupted run; one killed inside a phase resumes
exactly too where its checkpoint recorded the random state (:mod:`sb3_toc.lab.exact_resume`). Without
``resume`` a run folder that already holds a run is refused. Everything is validated before anything is written.

Seeding: the exploration is seeded with ``seed`` (the curiosity module's initial weights included),
the downstream phase afresh with ``seed + 10_000`` at the switch; a segment resumed from a checkpoint
in the middle of a phase goes on from the random state the checkpoint recorded, or, from one without it,
with a seed derived from those and the checkpoint's step.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv

import sb3_toc.lab.exact_resume as exact_resume
from sb3_toc.callback import CuriosityCallback
from sb3_toc.curiosity import CuriosityModule, make_curiosity
from sb3_toc.lab.algorithms import ALGORITHMS, algorithm, algorithm_names
from sb3_toc.lab.builders import curiosity_kwargs, image_keys, make_curiosity_callback, make_model, wrapper_kwargs
from sb3_toc.lab.memory import check_memory, process_memory, run_memory
from sb3_toc.lab.metrics_callback import MetricsCallback
from sb3_toc.lab.presets import Config, apply_torch_settings, with_added_keys
from sb3_toc.lab.provenance import read_versions, record_version
from sb3_toc.lab.run_folder import (
    BUFFER_FILE,
    CONFIG_FILE,
    CURIOSITY_FILE,
    METRICS_FILE,
    MODEL_FILE,
    RANDOM_STATE_FILE,
    STATE_FILE,
    SWITCH,
    RunFolder,
    RunFolderError,
    StopRequests,
    final_model,
    heatmap_file,
    load_file,
    read_json,
    save_model_atomic,
    verify_checkpoint,
)
from sb3_toc.lab.spec import RunSpec, check_device, run_config, segment_seed, with_added_fields
from sb3_toc.lab.switch import non_finite_arrays, relabel_with_task_reward, set_adapt_hyperparameters
from sb3_toc.lab.tensorboard import tensorboard_logger
from sb3_toc.networks import set_bf16
from sb3_toc.wrapper import CuriosityWrapper

__all__ = [
    "PhaseCheckpointCallback",
    "RunStopped",
    "TwoPhaseRun",
    "explore_then_adapt",
    "relabel_with_task_reward",
    "set_adapt_hyperparameters",
]


class RunStopped(Exception):
    """
    Training stopped on request (``sb3-toc stop``: a ``STOP`` file in the run folder or the folder above it), after
    writing a checkpoint that holds every step trained: nothing is lost, and a resume goes on from there.

    :param run_dir: the run folder
    :param phase: the phase it stopped in
    :param num_timesteps: the step of its checkpoint
    :param exact: whether the checkpoint recorded the random state (a resume then trains the uninterrupted run)
    :param request: the ``STOP`` file
    """

    def __init__(self, run_dir: Path, phase: str, num_timesteps: int, exact: bool, request: Path) -> None:
        self.run_dir, self.phase, self.num_timesteps, self.exact = run_dir, phase, num_timesteps, exact
        how = "exactly" if exact else "reproducibly (no episode end came within the wait)"
        super().__init__(
            f"{run_dir} stopped at step {num_timesteps:,} ({phase}) as {request} asked; its checkpoint holds every "
            f"step trained and it resumes {how}"
        )


class PhaseCheckpointCallback(BaseCallback):
    """
    Save the model, its replay buffer, the curiosity state, the metrics' state and the step counter
    to ``<run_dir>/checkpoint`` every ``save_freq`` env steps.

    A checkpoint is taken when a collection starts, where every step counted so far is complete: its
    transition stored in the replay buffer (and the reward ledger) and the gradient steps that follow it taken.
    (``on_step`` comes before SB3 stores the step's transition and trains.) The last steps of a phase are
    saved by :meth:`TwoPhaseRun._learn` once ``learn()`` returns, so no step is saved twice.

    With a single env, a checkpoint that is due waits for the end of an episode, and also records the random
    generators and the env's reset (:mod:`sb3_toc.lab.exact_resume`): a resume from it trains exactly what the
    uninterrupted run trains. The wait is at most the longest episode this segment has run (``save_freq`` steps
    before any episode ended); past it, and with several envs, whose episodes end at different steps, the checkpoint
    is written without them, and a resume from it is reproducible but not identical to the uninterrupted run. When
    ``learn()`` starts on a resumed run, this callback (the last of the list) puts those states back.

    A stop request (:func:`sb3_toc.lab.run_folder.request_stop`) made after the run started training is seen at the
    next step; the checkpoint is then written as one that is due (at an episode's end, within the same wait) and
    :class:`RunStopped` is raised.

    :param run: the run being trained (owns the files)
    :param phase: ``"explore"`` or ``"adapt"``
    :param save_freq: env steps between checkpoints
    """

    def __init__(self, run: TwoPhaseRun, phase: str, save_freq: int) -> None:
        super().__init__()
        self.run, self.phase, self.save_freq = run, phase, save_freq
        self.last_save = 0
        self._episode_ended = False
        self._episode_length = 0  # steps of the episode under way (one env)
        self._longest_episode: int | None = None
        self._stop: tuple[Path, int] | None = None  # the request and the step it was seen at

    def _on_training_start(self) -> None:
        self.last_save = self.num_timesteps
        self._episode_ended, self._episode_length, self._longest_episode = False, 0, None
        self._stop = None
        self.run.restore_random_state(self.training_env)

    def _on_rollout_start(self) -> None:
        if self._stop is not None:
            waited = self.num_timesteps - self._stop[1]  # since the request was seen
        else:
            waited = self.num_timesteps - self.last_save - self.save_freq  # since the checkpoint fell due
            if waited < 0:
                return
        wait = self.save_freq if self._longest_episode is None else self._longest_episode
        if not (self._episode_ended or self.training_env.num_envs > 1 or waited >= wait):
            return
        exact = self.run.save_checkpoint(self.phase, exact=self._episode_ended)
        self.last_save = self.num_timesteps
        if self._stop is not None:
            raise RunStopped(self.run.run_dir, self.phase, self.num_timesteps, exact, self._stop[0])

    def _on_step(self) -> bool:
        dones = self.locals["dones"]
        self._episode_ended = len(dones) == 1 and bool(dones[0])
        self._episode_length += 1
        if self._episode_ended:
            self._longest_episode = max(self._longest_episode or 0, self._episode_length)
            self._episode_length = 0
        if self._stop is None:
            request = self.run.stop_requests.pending()
            if request is not None:
                self._stop = (request, self.num_timesteps)
        return True


class TwoPhaseRun:
    """
    One run of :func:`explore_then_adapt` in a run folder (see the module docstring). Built by
    :func:`explore_then_adapt`; exposed for tests and for the command line.

    Everything is checked when it is built and when :meth:`train` starts (the configuration's values,
    the device, the env id and module, the curiosity method's arguments, against a probe env), before
    anything is written.

    :param spec: the run's definition
    :param run_dir: the run folder
    :param env_fn: builds one env (``None``: ``gym.make(spec.env, **spec.env_kwargs)``)
    :param device: ``"auto"``, ``"cpu"`` or ``"cuda"``
    :param checkpoint_freq: env steps between checkpoints
    :param progress_bar: show SB3's progress bar (tqdm / rich)
    :param verbose: SB3 verbosity
    :param metrics_kwargs: extra arguments of :class:`~sb3_toc.lab.MetricsCallback` (e.g. the heat-map range)
    :param keep_checkpoint: keep ``checkpoint/`` once the run has finished (``False``: remove it when
        ``final/model.zip`` is written, and when a finished run is resumed; ``switch/`` stays)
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
        keep_checkpoint: bool = True,
    ) -> None:
        if not isinstance(keep_checkpoint, bool):
            raise ValueError(f"keep_checkpoint must be True or False, got {keep_checkpoint!r}")
        if isinstance(checkpoint_freq, bool) or not isinstance(checkpoint_freq, int) or checkpoint_freq < 1:
            raise ValueError(f"checkpoint_freq must be a positive integer, got {checkpoint_freq!r}")
        check_device(device)
        self.spec = spec
        self.config = run_config(spec)
        self.resolved: Config = self.config["resolved"]
        #: The algorithm it trains (:mod:`sb3_toc.lab.algorithms`).
        self.algorithm = algorithm(spec.algo)
        self._check_rollouts()
        self.run_dir = Path(run_dir)
        self.folder = RunFolder(self.run_dir)
        self.env_fn = env_fn or spec.make_env
        self.device = device
        self.checkpoint_freq = checkpoint_freq
        self.progress_bar = progress_bar
        self.verbose = verbose
        self.metrics_kwargs = dict(metrics_kwargs or {})
        self.keep_checkpoint = keep_checkpoint
        self.model: BaseAlgorithm | None = None
        self.curiosity_callback: CuriosityCallback | None = None
        self.metrics_callback: MetricsCallback | None = None
        self.env: VecEnv | None = None
        self._spaces: tuple[gym.Space, gym.Space] | None = None
        # A resumed segment's random_state.json and its path, put back when learn() starts.
        self._pending_random_state: tuple[dict[str, Any], Path] | None = None
        #: Whether training has begun in this process (a fresh start that fails before it removes what it wrote).
        self._trained = False
        #: The stop requests made since this process started training the run.
        self.stop_requests = StopRequests((self.run_dir, self.run_dir.parent))

    # -- the run: train (or resume), then explore, switch, adapt -----------------------------------

    def train(self, resume: bool = False) -> BaseAlgorithm:
        """
        Run both phases, or with ``resume`` go on from the latest checkpoint. Everything is validated
        before anything is written; the run folder is locked while training (one process per run).

        Resuming loses the steps since the latest checkpoint: they are trained again, and the rows they
        had written to ``metrics.csv`` (and their TensorBoard events) are dropped, so that the metrics stay
        one timeline.

        A fresh start that fails before its first step (e.g. a network too large to allocate) removes the files it
        wrote, with a warning: the corrected command is not refused for a folder that "already holds a run".

        :raises FileExistsError: if the run folder already holds a run and ``resume`` is false
        :raises FileNotFoundError: if ``resume`` and the run folder holds no run
        :raises ValueError: for a bad argument, if resuming a run folder whose configuration differs from this
            run's, or (:class:`~sb3_toc.lab.run_folder.RunFolderError`) a damaged file in the run folder
        :raises RunStopped: if a stop was requested (``sb3-toc stop``) while it trained, once its checkpoint is written
        """
        self.stop_requests = StopRequests((self.run_dir, self.run_dir.parent))
        apply_torch_settings(self.resolved)
        self.validate()
        if resume and not self.folder.holds_run():
            raise FileNotFoundError(f"nothing to resume: {self.path(CONFIG_FILE)} does not exist")
        if not resume:
            self.folder.refuse_fresh_start()
        existed = self.run_dir.exists()
        with self.folder.lock():
            if resume:
                return self._resume()
            self.folder.refuse_fresh_start()  # again, now that no other process can write the folder
            try:
                self.folder.write_config(self.config)
                record_version(self.run_dir, "start", 0)
                self.explore()
                return self.adapt()
            except Exception as error:
                if not self._trained and self.folder.remove_failed_start(remove_folder=not existed):
                    warnings.warn(
                        f"the start of {self.run_dir} failed before its first step ({type(error).__name__}): the files "
                        f"it wrote are removed, so that the same or a corrected command can start it again",
                        stacklevel=2,
                    )
                raise

    def _resume(self) -> BaseAlgorithm:
        differing = self.config_differences()
        if differing:
            raise ValueError(
                f"{self.run_dir} was started with another configuration (differing: {differing}); resume it with "
                f"the arguments in {self.path(CONFIG_FILE)}"
            )
        point = self.folder.resume_point(self.uses_curiosity, self.spec.explore_steps, self.replay_buffer)
        if point.stage == "finished":
            self.model = load_file(
                final_model(self.run_dir),
                lambda path: self.algorithm.cls.load(path, device=self.device),
                "the run's final model is damaged",
            )
            self.drop_checkpoint()  # a run killed between its final model and the removal
            return self.model
        self.folder.check_writable(point.state)  # reading only: a refusal from here on has written nothing
        read_versions(self.run_dir)  # the record the resume appends to, refused if damaged
        if point.stage == "start":
            self.folder.rewind(None)
            record_version(self.run_dir, "resume", 0)
            self.explore()
            return self.adapt()
        checkpoint, state = point.checkpoint, point.state
        assert checkpoint is not None and state is not None

        def prepare() -> None:  # once everything the resume reads has been loaded and checked
            self.folder.rewind(checkpoint, state)
            record_version(self.run_dir, "resume", int(state["num_timesteps"]))

        if point.stage == "adapt":
            return self.adapt(resume_from=checkpoint, state=state, prepare=prepare)
        if point.stage == "explore":
            self.explore(resume_from=checkpoint, state=state, prepare=prepare)
            return self.adapt()
        return self.adapt(prepare=prepare)  # "switch": the exploration has ended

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

    def explore(
        self,
        resume_from: Path | None = None,
        state: Mapping[str, Any] | None = None,
        prepare: Callable[[], None] | None = None,
    ) -> None:
        """
        Train the exploration phase up to ``explore_steps`` and save the switch files.

        :param resume_from: a checkpoint of this phase to go on from (``None``: start)
        :param state: its verified ``state.json``
        :param prepare: called once everything of ``resume_from`` is loaded and checked, before anything is
            written (the resume's rewind of the metrics)
        """
        at = None if resume_from is None else int(state["num_timesteps"])  # type: ignore[index]
        seed = segment_seed(self.spec.seed, "explore", at)
        set_random_seed(seed)  # the curiosity module's initial weights come from the run's seed
        curiosity = self._make_curiosity() if self.uses_curiosity else None
        self.env = self._make_env("explore", curiosity, seed)
        if resume_from is None:
            self.model = make_model(self.spec.algo, self.env, self.resolved, seed=seed, device=self.device)
        else:
            self.model = self._load_model(resume_from, state)  # type: ignore[arg-type]
            self.model.set_random_seed(seed)
            self._read_random_state(resume_from, state)  # type: ignore[arg-type]
        callbacks: list[BaseCallback] = []
        if curiosity is not None:
            self.curiosity_callback = make_curiosity_callback(curiosity, self.resolved, algo=self.spec.algo)
            if resume_from is not None:
                remedy = f"the checkpoint {resume_from} is damaged; remove it to resume from the start"
                load_file(resume_from / CURIOSITY_FILE, lambda path: self.curiosity_callback.load(str(path)), remedy)
            callbacks.append(self.curiosity_callback)
        if prepare is not None:
            prepare()
        self._attach_logger(purge_step=0 if at is None else at + 1)
        if resume_from is None:
            self._log_config()
        self._learn("explore", self.spec.explore_steps, callbacks)
        self.folder.save_switch()
        self.env.close()

    def adapt(
        self,
        resume_from: Path | None = None,
        state: Mapping[str, Any] | None = None,
        prepare: Callable[[], None] | None = None,
    ) -> BaseAlgorithm:
        """
        Reload the switch files (or, resuming, the latest downstream checkpoint), relabel the buffer
        with the task reward (off-policy), switch the learning rate (and SAC's entropy coefficient), train to
        ``total_steps``. An on-policy model keeps its policy and collects fresh rollouts.

        :param resume_from: a downstream checkpoint to go on from (``None``: start from the switch files)
        :param state: its verified ``state.json``
        :param prepare: called once the model, the buffer (and the switch's reward ledger) are loaded and checked,
            before anything is written (the resume's rewind of the metrics)
        """
        source = resume_from or self.path(SWITCH)
        if state is None:
            state = verify_checkpoint(source, self.uses_curiosity, self.replay_buffer)
        at = None if resume_from is None else int(state["num_timesteps"])
        seed = segment_seed(self.spec.seed, "adapt", at)
        self.env = self._make_env("adapt", None, seed)
        self.model = self._load_model(source, state)
        self.model.set_random_seed(seed)
        if resume_from is not None:
            self._read_random_state(resume_from, state)
        else:
            if self.replay_buffer:
                relabel_with_task_reward(self.model, self.path(SWITCH, CURIOSITY_FILE))
            adapt = self.resolved["adapt"]
            learning_rate = adapt["learning_rate"]
            if learning_rate is None:  # the algorithm's own
                learning_rate = self.resolved[self.spec.algo]["learning_rate"]
            set_adapt_hyperparameters(self.model, adapt.get("ent_coef", "auto"), learning_rate)
        if prepare is not None:
            prepare()
        self._attach_logger(purge_step=int(state["num_timesteps"]) + 1)
        self._learn("adapt", self.spec.total_steps, [])
        save_model_atomic(self.model, final_model(self.run_dir))
        self.env.close()
        self.drop_checkpoint()
        return self.model

    # -- files -------------------------------------------------------------------------------------

    def path(self, *parts: str) -> Path:
        """:return: a path inside the run folder"""
        return self.folder.path(*parts)

    @property
    def uses_curiosity(self) -> bool:
        """:return: whether the exploration phase trains on a curiosity reward"""
        return self.spec.uses_curiosity

    @property
    def replay_buffer(self) -> bool:
        """:return: whether the algorithm is off-policy (its checkpoints hold its replay buffer)"""
        return not self.algorithm.on_policy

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

    # -- building ----------------------------------------------------------------------------------

    def validate(self) -> None:
        """
        Check what can only be checked against the env: build a probe env (importing ``env_module``) and,
        for a curiosity method, the curiosity module (then dropped). Called by :meth:`train` before it
        writes anything.

        :raises ValueError: for an env that cannot be made or curiosity arguments the method refuses
        """
        before = process_memory()
        try:
            probe = self.env_fn()
        except TypeError as error:  # gym.make with a keyword argument the env does not take
            raise ValueError(
                f"the env {self.spec.env!r} could not be made with env_kwargs {self.spec.env_kwargs} ({error}): "
                f"pass only the arguments its constructor or gym.make accepts"
            ) from error
        env_bytes = max(process_memory() - before, 0)
        try:
            self._spaces = (probe.observation_space, probe.action_space)
        finally:
            probe.close()
        if not isinstance(self._spaces[1], self.algorithm.actions):
            takers = [name for name in algorithm_names() if isinstance(self._spaces[1], ALGORITHMS[name].actions)]
            raise ValueError(
                f"the env {self.spec.env!r} has a {type(self._spaces[1]).__name__} action space, but "
                f"{self.spec.algo.upper()} takes {self.algorithm.action_names} actions: use --algo "
                f"{' or '.join(takers) or '(none installed takes them)'}"
            )
        self._check_inputs(self._spaces[0])
        self._check_memory(env_bytes)
        if self.uses_curiosity:
            with th.random.fork_rng(devices=[]):
                self._make_curiosity()

    def _check_rollouts(self) -> None:
        """
        :raises ValueError: if an on-policy run's phases are not whole rollouts (``n_steps`` x ``n_envs`` env steps):
            SB3 collects whole rollouts, so a phase would end past its length
        """
        if not self.algorithm.on_policy:
            return
        rollout = int(self.resolved[self.spec.algo]["n_steps"]) * self.spec.n_envs
        for name in ("explore_steps", "total_steps"):
            steps = getattr(self.spec, name)
            if steps % rollout:
                below, above = steps // rollout * rollout, (steps // rollout + 1) * rollout
                raise ValueError(
                    f"{name}={steps} is not a whole number of {self.spec.algo.upper()} rollouts of {rollout} env steps "
                    f"({self.spec.algo}.n_steps x n_envs), which SB3 collects whole: use {below or above}"
                    f"{f' or {above}' if below else ''}, or change {self.spec.algo}.n_steps"
                )

    def _check_memory(self, env_bytes: int) -> None:
        """:raises ValueError: if the run would allocate more memory than the machine has (:mod:`sb3_toc.lab.memory`)"""
        assert self._spaces is not None
        spaces = self._spaces
        curiosity = None
        if self.uses_curiosity:

            def curiosity() -> CuriosityModule:
                return make_curiosity(self.spec.method, *spaces, **curiosity_kwargs(self.resolved))

        with th.random.fork_rng(devices=[]):
            memory = run_memory(*spaces, self.resolved, self.spec.total_steps, self.spec.n_envs, env_bytes, curiosity)
        check_memory(memory, self.spec.total_steps, self.spec.n_envs)

    def _check_inputs(self, space: gym.Space) -> None:
        """:raises ValueError: if the preset reads a key the env's ``Dict`` observation lacks, naming what to use"""
        if not isinstance(space, gym.spaces.Dict):
            return
        keys = list(space.spaces)
        images = image_keys(space)
        policy_input = self.resolved["policy"]["input"]
        missing = []
        if policy_input == "state" and "state" not in keys:
            missing.append("policy.input='state'")
        if policy_input == "image" and not images:
            missing.append("policy.input='image'")
        if self.uses_curiosity and self.resolved["curiosity"]["vision_key"] not in keys:
            missing.append(f"curiosity.vision_key={self.resolved['curiosity']['vision_key']!r}")
        if not missing:
            return
        if "state" in keys and not images and self.spec.preset != "state":
            hint = "it observes a state vector: use the preset 'state' (--preset state), made for such envs"
        elif images and self.spec.preset == "state":
            hint = f"it observes images ({images}): use the preset 'cpu' or 'paper'"
        else:
            hint = "set curiosity.vision_key (and policy.input) to what it observes, with --set GROUP.KEY=VALUE"
        raise ValueError(
            f"the preset {self.spec.preset!r} reads {' and '.join(missing)}, but the env {self.spec.env!r} observes "
            f"the keys {keys}: {hint}"
        )

    def _make_env(self, phase: str, curiosity: CuriosityModule | None, seed: int) -> VecEnv:
        wrapper = CuriosityWrapper if phase == "explore" and curiosity is not None else None
        env = make_vec_env(
            lambda: exact_resume.ResetRecorder(self.env_fn()),
            n_envs=self.spec.n_envs,
            seed=seed,
            wrapper_class=wrapper,
            wrapper_kwargs={"curiosity": curiosity, **wrapper_kwargs(self.resolved)} if wrapper is not None else None,
        )
        # A NaN or inf observation, action or reward stops training where it appears.
        return VecCheckNan(env, raise_exception=True)

    def _make_curiosity(self) -> CuriosityModule:
        if self._spaces is None:
            self.validate()
        assert self._spaces is not None
        curiosity = make_curiosity(self.spec.method, *self._spaces, **curiosity_kwargs(self.resolved))
        set_bf16(curiosity, self.resolved["torch"]["bf16"])
        return curiosity

    def _attach_logger(self, purge_step: int) -> None:
        assert self.model is not None
        self.model.set_logger(tensorboard_logger(str(self.path("tb")), purge_step, self.verbose))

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

    def _log_config(self) -> None:
        assert self.model is not None
        rows = [f"| {key} | {value} |" for key, value in self.config.items() if key != "resolved"]
        rows += [
            f"| {group}.{key} | {value} |" for group, values in self.resolved.items() for key, value in values.items()
        ]
        table = "| parameter | value |\n| --- | --- |\n" + "\n".join(rows)
        self.model.logger.record("config", table, exclude=("stdout", "log", "json", "csv"))
        self.model.logger.dump(self.model.num_timesteps)

    def _learn(self, phase: str, until: int, callbacks: list[BaseCallback]) -> None:
        """Train to ``until`` steps and write the phase's last checkpoint."""
        assert self.model is not None
        self.metrics_callback = MetricsCallback(
            prefix=phase,
            csv_path=str(self.path(METRICS_FILE)),
            heatmap_path=str(self.path(heatmap_file(phase))),
            **self.metrics_kwargs,
        )
        everything = CallbackList(
            [*callbacks, self.metrics_callback, PhaseCheckpointCallback(self, phase, self.checkpoint_freq)]
        )
        steps = until - self.model.num_timesteps
        self._trained = True  # from here a failed start leaves its files: its steps' metrics, a resume "from the start"
        if steps > 0:
            try:
                self.model.learn(steps, callback=everything, reset_num_timesteps=False, progress_bar=self.progress_bar)
            except RunStopped:
                assert self.env is not None
                self.env.close()
                raise
            self.save_checkpoint(phase)
        else:
            # Nothing to train: bind the callbacks anyway, so that the state they restore (the reward ledger, the
            # heat maps) is what a checkpoint saves; resumed from the phase's last checkpoint, that one holds it.
            everything.init_callback(self.model)
            saved = self.checkpoint_state()
            if saved is None or (saved["phase"], saved["num_timesteps"]) != (phase, self.model.num_timesteps):
                self.save_checkpoint(phase)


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
    keep_checkpoint: bool = True,
    algo: str = "sac",
    env_wrappers: list[str] | None = None,
) -> BaseAlgorithm:
    """
    Explore with the intrinsic reward, then adapt to the task reward (see the module docstring).

    .. code-block:: python

        model = explore_then_adapt("MiniTouch/Pushing-v1", "runs/pushing_toc_0", method="toc",
                                   explore_steps=50_000, total_steps=100_000)

    :param env: a Gymnasium env id, or a function that builds the env (then give ``env_name``)
    :param run_dir: the run folder (refused if it holds a run, unless ``resume``)
    :param method: ``"sac"``, ``"toc"``, ``"toc-pure"``, ``"toc-future"``, ``"icm"``, ``"rnd"``, ``"disagreement"``
    :param explore_steps: env steps of the exploration phase
    :param total_steps: env steps of both phases
    :param seed: the seed
    :param preset: ``"cpu"``, ``"paper"`` or ``"state"``
    :param overrides: ``"group.key"`` -> value changes to the preset (:func:`sb3_toc.lab.presets.resolve_config`)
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
    :param metrics_kwargs: extra arguments of :class:`~sb3_toc.lab.MetricsCallback`
    :param verbose: SB3 verbosity
    :param keep_checkpoint: keep ``checkpoint/`` once the run has finished (see :class:`TwoPhaseRun`)
    :param algo: the algorithm (:mod:`sb3_toc.lab.algorithms`: ``"sac"``, the paper's, ``"td3"``, ``"ppo"``,
        ``"a2c"``, ``"dqn"``, ``"qrdqn"``); with another than SAC, ``method=algo`` is the run without curiosity
    :param env_wrappers: ``"module:Class"`` wrappers applied to an env id's env, in order
    :return: the trained model
    :raises RunStopped: if a stop was requested (``sb3-toc stop``) while it trained: go on with ``resume=True``
    """
    if callable(env):
        if env_kwargs or env_module or env_wrappers:
            raise ValueError(
                "env_kwargs, env_module and env_wrappers apply to env ids: give your env function what it needs"
            )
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
        algo=algo,
        env_wrappers=list(env_wrappers or []),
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
        keep_checkpoint=keep_checkpoint,
    )
    return run.train(resume=resume)
