"""sb3_toc.optim: a fused Adam step and zero_grad without torch.optim's per-call Python, with the same results."""

from __future__ import annotations

import copy

import pytest
import torch as th

from sb3_toc.optim import adam_step, zero_grad


def network() -> th.nn.Module:
    th.manual_seed(0)
    return th.nn.Sequential(th.nn.Linear(6, 16), th.nn.LeakyReLU(), th.nn.Linear(16, 3))


def set_gradients(model: th.nn.Module, generator: th.Generator) -> None:
    for parameter in model.parameters():
        parameter.grad = th.randn(parameter.shape, generator=generator)


def run(step, optimizer_kwargs: dict, steps: int = 6) -> tuple[th.nn.Module, th.optim.Optimizer]:
    """:return: a network and its optimizer after ``steps`` steps on seeded gradients, the lr changed half-way"""
    model = network()
    optimizer = th.optim.Adam(model.parameters(), **optimizer_kwargs)
    generator = th.Generator().manual_seed(1)
    for index in range(steps):
        if index == steps // 2:
            optimizer.param_groups[0]["lr"] = 1e-2  # as SB3's schedules do between updates
        set_gradients(model, generator)
        step(optimizer)
    return model, optimizer


@pytest.mark.parametrize(
    "optimizer_kwargs",
    [
        {"lr": 3e-4, "fused": True},
        {"lr": 1e-3, "fused": True, "weight_decay": 0.1, "betas": (0.8, 0.9), "eps": 1e-6},
        {"lr": 1e-3, "fused": True, "maximize": True},
        {"lr": 1e-3},  # not fused: optimizer.step()
        {"lr": 1e-3, "fused": True, "amsgrad": True},  # amsgrad: optimizer.step()
    ],
)
def test_adam_step_gives_the_parameters_and_state_of_optimizer_step_bit_for_bit(optimizer_kwargs) -> None:
    expected_model, expected = run(lambda optimizer: optimizer.step(), optimizer_kwargs)
    model, optimizer = run(adam_step, optimizer_kwargs)
    for a, b in zip(expected_model.parameters(), model.parameters()):
        assert th.equal(a, b)
    for state_a, state_b in zip(expected.state.values(), optimizer.state.values()):
        assert state_a.keys() == state_b.keys()
        for key in state_a:
            assert th.equal(state_a[key], state_b[key]), key


def test_adam_step_skips_parameters_without_a_gradient_as_adam_does() -> None:
    results = []
    for step in (lambda optimizer: optimizer.step(), adam_step):
        model = network()
        optimizer = th.optim.Adam(model.parameters(), lr=1e-2, fused=True)
        generator = th.Generator().manual_seed(2)
        set_gradients(model, generator)
        step(optimizer)  # every parameter has its state from here
        set_gradients(model, generator)
        model[2].bias.grad = None
        step(optimizer)
        results.append((model, optimizer))
    (model_a, _), (model_b, optimizer_b) = results
    for a, b in zip(model_a.parameters(), model_b.parameters()):
        assert th.equal(a, b)
    assert optimizer_b.state[model_b[2].bias]["step"].item() == 1  # not stepped the second time
    assert optimizer_b.state[model_b[0].weight]["step"].item() == 2


def test_adam_step_goes_through_optimizer_step_where_hooks_or_other_optimizers_need_it() -> None:
    model = network()
    optimizer = th.optim.Adam(model.parameters(), lr=1e-2, fused=True)
    calls = []
    optimizer.register_step_post_hook(lambda *_: calls.append("hook"))
    set_gradients(model, th.Generator().manual_seed(3))
    adam_step(optimizer)
    adam_step(optimizer)
    assert calls == ["hook", "hook"]

    sgd_model = network()
    reference = copy.deepcopy(sgd_model)
    sgd = th.optim.SGD(sgd_model.parameters(), lr=0.1)
    set_gradients(sgd_model, th.Generator().manual_seed(4))
    adam_step(sgd)
    for before, after in zip(reference.parameters(), sgd_model.parameters()):
        assert th.allclose(after, before - 0.1 * after.grad) and not th.equal(after, before)


def test_adam_step_after_load_state_dict_uses_the_loaded_state() -> None:
    """Four steps in one optimizer equal two, a save and load into a new optimizer, and two more."""
    generator = th.Generator().manual_seed(1)
    gradients = [[th.randn(p.shape, generator=generator) for p in network().parameters()] for _ in range(4)]

    def steps(model: th.nn.Module, optimizer: th.optim.Optimizer, indices: range) -> None:
        for index in indices:
            for parameter, gradient in zip(model.parameters(), gradients[index]):
                parameter.grad = gradient.clone()
            adam_step(optimizer)

    expected_model = network()
    steps(expected_model, th.optim.Adam(expected_model.parameters(), lr=1e-2, fused=True), range(4))
    model = network()
    first = th.optim.Adam(model.parameters(), lr=1e-2, fused=True)
    steps(model, first, range(2))
    second = th.optim.Adam(model.parameters(), lr=1e-2, fused=True)
    second.load_state_dict(first.state_dict())
    steps(model, second, range(2, 4))
    for a, b in zip(expected_model.parameters(), model.parameters()):
        assert th.equal(a, b)


def test_zero_grad_clears_every_gradient_and_defers_to_an_optimizer_of_its_own() -> None:
    model = network()
    optimizer = th.optim.Adam(model.parameters(), lr=1e-3)
    set_gradients(model, th.Generator().manual_seed(5))
    zero_grad(optimizer)
    assert all(parameter.grad is None for parameter in model.parameters())

    class Counting(th.optim.SGD):
        calls = 0

        def zero_grad(self, set_to_none: bool = True) -> None:
            Counting.calls += 1
            super().zero_grad(set_to_none)

    zero_grad(Counting(model.parameters(), lr=0.1))
    assert Counting.calls == 1
