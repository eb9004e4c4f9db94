"""Forward + backward time of the image encoders in fp32 against bf16 autocast on this CPU (for the speed issue).

    python benchmarks/encoder_precision.py [--batch 64] [--threads 1 2] [--repeats 50]

For the cpu preset's light encoder (two convolutions, 16 and 32 channels, 128 features) and the paper's encoder
(four convolutions, 256 features) on a batch of 84 x 84 uint8 frames: the median time of a forward pass, a
backward pass of the features' mean square and an Adam step, in fp32 and under
``torch.autocast("cpu", dtype=torch.bfloat16)``, after 10 untimed passes, per thread count; and how far the bf16
loss is from the fp32 one on the same weights and batch: the measurement behind the ``torch.bf16`` option
(:class:`sb3_toc.networks.ConvEncoder`; its effect on whole updates is in ``update_kernels.py``). Prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS, ConvEncoder

ENCODERS = {"light (cpu preset)": (LIGHT_CNN_CHANNELS, 128), "paper": (PAPER_CNN_CHANNELS, 256)}


def time_updates(encoder: ConvEncoder, frames: th.Tensor, bf16: bool, repeats: int) -> tuple[float, float]:
    """:return: the median seconds of one forward + backward + Adam step, and the last loss"""
    optimizer = th.optim.Adam(encoder.parameters(), lr=1e-4)
    times, loss = [], th.zeros(())
    for index in range(repeats + 10):
        start = time.perf_counter()
        with th.autocast("cpu", dtype=th.bfloat16, enabled=bf16):
            features = encoder(frames)
        loss = features.float().square().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if index >= 10:
            times.append(time.perf_counter() - start)
    return float(np.median(times)), float(loss.detach())


def loss_gap(encoder: ConvEncoder, frames: th.Tensor) -> float:
    """:return: the relative difference of the bf16-autocast loss from the fp32 one (same weights, same batch)"""
    with th.no_grad():
        exact = encoder(frames).square().mean()
        with th.autocast("cpu", dtype=th.bfloat16):
            approximate = encoder(frames).float().square().mean()
    return float(abs(approximate - exact) / exact)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    space = spaces.Box(0, 255, (1, 84, 84), np.uint8)
    generator = th.Generator().manual_seed(0)
    frames = th.randint(0, 256, (args.batch, 1, 84, 84), generator=generator, dtype=th.uint8).float()
    print(f"torch {th.__version__}, {platform.processor() or platform.machine()}, batch {args.batch}")
    print("| encoder | threads | fp32 (ms) | bf16 autocast (ms) | fp32 / bf16 | bf16 loss vs fp32 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, (channels, features_dim) in ENCODERS.items():
        for threads in args.threads:
            th.set_num_threads(threads)
            th.manual_seed(0)
            encoder = ConvEncoder(space, features_dim, channels)
            gap = loss_gap(encoder, frames)
            fp32, _ = time_updates(encoder, frames, bf16=False, repeats=args.repeats)
            bf16, _ = time_updates(encoder, frames, bf16=True, repeats=args.repeats)
            print(
                f"| {name} | {threads} | {1000 * fp32:.2f} | {1000 * bf16:.2f} | {fp32 / bf16:.2f} | "
                f"{100 * gap:.2f}% |",
                flush=True,
            )


if __name__ == "__main__":
    main()
