"""
What a checkpoint needs for a resume that trains exactly what the uninterrupted run trains.

A checkpoint holds the model, the replay buffer and the curiosity state. For the resumed segment to be the
uninterrupted run's, three more things must be as they were: the random generators (PyTorch's, NumPy's global one,
Python's and the action space's, which draw the policy's noise, the replay samples and the first random actions),
the env (its physics, its episode) and the callbacks' episodes under way. The last two cannot be saved in general,
so a checkpoint of a single-env run waits for the end of an episode (:class:`~sb3_toc.lab.PhaseCheckpointCallback`):
there, no episode is under way and the env has just reset, and that reset can be replayed by giving the env's
``np_random`` the state it had before it (:class:`ResetRecorder` keeps it). This module writes those states
(:func:`capture`, ``random_state.json`` in the checkpoint) and puts them back (:func:`restore`), and checks the
replay: the observation the env resets to must be, byte for byte, the one the checkpoint recorded. An env whose
reset draws on randomness other than ``np_random`` fails that check; the resume then goes on reproducibly but not
identically, with a warning.
"""

from __future__ import annotations

import hashlib
import random
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

__all__ = ["ResetRecorder", "capture", "check", "jsonable", "observation_digest", "restore"]

#: The version of ``random_state.json``.
FORMAT_VERSION = 1


class ResetRecorder(gym.Wrapper):
    """
    Keep what each ``reset`` was called with: the seed, and the state of the env's ``np_random`` just before it, so
    that :meth:`replay_reset` can put the env where the next ``reset`` starts the same episode. Observations, rewards
    and everything else pass through unchanged; reading a generator's state does not advance it.

    :param env: the env (the innermost wrapper of a run's env: below ``Monitor``)
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        #: The last reset: ``{"seed": ..., "generator": {"bit_generator": name, "state": ...} or None}``; ``None``
        #: before the first one, or after a reset with options (not replayed).
        self.last_reset: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        generator = getattr(self.env.unwrapped, "_np_random", None)
        self.last_reset = None
        if options is None:
            state = None
            if isinstance(generator, np.random.Generator):
                bit_generator = generator.bit_generator
                state = {"bit_generator": type(bit_generator).__name__, "state": jsonable(bit_generator.state)}
            self.last_reset = {"seed": seed, "generator": state}
        return self.env.reset(seed=seed, options=options)

    def replay_reset(self, record: dict[str, Any]) -> int | None:
        """
        Give the env's ``np_random`` the state a recorded reset found (the caller then resets with its seed).

        :param record: a :attr:`last_reset`
        :return: the seed to reset with
        :raises ValueError: if the record's generator is not one NumPy has
        """
        state = record["generator"]
        if state is not None:
            bit_generator = getattr(np.random, state["bit_generator"], None)
            if not (isinstance(bit_generator, type) and issubclass(bit_generator, np.random.BitGenerator)):
                raise ValueError(f"{state['bit_generator']!r} is not a NumPy bit generator")
            generator = bit_generator()
            generator.state = state["state"]
            self.env.unwrapped.np_random = np.random.Generator(generator)
        return record["seed"]


def jsonable(value: Any) -> Any:
    """:return: ``value`` with its NumPy arrays and scalars as lists and numbers (a generator's state, for JSON)"""
    if isinstance(value, dict):
        return {key: jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(item) for item in value]
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    return value


def observation_digest(observation: Any) -> str:
    """:return: the SHA-256 of a (VecEnv) observation: each key's name, dtype, shape and bytes, keys in order"""
    digest = hashlib.sha256()
    parts = sorted(observation.items()) if isinstance(observation, dict) else [("", observation)]
    for key, value in parts:
        array = np.ascontiguousarray(value)
        digest.update(f"{key}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def capture(model: BaseAlgorithm, env: VecEnv) -> dict[str, Any] | None:
    """
    The random generators' states, the env's last reset and the observation it gave, as JSON-able values.

    Call it where a single-env run's episode has just ended (its reset already done, nothing of the new episode
    stepped): a resume from there replays that reset.

    :param model: the model being trained on ``env``
    :param env: its (single) env
    :return: the state, or ``None`` where it cannot make a resume exact (several envs, an env without a
        :class:`ResetRecorder`, a reset with options or without a NumPy generator)
    """
    if env.num_envs != 1 or model._last_obs is None:
        return None
    try:
        record = env.get_attr("last_reset", indices=[0])[0]
    except AttributeError:
        return None
    if record is None or (record["generator"] is None and record["seed"] is None):
        return None
    numpy_state = np.random.get_state(legacy=False)
    version, internal, gauss = random.getstate()
    torch_state: dict[str, Any] = {"cpu": th.get_rng_state().tolist()}
    if model.device.type == "cuda":
        torch_state["cuda"] = [state.tolist() for state in th.cuda.get_rng_state_all()]
    return {
        "format_version": FORMAT_VERSION,
        "torch": torch_state,
        "numpy": jsonable(numpy_state),
        "python": [version, list(internal), gauss],
        "action_space": jsonable(model.action_space.np_random.bit_generator.state),
        "env_reset": record,
        "observation_sha256": observation_digest(model._last_obs),
    }


#: What a ``random_state.json`` holds.
KEYS = ("format_version", "torch", "numpy", "python", "action_space", "env_reset", "observation_sha256")


def check(saved: Any, where: str) -> None:
    """:raises ValueError: if ``saved`` is not what :func:`capture` writes in this version (naming ``where``)"""
    if not isinstance(saved, dict) or saved.get("format_version") != FORMAT_VERSION:
        version = saved.get("format_version") if isinstance(saved, dict) else None
        raise ValueError(f"{where} has random-state format {version!r}, this version reads {FORMAT_VERSION}")
    missing = [key for key in KEYS if key not in saved]
    if missing:
        raise ValueError(f"{where} lacks {', '.join(missing)}")


def restore(model: BaseAlgorithm, env: VecEnv, saved: dict[str, Any], where: str) -> bool:
    """
    Replay the env's reset and put the random generators back, as :func:`capture` found them. Call it when
    ``learn()`` starts (from a callback's ``on_training_start``), after everything that draws from the generators
    has been built.

    :param model: the model, loaded from the checkpoint, being trained on ``env``
    :param env: its (single) env, already reset by ``learn()``
    :param saved: what :func:`capture` returned (read back from JSON: pass it through :func:`check` first)
    :param where: the checkpoint, for the messages
    :return: whether the resume is exact; if not (the env reset to another observation), the env stays where the
        replayed reset put it, the generators as they were, and a warning says so
    """
    seed = env.env_method("replay_reset", saved["env_reset"], indices=[0])[0]
    if seed is not None:
        env.seed(seed)
    observation = env.reset()
    model._last_obs = observation  # type: ignore[assignment]
    model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
    if observation_digest(observation) != saved["observation_sha256"]:
        warnings.warn(
            f"resuming from {where}: the env did not reset to the observation the checkpoint recorded (its reset "
            f"draws on randomness other than its np_random), so this segment is reproducible but not the "
            f"uninterrupted run's",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    th.set_rng_state(th.tensor(saved["torch"]["cpu"], dtype=th.uint8))
    if "cuda" in saved["torch"] and th.cuda.is_available():
        th.cuda.set_rng_state_all([th.tensor(state, dtype=th.uint8) for state in saved["torch"]["cuda"]])
    np.random.set_state(saved["numpy"])  # the key as a list, as JSON holds it: NumPy takes it
    version, internal, gauss = saved["python"]
    random.setstate((version, tuple(internal), gauss))
    model.action_space.np_random.bit_generator.state = saved["action_space"]
    return True
