"""One MLP's regression update with autograd against a hand-written backward: wall time, and whether the bits agree.

    python benchmarks/manual_backward.py [--sizes 8 128 128 256] [--output-activation] [--batch 128]
        [--updates 200] [--rounds 7] [--threads 1]

What would an update cost if PyTorch's autograd did not record it? Issue 42's targets ask the state preset's SAC
and curiosity updates to run at about twice their arithmetic (benchmarks/README.md, "What the two targets need"),
and a product that autograd records costs about ten times a bare operator from Python. This benchmark takes the
smallest piece of both updates, one of the curiosity module's networks as the module builds it
(``sb3_toc.networks.mlp``: ``Linear`` layers with a LeakyReLU between them; ``--output-activation`` adds one after
the last, as ``MlpEncoder``, the state preset's encoder, does), of ``--sizes`` (the input, the hidden layers and
the output; the default is that encoder on ``MiniTouch/OpeningState-v3``'s 8-d state, with the preset's hidden
layers and 256 features), regressed by a mean squared error on a random batch and stepped by a fused Adam
(``sb3_toc.optim.adam_step``, as the updates do), and makes one update two ways, interleaved round by round:

* **autograd**: ``zero_grad``, the ``nn.Sequential``'s forward, ``F.mse_loss``, ``backward()``, ``adam_step``;
* **by hand**: the same forward under ``torch.no_grad()`` into buffers made once (``addmm`` with ``out=``, the
  LeakyReLU in place), then the backward written out: the squared error's gradient, and per layer the
  activation's backward (ATen's ``leaky_relu_backward``, the kernel autograd calls), the weight's and bias's
  gradients and the input's, with the products autograd's formulas for ``addmm`` use when its second matrix is a
  transposed weight (``grad.t() @ mat1`` for the weight, in the parameter's layout, ``grad @ weight`` for the
  input), then the same ``adam_step``.

It prints both paths' median milliseconds per update with the rounds' range, their ratio, the update's matrix
products alone at this machine's speed, and whether the two paths' losses, gradients and parameters after every
update of the first pass are equal to the bit (they start from the same weights and see the same batches).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable

import torch as th
import torch.nn.functional as F
from torch import nn

from sb3_toc.networks import mlp
from sb3_toc.optim import adam_step, zero_grad


class AutogradUpdate:
    """One regression update of an MLP as the training code makes it: autograd and a fused Adam."""

    def __init__(self, net: nn.Sequential, learning_rate: float) -> None:
        self.net = net
        self.optimizer = th.optim.Adam(net.parameters(), lr=learning_rate, fused=True)

    def __call__(self, inputs: th.Tensor, targets: th.Tensor) -> float:
        zero_grad(self.optimizer)
        loss = F.mse_loss(self.net(inputs), targets)
        loss.backward()
        adam_step(self.optimizer)
        return loss.item()


class ManualUpdate:
    """The same update with the forward's activations kept in buffers and the backward written out."""

    def __init__(self, net: nn.Sequential, learning_rate: float, batch: int) -> None:
        self.linears: list[nn.Linear] = []
        #: per linear layer, the negative slope of the LeakyReLU after it (``None``: none)
        self.slopes: list[float | None] = []
        for layer in net:
            if isinstance(layer, nn.Linear):
                self.linears.append(layer)
                self.slopes.append(None)
            elif isinstance(layer, nn.LeakyReLU) and self.slopes:
                self.slopes[-1] = layer.negative_slope
            else:
                raise ValueError(f"ManualUpdate takes Linear layers each followed by at most a LeakyReLU, got {net}")
        self.optimizer = th.optim.Adam(net.parameters(), lr=learning_rate, fused=True)
        self.outputs = [th.empty(batch, layer.out_features) for layer in self.linears]
        self.grad_outputs = [th.empty(batch, layer.out_features) for layer in self.linears]
        for layer in self.linears:
            layer.weight.grad = th.zeros_like(layer.weight)
            layer.bias.grad = th.zeros_like(layer.bias)

    def __call__(self, inputs: th.Tensor, targets: th.Tensor) -> float:
        with th.no_grad():
            layer_inputs = [inputs]
            for layer, slope, out in zip(self.linears, self.slopes, self.outputs, strict=True):
                th.addmm(layer.bias, layer_inputs[-1], layer.weight.t(), out=out)
                if slope is not None:
                    F.leaky_relu(out, slope, inplace=True)
                layer_inputs.append(out)
            prediction = self.outputs[-1]
            loss = F.mse_loss(prediction, targets)
            grad = self.grad_outputs[-1]
            # mse_loss's backward: 2 / numel * (input - target) * grad_output, with grad_output = 1
            th.sub(prediction, targets, out=grad).mul_(2.0 / prediction.numel())
            for index in range(len(self.linears) - 1, -1, -1):
                layer, slope = self.linears[index], self.slopes[index]
                if slope is not None:  # the activation's backward, in place (its output kept the input's sign)
                    th.ops.aten.leaky_relu_backward.grad_input(grad, self.outputs[index], slope, True, grad_input=grad)
                th.mm(grad.t(), layer_inputs[index], out=layer.weight.grad)
                th.sum(grad, 0, out=layer.bias.grad)
                if index:
                    grad = th.mm(grad, layer.weight, out=self.grad_outputs[index - 1])
        adam_step(self.optimizer)
        return loss.item()


def timed_ms(update: Callable[[th.Tensor, th.Tensor], float], batches: list[tuple[th.Tensor, th.Tensor]]) -> float:
    """:return: milliseconds per update over ``batches``"""
    start = time.perf_counter()
    for inputs, targets in batches:
        update(inputs, targets)
    return (time.perf_counter() - start) / len(batches) * 1e3


def matmul_ms(sizes: list[int], batch: int, repeats: int = 500) -> float:
    """:return: the milliseconds of the update's matrix products alone (forward, and two per layer backward)"""
    shapes = []
    for width_in, width_out in zip(sizes[:-1], sizes[1:], strict=True):
        shapes.append((th.randn(batch, width_in), th.randn(width_in, width_out)))  # forward
        shapes.append((th.randn(width_out, batch), th.randn(batch, width_in)))  # the weight's gradient
    for width_in, width_out in zip(sizes[1:-1], sizes[2:], strict=True):
        shapes.append((th.randn(batch, width_out), th.randn(width_out, width_in)))  # the input's gradient
    for left, right in shapes:
        th.mm(left, right)
    start = time.perf_counter()
    for _ in range(repeats):
        for left, right in shapes:
            th.mm(left, right)
    return (time.perf_counter() - start) / repeats * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 128, 128, 256], help="input, hidden, output")
    parser.add_argument("--output-activation", action="store_true", help="a LeakyReLU after the last layer too")
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--updates", type=int, default=200, help="updates per round and path")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    if len(args.sizes) < 2 or min(args.sizes) < 1:
        parser.error(f"--sizes takes at least two positive widths (input ... output), got {args.sizes}")
    th.set_num_threads(args.threads)
    th.manual_seed(0)
    autograd_net = mlp(args.sizes[0], args.sizes[-1], args.sizes[1:-1], output_activation=args.output_activation)
    manual_net = copy.deepcopy(autograd_net)
    by_autograd = AutogradUpdate(autograd_net, 1e-4)
    by_hand = ManualUpdate(manual_net, 1e-4, args.batch)
    batches = [(th.randn(args.batch, args.sizes[0]), th.randn(args.batch, args.sizes[-1])) for _ in range(args.updates)]

    equal = True
    for inputs, targets in batches:
        equal &= by_autograd(inputs, targets) == by_hand(inputs, targets)
        for left, right in zip(autograd_net.parameters(), manual_net.parameters(), strict=True):
            equal &= th.equal(left, right) and th.equal(left.grad, right.grad)
    ratios, autograd_ms, manual_ms = [], [], []
    for _ in range(args.rounds):
        autograd_ms.append(timed_ms(by_autograd, batches))
        manual_ms.append(timed_ms(by_hand, batches))
        ratios.append(autograd_ms[-1] / manual_ms[-1])

    def spread(values: list[float]) -> str:
        return f"{statistics.median(values):.3f} [{min(values):.3f}-{max(values):.3f}]"

    activation = "after every layer" if args.output_activation else "between the layers"
    print(f"MLP {args.sizes} (LeakyReLU {activation}), batch {args.batch}, {args.threads} thread(s)")
    print(f"{args.rounds} rounds of {args.updates} updates each way, interleaved")
    print(f"autograd: {spread(autograd_ms)} ms per update")
    print(f"by hand:  {spread(manual_ms)} ms per update")
    print(f"autograd / by hand: {spread(ratios)}x")
    print(f"the products alone: {matmul_ms(args.sizes, args.batch):.3f} ms per update")
    print(f"losses, gradients and parameters equal to the bit over {args.updates} updates: {equal}")


if __name__ == "__main__":
    main()
