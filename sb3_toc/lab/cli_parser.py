"""
What the ``sb3-toc`` command line accepts: every subcommand, its options and their help (:func:`build_parser`), and
``--set``'s values (:func:`parse_overrides`). What each subcommand does is :mod:`sb3_toc.lab.cli`'s.
"""

from __future__ import annotations

import argparse
import json
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_toc.curiosity import FEATURE_TYPES
from sb3_toc.lab.algorithms import algorithm_names
from sb3_toc.lab.evaluation import FIRST_EPISODE_SEED
from sb3_toc.lab.presets import PRESETS
from sb3_toc.lab.schema import GROUPS, CuriositySettings
from sb3_toc.lab.spec import TRAIN_METHODS
from sb3_toc.version import __version__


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


CURIOSITY_HELP = CuriositySettings.help()


def settings_epilog(width: int = 100) -> str:
    """:return: the settings ``--set`` takes, group by group, from the schema (:mod:`sb3_toc.lab.schema`)"""
    lines = ["settings (--set GROUP.KEY=VALUE; sb3-toc presets NAME [--algo ALGO] prints each one's value and help):"]
    for name, group in GROUPS.items():
        lines += textwrap.wrap(
            ", ".join(group.help()), width, initial_indent=f"  {name}: ", subsequent_indent=" " * (len(name) + 4)
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of every subcommand, its options and their help"""
    parser = argparse.ArgumentParser(prog="sb3-toc", description="Touch-based curiosity for Stable-Baselines3.")
    parser.add_argument("--version", action="version", version=f"sb3-toc {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser(
        "train",
        help="two-phase training: explore with curiosity, then adapt to the task",
        epilog=settings_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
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
        help=f"{CURIOSITY_HELP['features']} (as --set curiosity.features=...)",
    )
    train.add_argument(
        "--forward-weight",
        type=float,
        default=None,
        help=f"{CURIOSITY_HELP['forward_weight']} (as --set curiosity.forward_weight=...)",
    )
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
        "(what results/state/collect_runs.py copies from a finished run)",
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
