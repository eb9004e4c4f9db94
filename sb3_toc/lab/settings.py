"""
The schema of a run's settings: a group of settings is a frozen dataclass whose fields carry the check of their
values (:func:`accepts`, :class:`Group`), and the bounds and checks the groups share. The groups themselves are in
:mod:`sb3_toc.lab.presets` (SAC's, the networks', the curiosity's, ...) and :mod:`sb3_toc.lab.algorithms` (the other
algorithms').
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

#: The bounds of the settings: beyond them a value is a typo, or a run no machine of this field holds (the memory a
#: run allocates is checked too, against the machine's, before anything is written: ``sb3_toc.lab.memory``).
MAX_STEPS = 10**10
MAX_BUFFER = 10**9
MAX_BATCH = 10**6
MAX_WIDTH = 65_536
MAX_CHANNELS = 4_096
MAX_SCALE = 1e6
MAX_GRADIENT_STEPS = 10_000
MAX_THREADS = 1_024


def number(low: float, high: float = math.inf, low_open: bool = True, integer: bool = False) -> Callable[[Any], str]:
    kind = "an integer" if integer else "a number"
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high == math.inf else ']'}"

    def check(value: Any) -> str:
        numeric = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not numeric:
            return f"{kind} in {interval}"
        inside = (value > low if low_open else value >= low) and value <= high
        return "" if inside and math.isfinite(value) else f"{kind} in {interval}"

    return check


def sizes(low: int = 1, high: int = 100, largest: int = MAX_WIDTH) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        accepted = f"a list of {low} to {high} integers in [1, {largest}]"
        if not isinstance(value, (list, tuple)) or not low <= len(value) <= high:
            return accepted
        ok = all(isinstance(size, int) and not isinstance(size, bool) and 1 <= size <= largest for size in value)
        return "" if ok else accepted

    return check


def ent_coef_check(value: Any) -> str:
    accepted = f"a number in (0, {MAX_SCALE:g}], 'auto' or 'auto_<positive number>'"
    if isinstance(value, str):
        if value == "auto":
            return ""
        head, _, initial = value.partition("_")
        try:
            return "" if head == "auto" and 0 < float(initial) < math.inf else accepted
        except ValueError:
            return accepted
    return "" if not SCALE(value) else accepted


def or_none(check: Callable[[Any], str]) -> Callable[[Any], str]:
    return lambda value: "" if value is None else (check(value) and f"{check(value)} or null")


RATE = number(0.0, 1.0)  # a learning rate
SCALE = number(0.0, MAX_SCALE)  # a positive factor
STEPS = number(1, MAX_STEPS, low_open=False, integer=True)  # env steps between two things
COUNT = number(0, MAX_STEPS, low_open=False, integer=True)  # env steps before something
BATCH = number(1, MAX_BATCH, low_open=False, integer=True)
WIDTH = number(1, MAX_WIDTH, low_open=False, integer=True)
UNIT = number(0.0, 1.0)
CNN = sizes(1, 4, MAX_CHANNELS)
COEF = number(-MAX_SCALE, MAX_SCALE, low_open=False)


def KEY(value: Any) -> str:
    return "" if isinstance(value, str) and value else "a non-empty string (an observation key)"


def adapt_ent_coef(value: Any) -> str:
    return "" if value == "auto" else SCALE(value) and f"a number in (0, {MAX_SCALE:g}] or 'auto'"


def accepts(check: Callable[[Any], str], help: str, **kwargs: Any) -> Any:
    """
    :param check: judges a value: ``""`` for a good one, else what the field accepts
    :param help: what the setting does, in one line (``sb3-toc presets`` prints it)
    :return: the dataclass field
    """
    if not help:
        raise ValueError("every setting needs a line of help")
    return field(metadata={"check": check, "help": help}, **kwargs)


class Group:
    """
    A group of settings that checks its own values when it is made: each field's ``check`` (its metadata) returns
    ``""`` for a good value, else what the field accepts.
    """

    group: ClassVar[str]

    @classmethod
    def help(cls) -> dict[str, str]:
        """:return: each setting's line of help, by name"""
        return {item.name: item.metadata["help"] for item in fields(cls)}  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        for item in fields(self):  # type: ignore[arg-type]
            value = getattr(self, item.name)
            problem = item.metadata["check"](value)
            if problem:
                raise ValueError(
                    f"bad configuration value {self.group}.{item.name}={value!r}: accepted is {problem} "
                    f"({self.group}.{item.name}: {item.metadata['help']})"
                )


#: Checks the algorithms' groups share.
CLOSED_UNIT = number(0.0, 1.0, low_open=False)  # a discount, a lambda, a probability
BUFFER = number(1, MAX_BUFFER, low_open=False, integer=True)
GRADIENT_STEPS = number(1, MAX_GRADIENT_STEPS, low_open=False, integer=True)
NON_NEGATIVE = number(0.0, MAX_SCALE, low_open=False)
POSITIVE = number(0.0, MAX_SCALE)


@dataclass(frozen=True)
class OffPolicySettings(Group):
    """What every off-policy algorithm's group holds (SAC's, TD3's, DQN's): SB3's arguments they share."""

    learning_rate: float = accepts(RATE, help="the optimizers' learning rate (Adam's; SAC's entropy coefficient's too)")
    buffer_size: int = accepts(BUFFER, help="replay buffer slots (a run fills at most its steps)")
    batch_size: int = accepts(BATCH, help="minibatch of each gradient step")
    learning_starts: int = accepts(COUNT, help="env steps of random actions before the first update")
    train_freq: int = accepts(STEPS, help="env steps between two trainings")
    gradient_steps: int = accepts(GRADIENT_STEPS, help="gradient steps per training")
    gamma: float = accepts(CLOSED_UNIT, help="discount of the return")
    tau: float = accepts(UNIT, help="Polyak coefficient of the target networks' update (1: a copy)")


@dataclass(frozen=True)
class OnPolicySettings(Group):
    """What every on-policy algorithm's group holds (PPO's, A2C's): SB3's arguments they share."""

    learning_rate: float = accepts(RATE, help="the optimizer's learning rate (PPO: Adam, A2C: RMSprop)")
    n_steps: int = accepts(STEPS, help="env steps per env of a rollout")
    gamma: float = accepts(CLOSED_UNIT, help="discount of the return")
    gae_lambda: float = accepts(CLOSED_UNIT, help="GAE's lambda (1: plain returns)")
    ent_coef: float = accepts(NON_NEGATIVE, help="weight of the entropy bonus")
    vf_coef: float = accepts(NON_NEGATIVE, help="weight of the value loss")
    max_grad_norm: float = accepts(POSITIVE, help="gradient norm clip")
