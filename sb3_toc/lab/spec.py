"""
What a two-phase run is: :class:`RunSpec` (env, algorithm, method, seed, steps, preset and overrides), checked before
anything is written.
"""

from __future__ import annotations

import copy
import importlib
import importlib.util
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

from sb3_toc.curiosity import METHODS, CuriosityModule
from sb3_toc.lab.algorithms import ALGORITHMS, algorithm_names
from sb3_toc.lab.presets import resolve_config
from sb3_toc.lab.settings import MAX_STEPS

#: ``method`` values: plain SAC or one of the curiosity methods (with another ``algo``, its own name is the plain run).
TRAIN_METHODS = ("sac", *METHODS)
#: Fields added to :class:`RunSpec` after run folders were made, with the value those runs had: a ``config.json``
#: without them is read as having it (:func:`with_added_fields`), so that it still resumes and a sweep still finds it.
ADDED_FIELDS: dict[str, Any] = {"algo": "sac", "env_wrappers": []}
#: The downstream phase's envs are seeded with ``seed + ADAPT_SEED_OFFSET``.
ADAPT_SEED_OFFSET = 10_000
_MAX_SEED = 2**32 - 1 - ADAPT_SEED_OFFSET
#: The most envs a run steps together (a ``DummyVecEnv``, in one process).
MAX_ENVS = 1_024


#: The module that registers the MiniTouch ids, imported by default for them (and only for them).
MINITOUCH_MODULE = "minitouch_envs"


def default_env_module(env: str) -> str | None:
    """:return: the module to import before ``gym.make(env)`` when ``--env-module`` is not given"""
    return MINITOUCH_MODULE if env.startswith("MiniTouch/") else None


def run_name(env: str, method: str, seed: int, algo: str = "sac") -> str:
    """
    :return: the default run folder name ``<env without namespace>__<method>__<seed>``, the method prefixed by the
        algorithm for another than SAC (``<env>__ppo-rnd__<seed>``; the plain run: ``<env>__ppo__<seed>``)
    """
    return f"{env.split(':')[-1].split('/')[-1]}__{method_label(method, algo)}__{seed}"


def method_label(method: str, algo: str = "sac") -> str:
    """:return: ``method`` prefixed by an algorithm other than SAC (``"ppo-rnd"``; the plain run ``"ppo"``)"""
    return method if algo in ("sac", method) else f"{algo}-{method}"


def with_added_fields(saved: Any) -> Any:
    """:return: a ``config.json``'s content with the :data:`ADDED_FIELDS` it lacks (anything else as it is)"""
    if not isinstance(saved, dict):
        return saved
    return {**{key: copy.deepcopy(value) for key, value in ADDED_FIELDS.items()}, **saved}


def segment_seed(seed: int, phase: str, num_timesteps: int | None) -> int:
    """
    The seed of a training segment: ``seed`` for the exploration, ``seed + 10,000`` for the downstream
    phase, and for a segment resumed from a checkpoint one derived from both and the checkpoint's step,
    so that a resumed run is reproducible too. (Where the checkpoint recorded the random state,
    :mod:`sb3_toc.lab.exact_resume` then puts it back, and the resumed run is the uninterrupted one.)
    """
    base = seed if phase == "explore" else seed + ADAPT_SEED_OFFSET
    if num_timesteps is None:
        return base
    return int(np.random.SeedSequence([base, num_timesteps]).generate_state(1)[0])


def env_module_option(env_module: str | None) -> str | None:
    """:return: ``env_module`` as a run records it: a ``.py`` file's absolute path (workers may start elsewhere)"""
    if env_module and env_module.endswith(".py"):
        return str(Path(env_module).resolve())
    return env_module or None


def import_env_module(env_module: str) -> None:
    """
    Import the module that registers an env id: a module name (``minitouch_envs``), or the path of a ``.py`` file
    (``results/archive/control_envs.py``, imported under its file name, as once per process), so that a script
    beside one's results needs no ``PYTHONPATH``.

    :param env_module: the module's name or file
    :raises ImportError: if it cannot be found or its import fails
    """
    if not env_module.endswith(".py"):
        importlib.import_module(env_module)
        return
    path = Path(env_module)
    name = path.stem
    if name in sys.modules and getattr(sys.modules[name], "__file__", None) == str(path.resolve()):
        return
    if not path.is_file():
        raise ImportError(f"no file {path}")
    module_spec = importlib.util.spec_from_file_location(name, path.resolve())
    if module_spec is None or module_spec.loader is None:
        raise ImportError(f"{path} cannot be loaded as a Python module")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


def check_device(device: str) -> None:
    """
    :param device: ``"auto"`` or a PyTorch device (``"cpu"``, ``"cuda"``, ``"cuda:1"``, ...)
    :raises ValueError: for a name PyTorch does not know, or a CUDA / MPS device on a machine without one
    """
    if device == "auto":
        return
    try:
        kind = th.device(device).type
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"unknown device {device!r}: accepted are 'auto', 'cpu', 'cuda', 'cuda:<index>'") from error
    available = {"cuda": th.cuda.is_available, "mps": th.backends.mps.is_available}
    if kind in available and not available[kind]():
        raise ValueError(f"device {device!r} is not available on this machine: use 'auto' or 'cpu'")


@dataclass
class RunSpec:
    """
    What defines a run (written to ``config.json`` with the resolved preset).

    :param env: a Gymnasium env id (or, through the Python API, a name for a user's env factory)
    :param method: a curiosity method (:data:`sb3_toc.METHODS`), or the plain algorithm's name (``"sac"``, or
        ``algo``'s) for a run without curiosity
    :param algo: the algorithm (:data:`sb3_toc.lab.algorithms.ALGORITHMS`: ``"sac"``, the paper's, ``"td3"``,
        ``"ppo"``, ``"a2c"``, ``"dqn"``, and ``"qrdqn"`` with sb3-contrib)
    :param explore_steps: env steps of the exploration phase
    :param total_steps: env steps of both phases together
    :param seed: the seed of the model and the envs
    :param preset: ``"cpu"``, ``"paper"`` or ``"state"`` (:mod:`sb3_toc.lab.presets`)
    :param overrides: ``"group.key"`` -> value changes to the preset
    :param features: the curiosity features (``None``: the method's default)
    :param forward_weight: ToC's lambda (``None``: the method's default)
    :param n_envs: envs stepped together (a ``DummyVecEnv``)
    :param env_kwargs: keyword arguments of ``gym.make``
    :param env_module: a module to import before ``gym.make`` (one that registers ``env``, e.g. ``"minitouch_envs"``)
    :param env_wrappers: Gymnasium wrappers applied to the env in this order, each ``"module:Class"`` called with the
        env alone (as the RL Zoo's ``env_wrapper``), e.g. ``["minigrid.wrappers:ImgObsWrapper"]``
    """

    env: str
    method: str = "toc"
    explore_steps: int = 50_000
    total_steps: int = 100_000
    seed: int = 0
    preset: str = "cpu"
    overrides: dict[str, Any] = field(default_factory=dict)
    features: str | None = None
    forward_weight: float | None = None
    n_envs: int = 1
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_module: str | None = None
    algo: str = "sac"
    env_wrappers: list[str] = field(default_factory=list)

    @property
    def uses_curiosity(self) -> bool:
        """:return: whether the exploration phase trains on a curiosity reward (``method`` is not the plain run)"""
        return self.method not in ALGORITHMS

    def make_env(self, **kwargs: Any) -> gym.Env:
        """
        :param kwargs: more keyword arguments of ``gym.make`` (e.g. ``render_mode``), over ``env_kwargs``
        :return: a new env: ``gym.make(env, **env_kwargs, **kwargs)`` after importing ``env_module``
        :raises ValueError: if the module cannot be imported or the id is not registered
        """
        if self.env_module:
            try:
                import_env_module(self.env_module)
            except ImportError as error:
                raise ValueError(
                    f"env_module {self.env_module!r} cannot be imported ({error}): install it, or give the module "
                    f"(a name, or the path of a .py file) that registers {self.env!r} ('' for none)"
                ) from error
        try:
            env = gym.make(self.env, **{**self.env_kwargs, **kwargs})
        except gym.error.Error as error:
            hint = "" if self.env_module else " (is its module imported? give env_module / --env-module)"
            raise ValueError(f"cannot make env {self.env!r}: {error}{hint}") from error
        except TypeError as error:  # a keyword argument the env does not take
            raise ValueError(
                f"the env {self.env!r} could not be made with env_kwargs {self.env_kwargs} ({error}): pass only the "
                f"arguments its constructor or gym.make accepts"
            ) from error
        for wrapper in self.env_wrappers:
            env = load_wrapper(wrapper)(env)
        return env

    def check(self) -> None:
        """:raises ValueError: for a bad value, naming it and what is accepted"""
        if self.algo not in algorithm_names():
            raise ValueError(f"unknown algo {self.algo!r}: accepted are {list(algorithm_names())}")
        if self.method in ALGORITHMS and self.method != self.algo:
            raise ValueError(
                f"method {self.method!r} is plain {self.method.upper()}, but the run's algo is {self.algo!r}: give "
                f"method {self.algo!r} for {self.algo.upper()} without curiosity, or a curiosity method {list(METHODS)}"
            )
        if self.method not in METHODS and self.method != self.algo:
            accepted = [self.algo, *METHODS]
            raise ValueError(f"unknown method {self.method!r}: accepted are {accepted} (with algo {self.algo!r})")
        if not isinstance(self.env_wrappers, list) or not all(isinstance(item, str) for item in self.env_wrappers):
            raise ValueError(f"env_wrappers must be a list of 'module:Class' strings, got {self.env_wrappers!r}")
        for wrapper in self.env_wrappers:
            load_wrapper(wrapper)
        integers = {"explore_steps": self.explore_steps, "total_steps": self.total_steps, "n_envs": self.n_envs}
        for name, value in {**integers, "seed": self.seed}.items():
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{name} must be an integer, got {value!r}")
        if not 0 <= self.explore_steps <= self.total_steps or not 1 <= self.total_steps <= MAX_STEPS:
            raise ValueError(
                f"need 0 <= explore_steps <= total_steps and 1 <= total_steps <= {MAX_STEPS:.0e}, got "
                f"explore_steps={self.explore_steps}, total_steps={self.total_steps}"
            )
        if not 1 <= self.n_envs <= MAX_ENVS:
            raise ValueError(
                f"n_envs must be an integer in [1, {MAX_ENVS}] (envs stepped in one process), got {self.n_envs}"
            )
        if not 0 <= self.seed <= _MAX_SEED:
            raise ValueError(f"seed must be an integer in [0, {_MAX_SEED}], got {self.seed}")
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"env_kwargs must be a dict of gym.make keyword arguments, got {self.env_kwargs!r}")
        if not isinstance(self.overrides, dict):
            raise ValueError(f"overrides must be a dict of 'group.key' -> value, got {self.overrides!r}")
        features, forward_weight = self.curiosity_choices()
        if not self.uses_curiosity:
            if features is not None or forward_weight is not None:
                raise ValueError(f"method {self.method!r} has no curiosity: drop features / forward_weight")
            return
        module_class = METHODS[self.method]
        if features is not None and features not in module_class.feature_types:
            accepted = list(module_class.feature_types) or "none (the method has no feature choice)"
            raise ValueError(f"method {self.method!r} takes features {accepted}, got {features!r}")
        # Its range is the preset group's and the module's to check.
        if forward_weight is not None and not _takes_forward_weight(module_class):
            takers = [name for name, cls in METHODS.items() if _takes_forward_weight(cls)]
            raise ValueError(f"method {self.method!r} takes no forward_weight (accepted by {takers})")

    def curiosity_choices(self) -> tuple[str | None, float | None]:
        """
        :return: the run's ``features`` and ``forward_weight``: this spec's, or else the ``curiosity.features`` and
            ``curiosity.forward_weight`` overrides (``None``: the method's default)
        :raises ValueError: if a field and its override both give a value, and not the same
        """
        chosen = []
        for name in ("features", "forward_weight"):
            value, override = getattr(self, name), self.overrides.get(f"curiosity.{name}")
            if value is not None and override is not None and value != override:
                raise ValueError(
                    f"{name}={value!r} and the override curiosity.{name}={override!r} disagree: give one of them"
                )
            chosen.append(value if value is not None else override)
        return chosen[0], chosen[1]


def load_wrapper(name: str) -> Any:
    """
    :param name: ``"module:Class"`` (or ``"module.Class"``), a Gymnasium wrapper or any callable taking the env
    :return: what it names
    :raises ValueError: if it cannot be imported or is not callable
    """
    module_name, _, attribute = name.partition(":") if ":" in name else name.rpartition(".")
    if not module_name or not attribute:
        raise ValueError(f"env wrapper {name!r}: give it as 'module:Class', e.g. 'minigrid.wrappers:ImgObsWrapper'")
    try:
        wrapper = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as error:
        raise ValueError(
            f"env wrapper {name!r} cannot be imported ({error}): install its package or fix the name"
        ) from error
    if not callable(wrapper):
        raise ValueError(f"env wrapper {name!r} is a {type(wrapper).__name__}, not a wrapper class or function")
    return wrapper


def _takes_forward_weight(module_class: type[CuriosityModule]) -> bool:
    return "forward_weight" in module_class.parameter_names()


def option_suffix(key: str, value: Any) -> str:
    """:return: ``<key>=<value>`` as run folder names carry an option (sweeps' ablations, branches' changes)"""
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return f"{key}={text}".replace("/", "-").replace(" ", "")


def run_config(spec: RunSpec) -> dict[str, Any]:
    """
    :return: what ``config.json`` holds: the run's definition and its resolved (and checked) preset, whose
        ``curiosity.features`` and ``curiosity.forward_weight`` are the run's (:meth:`RunSpec.curiosity_choices`)
    """
    spec.check()
    features, forward_weight = spec.curiosity_choices()
    overrides = {**spec.overrides, "curiosity.features": features, "curiosity.forward_weight": forward_weight}
    return {**asdict(spec), "resolved": resolve_config(spec.preset, overrides, algo=spec.algo)}
