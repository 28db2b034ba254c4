"""SB3's own evaluation tools on the shipped VecEnv count agents' real episodes only, and the
SB3 / sb3-contrib baselines never store padding rows."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecMonitor

from sb3_pcdqn import PCDQN, MinefieldVecEnv, make_minefield_vec_env
from sb3_pcdqn.baselines import TrialDQN, TrialQRDQN
from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer
from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.rollouts import run_trials

TASK: dict[str, Any] = {"size": 8, "n_agents": 3, "n_mines": 4, "max_steps": 12}
N_WORLDS = 2
EVAL_SEED = 5


def _model(seed: int = 0) -> PCDQN:
    """An untrained PCDQN: a fixed greedy policy (learning never starts in these tests)."""
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=seed, **TASK)
    return PCDQN("MlpPolicy", env, learning_starts=10**6, policy_kwargs={"net_arch": [16]}, seed=seed)


def _replay(model: PCDQN, n_episodes: int) -> dict[str, list[Any]]:
    """Step a fresh env with ``model`` greedily and collect, per slot, its first real episodes as
    ``evaluate_policy`` divides them ((n + i) // num_envs for slot i), in step then slot order; also
    every pseudo-episode a done-counting evaluation would take (padding included)."""
    env = make_minefield_vec_env(n_worlds=N_WORLDS, **TASK)
    obs = env.reset(seed=EVAL_SEED)
    n_envs = env.num_envs
    targets = np.array([(n_episodes + i) // n_envs for i in range(n_envs)])
    counts = np.zeros(n_envs, dtype=int)
    naive_counts = np.zeros(n_envs, dtype=int)
    running = np.zeros(n_envs)
    out: dict[str, list[Any]] = {"returns": [], "lengths": [], "outcomes": [], "success": [], "naive": []}
    while (counts < targets).any() or (naive_counts < targets).any():
        actions, _ = model.predict(obs, deterministic=True)
        obs, rewards, dones, infos = env.step(actions)
        running += rewards
        for i in np.flatnonzero(dones):
            info = infos[i]
            if naive_counts[i] < targets[i]:
                out["naive"].append(running[i])
                naive_counts[i] += 1
            running[i] = 0.0
            if "episode" in info and counts[i] < targets[i]:
                assert not info.get("padding")
                out["returns"].append(info["episode"]["r"])
                out["lengths"].append(info["episode"]["l"])
                out["outcomes"].append(info["outcome"])
                out["success"].append(info["is_success"])
                counts[i] += 1
    return out


def test_vec_env_says_it_reports_monitor_statistics() -> None:
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=0, **TASK)
    assert env.env_is_wrapped(Monitor) == [True] * env.num_envs
    assert env.env_is_wrapped(Monitor, indices=[1]) == [True]
    assert not any(env.env_is_wrapped(VecMonitor))  # type: ignore[arg-type]
    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):
        VecMonitor(env)


@pytest.mark.parametrize("n_episodes", [7, 40])
def test_evaluate_policy_counts_real_episodes_only(n_episodes: int) -> None:
    model = _model()
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=EVAL_SEED, **TASK)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "not wrapped with a Monitor" warning either
        returns, lengths = evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=True,
                                           return_episode_rewards=True)
    expected = _replay(model, n_episodes)
    assert len(returns) == n_episodes
    assert returns == pytest.approx(expected["returns"], abs=0)
    assert lengths == expected["lengths"] and min(lengths) >= 1
    assert set(expected["outcomes"]) <= set(OUTCOMES)
    # counting every done gives other numbers once a slot's second episode is counted: after its agent's
    # first one, a slot pads until the trial ends (so the 40-episode case has teeth; at 7, one a slot, not)
    assert (expected["naive"] != expected["returns"]) == (n_episodes == 40)


def test_evaluate_policy_episodes_are_the_agents_of_the_first_trials() -> None:
    """k episodes per slot are each agent's episode in its world's first k trials: their outcomes add up
    to the outcome counts of those trials' records."""
    model = _model()
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=EVAL_SEED, **TASK)
    k = 4
    n_episodes = k * env.num_envs
    outcomes: list[str] = []

    def collect(local: dict[str, Any], _: dict[str, Any]) -> None:
        info, i = local["info"], local["i"]
        if local["done"] and "episode" in info and local["episode_counts"][i] < local["episode_count_targets"][i]:
            outcomes.append(info["outcome"])

    returns, _ = evaluate_policy(model, env, n_eval_episodes=n_episodes, callback=collect,
                                 return_episode_rewards=True)
    records = run_trials(model, make_minefield_vec_env(n_worlds=N_WORLDS, **TASK), n_trials=4 * k * N_WORLDS,
                         seed=EVAL_SEED)
    first = [r for r in records if r.world_trial < k]
    assert len(first) == k * N_WORLDS and len(returns) == len(outcomes) == n_episodes
    assert {name: outcomes.count(name) for name in OUTCOMES} == {name: sum(getattr(r, name) for r in first)
                                                                 for name in OUTCOMES}


def test_eval_callback_keeps_real_episodes_and_success_rate(tmp_path) -> None:
    model = _model()
    eval_env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=EVAL_SEED, **TASK)
    n_episodes = 20
    callback = EvalCallback(eval_env, n_eval_episodes=n_episodes, eval_freq=10, log_path=str(tmp_path),
                            deterministic=True, verbose=0, warn=True)
    model.learn(total_timesteps=10 * model.n_envs, callback=callback)  # one evaluation, no training
    assert len(callback.evaluations_results) == 1
    expected = _replay(model, n_episodes)
    assert callback.evaluations_results[0] == pytest.approx(expected["returns"], abs=0)
    assert callback.evaluations_length[0] == expected["lengths"]
    assert callback.evaluations_successes[0] == expected["success"]
    assert sum(expected["success"]) == expected["outcomes"].count("arrived")
    assert callback.last_mean_reward == pytest.approx(float(np.mean(expected["returns"])))


class _SlotCounter(BaseCallback):
    """Counts the real and the padding transitions the learner was shown."""

    def __init__(self) -> None:
        super().__init__()
        self.real = self.padding = 0

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if info.get("padding"):
                self.padding += 1
            else:
                self.real += 1
        return True


@pytest.mark.parametrize(("cls", "kwargs"), [(TrialDQN, {}), (TrialQRDQN, {}), (TrialDQN, {"n_steps": 3})])
def test_baselines_never_store_padding_rows(cls: type, kwargs: dict[str, Any]) -> None:
    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=0, **TASK)
    model = cls("MlpPolicy", env, learning_starts=100, buffer_size=10_000, seed=0,
                policy_kwargs={"net_arch": [16]}, **kwargs)
    counter = _SlotCounter()
    model.learn(total_timesteps=1_500, callback=counter)
    buffer = model.replay_buffer
    assert isinstance(buffer, PrioritizedReplayBuffer) and buffer.tree is None  # flat and uniform
    assert counter.padding > 0  # the layout does pad
    size = buffer.size()
    open_rows = (kwargs.get("n_steps", 1) - 1) * env.num_envs  # n-step rows still being folded
    assert counter.real - open_rows <= size <= counter.real
    # a real observation always holds the agent's one-hot id; a padding one is all zeros
    assert np.all(np.abs(buffer.observations[:size]).sum(axis=1) > 0)


def test_baseline_buffer_is_seeded_by_the_model() -> None:
    def sampled(seed: int) -> np.ndarray:
        env: MinefieldVecEnv = make_minefield_vec_env(n_worlds=N_WORLDS, seed=0, **TASK)
        model = TrialDQN("MlpPolicy", env, learning_starts=100, seed=seed, policy_kwargs={"net_arch": [16]})
        model.learn(total_timesteps=300)
        return model.replay_buffer.sample(16).indices

    assert np.array_equal(sampled(1), sampled(1))
    assert not np.array_equal(sampled(1), sampled(2))


def test_a_users_replay_buffer_class_is_kept() -> None:
    from stable_baselines3.common.buffers import ReplayBuffer

    env = make_minefield_vec_env(n_worlds=N_WORLDS, seed=0, **TASK)
    model = TrialDQN("MlpPolicy", env, replay_buffer_class=ReplayBuffer, seed=0)
    assert type(model.replay_buffer) is ReplayBuffer
