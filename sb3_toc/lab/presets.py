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
:func:`resolve_config` applies overrides to a preset and checks their names;
:mod:`sb3_toc.lab.builders` builds the pieces from it (:func:`~sb3_toc.lab.builders.make_model`,
:func:`~sb3_toc.lab.builders.make_curiosity_callback`). Each preset holds every algorithm's settings
(:mod:`sb3_toc.lab.algorithms`; :func:`other_algorithms`), and a configuration its run's algorithm's group alone.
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
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any

import torch as th

from sb3_toc.lab.algorithms import (
    A2CSettings,
    DQNSettings,
    PPOSettings,
    QRDQNSettings,
    TD3Settings,
    algorithm,
)
from sb3_toc.lab.schema import (  # noqa: F401  (the groups, which this module declared before schema)
    GROUPS,
    POLICY_INPUTS,
    AdaptSettings,
    CallbackSettings,
    CuriositySettings,
    PolicySettings,
    SACSettings,
    TorchSettings,
)
from sb3_toc.lab.settings import (
    Group,
)
from sb3_toc.networks import LIGHT_CNN_CHANNELS, PAPER_CNN_CHANNELS

Config = dict[str, dict[str, Any]]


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
    #: The other algorithms' groups, by name (:func:`other_algorithms`).
    algorithms: Mapping[str, Group] = field(default_factory=dict)

    def to_config(self, algo: str = "sac") -> Config:
        """
        :param algo: the algorithm whose group the configuration holds (its only algorithm group)
        :return: ``{group: {key: value}}`` (sequences as lists, as in ``config.json``); for another algorithm than
            SAC, ``adapt`` holds the learning rate only (``None``: the algorithm's), the entropy coefficient being SAC's
        :raises ValueError: for an algorithm the preset has no settings of
        """
        if algo != "sac" and algo not in self.algorithms:
            raise ValueError(f"unknown algo {algo!r}: accepted are {['sac', *self.algorithms]}")
        groups = {item.name: getattr(self, item.name) for item in fields(self) if item.name != "algorithms"}
        if algo != "sac":
            groups = {algo: self.algorithms[algo], **{name: value for name, value in groups.items() if name != "sac"}}
        config = {
            name: {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(group).items()}
            for name, group in groups.items()
        }
        if algo != "sac":
            config["adapt"] = {"learning_rate": None}
        return config


def other_algorithms(sac: SACSettings) -> dict[str, Group]:
    """
    The other algorithms' settings in a preset. The paper trains SAC only: TD3 takes the preset's SAC values where
    the two share a meaning (learning rate, buffer, minibatch, training frequency, discount, tau) and TD3's authors'
    for the rest (policy delay 2, target noise 0.2 clipped at 0.5, exploration noise 0.1); DQN and QR-DQN SB3's
    defaults with the preset's buffer and ``learning_starts``; PPO and A2C SB3's defaults.

    :param sac: the preset's SAC group
    :return: ``{algo: its group}``
    """
    shared = {
        key: getattr(sac, key)
        for key in ("learning_rate", "buffer_size", "batch_size", "learning_starts", "train_freq", "gradient_steps")
    }
    td3 = TD3Settings(
        **shared,
        gamma=sac.gamma,
        tau=sac.tau,
        policy_delay=2,
        target_policy_noise=0.2,
        target_noise_clip=0.5,
        action_noise=0.1,
    )
    dqn = {
        "learning_rate": 1e-4,
        "buffer_size": sac.buffer_size,
        "batch_size": 32,
        "learning_starts": sac.learning_starts,
        "train_freq": 4,
        "gradient_steps": 1,
        "gamma": 0.99,
        "tau": 1.0,
        "target_update_interval": 10_000,
        "exploration_fraction": 0.1,
        "exploration_initial_eps": 1.0,
        "exploration_final_eps": 0.05,
        "max_grad_norm": 10.0,
    }
    ppo = PPOSettings(
        learning_rate=3e-4,
        n_steps=2048,
        batch_size=64,
        n_epochs=10,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
    )
    a2c = A2CSettings(
        learning_rate=7e-4, n_steps=5, gamma=0.99, gae_lambda=1.0, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5
    )
    return {"td3": td3, "ppo": ppo, "a2c": a2c, "dqn": DQNSettings(**dqn), "qrdqn": QRDQNSettings(**dqn)}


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
PAPER_PRESET = replace(PAPER_PRESET, algorithms=other_algorithms(PAPER_PRESET.sac))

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
CPU_PRESET = replace(CPU_PRESET, algorithms=other_algorithms(CPU_PRESET.sac))

#: The paper's SAC table for state observations (the module docstring).
STATE_PRESET = replace(
    PAPER_PRESET,
    policy=replace(PAPER_PRESET.policy, input="state"),
    curiosity=replace(PAPER_PRESET.curiosity, vision_key="state"),
    adapt=replace(PAPER_PRESET.adapt, ent_coef="auto"),
    torch=TorchSettings(num_threads=1),
)

#: The typed presets by name.
TYPED_PRESETS: Mapping[str, Preset] = MappingProxyType(
    {"cpu": CPU_PRESET, "paper": PAPER_PRESET, "state": STATE_PRESET}
)
#: The presets by name, as read-only nested dicts of SAC runs (:func:`preset_config` returns a copy to modify, for
#: any algorithm).
PRESETS: Mapping[str, Mapping[str, Mapping[str, Any]]] = MappingProxyType(
    {
        name: MappingProxyType({group: MappingProxyType(values) for group, values in preset.to_config().items()})
        for name, preset in TYPED_PRESETS.items()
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


def preset_config(name: str, algo: str = "sac") -> Config:
    """
    :param name: ``"cpu"``, ``"paper"`` or ``"state"``
    :param algo: the run's algorithm (:data:`sb3_toc.lab.algorithms.ALGORITHMS`)
    :return: a deep copy of the preset's configuration for that algorithm (:meth:`Preset.to_config`)
    :raises ValueError: for an unknown preset or algorithm
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}: accepted are {list(PRESETS)}")
    if algo == "sac":
        return copy.deepcopy({group: dict(values) for group, values in PRESETS[name].items()})
    algorithm(algo)
    return TYPED_PRESETS[name].to_config(algo)


def resolve_config(name: str, overrides: Mapping[str, Any] | None = None, algo: str = "sac") -> Config:
    """
    A preset with some values replaced.

    .. code-block:: python

        config = resolve_config("cpu", {"sac.batch_size": 128, "callback.refresh_freq": None})

    :param name: the preset
    :param overrides: ``"group.key"`` -> value, for keys the preset has
    :param algo: the run's algorithm: the configuration holds its group and no other algorithm's
    :return: the resolved configuration
    :raises ValueError: for an unknown preset, group or key, or a value of the wrong type or out of range
        (:func:`check_config`)
    """
    config = preset_config(name, algo)
    for dotted, value in (overrides or {}).items():
        group, _, key = dotted.partition(".")
        if group not in config or key not in config[group]:
            raise ValueError(_unknown_key(dotted, config, algo))
        config[group][key] = value
    check_config(config)
    return config


def _unknown_key(dotted: str, config: Config, algo: str) -> str:
    """:return: why ``dotted`` is not a key of ``config``, with the nearest keys"""
    group = dotted.partition(".")[0]
    accepted = [f"{g}.{k}" for g, values in config.items() for k in values]
    near = [repr(name) for name in difflib.get_close_matches(dotted, accepted)]
    guess = " or ".join([", ".join(near[:-1]), near[-1]] if len(near) > 1 else near)
    hint = f"did you mean {guess}? (accepted are {accepted})" if near else f"accepted are {accepted}"
    if group in GROUPS and group not in config:
        owner = "SAC's" if group == "sac" else f"{group.upper()}'s"
        return f"configuration key {dotted!r} is {owner}, but the run's algo is {algo!r} (its group: {algo}.*): {hint}"
    if dotted == "adapt.ent_coef" and algo != "sac":
        return f"configuration key {dotted!r} is SAC's entropy coefficient; the run's algo is {algo!r}: {hint}"
    return f"unknown configuration key {dotted!r}: {hint}"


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
