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


class LossCompiler:
    """The curiosity module's ``compute_loss`` (every network's forward and the losses) through ``torch.compile``."""

    def __init__(self, curiosity: nn.Module) -> None:
        self.curiosity = curiosity

    def set(self, compiled: bool, mode: str) -> None:
        """Compile the module's ``compute_loss`` (its graph breaks where it reads a value), or restore the eager one"""
        if compiled:
            eager = type(self.curiosity).compute_loss.__get__(self.curiosity)
            self.curiosity.compute_loss = th.compile(eager, mode=mode)
        else:
            self.curiosity.__dict__.pop("compute_loss", None)


def set_compiled(modules: list[nn.Sequential | LossCompiler], compiled: bool, mode: str) -> None:
    """
    Route each module's calls through ``torch.compile`` or back to eager. ``nn.Module.compile()`` compiles nothing
    with PyTorch 2.13 here (it wraps ``Module._call_impl``, a frame of ``torch.nn`` that Dynamo skips: no graph, no
    compile time), so the module's call goes to a compiled :func:`run_layers` instead, through the attribute that
    ``nn.Module.compile`` sets (``_compiled_call_impl``; ``None`` is eager).
    """
    for module in modules:
        if isinstance(module, LossCompiler):
            module.set(compiled, mode)
        elif compiled:
            module._compiled_call_impl = th.compile(functools.partial(run_layers, module), mode=mode)
        else:
            module._compiled_call_impl = None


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
        "SAC update": (lambda: model.train(1, batch_size), sequentials(model.policy)),
        "curiosity update": (callback.train, sequentials(callback.curiosity)),
        "curiosity update, its whole loss compiled": (callback.train, [LossCompiler(callback.curiosity)]),
    }
    print(f"env: {args.env}; preset {args.preset}; PyTorch {th.__version__}, threads: {th.get_num_threads()}")
    print(f"{args.rounds} rounds of {args.updates} updates each way, interleaved; torch.compile mode {args.mode!r}\n")
    print("| update | modules compiled | compile time | eager, ms per update | compiled | compiled / eager |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, (update, modules) in updates.items():
        set_compiled(modules, True, args.mode)
        graphs_before = counters["stats"]["unique_graphs"]
        start = time.perf_counter()
        for _ in range(3):  # the first calls compile (and a second batch size would compile again)
            update()
        compile_s = time.perf_counter() - start
        graphs = counters["stats"]["unique_graphs"] - graphs_before
        eager, compiled = [], []
        for _ in range(args.rounds):
            set_compiled(modules, False, args.mode)
            eager.append(per_update_ms(update, args.updates))
            set_compiled(modules, True, args.mode)
            compiled.append(per_update_ms(update, args.updates))
        set_compiled(modules, False, args.mode)
        low, high = min(c / e for c, e in zip(compiled, eager)), max(c / e for c, e in zip(compiled, eager))
        eager_ms, compiled_ms = statistics.median(eager), statistics.median(compiled)
        print(
            f"| {name} | {len(modules)} ({graphs} graphs) | {compile_s:.1f} s | {eager_ms:.2f} | {compiled_ms:.2f} | "
            f"{compiled_ms / eager_ms:.2f}x [{low:.2f}-{high:.2f}] |"
        )
    env.close()


if __name__ == "__main__":
    main()
