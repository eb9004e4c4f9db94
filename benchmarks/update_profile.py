"""Where one SAC update and one curiosity update spend their time: operator counts and self times (torch.profiler).

    python benchmarks/update_profile.py [--env MiniTouch/OpeningState-v2] [--preset state] [--updates 50]
        [--threads 1] [--top 15]

Builds the preset's SAC + ToC run as ``train_components.py`` does, fills the replay buffer with
``learning_starts + 200`` steps of ``learn()``, then profiles ``--updates`` calls of ``model.train(1, batch_size)``
(SAC) and of ``callback.train()`` (curiosity), each apart, with ``torch.profiler`` on the CPU. For each it prints:

* the operators per update (ATen calls at every level: an ``aten::linear`` counts with the ``aten::addmm`` it calls)
  and the top-level operators per update (those no other operator called: what Python dispatched);
* the wall time per update, the share of it inside top-level operators, and the rest (Python around them:
  module calls, sampling's NumPy, logging);
* the matrix products' count, floating-point operations and self time (the arithmetic's share);
* the ``--top`` operators by self CPU time;
* before them, the cheapest operators' cost per call from Python on this machine (a view, an in-place add on one
  element, a product that autograd records): what each of the top-level operators costs at the least.

The profiler adds its own cost to every operator: read the counts and the shares, not the milliseconds.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import torch as th
from torch.profiler import ProfilerActivity, profile
from train_components import WARMUP_TRAIN_STEPS  # this folder's benchmark (run as a script)
from train_throughput import toc_env

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc.lab.builders import make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config

#: The operators whose floating-point operations the profiler counts here (the linear layers' arithmetic).
MATMULS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")


def matmul_gflops(repeats: int = 2000) -> float:
    """:return: this machine's GFLOP/s for the updates' typical product, (128 x 256) @ (256 x 128), unprofiled"""
    left, right = th.randn(128, 256), th.randn(256, 128)
    for _ in range(50):
        th.mm(left, right)
    start = time.perf_counter()
    for _ in range(repeats):
        th.mm(left, right)
    return 2 * 128 * 256 * 128 * repeats / (time.perf_counter() - start) / 1e9


def python_op_costs(calls: int = 20000, rounds: int = 5) -> dict[str, float]:
    """
    :return: microseconds per call, from Python, of the cheapest operators (the best of ``rounds`` rounds): a view
        (``t()``), an in-place add on one element, and a multiplication that autograd records
    """
    one, square = th.zeros(1), th.zeros(128, 128)
    weight = th.zeros(128, 128, requires_grad=True)
    operators = {
        "a view, t() of 128 x 128": lambda: square.t(),
        "an in-place add_ on 1 element": lambda: one.add_(1),
        "a product autograd records, 128 x 128 * 2": lambda: weight * 2,
    }
    costs = {}
    for name, operator in operators.items():
        for _ in range(1000):
            operator()
        best = math.inf
        for _ in range(rounds):
            start = time.perf_counter()
            for _ in range(calls):
                operator()
            best = min(best, (time.perf_counter() - start) / calls * 1e6)
        costs[name] = best
    return costs


def profile_updates(name: str, update: Callable[[], None], updates: int, top: int, gflops: float) -> None:
    """Profile ``updates`` calls of ``update`` and print their operator counts and times."""
    for _ in range(5):  # warm-up
        update()
    start = time.perf_counter()
    for _ in range(updates):
        update()
    wall_ms = 1000.0 * (time.perf_counter() - start) / updates
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        for _ in range(updates):
            update()
    events = [event for event in prof.events() if event.name.startswith("aten::")]
    top_level = [
        event for event in events if event.cpu_parent is None or not event.cpu_parent.name.startswith("aten::")
    ]
    inside_ms = sum(event.cpu_time_total for event in top_level) / 1000.0 / updates
    matmuls = [event for event in events if event.name in MATMULS]
    mflop = sum(event.flops or 0 for event in matmuls) / 1e6 / updates
    matmul_ms = sum(event.self_cpu_time_total for event in matmuls) / 1000.0 / updates
    print(f"\n## {name}\n")
    print(f"- wall time per update, unprofiled: {wall_ms:.3f} ms")
    print(f"- ATen operators per update: {len(events) / updates:.0f}; top-level ones: {len(top_level) / updates:.0f}")
    print(f"- time inside top-level operators (profiled): {inside_ms:.3f} ms per update")
    print(
        f"- matrix products: {len(matmuls) / updates:.0f} per update, {mflop:.1f} MFLOP, {matmul_ms:.3f} ms of self "
        f"time (profiled); at the machine's {gflops:.0f} GFLOP/s that arithmetic alone takes {mflop / gflops:.3f} ms"
    )
    counts = Counter(event.name for event in top_level)
    print("\n| top-level operator | calls per update |\n| --- | ---: |")
    for op, count in counts.most_common(top):
        print(f"| {op} | {count / updates:.1f} |")
    print()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=top))


def run_parser(description: str, updates: int) -> argparse.ArgumentParser:
    """:return: the options of the update benchmarks (this one's and ``update_compile.py``'s)"""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="MiniTouch/OpeningState-v2")
    parser.add_argument("--preset", default="state", choices=["cpu", "paper", "state"])
    parser.add_argument("--updates", type=int, default=updates)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    return parser


def filled_run(args: argparse.Namespace) -> tuple[Any, Any, Any, dict[str, Any]]:
    """
    :return: the preset's SAC + ToC run (env, model, callback, configuration) after ``learning_starts + 200`` steps of
        ``learn()``, so that both updates have a replay buffer to sample
    """
    config = resolve_config(args.preset, {"torch.num_threads": args.threads})
    apply_torch_settings(config)
    th.manual_seed(args.seed)
    env, callback = toc_env(args.env, config, args.seed)
    model = make_sac(env, config, seed=args.seed)
    model.learn(config["sac"]["learning_starts"] + WARMUP_TRAIN_STEPS, callback=callback)
    return env, model, callback, config


def main() -> None:
    parser = run_parser(__doc__, updates=50)
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    env, model, callback, config = filled_run(args)
    print(f"env: {args.env}; preset {args.preset}; PyTorch threads: {th.get_num_threads()}; {args.updates} updates")
    gflops = matmul_gflops()
    print(f"one (128 x 256) @ (256 x 128) product, unprofiled: {gflops:.1f} GFLOP/s")
    for name, cost in python_op_costs().items():
        print(f"{name}, from Python: {cost:.2f} us per call")
    batch_size = config["sac"]["batch_size"]
    sac_update = lambda: model.train(1, batch_size)  # noqa: E731
    profile_updates("SAC update (model.train(1, batch_size))", sac_update, args.updates, args.top, gflops)
    profile_updates("curiosity update (callback.train())", callback.train, args.updates, args.top, gflops)
    env.close()


if __name__ == "__main__":
    main()
