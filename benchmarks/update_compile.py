"""The SAC and curiosity updates in PyTorch eager against ``torch.compile``: wall time per update, interleaved.

    python benchmarks/update_compile.py [--env MiniTouch/OpeningState-v2] [--preset state] [--updates 100]
        [--rounds 5] [--threads 1] [--mode default]

Builds the preset's SAC + ToC run as ``update_profile.py`` does (the replay buffer filled by ``learning_starts + 200``
steps of ``learn()``), then times ``--updates`` calls of ``model.train(1, batch_size)`` (SAC) and of
``callback.train()`` (curiosity) per round, eager and compiled in turn (``--rounds`` of each, interleaved, so that a
busy host slows both alike). "Compiled" is what a user can do without touching the training code:
``torch.compile(mode=...)`` of every ``nn.Sequential`` of the policy (the actor's and the critics' MLPs) and of
the curiosity module (its encoder's, touch decoder's and forward model's), Inductor's default backend; the losses,
optimizers, sampling and logging stay eager. A third row compiles the curiosity module's whole ``compute_loss``
(the networks' forwards, the statistics and the losses; Dynamo breaks the graph where the code reads a value). The
compile time (the first compiled calls; Inductor's on-disk cache of an earlier run shortens it) is printed apart.
The compiled updates train the same networks, so the run goes on between rounds; they do not round like the eager
ones (Inductor fuses the element-wise operations), so a compiled run is not the seeded reproduction's.
"""

from __future__ import annotations

import functools
import statistics
import time
from collections.abc import Callable

import torch as th
from torch import nn
from torch._dynamo.utils import counters
from update_profile import filled_run, run_parser  # this folder's benchmark (run as a script)


def sequentials(root: nn.Module) -> list[nn.Sequential]:
    """:return: the outermost ``nn.Sequential`` modules under ``root`` that hold parameters"""
    found = []
    for child in root.children():
        if isinstance(child, nn.Sequential):
            if any(True for _ in child.parameters()):
                found.append(child)
        else:
            found += sequentials(child)
    return found


def run_layers(module: nn.Sequential, inputs: th.Tensor) -> th.Tensor:
    """:return: ``module(inputs)``, layer by layer: a function of this file, which ``torch.compile`` traces"""
    for layer in module:
        inputs = layer(inputs)
    return inputs


class Switch:
    """
    One module's calls, eager or through a ``torch.compile`` wrapper made once (so that every compiled round reuses
    what the first compiled): an ``nn.Sequential``'s calls, or with ``whole_loss`` a curiosity module's
    ``compute_loss`` (every network's forward, the statistics and the losses; its graph breaks where it reads a
    value).

    ``nn.Module.compile()`` compiles nothing with PyTorch 2.13 here (it wraps ``Module._call_impl``, a frame of
    ``torch.nn`` that Dynamo skips: no graph, no compile time), so a ``Sequential``'s call goes to a compiled
    :func:`run_layers` instead, through the attribute that ``nn.Module.compile`` sets (``_compiled_call_impl``;
    ``None`` is eager).
    """

    def __init__(self, module: nn.Module, mode: str, whole_loss: bool = False) -> None:
        self.module, self.whole_loss = module, whole_loss
        eager = type(module).compute_loss.__get__(module) if whole_loss else functools.partial(run_layers, module)
        self.compiled = th.compile(eager, mode=mode)

    def set(self, compiled: bool) -> None:
        """Route the calls through the compiled wrapper (``True``) or back to eager"""
        if self.whole_loss:
            if compiled:
                self.module.compute_loss = self.compiled
            else:
                self.module.__dict__.pop("compute_loss", None)
        else:
            self.module._compiled_call_impl = self.compiled if compiled else None


def set_compiled(switches: list[Switch], compiled: bool) -> None:
    """Route every switch's calls through its compiled wrapper, or back to eager"""
    for switch in switches:
        switch.set(compiled)


def per_update_ms(update: Callable[[], None], updates: int) -> float:
    """:return: the wall time of one call of ``update``, over ``updates`` calls"""
    start = time.perf_counter()
    for _ in range(updates):
        update()
    return 1000.0 * (time.perf_counter() - start) / updates


def main() -> None:
    parser = run_parser(__doc__, updates=100)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--mode", default="default", help="torch.compile's mode (default, max-autotune-no-cudagraphs)")
    args = parser.parse_args()
    if args.updates < 1 or args.rounds < 1:
        parser.error(f"--updates and --rounds must be at least 1, got {args.updates} and {args.rounds}")
    # Every module's run_layers is one code object with its own guards (and the target critics run without grad):
    # more variants than Dynamo's default of 8 per code object, past which it would run them eager.
    th._dynamo.config.recompile_limit = 64
    env, model, callback, config = filled_run(args)
    batch_size = config["sac"]["batch_size"]
    updates = {
        "SAC update": (
            lambda: model.train(1, batch_size),
            [Switch(module, args.mode) for module in sequentials(model.policy)],
        ),
        "curiosity update": (
            callback.train,
            [Switch(module, args.mode) for module in sequentials(callback.curiosity)],
        ),
        "curiosity update, its whole loss compiled": (
            callback.train,
            [Switch(callback.curiosity, args.mode, whole_loss=True)],
        ),
    }
    print(f"env: {args.env}; preset {args.preset}; PyTorch {th.__version__}, threads: {th.get_num_threads()}")
    print(f"{args.rounds} rounds of {args.updates} updates each way, interleaved; torch.compile mode {args.mode!r}\n")
    print("| update | modules compiled | compile time | eager, ms per update | compiled | compiled / eager |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, (update, switches) in updates.items():
        set_compiled(switches, True)
        graphs_before = counters["stats"]["unique_graphs"]
        start = time.perf_counter()
        for _ in range(3):  # the first calls compile (and a second batch size would compile again)
            update()
        compile_s = time.perf_counter() - start
        graphs = counters["stats"]["unique_graphs"] - graphs_before
        eager, compiled = [], []
        for _ in range(args.rounds):
            set_compiled(switches, False)
            eager.append(per_update_ms(update, args.updates))
            set_compiled(switches, True)
            compiled.append(per_update_ms(update, args.updates))
        set_compiled(switches, False)
        low, high = min(c / e for c, e in zip(compiled, eager)), max(c / e for c, e in zip(compiled, eager))
        eager_ms, compiled_ms = statistics.median(eager), statistics.median(compiled)
        print(
            f"| {name} | {len(switches)} ({graphs} graphs) | {compile_s:.1f} s | {eager_ms:.2f} | {compiled_ms:.2f} | "
            f"{compiled_ms / eager_ms:.2f}x [{low:.2f}-{high:.2f}] |"
        )
    env.close()


if __name__ == "__main__":
    main()
