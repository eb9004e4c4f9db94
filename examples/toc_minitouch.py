"""A ToC exploration run on a MiniTouch task: a few minutes that learn, a table of early against late, a picture.

    python examples/toc_minitouch.py                       # Playing, 5,000 steps, about 2-3 minutes on 2 cores
    python examples/toc_minitouch.py --env MiniTouch/OpeningState-v3   # state observations, the state preset
    tensorboard --logdir runs

SAC learns from the intrinsic reward alone (the paper's exploration phase); the task reward is kept in
``info["extrinsic_reward"]`` and never used. Networks, batch sizes and update ratios are the ``--preset``'s
(``sb3_toc.lab.presets``: by default ``cpu`` for the image ids and ``state``, the paper's SAC table on MLPs, for
the state-observation ids such as ``MiniTouch/OpeningState-v3``), with SAC and the curiosity module learning from
step 500 so that a short run trains, and the stored intrinsic rewards refreshed every 1,000 steps. Besides SB3's
and the curiosity module's TensorBoard logs (``curiosity/touch_loss``, ``curiosity/forward_loss``,
``curiosity/intrinsic_reward_mean``, ...), the run logs the paper's metrics per episode
(``explore/touch_interaction``, ``explore/touch_contacts``, ...), heat maps of the object and hand positions, and
``explore/contact_rate`` (the share of steps touching the object) and ``explore/at_bound_rate`` (the share of
steps with the hand within 1 cm of an x-y bound of the workspace).

At the end it prints what it measured over the first and the last quarter of the run, and writes next to the
TensorBoard logs ``metrics.csv`` (one row per episode), ``heatmaps_explore.npz`` and ``summary.png`` (learning
curves and heat maps; needs matplotlib: ``pip install -e ".[plots]"``). At this scale the curiosity module's
losses fall and the stored intrinsic reward with them; whether the policy touches the cube more than chance is
what ``results/archive/README.md`` measures at 30k steps (it does not). ``--device auto`` uses CUDA when present.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed

import minitouch_envs
from sb3_toc import METHODS, CuriosityWrapper, make_curiosity
from sb3_toc.lab import MetricsCallback
from sb3_toc.lab.builders import curiosity_kwargs, make_curiosity_callback, make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config

#: The curiosity losses traced over the run (those the method logs).
LOSSES = ("touch_loss", "forward_loss", "inverse_loss", "loss")
#: Logged loss values per point of the picture's running mean.
SMOOTHING = 25


class Trace(BaseCallback):
    """
    Per env step: whether the robot touched the object (``info["contact"]``) and whether the hand was within
    ``margin`` metres of an x-y bound of its workspace (``results/archive/downstream/policy_probe.py``'s measure);
    per rollout: the curiosity losses last logged. Logs the recent shares as ``explore/contact_rate`` and
    ``explore/at_bound_rate``.
    """

    def __init__(self, margin: float = 0.01) -> None:
        super().__init__()
        self.margin = margin
        self.contact: list[bool] = []
        self.at_bound: list[bool] = []
        self.losses: dict[str, list[tuple[int, float]]] = {name: [] for name in LOSSES}

    def _init_callback(self) -> None:
        task = self.training_env.get_attr("task", indices=[0])[0]
        self._low, self._high = np.asarray(task.hand_low)[:2], np.asarray(task.hand_high)[:2]

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            self.contact.append(bool(info.get("contact", False)))
            hand = np.asarray(info["ee_position"])[:2]
            self.at_bound.append(bool(np.any((hand - self._low < self.margin) | (self._high - hand < self.margin))))
        return True

    def _on_rollout_end(self) -> None:
        for name in LOSSES:
            value = self.logger.name_to_value.get(f"curiosity/{name}")
            if value is not None and (not self.losses[name] or self.losses[name][-1][0] != self.num_timesteps):
                self.losses[name].append((self.num_timesteps, float(value)))
        if self.contact:
            self.logger.record("explore/contact_rate", float(np.mean(self.contact[-1000:])))
            self.logger.record("explore/at_bound_rate", float(np.mean(self.at_bound[-1000:])))


def _quarter_means(pairs: list[tuple[int, float]], edges: tuple[int, int]) -> tuple[float, float]:
    """Means of the values logged in the first quarter (steps <= edges[0]) and the last (steps > edges[1])."""
    early = [value for step, value in pairs if step <= edges[0]]
    late = [value for step, value in pairs if step > edges[1]]
    return (float(np.mean(early)) if early else float("nan"), float(np.mean(late)) if late else float("nan"))


def summary_rows(trace: Trace, episodes: list[dict[str, float]], steps: int) -> list[tuple[str, float, float]]:
    """:return: ``(what, first quarter, last quarter)`` for the losses, step shares and episode metrics measured."""
    edges = (steps // 4, steps - steps // 4)
    rows = []
    for name, pairs in trace.losses.items():
        if pairs:  # the first and the last quarter of the updates
            first, last = pairs[0][0], pairs[-1][0]
            quarter = (last - first) // 4
            rows.append(
                (f"curiosity {name.replace('_', ' ')}", *_quarter_means(pairs, (first + quarter, last - quarter)))
            )
    for label, flags in (
        ("share of steps touching the object", trace.contact),
        ("share of steps at a bound", trace.at_bound),
    ):
        rows.append((label, *_quarter_means(list(enumerate(map(float, flags), start=1)), edges)))
    for label, column in (
        ("intrinsic return / episode (as stored)", "trained_return"),
        ("touch interaction / episode (N^2)", "touch_interaction"),
        ("object contacts / episode", "touch_contacts"),
        ("object displacement / episode (mm)", "object_displacement_mm"),
    ):
        pairs = [(int(row["timestep"]), row[column]) for row in episodes if np.isfinite(row[column])]
        rows.append((label, *_quarter_means(pairs, edges)))
    return rows


def read_episodes(path: Path) -> list[dict[str, float]]:
    with path.open(newline="") as file:
        return [{key: float(value) for key, value in row.items() if key != "phase"} for row in csv.DictReader(file)]


def write_picture(path: Path, trace: Trace, episodes: list[dict[str, float]], heatmaps: Path) -> bool:
    """Learning curves and the hand / object heat maps in one PNG; ``False`` (nothing written) without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    figure, axes = plt.subplots(2, 4, figsize=(15, 7))
    for name, pairs in trace.losses.items():
        if pairs and name != "loss":
            steps, values = map(np.asarray, zip(*pairs))
            width = min(SMOOTHING, len(values))  # a running mean: touch losses spike at the rare contacts
            smooth = np.convolve(values, np.ones(width) / width, mode="valid")
            axes[0, 0].plot(steps[width - 1 :], smooth, label=name)
    axes[0, 0].set(title=f"curiosity losses (running mean of {SMOOTHING})", xlabel="env step", yscale="log")
    axes[0, 0].legend(fontsize=8)
    timesteps = [row["timestep"] for row in episodes]
    for axis, column, title in (
        (axes[0, 1], "trained_return", "intrinsic return / episode"),
        (axes[0, 2], "touch_interaction", "touch interaction / episode (N^2)"),
        (axes[0, 3], "touch_contacts", "object contacts / episode"),
    ):
        axis.plot(timesteps, [row[column] for row in episodes], "o-", markersize=3)
        axis.set(title=title, xlabel="env step")
    axes[0, 1].set_yscale("symlog")
    with np.load(heatmaps) as saved:
        extent = (saved["y_edges"][0], saved["y_edges"][-1], saved["x_edges"][0], saved["x_edges"][-1])
        for axis, name in zip(axes[1], ("hand_early", "hand_late", "object_early", "object_late")):
            share = saved[name] / max(saved[name].sum(), 1)
            image = axis.imshow(np.ma.masked_equal(share, 0), origin="lower", extent=extent, norm=LogNorm(1e-4, 1))
            axis.set(title=f"{name.replace('_', ', ')} quarter: share of steps", xlabel="y (m)", ylabel="x (m)")
            figure.colorbar(image, ax=axis, label="share of steps", shrink=0.85)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/Playing-v3", choices=minitouch_envs.ENV_IDS)
    parser.add_argument("--method", default="toc", choices=list(METHODS))
    parser.add_argument("--steps", type=int, default=5000, help="environment steps (at least 8)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--logdir", default="runs", help="TensorBoard log folder")
    parser.add_argument("--device", default="auto")
    parser.add_argument(
        "--preset",
        default=None,
        choices=["cpu", "paper", "state"],
        help="settings (default: state for the state-observation ids, else cpu)",
    )
    args = parser.parse_args()
    if args.steps < 8:
        parser.error(f"--steps must be at least 8 (a first and a last quarter), got {args.steps}")
    state_env = args.env in minitouch_envs.STATE_IDS
    preset = args.preset or ("state" if state_env else "cpu")
    if state_env != (preset == "state"):
        reads, has = ("the state vector", "images") if preset == "state" else ("images", "the state vector only")
        parser.error(
            f"--preset {preset} reads {reads}, but {args.env} observes {has}: use --preset "
            f"{'cpu or paper' if preset == 'state' else 'state'} with it, or a "
            f"{'state-observation id (e.g. MiniTouch/OpeningState-v3)' if preset == 'state' else 'camera id'}"
        )

    starts = min(500, args.steps // 4)
    overrides = {"sac.learning_starts": starts, "callback.learning_starts": starts, "callback.refresh_freq": 1000}
    config = resolve_config(preset, overrides)
    apply_torch_settings(config)
    set_random_seed(args.seed)  # before the curiosity module draws its initial weights: --seed gives one run
    probe = gym.make(args.env)
    curiosity = make_curiosity(args.method, probe.observation_space, probe.action_space, **curiosity_kwargs(config))
    low, high = np.asarray(probe.unwrapped.task.hand_low), np.asarray(probe.unwrapped.task.hand_high)
    probe.close()
    env = make_vec_env(
        args.env, n_envs=1, seed=args.seed, wrapper_class=CuriosityWrapper, wrapper_kwargs={"curiosity": curiosity}
    )
    run_name = f"{args.env.split('/')[-1]}__{args.method}__{args.seed}__{int(time.time())}"
    model = make_sac(env, config, seed=args.seed, device=args.device, tensorboard_log=args.logdir)
    log_dir = Path(args.logdir) / run_name
    model.set_logger(configure(str(log_dir), ["tensorboard"]))
    callback = make_curiosity_callback(curiosity, config)
    metrics = MetricsCallback(
        prefix="explore",
        csv_path=log_dir / "metrics.csv",
        log_window=10,
        heatmap_steps=max(args.steps // 4, 1),
        heatmap_path=log_dir / "heatmaps_explore.npz",
        heatmap_range=list(zip(low[:2] - 0.05, high[:2] + 0.05)),  # the hand's x-y workspace and a margin
    )
    trace = Trace()
    start = time.perf_counter()
    model.learn(
        args.steps,
        callback=CallbackList([callback, metrics, trace]),
        log_interval=1,
        progress_bar=True,
    )
    elapsed = time.perf_counter() - start
    env.close()

    episodes = read_episodes(log_dir / "metrics.csv")
    print(f"{args.method} on {args.env}: {args.steps} steps in {elapsed:.0f} s ({args.steps / elapsed:.1f} steps/s)")
    print(f"SAC updates: {model._n_updates}; curiosity updates: {callback.n_updates}; episodes: {len(episodes)}")
    quarter = args.steps // 4
    print(
        f"\n| measured (losses: first / last quarter of the updates) | first {quarter} steps | last {quarter} steps |"
    )
    print("| --- | ---: | ---: |")
    for label, early, late in summary_rows(trace, episodes, args.steps):
        print(f"| {label} | {early:.4g} | {late:.4g} |")
    picture = log_dir / "summary.png"
    if write_picture(picture, trace, episodes, log_dir / "heatmaps_explore.npz"):
        print(f"\npicture: {picture}")
    else:
        print('\nno picture: matplotlib is not installed (pip install -e ".[plots]")')
    print(f"TensorBoard logs in {log_dir} (tensorboard --logdir {args.logdir})")


if __name__ == "__main__":
    main()
