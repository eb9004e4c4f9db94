"""
The schema of a run's configuration: one frozen dataclass per group (``sac``, ``policy``, ``curiosity``,
``callback``, ``adapt``, ``torch``; the other algorithms' groups are in :mod:`sb3_toc.lab.algorithms`), each field
with its type, its check (range or choices) and one line of help (:func:`~sb3_toc.lab.settings.accepts`). From it
come the presets' values (:mod:`sb3_toc.lab.presets`), ``--set GROUP.KEY=VALUE`` and its errors, ``sb3-toc
presets`` and the checks of every ``config.json`` read back.

Why dataclasses and not a schema library (pydantic, OmegaConf): the groups are a few flat records of numbers,
strings and tuples whose checks are ranges and choices; the standard library's frozen dataclasses with a check and a
help per field do all of it (typed values, an error naming the key, the bad value and what is accepted, the help
line), and a library would add a dependency of its own version range to every install for no behaviour a user
would see.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

from sb3_toc.curiosity.base import REWARD_NORMALIZERS
from sb3_toc.curiosity.features import FEATURE_TYPES
from sb3_toc.lab.algorithms import (
    ALGORITHMS,
)
from sb3_toc.lab.settings import (
    BATCH,
    CLOSED_UNIT,
    CNN,
    COEF,
    COUNT,
    KEY,
    MAX_GRADIENT_STEPS,
    MAX_THREADS,
    RATE,
    SCALE,
    STEPS,
    WIDTH,
    Group,
    OffPolicySettings,
    accepts,
    adapt_ent_coef,
    ent_coef_check,
    number,
    or_none,
    sizes,
)
from sb3_toc.replay.ledger import REWARD_MODES

#: What SAC's policy reads (``policy.input``): ``"image"``, the image keys of a ``Dict`` observation alone (the
#: paper: "the input to RL agent consists of visual features alone"; touch goes to the curiosity module only),
#: ``"state"``, its ``state`` key alone (MiniTouch's ``obs_mode="state"``: the same split with the scene as numbers),
#: or ``"image+touch"``, every key. A ``Box`` observation is read whole either way.
POLICY_INPUTS = ("image", "state", "image+touch")


def _normalizer(value: Any) -> str:
    good = isinstance(value, bool) or (isinstance(value, str) and value in REWARD_NORMALIZERS)
    return "" if good else "true (as 'std'), 'std', 'rms' or false"


def _features(value: Any) -> str:
    return "" if value is None or value in FEATURE_TYPES else f"one of {list(FEATURE_TYPES)} or null (the method's)"


@dataclass(frozen=True)
class SACSettings(OffPolicySettings):
    """The ``sac`` group: SB3 ``SAC``'s arguments and :class:`~sb3_toc.SharedEncoderSAC`'s ``reward_scale``."""

    group: ClassVar[str] = "sac"

    ent_coef: float | str = accepts(
        ent_coef_check,
        help="entropy coefficient: a number, 'auto' (tuned towards the target entropy) or 'auto_<initial>'",
    )
    reward_scale: float = accepts(SCALE, help="factor of the reward SAC learns from (the paper's 100)")


@dataclass(frozen=True)
class PolicySettings(Group):
    """The ``policy`` group: the SAC networks and what they read (:data:`POLICY_INPUTS`)."""

    group: ClassVar[str] = "policy"

    net_arch: tuple[int, ...] = accepts(sizes(), help="hidden layers of the actor and the critics (LeakyReLU)")
    cnn_channels: tuple[int, ...] = accepts(
        CNN, help="channels of the image encoder's convolutions (the paper's kernels and strides)"
    )
    cnn_output_dim: int = accepts(WIDTH, help="features of each image")
    input: str = accepts(
        lambda value: "" if value in POLICY_INPUTS else f"one of {list(POLICY_INPUTS)}",
        help="what the policy reads: 'image' (the image keys), 'state' (the state key) or 'image+touch' (every key)",
    )


@dataclass(frozen=True)
class CuriositySettings(Group):
    """
    The ``curiosity`` group: the module's features and ToC's lambda (``None``: the method's default; a run's
    ``RunSpec.features`` and ``forward_weight`` set them too), its networks and keys, and the exploration's reward
    mode and weights.
    """

    group: ClassVar[str] = "curiosity"

    features_dim: int = accepts(WIDTH, help="features of the curiosity module's encoder")
    hidden_dims: tuple[int, ...] = accepts(sizes(), help="hidden layers of its decoders and forward models")
    cnn_channels: tuple[int, ...] = accepts(CNN, help="channels of its image encoder's convolutions")
    vision_key: str = accepts(KEY, help="the observation key it sees (an image, or a state vector)")
    touch_key: str = accepts(KEY, help="the observation key of the touch vector (the ToC methods' target)")
    reward_mode: str = accepts(
        lambda value: "" if value in REWARD_MODES else f"one of {list(REWARD_MODES)}",
        help="the exploration's reward: 'intrinsic' alone (the paper's), 'mixed' or 'extrinsic'",
    )
    extrinsic_coef: float = accepts(COEF, help="weight of the task reward in a mixed reward")
    intrinsic_coef: float = accepts(COEF, help="weight of the intrinsic reward")
    normalize_reward: bool | str = accepts(
        _normalizer, default=True, help="the intrinsic reward's normaliser: 'std', 'rms', 'centred' or false"
    )
    features: str | None = accepts(
        _features, default=None, help="the module's features: 'learned', 'random' or 'idf' (null: the method's)"
    )
    forward_weight: float | None = accepts(
        or_none(CLOSED_UNIT),
        default=None,
        help="ToC's lambda: the forward model's share of the intrinsic reward (null: the method's)",
    )


@dataclass(frozen=True)
class CallbackSettings(Group):
    """The ``callback`` group: :class:`~sb3_toc.CuriosityCallback`'s arguments."""

    group: ClassVar[str] = "callback"

    learning_rate: float = accepts(RATE, help="Adam's learning rate of the curiosity module")
    batch_size: int = accepts(BATCH, help="minibatch of each of its updates")
    train_freq: int = accepts(STEPS, help="env steps between two trainings (off-policy)")
    gradient_steps: int = accepts(
        number(0, MAX_GRADIENT_STEPS, low_open=False, integer=True),
        help="gradient steps per training (on-policy: passes over the rollout)",
    )
    learning_starts: int = accepts(COUNT, help="transitions collected before the module's first update")
    refresh_freq: int | None = accepts(
        or_none(STEPS), help="env steps between two recomputations of the stored rewards (null: never)"
    )
    refresh_batch_size: int = accepts(BATCH, help="transitions per batch of a refresh")
    episodic: bool = accepts(
        lambda value: "" if isinstance(value, bool) else "true or false",
        help="whether the intrinsic return stops at episode ends (false: terminations stored as time-outs)",
    )


@dataclass(frozen=True)
class AdaptSettings(Group):
    """The ``adapt`` group: the two values the downstream phase changes."""

    group: ClassVar[str] = "adapt"

    ent_coef: float | str = accepts(
        adapt_ent_coef,
        default="auto",
        help="SAC's entropy coefficient downstream: a number, or 'auto' to go on tuning it",
    )
    learning_rate: float | None = accepts(
        or_none(RATE), default=None, help="the learning rate downstream (null: the algorithm's own)"
    )


@dataclass(frozen=True)
class TorchSettings(Group):
    """
    The ``torch`` group: ``num_threads`` (``None``: PyTorch's default) and ``bf16`` (the image encoders of SAC and
    of the curiosity module under bfloat16 autocast: :class:`~sb3_toc.networks.ConvEncoder`; off in both presets).
    """

    group: ClassVar[str] = "torch"

    num_threads: int | None = accepts(
        or_none(number(1, MAX_THREADS, low_open=False, integer=True)),
        help="PyTorch's threads (null: its default, one per physical core)",
    )
    bf16: bool = accepts(
        lambda value: "" if isinstance(value, bool) else "true or false",
        default=False,
        help="the image encoders under bfloat16 autocast",
    )


#: The settings class of each group, by the group's name in a configuration.
GROUPS: Mapping[str, type[Group]] = MappingProxyType(
    {
        "sac": SACSettings,
        **{name: item.settings for name, item in ALGORITHMS.items() if item.settings is not None},
        "policy": PolicySettings,
        "curiosity": CuriositySettings,
        "callback": CallbackSettings,
        "adapt": AdaptSettings,
        "torch": TorchSettings,
    }
)
