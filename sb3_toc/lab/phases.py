"""
:class:`TwoPhaseRun`: one run of the paper's two phases in a run folder, read top to bottom as the run it is:
:meth:`~TwoPhaseRun.train` explores (:meth:`~TwoPhaseRun.explore`), switches and adapts
(:meth:`~TwoPhaseRun.adapt`), or resumes from the run folder's latest checkpoint. Its checks are
:class:`~sb3_toc.lab.run_checks.RunChecks`', its checkpoints and exact-resume state
:class:`~sb3_toc.lab.run_resume.RunResume`'s, the checkpoint and stop callback
:class:`~sb3_toc.lab.phase_checkpoint.PhaseCheckpointCallback`. What the phases do, the run folder's files and the
seeding: :mod:`sb3_toc.lab.two_phase`, whose :func:`~sb3_toc.lab.two_phase.explore_then_adapt` builds a run.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv

import sb3_toc.lab.exact_resume as exact_resume
from sb3_toc.callback import CuriosityCallback
from sb3_toc.curiosity import CuriosityModule, make_curiosity
from sb3_toc.lab.algorithms import algorithm
from sb3_toc.lab.builders import curiosity_kwargs, make_curiosity_callback, make_model, wrapper_kwargs
from sb3_toc.lab.metrics_callback import MetricsCallback
from sb3_toc.lab.phase_checkpoint import PhaseCheckpointCallback, RunStopped
from sb3_toc.lab.presets import Config, apply_torch_settings
from sb3_toc.lab.provenance import read_versions, record_version
from sb3_toc.lab.run_checks import RunChecks
from sb3_toc.lab.run_folder import (
    CONFIG_FILE,
    CURIOSITY_FILE,
    METRICS_FILE,
    SWITCH,
    RunFolder,
    StopRequests,
    final_model,
    heatmap_file,
    load_file,
    save_model_atomic,
    verify_checkpoint,
)
from sb3_toc.lab.run_resume import RunResume
from sb3_toc.lab.spec import RunSpec, check_device, run_config, segment_seed
from sb3_toc.lab.switch import relabel_with_task_reward, set_adapt_hyperparameters
from sb3_toc.lab.tensorboard import tensorboard_logger
from sb3_toc.networks import set_bf16
from sb3_toc.wrapper import CuriosityWrapper

__all__ = [
    "PhaseCheckpointCallback",
    "RunStopped",
    "TwoPhaseRun",
    "relabel_with_task_reward",
    "set_adapt_hyperparameters",
]


class TwoPhaseRun(RunChecks, RunResume):
    """
    One run of :func:`~sb3_toc.lab.two_phase.explore_then_adapt` in a run folder (:mod:`sb3_toc.lab.two_phase` says
    what it does). Built by that function; exposed for tests and for the command line.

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
            self.switch()
        if prepare is not None:
            prepare()
        self._attach_logger(purge_step=int(state["num_timesteps"]) + 1)
        self._learn("adapt", self.spec.total_steps, [])
        save_model_atomic(self.model, final_model(self.run_dir))
        self.env.close()
        self.drop_checkpoint()
        return self.model

    def switch(self) -> None:
        """
        The switch to the task, on the model reloaded from the switch files: relabel its replay buffer with the
        task reward recorded in the reward ledger (off-policy algorithms), and set the downstream phase's learning
        rate (``adapt.learning_rate``; ``None``: the algorithm's own) and SAC's entropy coefficient
        (``adapt.ent_coef``).
        """
        if self.replay_buffer:
            relabel_with_task_reward(self.model, self.path(SWITCH, CURIOSITY_FILE))
        adapt = self.resolved["adapt"]
        learning_rate = adapt["learning_rate"]
        if learning_rate is None:  # the algorithm's own
            learning_rate = self.resolved[self.spec.algo]["learning_rate"]
        set_adapt_hyperparameters(self.model, adapt.get("ent_coef", "auto"), learning_rate)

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

    # -- building ----------------------------------------------------------------------------------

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
