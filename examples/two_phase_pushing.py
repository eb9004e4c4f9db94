"""The paper's two phases on MiniTouch Pushing: explore with ToC's intrinsic reward, then adapt to the task.

    python examples/two_phase_pushing.py --explore-steps 3000 --total-steps 6000 --run-dir runs/pushing_toc
    tensorboard --logdir runs/pushing_toc/tb

The same as ``sb3-toc train --env MiniTouch/Pushing-v3 --method toc ...`` through the Python API
(:func:`sb3_toc.lab.explore_then_adapt`), with the ``cpu`` preset. At the switch the SAC model, its replay buffer
and the curiosity state are saved to ``<run-dir>/switch``; the downstream phase reloads them, relabels every
stored transition with its task reward and trains on it. The defaults take about 3 minutes on 2 cores; the run
is far too short to learn Pushing (the paper trains for 1M steps), it shows the mechanics and the logs. After
it, the script evaluates the final policy.
"""

from __future__ import annotations

import argparse

from sb3_toc import METHODS
from sb3_toc.lab import evaluate_run, explore_then_adapt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="toc", choices=["sac", *METHODS])
    parser.add_argument("--explore-steps", type=int, default=3_000)
    parser.add_argument("--total-steps", type=int, default=6_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-dir", default="runs/pushing_toc")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run")
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()

    model = explore_then_adapt(
        "MiniTouch/Pushing-v3",
        args.run_dir,
        method=args.method,
        explore_steps=args.explore_steps,
        total_steps=args.total_steps,
        seed=args.seed,
        preset="cpu",
        # Learning starts after 1,000 steps (the preset's); keep the stored rewards fresher in a short run.
        overrides={"callback.refresh_freq": 1_000},
        env_module="minitouch_envs",
        device=args.device,
        checkpoint_freq=2_000,
        resume=args.resume,
    )
    print(f"trained {model.num_timesteps} env steps; run folder {args.run_dir}")
    for key, value in evaluate_run(args.run_dir, episodes=5).items():
        print(f"{key}: {value:g}")


if __name__ == "__main__":
    main()
