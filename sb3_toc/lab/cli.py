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

from sb3_toc.lab.branch import branch_name, branch_run, branch_spec
from sb3_toc.lab.cli_parser import build_parser, parse_overrides
from sb3_toc.lab.evaluation import evaluate_run, find_model, load_run_spec
from sb3_toc.lab.phases import RunStopped, TwoPhaseRun
from sb3_toc.lab.presets import PRESETS, resolve_config
from sb3_toc.lab.provenance import code_version
from sb3_toc.lab.run_folder import request_stop, write_text_atomic
from sb3_toc.lab.schema import GROUPS
from sb3_toc.lab.spec import RunSpec, default_env_module, env_module_option, run_name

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
    from sb3_toc.lab.report import REPORT_METRICS, report, report_figure
    from sb3_toc.lab.run_reader import LeftOutRunWarning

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
    parser = build_parser()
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
