"""
:func:`adam_step`: one step of a fused ``torch.optim.Adam`` without the optimizer's per-call Python, and
:func:`zero_grad`: ``optimizer.zero_grad()`` likewise.

``Adam.step()`` with ``fused=True`` runs one kernel for all its parameters, but around it ``torch.optim`` spends
about 80 us per call on the CPU (the step wrapper, its profiler range and hooks, the per-parameter state checks of
``_init_group``, the grouping of tensors by device and dtype). The networks of the ``state`` preset are small
enough that this is a sizeable part of an update, and SAC + curiosity take four optimizer steps per env step.
:func:`adam_step` makes the same two calls ``Adam.step()`` makes for such an optimizer
(``torch._foreach_add_`` of the step counts, then ``torch._fused_adam_`` on the same lists, with the same
hyperparameters read from each parameter group at every call), so the parameters and the optimizer state are
the same bits, and the optimizer is an ordinary ``Adam`` whose ``state_dict()`` saves and loads as before.
Every case it does not cover goes through ``optimizer.step()``: another optimizer class, a group that is not
fused or uses amsgrad, a tensor learning rate, decoupled weight decay, complex or sparse tensors, parameters of
several devices or dtypes in one group, a parameter whose state is not made yet (the first step), a gradient
scaler's ``grad_scale`` or a registered step hook.
"""

from __future__ import annotations

import torch as th
from torch.optim.optimizer import _global_optimizer_post_hooks, _global_optimizer_pre_hooks

__all__ = ["adam_step", "zero_grad"]


def _fused_work(optimizer: th.optim.Optimizer) -> list[tuple[dict, list[th.Tensor], list[dict]]] | None:
    """:return: per parameter group, the parameters with a gradient and their states; ``None``: not covered"""
    if type(optimizer) is not th.optim.Adam or _global_optimizer_pre_hooks or _global_optimizer_post_hooks:
        return None
    if optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks:
        return None
    if getattr(optimizer, "grad_scale", None) is not None or getattr(optimizer, "found_inf", None) is not None:
        return None
    work = []
    for group in optimizer.param_groups:
        if not group["fused"] or group["amsgrad"] or group["differentiable"] or group["decoupled_weight_decay"]:
            return None
        if isinstance(group["lr"], th.Tensor):
            return None
        params = [param for param in group["params"] if param.grad is not None]
        if not params:
            continue
        first = params[0]
        states = []
        for param in params:
            state = optimizer.state.get(param)
            if not state or param.grad.is_sparse or param.is_complex():
                return None
            if param.device != first.device or param.dtype != first.dtype:
                return None
            states.append(state)
        work.append((group, params, states))
    return work


def adam_step(optimizer: th.optim.Optimizer) -> None:
    """
    ``optimizer.step()``, with the same result, for a fused Adam in the common case (see the module docstring).

    :param optimizer: any optimizer; those :func:`adam_step` does not cover take ``optimizer.step()``
    """
    work = _fused_work(optimizer)
    if work is None:
        optimizer.step()
        return
    with th.no_grad():
        for group, params, states in work:
            steps = [state["step"] for state in states]
            beta1, beta2 = group["betas"]
            th._foreach_add_(steps, 1)
            th._fused_adam_(
                params,
                [param.grad for param in params],
                [state["exp_avg"] for state in states],
                [state["exp_avg_sq"] for state in states],
                [],
                steps,
                amsgrad=False,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                maximize=group["maximize"],
                grad_scale=None,
                found_inf=None,
            )


def zero_grad(optimizer: th.optim.Optimizer) -> None:
    """
    ``optimizer.zero_grad()`` (``set_to_none=True``, its default): every parameter's gradient set to ``None``, without
    the profiler range and the per-group bookkeeping around it (about 50 us per call on the CPU). An optimizer class
    with its own ``zero_grad`` takes that one.

    :param optimizer: any optimizer
    """
    if type(optimizer).zero_grad is not th.optim.Optimizer.zero_grad:
        optimizer.zero_grad()
        return
    for group in optimizer.param_groups:
        for param in group["params"]:
            param.grad = None
