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

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_toc.lab.phases import TwoPhaseRun
from sb3_toc.lab.spec import RunSpec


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
    :param keep_checkpoint: keep ``checkpoint/`` once the run has finished (:class:`~sb3_toc.lab.phases.TwoPhaseRun`)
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
