"""
What a two-phase run checks against its env before it writes anything: the env can be made and its actions suit
the algorithm, an on-policy run's phases are whole rollouts, the observation holds what the preset reads, the
machine holds the memory the run allocates, and the curiosity method takes its arguments. A mixin of
:class:`~sb3_toc.lab.TwoPhaseRun`, reading its settings.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import torch as th

from sb3_toc.curiosity import CuriosityModule, make_curiosity
from sb3_toc.lab.algorithms import ALGORITHMS, Algorithm, algorithm_names
from sb3_toc.lab.builders import curiosity_kwargs, image_keys
from sb3_toc.lab.memory import check_memory, process_memory, run_memory
from sb3_toc.lab.presets import Config
from sb3_toc.lab.spec import RunSpec


class RunChecks:
    """The checks of :class:`~sb3_toc.lab.TwoPhaseRun` (see the module docstring)."""

    spec: RunSpec
    resolved: Config
    algorithm: Algorithm
    env_fn: Callable[[], gym.Env]
    uses_curiosity: bool
    _spaces: tuple[gym.Space, gym.Space] | None
    _make_curiosity: Callable[[], CuriosityModule]

    def validate(self) -> None:
        """
        Check what can only be checked against the env: build a probe env (importing ``env_module``) and,
        for a curiosity method, the curiosity module (then dropped). Called by :meth:`train` before it
        writes anything.

        :raises ValueError: for an env that cannot be made or curiosity arguments the method refuses
        """
        before = process_memory()
        try:
            probe = self.env_fn()
        except TypeError as error:  # gym.make with a keyword argument the env does not take
            raise ValueError(
                f"the env {self.spec.env!r} could not be made with env_kwargs {self.spec.env_kwargs} ({error}): "
                f"pass only the arguments its constructor or gym.make accepts"
            ) from error
        env_bytes = max(process_memory() - before, 0)
        try:
            self._spaces = (probe.observation_space, probe.action_space)
        finally:
            probe.close()
        if not isinstance(self._spaces[1], self.algorithm.actions):
            takers = [name for name in algorithm_names() if isinstance(self._spaces[1], ALGORITHMS[name].actions)]
            raise ValueError(
                f"the env {self.spec.env!r} has a {type(self._spaces[1]).__name__} action space, but "
                f"{self.spec.algo.upper()} takes {self.algorithm.action_names} actions: use --algo "
                f"{' or '.join(takers) or '(none installed takes them)'}"
            )
        self._check_inputs(self._spaces[0])
        self._check_memory(env_bytes)
        if self.uses_curiosity:
            with th.random.fork_rng(devices=[]):
                self._make_curiosity()

    def _check_rollouts(self) -> None:
        """
        :raises ValueError: if an on-policy run's phases are not whole rollouts (``n_steps`` x ``n_envs`` env steps):
            SB3 collects whole rollouts, so a phase would end past its length
        """
        if not self.algorithm.on_policy:
            return
        rollout = int(self.resolved[self.spec.algo]["n_steps"]) * self.spec.n_envs
        for name in ("explore_steps", "total_steps"):
            steps = getattr(self.spec, name)
            if steps % rollout:
                below, above = steps // rollout * rollout, (steps // rollout + 1) * rollout
                raise ValueError(
                    f"{name}={steps} is not a whole number of {self.spec.algo.upper()} rollouts of {rollout} env steps "
                    f"({self.spec.algo}.n_steps x n_envs), which SB3 collects whole: use {below or above}"
                    f"{f' or {above}' if below else ''}, or change {self.spec.algo}.n_steps"
                )

    def _check_memory(self, env_bytes: int) -> None:
        """:raises ValueError: if the run would allocate more memory than the machine has (:mod:`sb3_toc.lab.memory`)"""
        assert self._spaces is not None
        spaces = self._spaces
        curiosity = None
        if self.uses_curiosity:

            def curiosity() -> CuriosityModule:
                return make_curiosity(self.spec.method, *spaces, **curiosity_kwargs(self.resolved))

        with th.random.fork_rng(devices=[]):
            memory = run_memory(*spaces, self.resolved, self.spec.total_steps, self.spec.n_envs, env_bytes, curiosity)
        check_memory(memory, self.spec.total_steps, self.spec.n_envs)

    def _check_inputs(self, space: gym.Space) -> None:
        """:raises ValueError: if the preset reads a key the env's ``Dict`` observation lacks, naming what to use"""
        if not isinstance(space, gym.spaces.Dict):
            return
        keys = list(space.spaces)
        images = image_keys(space)
        policy_input = self.resolved["policy"]["input"]
        missing = []
        if policy_input == "state" and "state" not in keys:
            missing.append("policy.input='state'")
        if policy_input == "image" and not images:
            missing.append("policy.input='image'")
        if self.uses_curiosity and self.resolved["curiosity"]["vision_key"] not in keys:
            missing.append(f"curiosity.vision_key={self.resolved['curiosity']['vision_key']!r}")
        if not missing:
            return
        if "state" in keys and not images and self.spec.preset != "state":
            hint = "it observes a state vector: use the preset 'state' (--preset state), made for such envs"
        elif images and self.spec.preset == "state":
            hint = f"it observes images ({images}): use the preset 'cpu' or 'paper'"
        else:
            hint = "set curiosity.vision_key (and policy.input) to what it observes, with --set GROUP.KEY=VALUE"
        raise ValueError(
            f"the preset {self.spec.preset!r} reads {' and '.join(missing)}, but the env {self.spec.env!r} observes "
            f"the keys {keys}: {hint}"
        )
