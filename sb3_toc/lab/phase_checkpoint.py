"""
The checkpoints a two-phase run writes while it trains, and its stop on request: :class:`PhaseCheckpointCallback`
and :class:`RunStopped` (the run folder's files: :mod:`sb3_toc.lab.run_folder`; what a checkpoint holds for an exact
resume: :mod:`sb3_toc.lab.exact_resume`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_toc.lab.run_folder import StopRequests


class CheckpointedRun(Protocol):
    """What the callback needs of the run it checkpoints (:class:`~sb3_toc.lab.TwoPhaseRun` is one)."""

    run_dir: Path
    stop_requests: StopRequests

    def save_checkpoint(self, phase: str, exact: bool = False) -> bool:
        """Write the latest checkpoint of ``phase``; :return: whether it holds the random state (an exact resume)"""
        ...

    def restore_random_state(self, env: VecEnv) -> None:
        """Put back a resumed checkpoint's random state when ``learn()`` starts (nothing for a fresh segment)."""
        ...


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

    def __init__(self, run: CheckpointedRun, phase: str, save_freq: int) -> None:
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
