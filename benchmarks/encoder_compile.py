"""Does ``torch.compile`` pay for the image encoders on this machine? Eager against compiled, interleaved.

    python benchmarks/encoder_compile.py [--batch 64] [--threads 1] [--rounds 4] [--repeats 15]

For the cpu preset's light encoder and the paper's (each followed by a two-layer head on the features and a
4-d action, as the critic reads them): the compile time (the first compiled forward and backward), then
``--rounds`` interleaved rounds of the median time of ``--repeats`` forward + backward passes, eager and compiled
(``torch.compile`` with its defaults, Inductor). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from gymnasium import spaces
from train_components import median_ms  # this folder's benchmark (run as a script)

from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS, ConvEncoder, mlp

ENCODERS = {"light (cpu preset)": (LIGHT_CNN_CHANNELS, 128), "paper": (PAPER_CNN_CHANNELS, 256)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(f"torch {th.__version__}; PyTorch threads: {args.threads}; batch {args.batch}\n")
    print("| encoder | compile time (s) | eager, ms per round | compiled, ms per round | eager / compiled |")
    print("| --- | ---: | --- | --- | ---: |")
    for name, (channels, features_dim) in ENCODERS.items():
        compile_s, eager_ms, compiled_ms = time_encoder(channels, features_dim, args)
        ratio = np.median(eager_ms) / np.median(compiled_ms)
        print(
            f"| {name} | {compile_s:.1f} | {' '.join(f'{value:.1f}' for value in eager_ms)} | "
            f"{' '.join(f'{value:.1f}' for value in compiled_ms)} | {ratio:.2f} |",
            flush=True,
        )


def time_encoder(
    channels: tuple[int, ...], features_dim: int, args: argparse.Namespace
) -> tuple[float, list[float], list[float]]:
    """:return: the compile time (s) and the eager and compiled milliseconds of each round"""
    th.manual_seed(0)
    encoder = ConvEncoder(spaces.Box(0, 255, (1, 84, 84), np.uint8), features_dim, channels, scale_input=False)
    head = mlp(features_dim + 4, 1, (128, 128))
    compiled = th.compile(encoder)
    images, actions = th.rand(args.batch, 1, 84, 84), th.rand(args.batch, 4)

    def passes(module: th.nn.Module) -> None:
        head(th.cat([module(images), actions], 1)).square().mean().backward()

    start = time.perf_counter()
    passes(compiled)
    compile_s = time.perf_counter() - start
    eager_ms, compiled_ms = [], []
    for _ in range(args.rounds):
        eager_ms.append(median_ms(lambda: passes(encoder), args.repeats))
        compiled_ms.append(median_ms(lambda: passes(compiled), args.repeats))
    return compile_s, eager_ms, compiled_ms


if __name__ == "__main__":
    main()
