"""Kernel choices of the SAC and curiosity updates, each against its alternative on the same model, interleaved.

    python benchmarks/update_kernels.py [--preset cpu] [--threads 1] [--rounds 6] [--repeats 40]

On the preset's ``SharedEncoderSAC`` with ToC for MiniTouch Playing (after ``learning_starts + 100`` steps of
``learn()``):

* **Adam**: one optimizer step over the critic's parameters (shared encoder and both Q networks) with PyTorch's
  fused kernel (``fused=True``, what :func:`sb3_toc.networks.fused_adam_kwargs` chooses) against the
  per-tensor loop (``foreach=False``), on the same random gradients;
* **memory format**: the SAC update's forward and backward passes on a fixed batch
  (``train_components.update_arithmetic``) with the encoders' convolutions channels-last (as ``ConvEncoder`` runs
  them) against channel-first;
* **bfloat16**: the same SAC update passes, and ToC's update passes (``compute_loss`` and its backward on a fixed
  replay batch), with the image encoders under bfloat16 autocast (``torch.bf16``: :func:`sb3_toc.networks.set_bf16`)
  against float32.

Each alternative is timed ``--rounds`` times, the two alternately (a shared machine's speed drifts), as the median
of ``--repeats`` calls; prints every round's median and the median over rounds.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch as th
from train_components import curiosity_arithmetic, median_ms, update_arithmetic  # this folder's benchmarks
from train_throughput import toc_env

import minitouch_envs  # noqa: F401  (registers the envs)
from sb3_toc import networks
from sb3_toc.lab.builders import make_sac
from sb3_toc.lab.presets import apply_torch_settings, resolve_config
from sb3_toc.networks import set_bf16


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=40)
    args = parser.parse_args()
    config = resolve_config(args.preset, {"torch.num_threads": args.threads})
    apply_torch_settings(config)
    env, callback = toc_env("MiniTouch/Playing-v1", config, seed=0)
    model = make_sac(env, config, seed=0)
    model.learn(config["sac"]["learning_starts"] + 100, callback=callback)
    curiosity = callback.curiosity
    curiosity_passes = curiosity_arithmetic(model, callback)

    parameters = list(model.critic.parameters())
    optimizers = {
        "fused Adam": th.optim.Adam(parameters, lr=3e-4, fused=True),
        "per-tensor Adam": th.optim.Adam(parameters, lr=3e-4, foreach=False),
    }
    gradients = [th.randn_like(parameter) for parameter in parameters]

    def adam(name: str) -> float:
        # The update passes below clear the gradients: give every step the same ones again.
        for parameter, gradient in zip(parameters, gradients):
            parameter.grad = gradient.clone()
        return median_ms(optimizers[name].step, args.repeats)

    passes = update_arithmetic(model)
    encoders = [module for module in model.policy.modules() if isinstance(module, networks.ConvEncoder)]
    channels_last_forward = networks.ConvEncoder.forward

    def channel_first_forward(self: networks.ConvEncoder, observations: th.Tensor) -> th.Tensor:
        x = observations.float()
        return self.linear(self.cnn(x / 255.0 if self.scale_input else x))

    def memory_format(channels_last: bool) -> None:
        for encoder in encoders:
            encoder.cnn.to(memory_format=th.channels_last if channels_last else th.contiguous_format)
        networks.ConvEncoder.forward = channels_last_forward if channels_last else channel_first_forward

    def update(channels_last: bool) -> float:
        memory_format(channels_last)
        return median_ms(passes, args.repeats)

    def in_bf16(function, enabled: bool) -> float:
        memory_format(True)  # ConvEncoder's own forward: the channel-first stand-in above has no bfloat16 path
        set_bf16(model.policy, enabled)
        set_bf16(curiosity, enabled)
        try:
            return median_ms(function, args.repeats)
        finally:
            set_bf16(model.policy, False)
            set_bf16(curiosity, False)

    timings = {
        "fused Adam": lambda: adam("fused Adam"),
        "per-tensor Adam": lambda: adam("per-tensor Adam"),
        "update passes, channels-last": lambda: update(True),
        "update passes, channel-first": lambda: update(False),
        "SAC update passes, bfloat16": lambda: in_bf16(passes, True),
        "SAC update passes, float32": lambda: in_bf16(passes, False),
        "ToC update passes, bfloat16": lambda: in_bf16(curiosity_passes, True),
        "ToC update passes, float32": lambda: in_bf16(curiosity_passes, False),
    }
    results: dict[str, list[float]] = {name: [] for name in timings}
    for _ in range(args.rounds):
        for name, timing in timings.items():
            results[name].append(timing())
    memory_format(True)
    print(
        f"preset {args.preset}; PyTorch threads: {args.threads}; {len(parameters)} critic tensors; "
        f"median of {args.repeats} per round\n"
    )
    print("| what | ms per round | median over rounds (ms) |")
    print("| --- | --- | ---: |")
    for name, values in results.items():
        print(f"| {name} | {' '.join(f'{value:.2f}' for value in values)} | {np.median(values):.2f} |")


if __name__ == "__main__":
    main()
