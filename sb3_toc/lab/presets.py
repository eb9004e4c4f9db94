"""
Training presets: every hyper-parameter of an image SAC + curiosity run in one place.

* ``"paper"``: the paper's SAC table (Adam, learning rate 3e-5, minibatch 128, reward scale 100,
  replay buffer 1e6, two hidden layers of 128 with LeakyReLU, discount 0.99) and its encoder (four
  convolutions, 256 features) for both SAC and the curiosity module; one gradient step per env step.
  Meant for CUDA: on a 2-core CPU it runs at a few env steps per second (see the README).
* ``"state"``: the paper's SAC table exactly, for state observations (MiniTouch's ``*State-v3`` ids, whose
  ``state`` key stands for the image): ``"paper"`` with SAC reading ``state`` alone (``policy.input="state"``,
  through :func:`~sb3_toc.sac.policies.symlog` into the paper's two hidden layers of 128 with LeakyReLU, so no
  convolution anywhere) and the curiosity module's vision encoder an MLP on ``state``
  (:class:`~sb3_toc.networks.MlpEncoder`: the paper's 256 features and 128-wide hidden layers). One PyTorch thread
  (a 128-wide MLP gains nothing from a second; two runs share a 2-core machine). Its downstream phase keeps the
  automatic entropy coefficient (``adapt.ent_coef="auto"``, tuned on from its value at the switch towards SAC's
  target entropy) and the paper's learning rate 3e-5. The pilot (``results/state/README.md``) chose this over
  ``"paper"``'s fixed 0.01: at the paper's reward scale of 100 a fixed 0.01 made the downstream policy
  near-deterministic (ToC's entropy -42 nats on average over the first 20k downstream steps, SAC's -9), while the
  automatic coefficient held it near the target (-4.9 and +2.4 nats).
* ``"cpu"``: sized for a 2-core machine. What differs from ``"paper"``, and why:

  - the encoders are the paper's first two convolutions at half width (16 and 32 channels) with 128
    features, for SAC and for the curiosity module: a forward + backward pass over 64 frames costs
    about 6 ms instead of 60 ms;
  - minibatch 64 and one SAC gradient step per **two** env steps (``train_freq=2``), one curiosity
    update per four env steps;
  - learning rate 3e-4 (SB3's default; the paper's 3e-5 is for 1M-step runs), reward scale 1 with
    the entropy coefficient tuned automatically (the intrinsic reward is already normalised to unit
    std), replay buffer of 100k frames stored once (:class:`~sb3_toc.FrameOnceDictReplayBuffer`);
  - the stored intrinsic rewards are refreshed every 10k steps (the staleness bound of
    :class:`~sb3_toc.CuriosityCallback`).

The presets are typed (:class:`Preset`, :data:`PAPER_PRESET`, :data:`CPU_PRESET`, :data:`STATE_PRESET`: frozen
dataclasses, one per group, each checking its own values when it is made); a run's configuration is their
nested-dict form, checked by making the groups from it (:func:`check_config`). The presets use
:class:`~sb3_toc.SharedEncoderSAC` (one critic-trained encoder, read detached by the actor). A configuration is a
nested dict ``{"sac": ..., "policy": ..., "curiosity": ..., "callback": ..., "adapt": ...}``;
:func:`resolve_config` applies overrides to a preset and checks their names, :func:`make_sac` and
:func:`make_curiosity_callback` build the pieces from it.
"adapt" holds the two values the paper changes for the downstream phase: the entropy coefficient
and the learning rate. The paper gives neither value; in both presets ``adapt.learning_rate`` equals
the SAC learning rate, so only the entropy coefficient changes at the switch (nothing measured here
yet says which other learning rate to use); the state preset keeps it automatic (its pilot: the module docstring's
``"state"`` item). ``callback.episodic=False`` makes the exploration's
intrinsic return non-episodic (see :class:`~sb3_toc.CuriosityCallback`); ``policy.input`` chooses
what SAC reads (:data:`POLICY_INPUTS`).
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_toc.callback import CuriosityCallback
from sb3_toc.curiosity.base import REWARD_NORMALIZERS, CuriosityModule
from sb3_toc.curiosity.features import FEATURE_TYPES
from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS
from sb3_toc.replay.buffer import FrameOnceDictReplayBuffer
from sb3_toc.replay.compact import CompactReplayBuffer
from sb3_toc.replay.ledger import REWARD_MODES
from sb3_toc.sac.algorithm import SharedEncoderSAC

Config = dict[str, dict[str, Any]]

#: What SAC's policy reads (``policy.input``): ``"image"``, the image keys of a ``Dict`` observation alone (the
#: paper: "the input to RL agent consists of visual features alone"; touch goes to the curiosity module only),
#: ``"state"``, its ``state`` key alone (MiniTouch's ``obs_mode="state"``: the same split with the scene as numbers),
#: or ``"image+touch"``, every key. A ``Box`` observation is read whole either way.
POLICY_INPUTS = ("image", "state", "image+touch")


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


def _number(low: float, high: float = math.inf, low_open: bool = True, integer: bool = False) -> Callable[[Any], str]:
    kind = "an integer" if integer else "a number"
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high == math.inf else ']'}"

    def check(value: Any) -> str:
        numeric = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not numeric:
            return f"{kind} in {interval}"
        inside = (value > low if low_open else value >= low) and value <= high
        return "" if inside and math.isfinite(value) else f"{kind} in {interval}"

    return check


def _sizes(low: int = 1, high: int = 100, largest: int = MAX_WIDTH) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        accepted = f"a list of {low} to {high} integers in [1, {largest}]"
        if not isinstance(value, (list, tuple)) or not low <= len(value) <= high:
            return accepted
        ok = all(isinstance(size, int) and not isinstance(size, bool) and 1 <= size <= largest for size in value)
        return "" if ok else accepted

    return check


def _ent_coef(value: Any) -> str:
    accepted = f"a number in (0, {MAX_SCALE:g}], 'auto' or 'auto_<positive number>'"
    if isinstance(value, str):
        if value == "auto":
            return ""
        head, _, initial = value.partition("_")
        try:
            return "" if head == "auto" and 0 < float(initial) < math.inf else accepted
        except ValueError:
            return accepted
    return "" if not _SCALE(value) else accepted


def _or_none(check: Callable[[Any], str]) -> Callable[[Any], str]:
    return lambda value: "" if value is None else (check(value) and f"{check(value)} or null")


_RATE = _number(0.0, 1.0)  # a learning rate
_SCALE = _number(0.0, MAX_SCALE)  # a positive factor
_STEPS = _number(1, MAX_STEPS, low_open=False, integer=True)  # env steps between two things
_COUNT = _number(0, MAX_STEPS, low_open=False, integer=True)  # env steps before something
_BATCH = _number(1, MAX_BATCH, low_open=False, integer=True)
_WIDTH = _number(1, MAX_WIDTH, low_open=False, integer=True)
_UNIT = _number(0.0, 1.0)
_CNN = _sizes(1, 4, MAX_CHANNELS)
_COEF = _number(-MAX_SCALE, MAX_SCALE, low_open=False)


def _normalizer(value: Any) -> str:
    good = isinstance(value, bool) or (isinstance(value, str) and value in REWARD_NORMALIZERS)
    return "" if good else "true (as 'std'), 'std', 'rms' or false"


def _features(value: Any) -> str:
    return "" if value is None or value in FEATURE_TYPES else f"one of {list(FEATURE_TYPES)} or null (the method's)"


def _KEY(value: Any) -> str:
    return "" if isinstance(value, str) and value else "a non-empty string (an observation key)"


def _adapt_ent_coef(value: Any) -> str:
    return "" if value == "auto" else _SCALE(value) and f"a number in (0, {MAX_SCALE:g}] or 'auto'"


def _accepts(check: Callable[[Any], str], **kwargs: Any) -> Any:
    """:return: a dataclass field whose values ``check`` judges (``""``: good, else what is accepted)"""
    return field(metadata={"check": check}, **kwargs)


class _Group:
    """
    A group of settings that checks its own values when it is made: each field's ``check`` (its metadata) returns
    ``""`` for a good value, else what the field accepts.
    """

    group: ClassVar[str]

    def __post_init__(self) -> None:
        for item in fields(self):  # type: ignore[arg-type]
            value = getattr(self, item.name)
            problem = item.metadata["check"](value)
            if problem:
                raise ValueError(f"bad configuration value {self.group}.{item.name}={value!r}: accepted is {problem}")


@dataclass(frozen=True)
class SACSettings(_Group):
    """The ``sac`` group: SB3 ``SAC``'s arguments and :class:`~sb3_toc.SharedEncoderSAC`'s ``reward_scale``."""

    group: ClassVar[str] = "sac"

    learning_rate: float = _accepts(_RATE)
    buffer_size: int = _accepts(_number(1, MAX_BUFFER, low_open=False, integer=True))
    batch_size: int = _accepts(_BATCH)
    learning_starts: int = _accepts(_COUNT)
    train_freq: int = _accepts(_STEPS)
    gradient_steps: int = _accepts(_number(1, MAX_GRADIENT_STEPS, low_open=False, integer=True))
    gamma: float = _accepts(_number(0.0, 1.0, low_open=False))
    tau: float = _accepts(_UNIT)
    ent_coef: float | str = _accepts(_ent_coef)
    reward_scale: float = _accepts(_SCALE)


@dataclass(frozen=True)
class PolicySettings(_Group):
    """The ``policy`` group: the SAC networks and what they read (:data:`POLICY_INPUTS`)."""

    group: ClassVar[str] = "policy"

    net_arch: tuple[int, ...] = _accepts(_sizes())
    cnn_channels: tuple[int, ...] = _accepts(_CNN)
    cnn_output_dim: int = _accepts(_WIDTH)
    input: str = _accepts(lambda value: "" if value in POLICY_INPUTS else f"one of {list(POLICY_INPUTS)}")


@dataclass(frozen=True)
class CuriositySettings(_Group):
    """
    The ``curiosity`` group: the module's features and ToC's lambda (``None``: the method's default; a run's
    ``RunSpec.features`` and ``forward_weight`` set them too), its networks and keys, and the exploration's reward
    mode and weights.
    """

    group: ClassVar[str] = "curiosity"

    features_dim: int = _accepts(_WIDTH)
    hidden_dims: tuple[int, ...] = _accepts(_sizes())
    cnn_channels: tuple[int, ...] = _accepts(_CNN)
    vision_key: str = _accepts(_KEY)
    touch_key: str = _accepts(_KEY)
    reward_mode: str = _accepts(lambda value: "" if value in REWARD_MODES else f"one of {list(REWARD_MODES)}")
    extrinsic_coef: float = _accepts(_COEF)
    intrinsic_coef: float = _accepts(_COEF)
    normalize_reward: bool | str = _accepts(_normalizer, default=True)
    features: str | None = _accepts(_features, default=None)
    forward_weight: float | None = _accepts(_or_none(_number(0.0, 1.0, low_open=False)), default=None)


@dataclass(frozen=True)
class CallbackSettings(_Group):
    """The ``callback`` group: :class:`~sb3_toc.CuriosityCallback`'s arguments."""

    group: ClassVar[str] = "callback"

    learning_rate: float = _accepts(_RATE)
    batch_size: int = _accepts(_BATCH)
    train_freq: int = _accepts(_STEPS)
    gradient_steps: int = _accepts(_number(0, MAX_GRADIENT_STEPS, low_open=False, integer=True))
    learning_starts: int = _accepts(_COUNT)
    refresh_freq: int | None = _accepts(_or_none(_STEPS))
    refresh_batch_size: int = _accepts(_BATCH)
    episodic: bool = _accepts(lambda value: "" if isinstance(value, bool) else "true or false")


@dataclass(frozen=True)
class AdaptSettings(_Group):
    """The ``adapt`` group: the two values the downstream phase changes."""

    group: ClassVar[str] = "adapt"

    ent_coef: float | str = _accepts(_adapt_ent_coef)
    learning_rate: float = _accepts(_RATE)


@dataclass(frozen=True)
class TorchSettings(_Group):
    """
    The ``torch`` group: ``num_threads`` (``None``: PyTorch's default) and ``bf16`` (the image encoders of SAC and
    of the curiosity module under bfloat16 autocast: :class:`~sb3_toc.networks.ConvEncoder`; off in both presets).
    """

    group: ClassVar[str] = "torch"

    num_threads: int | None = _accepts(_or_none(_number(1, MAX_THREADS, low_open=False, integer=True)))
    bf16: bool = _accepts(lambda value: "" if isinstance(value, bool) else "true or false", default=False)


@dataclass(frozen=True)
class Preset:
    """
    A preset, typed: every value of every group, as an editor and a reader see them. :meth:`to_config` gives
    the nested dict that :func:`resolve_config`, ``--set`` and ``config.json`` use.
    """

    sac: SACSettings
    policy: PolicySettings
    curiosity: CuriositySettings
    callback: CallbackSettings
    adapt: AdaptSettings
    torch: TorchSettings

    def to_config(self) -> Config:
        """:return: ``{group: {key: value}}`` (sequences as lists, as in ``config.json``)"""
        return {
            group.name: {
                key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(getattr(self, group.name)).items()
            }
            for group in fields(self)
        }


#: The settings class of each group, by the group's name in a configuration.
GROUPS: Mapping[str, type[_Group]] = MappingProxyType(
    {
        "sac": SACSettings,
        "policy": PolicySettings,
        "curiosity": CuriositySettings,
        "callback": CallbackSettings,
        "adapt": AdaptSettings,
        "torch": TorchSettings,
    }
)

#: The paper's preset.
PAPER_PRESET = Preset(
    sac=SACSettings(
        learning_rate=3e-5,
        buffer_size=1_000_000,
        batch_size=128,
        learning_starts=1_000,
        train_freq=1,
        gradient_steps=1,
        gamma=0.99,
        tau=0.005,
        ent_coef="auto",
        reward_scale=100.0,
    ),
    policy=PolicySettings(net_arch=(128, 128), cnn_channels=PAPER_CNN_CHANNELS, cnn_output_dim=256, input="image"),
    curiosity=CuriositySettings(
        features_dim=256,
        hidden_dims=(128, 128),
        cnn_channels=PAPER_CNN_CHANNELS,
        vision_key="image",
        touch_key="touch",
        reward_mode="intrinsic",
        extrinsic_coef=1.0,
        intrinsic_coef=1.0,
    ),
    callback=CallbackSettings(
        learning_rate=1e-4,
        batch_size=128,
        train_freq=1,
        gradient_steps=1,
        learning_starts=1_000,
        refresh_freq=10_000,
        refresh_batch_size=512,
        episodic=False,
    ),
    adapt=AdaptSettings(ent_coef=0.01, learning_rate=3e-5),
    torch=TorchSettings(num_threads=None),
)

#: The preset sized for a 2-core CPU (what differs from the paper's: the module docstring).
CPU_PRESET = replace(
    PAPER_PRESET,
    sac=replace(
        PAPER_PRESET.sac,
        learning_rate=3e-4,
        buffer_size=100_000,
        batch_size=64,
        train_freq=2,
        tau=0.01,
        reward_scale=1.0,
    ),
    policy=replace(PAPER_PRESET.policy, cnn_channels=LIGHT_CNN_CHANNELS, cnn_output_dim=128),
    curiosity=replace(PAPER_PRESET.curiosity, features_dim=128, cnn_channels=LIGHT_CNN_CHANNELS),
    callback=replace(PAPER_PRESET.callback, batch_size=64, train_freq=4),
    adapt=replace(PAPER_PRESET.adapt, learning_rate=3e-4),
)

#: The paper's SAC table for state observations (the module docstring).
STATE_PRESET = replace(
    PAPER_PRESET,
    policy=replace(PAPER_PRESET.policy, input="state"),
    curiosity=replace(PAPER_PRESET.curiosity, vision_key="state"),
    adapt=replace(PAPER_PRESET.adapt, ent_coef="auto"),
    torch=TorchSettings(num_threads=1),
)

#: The presets by name, as read-only nested dicts (:func:`preset_config` returns a copy to modify).
PRESETS: Mapping[str, Mapping[str, Mapping[str, Any]]] = MappingProxyType(
    {
        name: MappingProxyType({group: MappingProxyType(values) for group, values in preset.to_config().items()})
        for name, preset in (("cpu", CPU_PRESET), ("paper", PAPER_PRESET), ("state", STATE_PRESET))
    }
)


#: Keys added after run folders were made, with the value those runs had: a ``config.json`` written before a key
#: existed is read as having it (:func:`with_added_keys`), so the folder still resumes.
ADDED_KEYS: Mapping[str, Any] = MappingProxyType(
    {
        "torch.bf16": False,
        "curiosity.normalize_reward": True,
        "curiosity.features": None,
        "curiosity.forward_weight": None,
    }
)


#: Keys that a ``config.json`` written before they joined the preset kept only in the run's definition (``RunSpec``'s
#: field of the same meaning, at the top level): :func:`with_added_keys` reads them from there.
MOVED_KEYS: Mapping[str, str] = MappingProxyType(
    {"curiosity.features": "features", "curiosity.forward_weight": "forward_weight"}
)


def with_added_keys(resolved: Any, definition: Mapping[str, Any] | None = None) -> Any:
    """
    :param resolved: a resolved configuration as ``config.json`` stores it (``{group: {key: value}}``)
    :param definition: the whole ``config.json`` it came from, whose run definition gives the :data:`MOVED_KEYS`
    :return: a copy with every :data:`ADDED_KEYS` key it lacks, at the value runs had before the key existed, or the
        definition's value for a moved key (anything that is not such a mapping is returned as it is)
    """
    if not isinstance(resolved, dict) or not all(isinstance(values, dict) for values in resolved.values()):
        return resolved
    filled = {group: dict(values) for group, values in resolved.items()}
    for dotted, value in ADDED_KEYS.items():
        group, key = dotted.split(".")
        if dotted in MOVED_KEYS and isinstance(definition, Mapping):
            value = definition.get(MOVED_KEYS[dotted], value)
        if group in filled:
            filled[group].setdefault(key, value)
    return filled


def check_config(config: Config) -> None:
    """
    Check the type and range of every value of a configuration: each group is made from it, and checks itself.

    :param config: a configuration (:func:`resolve_config` checks the ones it returns)
    :raises ValueError: naming the first bad value and what it accepts, or a group or key that does not exist
    """
    for group, values in config.items():
        if group not in GROUPS:
            raise ValueError(f"unknown configuration group {group!r}: accepted are {list(GROUPS)}")
        names = [item.name for item in fields(GROUPS[group])]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ValueError(f"unknown configuration keys {[f'{group}.{key}' for key in unknown]}")
        GROUPS[group](**values)


def preset_config(name: str) -> Config:
    """
    :param name: ``"cpu"``, ``"paper"`` or ``"state"``
    :return: a deep copy of the preset's configuration
    :raises ValueError: for an unknown preset
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}: accepted are {list(PRESETS)}")
    return copy.deepcopy({group: dict(values) for group, values in PRESETS[name].items()})


def resolve_config(name: str, overrides: Mapping[str, Any] | None = None) -> Config:
    """
    A preset with some values replaced.

    .. code-block:: python

        config = resolve_config("cpu", {"sac.batch_size": 128, "callback.refresh_freq": None})

    :param name: the preset
    :param overrides: ``"group.key"`` -> value, for keys the preset has
    :return: the resolved configuration
    :raises ValueError: for an unknown preset, group or key, or a value of the wrong type or out of range
        (:func:`check_config`)
    """
    config = preset_config(name)
    for dotted, value in (overrides or {}).items():
        group, _, key = dotted.partition(".")
        if group not in config or key not in config[group]:
            accepted = [f"{g}.{k}" for g, values in config.items() for k in values]
            near = [repr(name) for name in difflib.get_close_matches(dotted, accepted)]
            guess = " or ".join([", ".join(near[:-1]), near[-1]] if len(near) > 1 else near)
            hint = f"did you mean {guess}? (accepted are {accepted})" if near else f"accepted are {accepted}"
            raise ValueError(f"unknown configuration key {dotted!r}: {hint}")
        config[group][key] = value
    check_config(config)
    return config


def apply_torch_settings(config: Config) -> int:
    """
    Apply ``config["torch"]``: ``num_threads`` (``None``: PyTorch's default, one per physical core).

    :param config: a resolved configuration
    :return: the number of threads PyTorch uses
    """
    threads = config["torch"]["num_threads"]
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"torch.num_threads must be a positive integer or None, got {threads}")
        th.set_num_threads(int(threads))
    return th.get_num_threads()


def image_keys(space: spaces.Dict) -> list[str]:
    """:return: the keys of ``space`` that hold images (SB3's ``is_image_space``, the channels not checked)"""
    return [
        key
        for key, value in space.spaces.items()
        if is_image_space(value, check_channels=False, normalized_image=False)
    ]


def features_extractor_kwargs(observation_space: spaces.Space, config: Config) -> dict[str, Any]:
    """
    :param observation_space: what SAC observes
    :param config: a resolved configuration
    :return: the arguments of SAC's :class:`~sb3_toc.sac.ImageTouchExtractor` (``policy.input``'s keys)
    :raises ValueError: if the observation lacks what ``policy.input`` reads
    """
    policy = config["policy"]
    extractor_kwargs: dict[str, Any] = {
        "cnn_channels": tuple(policy["cnn_channels"]),
        "cnn_output_dim": int(policy["cnn_output_dim"]),
        "bf16": bool(config["torch"]["bf16"]),
    }
    if policy["input"] == "state" and isinstance(observation_space, spaces.Dict):
        if "state" not in observation_space.spaces:
            raise ValueError(
                f"policy.input='state' but the observation has no 'state' key ({list(observation_space.spaces)}):"
                f" use a state env (e.g. MiniTouch/OpeningState-v3) or policy.input='image' / 'image+touch'"
            )
        extractor_kwargs["keys"] = ["state"]
    if policy["input"] == "image" and isinstance(observation_space, spaces.Dict):
        images = image_keys(observation_space)
        if not images:
            raise ValueError(
                f"policy.input='image' but the observation has no image key ({list(observation_space.spaces)}): "
                f"set policy.input='image+touch' to read every key"
            )
        extractor_kwargs["keys"] = images
    return extractor_kwargs


def make_sac(
    env: VecEnv,
    config: Config,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
    verbose: int = 0,
) -> SharedEncoderSAC:
    """
    :param env: the training envs (``Dict`` observations use the frame-once replay buffer, others SB3's, pickled
        with the filled slots only as the frame-once one is)
    :param config: a resolved configuration (:func:`resolve_config`)
    :param seed: the model's seed
    :param device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``
    :param tensorboard_log: TensorBoard folder
    :param verbose: SB3 verbosity
    :return: the SAC model
    """
    policy = config["policy"]
    extractor_kwargs = features_extractor_kwargs(env.observation_space, config)
    policy_kwargs = {"net_arch": list(policy["net_arch"]), "activation_fn": nn.LeakyReLU}
    policy_kwargs["features_extractor_kwargs"] = extractor_kwargs
    buffer_class = FrameOnceDictReplayBuffer if isinstance(env.observation_space, spaces.Dict) else CompactReplayBuffer
    return SharedEncoderSAC(
        "SharedEncoderPolicy",
        env,
        replay_buffer_class=buffer_class,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device=device,
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        **config["sac"],
    )


def curiosity_kwargs(config: Config) -> dict[str, Any]:
    """
    :param config: a resolved configuration
    :return: the network sizes and observation keys to pass to :func:`sb3_toc.make_curiosity`
    """
    values = config["curiosity"]
    kwargs = {
        "features_dim": int(values["features_dim"]),
        "hidden_dims": tuple(values["hidden_dims"]),
        "cnn_channels": tuple(values["cnn_channels"]),
        "vision_key": values["vision_key"],
        "touch_key": values["touch_key"],
        "normalize_reward": values["normalize_reward"],
    }
    # None: the method's default (make_curiosity's features=None; a forward_weight only for the methods with one).
    kwargs["features"] = values.get("features")
    if values.get("forward_weight") is not None:
        kwargs["forward_weight"] = float(values["forward_weight"])
    return kwargs


def wrapper_kwargs(config: Config) -> dict[str, Any]:
    """
    :param config: a resolved configuration
    :return: the exploration's reward mode and weights, for :class:`~sb3_toc.CuriosityWrapper`
    """
    values = config["curiosity"]
    return {key: values[key] for key in ("reward_mode", "extrinsic_coef", "intrinsic_coef")}


def make_curiosity_callback(curiosity: CuriosityModule, config: Config, verbose: int = 0) -> CuriosityCallback:
    """
    :param curiosity: the module (built with :func:`curiosity_kwargs`)
    :param config: a resolved configuration
    :param verbose: verbosity
    :return: the callback that trains it and keeps the replay rewards fresh
    """
    return CuriosityCallback(curiosity, verbose=verbose, **config["callback"])
