"""
The ``sb3-toc`` command line (also ``python -m sb3_toc``).

.. code-block:: text

    sb3-toc train --env MiniTouch/Pushing-v3 --method toc --explore-steps 50000 --total-steps 100000 \\
        --seed 0 --logdir runs/
    sb3-toc train ... --resume                 # go on from the run's latest checkpoint
    sb3-toc train --algo ppo --method rnd --env MiniGrid-DoorKey-8x8-v0 --env-module minigrid \\
        --env-wrapper minigrid.wrappers:ImgObsWrapper --explore-steps 102400 --total-steps 204800
    sb3-toc evaluate runs/Pushing-v3__toc__0 --episodes 20 [--video pushing.gif]
    sb3-toc plot runs/Playing-v3__* --out playing.png
    sb3-toc sweep results/archive/playing.yaml [--address ADDRESS] [--max-concurrent N] [--done DIR] [--dry-run]
    sb3-toc report runs/sweeps/playing          # summary.csv and summary.md (IQM, 95% CIs, P(improvement))

``train`` writes the run to ``<logdir>/<env>__<method>__<seed>`` (``<env>__<algo>-<method>__<seed>`` with another
``--algo`` than SAC; ``--run-name`` to choose another name; see :mod:`sb3_toc.lab` for its contents). Every value of
the preset can be changed with ``--set group.key=value`` (``--set sac.batch_size=128 --set adapt.ent_coef=auto``;
values are read as JSON, else kept as strings); ``sb3-toc presets [--algo ALGO]`` prints them. A missing optional
package is named with the extra that installs it (:data:`MODULE_EXTRAS`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

from sb3_toc.curiosity import FEATURE_TYPES
from sb3_toc.lab.algorithms import algorithm_names
from sb3_toc.lab.branch import branch_name, branch_run, branch_spec
from sb3_toc.lab.evaluation import FIRST_EPISODE_SEED, evaluate_run, find_model, load_run_spec
from sb3_toc.lab.phases import RunStopped, TwoPhaseRun
from sb3_toc.lab.presets import GROUPS, PRESETS, resolve_config
from sb3_toc.lab.provenance import code_version
from sb3_toc.lab.run_folder import request_stop, write_text_atomic
from sb3_toc.lab.spec import TRAIN_METHODS, RunSpec, default_env_module, env_module_option, run_name
from sb3_toc.version import __version__

#: The packages the commands import only when they need them: module -> (the package that pip installs, the extra of
#: setup.cfg that brings it; ``""``: a requirement of sb3-toc itself). An ``ImportError`` of one names the install.
MODULE_EXTRAS: Mapping[str, tuple[str, str]] = MappingProxyType(
    {
        "matplotlib": ("matplotlib", "plots"),
        "imageio": ("imageio", "video"),
        "ray": ("ray", "sweep"),
        "yaml": ("pyyaml", "sweep"),
        "rl_zoo3": ("rl_zoo3", "zoo"),
        "sb3_contrib": ("sb3-contrib", "contrib"),
        "pybullet": ("pybullet", "minitouch"),
        "pybullet_data": ("pybullet", "minitouch"),
        "minigrid": ("minigrid", "minigrid"),
        "scipy": ("scipy", ""),
    }
)


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """
    :param items: ``"group.key=value"`` strings
    :return: ``{"group.key": value}`` with each value read as JSON if it parses (numbers, ``null``,
        lists), else as a string
    :raises ValueError: for an item without ``=``
    """
    overrides: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects group.key=value (e.g. sac.batch_size=128), got {item!r}")
        try:
            overrides[key] = json.loads(text)
        except json.JSONDecodeError:
            overrides[key] = text
    return overrides


#: The help of ``--checkpoint-freq`` and ``--keep-checkpoint`` (train and branch; a grid file's keys of those names).
CHECKPOINT_HELP = "env steps between checkpoints (one env: the first episode end from then on, for an exact resume)"
KEEP_HELP = (
    "keep checkpoint/ once the run has finished (the default); --no-keep-checkpoint removes it then: it holds the "
    "final model again and the last replay buffer (its filled slots: 0.7 GB once the cpu preset's 100k are filled), "
    "which nothing reads once final/ exists"
)

#: The help of ``--set`` (train).
SET_HELP = (
    "change a value of the preset (repeatable; the value is read as JSON, else as a string; sb3-toc presets prints "
    "the keys), e.g. --set sac.batch_size=128"
)
#: The help of ``--no-progress-bar`` and ``--verbose`` (train and branch).
NO_PROGRESS_HELP = "do not show SB3's progress bar"
VERBOSE_HELP = "SB3's verbosity: 0 quiet (the default), 1 its training log, 2 debug"

#: The help of ``--include-unfinished`` (report and plot).
UNFINISHED_HELP = (
    "also count the part-way runs (no whole final/model.zip; in a results folder, no evaluation.json of it and rows "
    "short of the total steps), marked as such; by default they are left out, each named in a warning"
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-toc", description="Touch-based curiosity for Stable-Baselines3.")
    parser.add_argument("--version", action="version", version=f"sb3-toc {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="two-phase training: explore with curiosity, then adapt to the task")
    train.add_argument(
        "--env",
        required=True,
        help="Gymnasium env id, e.g. MiniTouch/Opening-v3 (camera) or MiniTouch/OpeningState-v3 (state vector)",
    )
    train.add_argument(
        "--algo",
        default="sac",
        choices=algorithm_names(),
        help="the RL algorithm (default sac, the paper's); td3 and sac take continuous actions, dqn and qrdqn "
        "discrete ones, ppo and a2c either (on-policy: no replay buffer; the downstream phase keeps the policy)",
    )
    train.add_argument(
        "--method",
        default="toc",
        choices=[*dict.fromkeys([*TRAIN_METHODS, *algorithm_names()])],
        help="the exploration phase's curiosity: toc (touch-based; toc-pure and toc-future its variants), the "
        "baselines icm, rnd, disagreement, re3 and e3b, or the algorithm's own name (sac, ppo, ...) for none (both "
        "phases on the task reward)",
    )
    train.add_argument("--explore-steps", type=int, required=True, help="env steps of the exploration phase")
    train.add_argument("--total-steps", type=int, required=True, help="env steps of both phases")
    train.add_argument("--seed", type=int, default=0, help="seed of the model and the envs (default 0)")
    train.add_argument("--logdir", default="runs", help="folder of the run folders")
    train.add_argument(
        "--run-name",
        default=None,
        help="run folder name (default <env>__<method>__<seed>, <env>__<algo>-<method>__... for another algo than sac)",
    )
    train.add_argument(
        "--preset",
        default="cpu",
        choices=list(PRESETS),
        help="the settings (sb3-toc presets NAME prints them): cpu and paper read images, state a state vector",
    )
    train.add_argument("--set", dest="overrides", action="append", default=[], metavar="GROUP.KEY=VALUE", help=SET_HELP)
    train.add_argument(
        "--features",
        default=None,
        choices=FEATURE_TYPES,
        help="the curiosity encoder: learned by the method's objective, frozen random, or trained by inverse dynamics "
        "(default: the method's)",
    )
    train.add_argument("--forward-weight", type=float, default=None, help="ToC's lambda in [0, 1]")
    train.add_argument("--n-envs", type=int, default=1, help="envs stepped together in one process (default 1)")
    train.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    train.add_argument("--checkpoint-freq", type=int, default=10_000, help=CHECKPOINT_HELP)
    train.add_argument("--keep-checkpoint", action=argparse.BooleanOptionalAction, default=True, help=KEEP_HELP)
    train.add_argument("--resume", action="store_true", help="continue the run folder from its latest checkpoint")
    train.add_argument(
        "--env-kwargs",
        type=json.loads,
        default={},
        help="JSON keyword arguments of gym.make, e.g. '{\"max_episode_steps\": 100}'",
    )
    train.add_argument(
        "--env-module",
        default=None,
        help="module (a name, or a .py file) imported first to register the env (default: minitouch_envs for "
        "MiniTouch/ ids, else none)",
    )
    train.add_argument(
        "--env-wrapper",
        dest="env_wrappers",
        action="append",
        default=[],
        metavar="MODULE:CLASS",
        help="a Gymnasium wrapper applied to the env (repeatable, in order), e.g. minigrid.wrappers:ImgObsWrapper for "
        "MiniGrid's image alone",
    )
    train.add_argument("--no-progress-bar", action="store_true", help=NO_PROGRESS_HELP)
    train.add_argument("-v", "--verbose", type=int, default=0, help=VERBOSE_HELP)

    branch = commands.add_parser(
        "branch", help="train a run's downstream phase again from its switch, with other adapt.* settings"
    )
    branch.add_argument("source", help="a run folder whose exploration has finished")
    branch.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="adapt.KEY=VALUE",
        help="change a downstream setting (repeatable; sb3-toc presets prints them), e.g. --set adapt.ent_coef=auto",
    )
    branch.add_argument("--total-steps", type=int, default=None, help="env steps of both phases (default: source's)")
    branch.add_argument("--logdir", default=None, help="folder of the new run folder (default: the source's)")
    branch.add_argument("--run-name", default=None, help="folder name (default <source>__<key>=<value>...)")
    branch.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    branch.add_argument("--checkpoint-freq", type=int, default=10_000, help=CHECKPOINT_HELP)
    branch.add_argument("--keep-checkpoint", action=argparse.BooleanOptionalAction, default=True, help=KEEP_HELP)
    branch.add_argument("--resume", action="store_true", help="go on with the branch made earlier in that folder")
    branch.add_argument("--no-progress-bar", action="store_true", help=NO_PROGRESS_HELP)
    branch.add_argument("-v", "--verbose", type=int, default=0, help=VERBOSE_HELP)

    evaluate = commands.add_parser("evaluate", help="evaluate a run's policy (its mean action; --stochastic samples)")
    evaluate.add_argument("run_dir", help="a run folder (its final model, else its latest checkpoint)")
    evaluate.add_argument("--episodes", type=int, default=10, help="evaluation episodes (default 10)")
    evaluate.add_argument("--seed", type=int, default=FIRST_EPISODE_SEED, help="seed of the first evaluation episode")
    evaluate.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    evaluate.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    evaluate.add_argument("--video", default=None, help="also record episodes to this .gif (or .mp4) file")
    evaluate.add_argument("--video-episodes", type=int, default=1, help="episodes in the video")
    evaluate.add_argument("--out", default=None, help="also write the figures to this JSON file")

    plot = commands.add_parser("plot", help="mean and a band across seeds per method over training steps")
    plot.add_argument("run_dirs", nargs="+", help="run folders or folders of run folders (a sweep)")
    plot.add_argument("--out", required=True, help="PNG file to write")
    plot.add_argument(
        "--metrics", nargs="+", default=None, help="metrics to plot, or 'all' (default: the paper's four)"
    )
    plot.add_argument("--bins", type=int, default=20, help="number of step bins")
    plot.add_argument(
        "--band",
        choices=["std", "bootstrap"],
        default="std",
        help="the band around each mean: one std across seeds, or the 95%% bootstrap interval of the mean",
    )
    plot.add_argument("--include-unfinished", action="store_true", help=UNFINISHED_HELP)

    sweep = commands.add_parser("sweep", help="a grid of runs from a YAML file, on Ray (the sweep extra)")
    sweep.add_argument("grid", help="the grid file: YAML, or JSON for a .json file (see sb3_toc.lab.sweep)")
    sweep.add_argument("--address", default=None, help="a Ray cluster's address (default: a local Ray)")
    sweep.add_argument("--max-concurrent", type=int, default=None, help="at most this many runs at a time")
    sweep.add_argument(
        "--done",
        default=None,
        metavar="DIR",
        help="a results folder: also skip the runs committed there, DIR/<run folder name> holding the run's "
        "config.json (the same configuration, else an error), metrics.csv and the evaluation.json of its final model "
        "(what results/collect_runs.py copies from a finished run)",
    )
    sweep.add_argument(
        "--dry-run",
        action="store_true",
        help="list the runs and their env steps (and, with --done, which are committed and skipped), check that this "
        "machine has the resources each run asks for (with --address, the sweep checks the cluster's nodes as it "
        "starts), train nothing",
    )
    sweep.add_argument(
        "--progress-interval",
        type=float,
        default=60.0,
        help="seconds between progress lines, from 1 to 86400 (a day; default 60)",
    )

    report = commands.add_parser("report", help="mean, median, IQM with 95%% CIs and P(improvement) over SAC")
    report.add_argument("run_dirs", nargs="+", help="run folders or folders of run folders (a sweep)")
    report.add_argument("--out", default=None, help="folder for summary.csv / summary.md (default: the first)")
    report.add_argument("--metrics", nargs="+", default=None, help="metrics to report (default: the paper's)")
    report.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    report.add_argument(
        "--figure",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also draw learning_curves.png: each metric per method with its 95%% bootstrap band (needs matplotlib)",
    )
    report.add_argument("--include-unfinished", action="store_true", help=UNFINISHED_HELP)

    stop = commands.add_parser(
        "stop",
        help="ask the runs training in run folders, or in a sweep's folder, to write a checkpoint at their next "
        "episode end and stop (a sweep then starts no more runs); they resume with --resume or the same sweep",
    )
    stop.add_argument("folders", nargs="+", type=Path, help="run folders, or the folders holding a sweep's runs")

    presets = commands.add_parser("presets", help="print the presets' values")
    presets.add_argument("name", nargs="?", choices=list(PRESETS), help="the preset to print (default: all)")
    presets.add_argument(
        "--algo", default="sac", choices=algorithm_names(), help="the algorithm whose settings to print (default sac)"
    )
    return parser


def _train(args: argparse.Namespace) -> None:
    spec = RunSpec(
        env=args.env,
        method=args.method,
        explore_steps=args.explore_steps,
        total_steps=args.total_steps,
        seed=args.seed,
        preset=args.preset,
        overrides=parse_overrides(args.overrides),
        features=args.features,
        forward_weight=args.forward_weight,
        n_envs=args.n_envs,
        env_kwargs=args.env_kwargs,
        env_module=env_module_option(default_env_module(args.env) if args.env_module is None else args.env_module),
        algo=args.algo,
        env_wrappers=list(args.env_wrappers),
    )
    name = run_name(args.env, args.method, args.seed, args.algo) if args.run_name is None else args.run_name
    _check_folder_name(name)
    run_dir = Path(args.logdir) / name
    run = TwoPhaseRun(
        spec,
        run_dir,
        device=args.device,
        checkpoint_freq=args.checkpoint_freq,
        progress_bar=not args.no_progress_bar,
        verbose=args.verbose,
        keep_checkpoint=args.keep_checkpoint,
    )
    # The checks that need the env, and the folder's, before the folder is named: a refused run prints no folder it
    # never makes. train() checks again (about 0.1 s: the env's modules are imported by then).
    run.validate()
    if not args.resume:
        run.folder.refuse_fresh_start()
    if not args.resume or run.folder.holds_run():  # else train() refuses: nothing to resume
        print(f"run folder: {run_dir}")
    try:
        model = run.train(resume=args.resume)
    except RunStopped as stopped:
        print(f"stopped: {stopped}; go on with the same command and --resume")
        return
    print(f"done: {model.num_timesteps} env steps; TensorBoard: tensorboard --logdir {run_dir / 'tb'}")


def _branch(args: argparse.Namespace) -> None:
    source = Path(args.source)
    overrides = parse_overrides(args.overrides)
    name = branch_name(source, overrides, args.total_steps) if args.run_name is None else args.run_name
    _check_folder_name(name)
    run_dir = Path(args.logdir if args.logdir is not None else source.parent) / name
    branch_spec(source, overrides, args.total_steps)  # the source and the changes, checked before the folder is named
    print(f"run folder: {run_dir}")
    try:
        model = branch_run(
            source,
            run_dir,
            overrides,
            total_steps=args.total_steps,
            resume=args.resume,
            device=args.device,
            checkpoint_freq=args.checkpoint_freq,
            progress_bar=not args.no_progress_bar,
            verbose=args.verbose,
            keep_checkpoint=args.keep_checkpoint,
        )
    except RunStopped as stopped:
        print(f"stopped: {stopped}; go on with the same command and --resume")
        return
    print(f"done: {model.num_timesteps} env steps; TensorBoard: tensorboard --logdir {run_dir / 'tb'}")


def _stop(args: argparse.Namespace) -> None:
    for folder in args.folders:
        print(f"asked the runs in {folder} to stop at their next episode end: {request_stop(folder)}")


def _check_folder_name(name: str) -> None:
    if name in ("", ".", "..") or any(separator in name for separator in ("/", "\\", os.sep)):
        raise ValueError(f"--run-name must be a folder name inside --logdir, without '/' or '..', got {name!r}")


def _evaluate(args: argparse.Namespace) -> None:
    result = evaluate_run(
        args.run_dir, episodes=args.episodes, seed=args.seed, deterministic=not args.stochastic, device=args.device
    )
    success_keys = ("success_rate", "success_rate_low", "success_rate_high", "mean_steps_to_success")
    for key, value in result.items():
        if key == "reports_success" or (key in success_keys and not result["reports_success"]):
            continue
        print(f"{key}: {'nan' if math.isnan(value) else f'{value:g}'}")
    if not result["reports_success"]:
        print("success: none of the env's steps reports one (no info['is_success']), so no success rate")
    if args.out:
        model = find_model(args.run_dir).relative_to(args.run_dir).as_posix()  # final/ or checkpoint/
        settings = {
            "run_dir": str(args.run_dir),
            "model": model,
            "seed": args.seed,
            "deterministic": not args.stochastic,
            "code": code_version(),
        }
        write_text_atomic(args.out, json.dumps({**settings, **result}, indent=2, allow_nan=True) + "\n")
    if args.video:
        from sb3_toc.lab.video import FORCE_KEY, record_video

        frames, touch = record_video(
            args.run_dir,
            args.video,
            load_run_spec(args.run_dir).make_env,
            episodes=args.video_episodes,
            seed=args.seed,
            deterministic=not args.stochastic,
            device=args.device,
        )
        print(f"wrote {args.video} ({frames} frames)")
        if not touch:
            print(f"touch: the env gives no reading (info[{FORCE_KEY!r}]), so the video shows its camera alone")


def _plot(args: argparse.Namespace) -> None:
    from sb3_toc.lab.plotting import plot_runs

    path = plot_runs(
        args.run_dirs,
        args.out,
        metrics=args.metrics,
        bins=args.bins,
        band=args.band,
        include_unfinished=args.include_unfinished,
    )
    print(f"wrote {path}")


def _sweep(args: argparse.Namespace) -> int:
    from sb3_toc.lab.sweep import sweep

    result = sweep(
        args.grid,
        address=args.address,
        max_concurrent=args.max_concurrent,
        dry_run=args.dry_run,
        progress_interval=args.progress_interval,
        print_fn=lambda line: print(line, flush=True),
        done=args.done,
    )
    if result.failed:
        print(f"{len(result.failed)} run(s) failed: {sorted(result.failed)}", file=sys.stderr)
        return 1
    if result.stopped or result.not_started:
        print(
            f"stopped on request: {len(result.stopped)} run(s) stopped, {len(result.not_started)} not started; run the "
            f"same command to go on"
        )
    return 0


def _report(args: argparse.Namespace) -> None:
    from sb3_toc.lab.plotting import LeftOutRunWarning
    from sb3_toc.lab.report import REPORT_METRICS, report, report_figure

    metrics = REPORT_METRICS if args.metrics is None else args.metrics
    unfinished = args.include_unfinished
    for path in report(args.run_dirs, out_dir=args.out, metrics=metrics, reps=args.reps, include_unfinished=unfinished):
        print(f"wrote {path}")
    if args.figure:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LeftOutRunWarning)  # the same folders the table named
                figure = report_figure(args.run_dirs, out_dir=args.out, metrics=metrics, include_unfinished=unfinished)
            print(f"wrote {figure}")
        except ImportError:
            print('no learning curves: matplotlib is not installed (pip install -e ".[plots]")')


def _presets(args: argparse.Namespace) -> None:
    for name in [args.name] if args.name else list(PRESETS):
        print(f"[{name}] (algo {args.algo})")
        for group, values in resolve_config(name, algo=args.algo).items():
            help_lines = GROUPS[group].help()
            for key, value in values.items():
                print(f"{group}.{key} = {json.dumps(value)}  # {help_lines[key]}")


def missing_package_message(error: ImportError) -> str:
    """
    :param error: an ``ImportError`` a command raised (or one raised from it, e.g. with the name of what needs it)
    :return: for a package of :data:`MODULE_EXTRAS` that is not installed, the import's error with the package and
        the ``pip install`` that brings it; else (or if it names one already) the error's message as it is
    """
    if "pip install" in str(error):  # it says already what to install (e.g. the sweep's own message)
        return str(error)
    cause: BaseException | None = error
    while cause is not None:
        module = (getattr(cause, "name", None) or "").partition(".")[0]
        if isinstance(cause, ModuleNotFoundError) and module in MODULE_EXTRAS:
            package, extra = MODULE_EXTRAS[module]
            if not extra:
                return f"{cause}: {package} is a requirement of sb3-toc; install it with pip install -e ."
            return f'{cause}: {package} comes with the {extra} extra; install it with pip install -e ".[{extra}]"'
        cause = cause.__cause__
    return str(error)


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the command line.

    :param argv: the arguments (``None``: ``sys.argv[1:]``)
    :return: the exit status: 2 for a bad argument or a damaged run folder, 1 for a NaN or inf in training, a
        sweep with a failed run, a sweep whose Ray did not start, or a fault of the machine (a folder that cannot be
        written, a full disk: an ``OSError``), the error on stderr in one line
    """
    parser = _parser()
    args = parser.parse_args(argv)
    commands = {
        "train": _train,
        "branch": _branch,
        "evaluate": _evaluate,
        "plot": _plot,
        "sweep": _sweep,
        "report": _report,
        "stop": _stop,
        "presets": _presets,
    }
    try:
        status = commands[args.command](args)
    except ImportError as error:  # a missing extra
        parser.exit(2, f"sb3-toc {args.command}: error: {missing_package_message(error)}\n")
    except (ValueError, FileExistsError, FileNotFoundError) as error:
        parser.exit(2, f"sb3-toc {args.command}: error: {error}\n")
    except FloatingPointError as error:
        parser.exit(1, f"sb3-toc {args.command}: training stopped: {error}\n")
    except ConnectionError as error:  # a sweep's Ray that did not start or could not be reached
        parser.exit(1, f"sb3-toc {args.command}: error: {error}\n")
    except OSError as error:  # the machine's fault: a read-only folder, a full disk, ...
        where = f" ({error.filename})" if getattr(error, "filename", None) else ""
        parser.exit(
            1,
            f"sb3-toc {args.command}: error: {error.strerror or error}{where}: check that the folder can be written "
            f"(not a file, not read-only, disk space) and retry\n",
        )
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
