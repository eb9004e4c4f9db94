"""CuriosityCallback with SAC: stored rewards, terminal observations, staleness, relabelling, save/resume, errors."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
import torch as th
from curiosity_cases import COMBOS, TINY
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import VecNormalize

from sb3_toc import CuriosityCallback, CuriosityWrapper, load_reward_ledger, make_curiosity
from sb3_toc.curiosity import CuriosityModule
from sb3_toc.envs import PointEnv, TouchImageEnv
from sb3_toc.replay.slots import read_transitions, stored_slots

SAC_TINY: dict[str, Any] = {
    "buffer_size": 500,
    "batch_size": 16,
    "policy_kwargs": {"net_arch": [32, 32]},
}
CALLBACK_TINY: dict[str, Any] = {"batch_size": 16, "learning_starts": 16, "learning_rate": 1e-3}


class RecordingWriter(KVWriter):
    """Keeps every dump of the logger."""

    def __init__(self) -> None:
        self.dumps: list[dict[str, Any]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.dumps.append(dict(key_values))


def build_sac(
    method: str = "toc",
    features: str | None = None,
    n_envs: int = 1,
    env_class: type = TouchImageEnv,
    sac_learning_starts: int = 10_000,
    seed: int = 0,
    curiosity_kwargs: dict[str, Any] | None = None,
    wrapper_kwargs: dict[str, Any] | None = None,
    **sac_kwargs: Any,
) -> tuple[SAC, CuriosityModule, RecordingWriter]:
    """SAC on wrapped synthetic envs; by default SAC itself does not train (fast), the curiosity module does."""
    th.manual_seed(seed)
    probe = env_class()
    curiosity = make_curiosity(
        method, probe.observation_space, probe.action_space, features=features, **TINY, **(curiosity_kwargs or {})
    )
    env = make_vec_env(
        lambda: CuriosityWrapper(env_class(), curiosity, **(wrapper_kwargs or {})), n_envs=n_envs, seed=seed
    )
    policy = "MultiInputPolicy" if issubclass(env_class, TouchImageEnv) else "MlpPolicy"
    kwargs = {**SAC_TINY, **sac_kwargs}
    if issubclass(env_class, TouchImageEnv):
        kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], "features_extractor_kwargs": {"cnn_output_dim": 16}}
    model = SAC(policy, env, learning_starts=sac_learning_starts, seed=seed, **kwargs)
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    return model, curiosity, writer


def module_rewards(model: SAC, curiosity: CuriosityModule) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The module's current intrinsic reward of every stored transition, and the slots."""
    buffer = model.replay_buffer
    slots = stored_slots(buffer)
    observations, actions, next_observations = read_transitions(buffer, *slots)
    device = curiosity.device
    to_tensor = (
        (lambda x: {k: th.as_tensor(v, device=device) for k, v in x.items()})
        if isinstance(observations, dict)
        else (lambda x: th.as_tensor(x, device=device))
    )
    rewards = curiosity.intrinsic_reward(
        to_tensor(observations), th.as_tensor(actions, device=device), to_tensor(next_observations)
    )
    return rewards.cpu().numpy(), slots


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize(("method", "features"), COMBOS)
def test_learn_trains_the_module_and_leaves_fresh_rewards(method: str, features: str | None, n_envs: int) -> None:
    model, curiosity, writer = build_sac(method, features, n_envs)
    callback = CuriosityCallback(curiosity, refresh_freq=20, **CALLBACK_TINY)
    model.learn(40 * n_envs, callback=callback, log_interval=1)
    buffer = model.replay_buffer
    assert buffer.size() == 40
    # One update per env step once 16 transitions are stored (RE3: nothing to train).
    updates = sum(1 for step in range(40) if step * n_envs >= 16)
    assert callback.n_updates == (updates if curiosity.trains else 0)
    if curiosity.refreshable:
        expected, slots = module_rewards(model, curiosity)
        # After learn() the stored rewards are exactly the current module's (intrinsic mode).
        np.testing.assert_allclose(buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)
    else:  # E3B: each reward as labelled when its step happened, the intrinsic rewards the ledger holds
        slots = (np.arange(40)[:, None].repeat(n_envs, 1), np.arange(n_envs)[None, :].repeat(40, 0))
        np.testing.assert_array_equal(buffer.rewards[slots], callback.rewards.intrinsic[slots])
    # The env's own reward is the square's x position after the step, kept aside for relabelling.
    assert callback.rewards is not None
    np.testing.assert_allclose(
        callback.rewards.extrinsic[slots], buffer.next_observations["touch"][(*slots, 0)], rtol=1e-6
    )
    logged = {key: value for dump in writer.dumps for key, value in dump.items()}  # the latest value of each key
    loss_names = set(curiosity.compute_loss(*_first_batch(model, curiosity)))
    assert ({f"curiosity/{name}" for name in loss_names} <= set(logged)) is curiosity.trains  # RE3 logs no loss
    assert logged["curiosity/intrinsic_reward_std"] > 0
    assert logged["curiosity/intrinsic_reward_mean"] > 0


def _first_batch(model: SAC, curiosity: CuriosityModule) -> tuple[Any, th.Tensor, Any]:
    batch = model.replay_buffer.sample(4)
    return batch.observations, batch.actions, batch.next_observations


@pytest.mark.parametrize("n_envs", [1, 2])
def test_new_transitions_use_the_terminal_observation(n_envs: int) -> None:
    """Frozen module, no refresh: what is stored is what the callback computed when the step happened."""
    model, curiosity, _ = build_sac("toc", None, n_envs, curiosity_kwargs={"normalize_reward": False})
    callback = CuriosityCallback(curiosity, refresh_freq=None, gradient_steps=0, **CALLBACK_TINY)
    model.learn(25 * n_envs, callback=callback)
    buffer = model.replay_buffer
    expected, slots = module_rewards(model, curiosity)
    np.testing.assert_allclose(buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)
    ends = np.flatnonzero(buffer.dones[: buffer.size() - 1, 0])
    assert len(ends) >= 2
    # At an episode end SB3 stores the terminal observation, not the reset one the env returned.
    assert not np.array_equal(buffer.next_observations["touch"][ends, 0], buffer.observations["touch"][ends + 1, 0])


def test_rewards_stay_within_the_staleness_bound_while_sac_trains() -> None:
    refresh_freq = 12

    class Probe(BaseCallback):
        def __init__(self, curiosity_callback: CuriosityCallback) -> None:
            super().__init__()
            self.curiosity_callback = curiosity_callback
            self.checked_refreshes = 0

        def _on_step(self) -> bool:
            assert self.num_timesteps - self.curiosity_callback.last_refresh_timestep < refresh_freq
            if self.curiosity_callback.last_refresh_timestep == self.num_timesteps:
                expected, slots = module_rewards(self.model, self.curiosity_callback.curiosity)
                np.testing.assert_allclose(self.model.replay_buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)
                self.checked_refreshes += 1
            return True

    model, curiosity, _ = build_sac("toc", None, n_envs=2, sac_learning_starts=20)
    callback = CuriosityCallback(curiosity, refresh_freq=refresh_freq, **CALLBACK_TINY)
    probe = Probe(callback)
    model.learn(60, callback=CallbackList([callback, probe]))
    assert probe.checked_refreshes >= 4
    assert model._n_updates > 0


def test_without_refresh_rewards_go_stale() -> None:
    model, curiosity, _ = build_sac("toc", None)
    callback = CuriosityCallback(curiosity, refresh_freq=None, **CALLBACK_TINY)
    model.learn(40, callback=callback)
    expected, slots = module_rewards(model, curiosity)
    assert not np.allclose(model.replay_buffer.rewards[slots], expected, rtol=1e-3)
    callback.refresh_rewards()
    np.testing.assert_allclose(model.replay_buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)


def test_mixed_mode_and_relabelling_with_the_extrinsic_reward() -> None:
    model, curiosity, _ = build_sac(
        "icm", None, n_envs=2, wrapper_kwargs={"reward_mode": "mixed", "extrinsic_coef": 0.5, "intrinsic_coef": 2.0}
    )
    callback = CuriosityCallback(curiosity, refresh_freq=10, **CALLBACK_TINY)
    model.learn(40, callback=callback)
    buffer = model.replay_buffer
    intrinsic, slots = module_rewards(model, curiosity)
    extrinsic = buffer.next_observations["touch"][(*slots, 0)]
    np.testing.assert_allclose(buffer.rewards[slots], 0.5 * extrinsic + 2.0 * intrinsic, rtol=1e-5, atol=1e-5)
    assert callback.rewards is not None
    callback.rewards.relabel(buffer)
    np.testing.assert_allclose(buffer.rewards[slots], extrinsic, rtol=1e-6)
    # Later refreshes keep the relabelled coefficients: the task reward stays.
    callback.refresh_rewards()
    np.testing.assert_allclose(buffer.rewards[slots], extrinsic, rtol=1e-6)


def test_switching_the_wrapper_to_extrinsic_stores_the_task_reward() -> None:
    model, curiosity, _ = build_sac("rnd", None, n_envs=2)
    callback = CuriosityCallback(curiosity, refresh_freq=10, **CALLBACK_TINY)
    model.learn(20, callback=callback)
    model.get_env().env_method("set_reward_mode", "extrinsic")
    model.learn(20, callback=callback, reset_num_timesteps=False)
    buffer = model.replay_buffer
    intrinsic, slots = module_rewards(model, curiosity)
    extrinsic = buffer.next_observations["touch"][(*slots, 0)]
    np.testing.assert_allclose(buffer.rewards[:10], intrinsic[:20].reshape(10, 2), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.rewards[10:20], extrinsic[20:].reshape(10, 2), rtol=1e-6)


def test_the_callback_switches_new_and_stored_rewards_in_one_call() -> None:
    model, curiosity, _ = build_sac("rnd", None, n_envs=2)
    callback = CuriosityCallback(curiosity, refresh_freq=10, **CALLBACK_TINY)
    model.learn(20, callback=callback)
    with pytest.raises(ValueError, match="unknown reward_mode 'task'"):
        callback.set_reward_mode("task")
    assert model.get_env().get_attr("reward_mode") == ["intrinsic", "intrinsic"]
    callback.set_reward_mode("extrinsic")
    assert model.get_env().get_attr("reward_mode") == ["extrinsic", "extrinsic"]
    model.learn(20, callback=callback, reset_num_timesteps=False)
    buffer = model.replay_buffer
    _, slots = module_rewards(model, curiosity)
    extrinsic = buffer.next_observations["touch"][(*slots, 0)]
    np.testing.assert_allclose(buffer.rewards[:20], extrinsic.reshape(20, 2), rtol=1e-6)
    assert np.abs(extrinsic).sum() > 0
    callback.set_reward_mode("mixed", extrinsic_coef=0.5, intrinsic_coef=2.0)
    intrinsic, _ = module_rewards(model, curiosity)
    np.testing.assert_allclose(
        buffer.rewards[:20], (0.5 * extrinsic + 2.0 * intrinsic).reshape(20, 2), rtol=1e-5, atol=1e-5
    )


def test_box_env_with_a_memory_optimised_buffer() -> None:
    model, curiosity, _ = build_sac(
        "disagreement",
        None,
        env_class=PointEnv,
        optimize_memory_usage=True,
        replay_buffer_kwargs={"handle_timeout_termination": False},
        sac_learning_starts=20,
    )
    # SB3's memory-optimised buffer has no time-outs to store non-episodic terminations with.
    with pytest.raises(ValueError, match="handle_timeout_termination=True"):
        model.learn(10, callback=CuriosityCallback(curiosity, **CALLBACK_TINY))
    callback = CuriosityCallback(curiosity, refresh_freq=15, episodic=True, **CALLBACK_TINY)
    model.learn(50, callback=callback)
    expected, slots = module_rewards(model, curiosity)
    np.testing.assert_allclose(model.replay_buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)
    assert callback.n_updates > 0


def test_save_and_resume(tmp_path) -> None:
    model, curiosity, _ = build_sac("toc", None, n_envs=2)
    callback = CuriosityCallback(curiosity, refresh_freq=10, **CALLBACK_TINY)
    model.learn(40, callback=callback)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffer")
    callback.save(str(tmp_path / "model_curiosity.pt"))
    expected, _ = module_rewards(model, curiosity)
    assert callback.optimizer is not None
    saved_adam_steps = [state["step"].item() for state in callback.optimizer.state.values()]

    _, fresh_curiosity, _ = build_sac("toc", None, n_envs=2, seed=1)
    assert not np.allclose(module_rewards(model, fresh_curiosity)[0], expected)
    env = model.get_env()
    resumed = SAC.load(tmp_path / "model", env=env)
    resumed.load_replay_buffer(tmp_path / "buffer")
    resumed_callback = CuriosityCallback(fresh_curiosity, refresh_freq=10, **CALLBACK_TINY)
    resumed_callback.load(str(tmp_path / "model_curiosity.pt"))
    np.testing.assert_allclose(module_rewards(resumed, fresh_curiosity)[0], expected, rtol=1e-6)
    assert resumed_callback.n_updates == callback.n_updates
    resumed.learn(0, callback=resumed_callback, reset_num_timesteps=False)
    assert resumed_callback.optimizer is not None
    assert [s["step"].item() for s in resumed_callback.optimizer.state.values()] == saved_adam_steps
    assert resumed_callback.rewards is not None and callback.rewards is not None
    np.testing.assert_array_equal(resumed_callback.rewards.extrinsic, callback.rewards.extrinsic)
    resumed.learn(10, callback=resumed_callback, reset_num_timesteps=False)
    assert resumed_callback.n_updates == callback.n_updates + 5
    ledger = load_reward_ledger(str(tmp_path / "model_curiosity.pt"))
    assert ledger is not None
    np.testing.assert_array_equal(ledger.extrinsic, callback.rewards.extrinsic)


def test_resume_without_the_saved_buffer_is_refused(tmp_path) -> None:
    model, curiosity, _ = build_sac("icm", None)
    callback = CuriosityCallback(curiosity, **CALLBACK_TINY)
    model.learn(20, callback=callback)
    callback.save(str(tmp_path / "curiosity.pt"))
    fresh_model, fresh_curiosity, _ = build_sac("icm", None)
    fresh_callback = CuriosityCallback(fresh_curiosity, **CALLBACK_TINY)
    fresh_callback.load(str(tmp_path / "curiosity.pt"))
    with pytest.raises(ValueError, match="does not match the replay buffer"):
        fresh_model.learn(10, callback=fresh_callback)
    other_callback = CuriosityCallback(fresh_curiosity, **CALLBACK_TINY)
    model.save_replay_buffer(tmp_path / "buffer")
    fresh_model.load_replay_buffer(tmp_path / "buffer")
    with pytest.raises(ValueError, match="20 transitions whose rewards this callback did not label"):
        fresh_model.learn(10, callback=other_callback)


def test_needs_wrapped_envs() -> None:
    probe = TouchImageEnv()
    curiosity = make_curiosity("toc", probe.observation_space, probe.action_space, **TINY)
    model = SAC("MultiInputPolicy", make_vec_env(TouchImageEnv, n_envs=1), **SAC_TINY)
    with pytest.raises(ValueError, match="wrapped in CuriosityWrapper"):
        model.learn(5, callback=CuriosityCallback(curiosity))


def test_on_policy_models_are_taken_too() -> None:
    probe = PointEnv()
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    model = PPO("MlpPolicy", make_vec_env(lambda: CuriosityWrapper(PointEnv(), curiosity)), n_steps=8, batch_size=8)
    callback = CuriosityCallback(curiosity, learning_starts=8, batch_size=8)
    model.learn(16, callback=callback)  # tests/test_sb3_toc_on_policy.py has the rest
    assert callback.on_policy and callback.n_updates == 2


def test_rejects_vec_normalize() -> None:
    probe = PointEnv()
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    env = VecNormalize(make_vec_env(lambda: CuriosityWrapper(PointEnv(), curiosity)))
    model = SAC("MlpPolicy", env, **SAC_TINY)
    with pytest.raises(ValueError, match="does not support VecNormalize"):
        model.learn(5, callback=CuriosityCallback(curiosity))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"batch_size": 0}, "batch_size must be a positive integer, got 0"),
        ({"refresh_freq": 0}, "refresh_freq must be a positive integer, got 0"),
        ({"learning_rate": -1.0}, "learning_rate must be positive, got -1.0"),
    ],
)
def test_rejects_bad_arguments(kwargs: dict[str, Any], message: str) -> None:
    probe = PointEnv()
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    with pytest.raises(ValueError, match=message):
        CuriosityCallback(curiosity, **kwargs)


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs CUDA")
def test_runs_on_cuda_with_the_model() -> None:
    model, curiosity, _ = build_sac("toc", None, n_envs=2, sac_learning_starts=20, device="cuda")
    callback = CuriosityCallback(curiosity, refresh_freq=10, **CALLBACK_TINY)
    model.learn(40, callback=callback)
    assert curiosity.device.type == "cuda"
    assert all(state["exp_avg"].is_cuda for state in callback.optimizer.state.values())
    expected, slots = module_rewards(model, curiosity)
    np.testing.assert_allclose(model.replay_buffer.rewards[slots], expected, rtol=1e-4, atol=1e-5)


class TerminatesAtStep3(TouchImageEnv):
    """Episodes terminate at step 3 (a "success"), with a task reward of 25 there."""

    def step(self, action):
        observation, _, _, _, info = super().step(action)
        ended = self._steps == 3
        return observation, 25.0 if ended else 0.0, ended, False, info


@pytest.mark.parametrize("episodic", [False, True])
def test_terminations_are_time_outs_during_a_non_episodic_exploration(episodic: bool) -> None:
    model, curiosity, _ = build_sac("toc", "random", env_class=TerminatesAtStep3)
    callback = CuriosityCallback(curiosity, episodic=episodic, **CALLBACK_TINY)
    model.learn(30, callback=callback)
    buffer, ledger = model.replay_buffer, callback.rewards
    ends = np.flatnonzero(buffer.dones[:30, 0])
    np.testing.assert_array_equal(ends, np.arange(2, 30, 3))  # every third transition ends an episode
    np.testing.assert_array_equal(np.flatnonzero(ledger.terminated[:30, 0]), ends)
    # Non-episodic: stored as time-outs, so the critic target bootstraps through them (done = 0 in samples).
    assert np.all(buffer.timeouts[ends, 0] == (0.0 if episodic else 1.0))
    # The switch to the task reward restores the terminations with the reward of 25 they carry.
    ledger.relabel(buffer)
    assert np.all(buffer.timeouts[ends, 0] == 0.0) and np.all(buffer.rewards[ends, 0] == 25.0)
    samples = buffer.sample(200)
    ended = samples.rewards.flatten() == 25.0
    assert ended.any() and th.all(samples.dones.flatten()[ended] == 1.0)


def test_switching_to_the_task_reward_in_ones_own_loop_ends_episodes_at_terminations() -> None:
    """The one termination rule: non-episodic for an intrinsic-only reward, true terminations with a task reward."""
    model, curiosity, _ = build_sac("toc", "random", env_class=TerminatesAtStep3)
    callback = CuriosityCallback(curiosity, **CALLBACK_TINY)  # off-policy: non-episodic by default
    model.learn(30, callback=callback)
    buffer = model.replay_buffer
    assert np.all(buffer.timeouts[np.arange(2, 30, 3), 0] == 1.0)  # the exploration's terminations: time-outs
    callback.set_reward_mode("extrinsic")
    assert np.all(buffer.timeouts[np.arange(2, 30, 3), 0] == 0.0)  # restored, as the two-phase run's switch does
    model.learn(30, callback=callback, reset_num_timesteps=False)
    ends = np.flatnonzero(buffer.dones[:60, 0])
    np.testing.assert_array_equal(ends, np.arange(2, 60, 3))
    assert np.all(buffer.timeouts[ends, 0] == 0.0)  # the new ones are stored as terminations too
    assert np.all(buffer.rewards[ends, 0] == 25.0)
    callback.set_reward_mode("intrinsic")  # back to curiosity alone: non-episodic again
    assert np.all(buffer.timeouts[ends, 0] == 1.0)
    callback.set_reward_mode("mixed", extrinsic_coef=0.5, intrinsic_coef=1.0)  # a task part: terminations again
    assert np.all(buffer.timeouts[ends, 0] == 0.0)


def test_the_two_phase_runs_switch_and_set_reward_mode_relabel_alike(tmp_path) -> None:
    """Both switches to the task reward are RewardLedger.relabel: the same rewards and the same time-outs."""
    import copy

    from sb3_toc import RewardLedger

    model, curiosity, _ = build_sac("toc", "random", env_class=TerminatesAtStep3)
    callback = CuriosityCallback(curiosity, **CALLBACK_TINY)
    model.learn(30, callback=callback)
    callback.save(str(tmp_path / "curiosity.pt"))
    reloaded = copy.deepcopy(model.replay_buffer)  # what the two-phase run reloads at its switch
    RewardLedger.from_file(str(tmp_path / "curiosity.pt")).relabel(reloaded)
    callback.set_reward_mode("extrinsic")
    np.testing.assert_array_equal(reloaded.rewards, model.replay_buffer.rewards)
    np.testing.assert_array_equal(reloaded.timeouts, model.replay_buffer.timeouts)
    assert reloaded.rewards[2, 0] == 25.0 and reloaded.timeouts[2, 0] == 0.0


class InfoRecorder(BaseCallback):
    """After a CuriosityCallback: keeps each env's steps' infos and stored rewards."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[list[dict[str, Any]]] = []

    def _on_step(self) -> bool:
        self.steps.append([dict(info) for info in self.locals["infos"]])
        return True


def test_episode_returns_are_summed_once_and_left_in_the_last_info() -> None:
    from sb3_toc.replay.ledger import EPISODE_TASK_RETURN_KEY, EPISODE_TRAINED_RETURN_KEY, TRAINED_REWARD_KEY

    model, curiosity, _ = build_sac("rnd", None, env_class=PointEnv, n_envs=2)
    callback, recorder = CuriosityCallback(curiosity, **CALLBACK_TINY), InfoRecorder()
    model.learn(30, callback=CallbackList([callback, recorder]))
    recorder.steps = []
    model.learn(130, callback=CallbackList([callback, recorder]))  # restarts the count, resets the envs
    checked = 0
    for env in range(2):
        task = trained = 0.0
        for infos in recorder.steps:
            info = infos[env]
            task, trained = task + info["extrinsic_reward"], trained + info[TRAINED_REWARD_KEY]
            if EPISODE_TASK_RETURN_KEY in info:  # the episode's last step
                assert info[EPISODE_TASK_RETURN_KEY] == pytest.approx(task, rel=1e-12) and task < 0
                assert info[EPISODE_TRAINED_RETURN_KEY] == pytest.approx(trained, rel=1e-12) and trained > 0
                task = trained = 0.0
                checked += 1
    # Every episode's last step, and only those; the first ones after the reset were summed from the reset.
    ends = sum("terminal_observation" in info for infos in recorder.steps for info in infos)
    assert checked == ends >= 4


def test_episodic_must_be_a_bool() -> None:
    _, curiosity, _ = build_sac("rnd", None, env_class=PointEnv)
    with pytest.raises(ValueError, match=r"episodic must be True, False or None \(the model's default\)"):
        CuriosityCallback(curiosity, episodic="no")


def test_her_is_refused() -> None:
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.envs import BitFlippingEnv

    probe = BitFlippingEnv(n_bits=4, continuous=True, max_steps=4)
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, vision_key="observation", **TINY)
    env = make_vec_env(lambda: CuriosityWrapper(BitFlippingEnv(n_bits=4, continuous=True, max_steps=4), curiosity))
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, learning_starts=100, **SAC_TINY)
    with pytest.raises(ValueError, match="does not support HerReplayBuffer"):
        model.learn(10, callback=CuriosityCallback(curiosity, **CALLBACK_TINY))


def test_a_callback_without_a_module_trains_the_one_its_wrapper_built_by_name() -> None:
    env = make_vec_env(lambda: CuriosityWrapper(PointEnv(), "rnd", curiosity_kwargs=TINY), n_envs=2, seed=0)
    model = SAC("MlpPolicy", env, learning_starts=10_000, **SAC_TINY)
    callback = CuriosityCallback(**CALLBACK_TINY)
    with pytest.raises(ValueError, match="needs the module to load into"):
        callback.load("unused.pt")
    model.learn(60, callback=callback)
    assert callback.curiosity is env.envs[0].get_wrapper_attr("curiosity") and callback.n_updates > 0
    expected, slots = module_rewards(model, callback.curiosity)
    np.testing.assert_allclose(model.replay_buffer.rewards[slots], expected, rtol=1e-5, atol=1e-6)


def test_episode_returns_of_both_rewards_are_logged_wherever_monitor_sits() -> None:
    model, curiosity, writer = build_sac("rnd", None, env_class=PointEnv, n_envs=2)
    model.learn(40, callback=CuriosityCallback(curiosity, **CALLBACK_TINY), log_interval=1)
    # Two envs ending episodes at the same step make SB3 dump twice: the second dump has only the rollout keys.
    logged = next(dump for dump in reversed(writer.dumps) if "curiosity/ep_task_return_mean" in dump)
    assert logged["curiosity/ep_task_return_mean"] < 0  # PointEnv's reward is -||(x, y)||
    assert logged["curiosity/ep_trained_return_mean"] > 0  # the intrinsic rewards
    assert logged["rollout/ep_rew_mean"] == 0  # Monitor sits outside the wrapper: it sees 0 * the task reward


def test_a_module_that_can_never_train_is_refused_at_learns_start() -> None:
    model, curiosity, _ = build_sac("rnd", None, env_class=PointEnv)  # a buffer of 500 transitions
    with pytest.raises(ValueError, match=r"learning_starts=600\) can never train: the replay buffer holds at most 500"):
        model.learn(10, callback=CuriosityCallback(curiosity, **{**CALLBACK_TINY, "learning_starts": 600}))
    assert model.num_timesteps == 0


def model_and_module(algorithm: str) -> tuple[Any, CuriosityModule]:
    """A SAC (a buffer of 10,000) or PPO model on PointEnv, wrapped with an RND module."""
    if algorithm == "sac":
        model, curiosity, _ = build_sac("rnd", None, env_class=PointEnv, buffer_size=10_000)
        return model, curiosity
    probe = PointEnv()
    curiosity = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    env = make_vec_env(lambda: CuriosityWrapper(PointEnv(), curiosity), n_envs=1, seed=0)
    return PPO("MlpPolicy", env, n_steps=32, batch_size=16, policy_kwargs={"net_arch": [16]}), curiosity


@pytest.mark.parametrize("algorithm", ["sac", "ppo"])
def test_a_module_that_will_not_train_in_this_learn_is_named_in_one_warning(algorithm) -> None:
    model, curiosity = model_and_module(algorithm)
    callback = CuriosityCallback(curiosity, **{**CALLBACK_TINY, "learning_starts": 5_000})
    with pytest.warns(UserWarning, match=r"learning_starts=5000\) will not train in this learn\(\)") as caught:
        model.learn(64, callback=callback)
    (warning,) = [item for item in caught if "will not train" in str(item.message)]
    assert "\n" not in str(warning.message) and callback.n_updates == 0
    model, curiosity = model_and_module(algorithm)
    callback = CuriosityCallback(curiosity, **CALLBACK_TINY)  # learning_starts=16: it trains
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*will not train")
        model.learn(64, callback=callback)
    assert callback.n_updates > 0


def test_a_callback_given_another_module_than_its_wrappers_says_so() -> None:
    model, curiosity, _ = build_sac("rnd", None, env_class=PointEnv, n_envs=2)
    probe = PointEnv()
    other = make_curiosity("rnd", probe.observation_space, probe.action_space, **TINY)
    with pytest.warns(UserWarning, match=r"not the one its envs' CuriosityWrapper holds \(envs \[0, 1\] hold another"):
        model.learn(10, callback=CuriosityCallback(other, **CALLBACK_TINY))
    model, curiosity, _ = build_sac("rnd", None, env_class=PointEnv, n_envs=2)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*CuriosityWrapper holds")
        model.learn(40, callback=CuriosityCallback(curiosity, **CALLBACK_TINY))  # its own: nothing to say
