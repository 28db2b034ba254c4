"""PCDQN (README, PCDQN): double targets, annealed beta, learning, trial budgets, SB3 plumbing, save/load."""

from __future__ import annotations

import csv
import glob
import importlib.util
import os
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn

from sb3_pcdqn import PCDQN, PrioritizedReplayBuffer, make_minefield_vec_env
from sb3_pcdqn.envs.records import outcome_rates
from sb3_pcdqn.rollouts import run_trials

SMALL_MF = dict(size=8, n_agents=2, n_mines=3)


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """The networks here are tiny: extra intra-op threads only add synchronisation (and contention)."""
    n = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(n)


# ---------------------------------------------------------------------------------------------- envs
class TinyEnv(gym.Env):
    """Box(2) observations, Discrete(3) actions; only its spaces matter."""

    observation_space = spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
    action_space = spaces.Discrete(3)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), 0.0, self.t >= 5, False, {}


class ChainEnv(gym.Env):
    """Deterministic chain 0..length-1 from 0; action 1 right, 0 left; reward 1 at the right end
    (terminal), -0.1 for every other step. Optimal return with length 6: 4 * -0.1 + 1 = 0.6 in 5 steps."""

    def __init__(self, length: int = 6) -> None:
        self.length = length
        self.observation_space = spaces.Box(0.0, 1.0, shape=(length,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.pos = 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(self.length, dtype=np.float32)
        obs[self.pos] = 1.0
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.pos = 0
        return self._obs(), {}

    def step(self, action):
        self.pos = min(self.pos + 1, self.length - 1) if int(action) == 1 else max(self.pos - 1, 0)
        if self.pos == self.length - 1:
            return self._obs(), 1.0, True, False, {}
        return self._obs(), -0.1, False, False, {}


def chain_vec_env(n_envs: int = 4, time_limit: int = 20) -> DummyVecEnv:
    return DummyVecEnv([lambda: TimeLimit(ChainEnv(), time_limit) for _ in range(n_envs)])


def greedy_chain_return(model: PCDQN) -> tuple[float, int]:
    env = TimeLimit(ChainEnv(), 20)
    obs, _ = env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(int(action))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return total, steps


class BigRewardEnv(gym.Env):
    observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    action_space = spaces.Discrete(3)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), {}

    def step(self, action):
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), 1e6, False, False, {}


# ------------------------------------------------------------------------------------------ helpers
def _only_linear(net: nn.Module) -> nn.Linear:
    lins = [m for m in net.modules() if isinstance(m, nn.Linear)]
    assert len(lins) == 1, "net_arch=[] and dueling=False should leave one Linear layer"
    return lins[0]


@th.no_grad()
def _set_linear(layer: nn.Linear, weight: list, bias: list) -> None:
    layer.weight.copy_(th.tensor(weight, dtype=th.float32))
    layer.bias.copy_(th.tensor(bias, dtype=th.float32))


class StepRecorder(BaseCallback):
    """Records, at each step, what the model and ``locals['infos']`` show."""

    def __init__(self) -> None:
        super().__init__()
        self.started = self.ended = False
        self.rollout_starts = 0
        self.betas: dict[int, float] = {}
        self.trials_per_step: list[int] = []
        self.real_per_step: list[int] = []
        self.padding_per_step: list[int] = []

    def _on_training_start(self) -> None:
        self.started = True

    def _on_rollout_start(self) -> None:
        self.rollout_starts += 1

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        self.betas[self.model.num_timesteps] = self.model.beta
        self.trials_per_step.append(sum("trial" in info for info in infos))
        padding = sum(bool(info.get("padding")) for info in infos)
        self.padding_per_step.append(padding)
        self.real_per_step.append(len(infos) - padding)
        return True

    def _on_training_end(self) -> None:
        self.ended = True


# ------------------------------------------------------------------------------------ double target
# Q(s) = W s + b on 2-dim states, 3 actions. All transitions: s = (0, 1), s' = (1, 0).
#   online:  W = [[1, .5], [3, -1], [2, 2]], b = (0, .5, 0)
#            Q_online(s')  = (1, 3.5, 2)   -> a* = 1
#            Q_online(s)   = (.5, -.5, 2)
#   target:  W = [[5, 0], [0, 0], [4, 0]], b = (.1, .2, .3)
#            Q_target(s')  = (5.1, .2, 4.3) -> max at action 0 (5.1), double value Q_target(s', 1) = .2
# rows (a, r, done, discount):
#   0: (0,  1.0, 0, .9)   double y = 1 + .9 * .2 = 1.18;      td = 1.18 - .5   = .68
#                         max    y = 1 + .9 * 5.1 = 5.59;     td = 5.59 - .5   = 5.09
#   1: (2, -1.0, 1, .9)   both   y = -1;                      td = -1 - 2      = -3
#   2: (1,  0.5, 0, .81)  double y = .5 + .81 * .2 = .662;    td = .662 + .5   = 1.162
#                         max    y = .5 + .81 * 5.1 = 4.631;  td = 4.631 + .5  = 5.131
ONLINE_W, ONLINE_B = [[1.0, 0.5], [3.0, -1.0], [2.0, 2.0]], [0.0, 0.5, 0.0]
TARGET_W, TARGET_B = [[5.0, 0.0], [0.0, 0.0], [4.0, 0.0]], [0.1, 0.2, 0.3]
ROWS_ACTIONS = [0, 2, 1]
ROWS_REWARDS = [1.0, -1.0, 0.5]
ROWS_DONES = [0.0, 1.0, 0.0]
ROWS_DISCOUNTS = [0.9, 0.9, 0.81]
ABS_TD = {True: [0.68, 3.0, 1.162], False: [5.09, 3.0, 5.131]}
# mean Huber (smooth L1, delta 1) with unit weights: 0.5 td^2 if |td| < 1 else |td| - 0.5
LOSS = {True: (0.5 * 0.68**2 + 2.5 + 0.662) / 3, False: (4.59 + 2.5 + 4.631) / 3}


def _hand_set_model(tmp_path, double_q: bool) -> PCDQN:
    model = PCDQN(
        "MlpPolicy", DummyVecEnv([TinyEnv]), learning_rate=0.0, dueling=False, double_q=double_q,
        prioritized=True, alpha=1.0, prio_eps=1e-6, batch_size=3, learning_starts=0, gamma=0.9,
        policy_kwargs={"net_arch": []}, seed=0,
    )
    model.set_logger(configure(str(tmp_path), []))
    _set_linear(_only_linear(model.q_net), ONLINE_W, ONLINE_B)
    _set_linear(_only_linear(model.q_net_target), TARGET_W, TARGET_B)
    s = np.array([[0.0, 1.0]] * 3, dtype=np.float32)
    s_next = np.array([[1.0, 0.0]] * 3, dtype=np.float32)
    model.replay_buffer.add_transitions(
        s, s_next, np.array(ROWS_ACTIONS), np.array(ROWS_REWARDS, dtype=np.float32),
        np.array(ROWS_DONES, dtype=np.float32), np.array(ROWS_DISCOUNTS, dtype=np.float32),
    )
    return model


def _train_once_and_capture(model: PCDQN, monkeypatch) -> dict[int, float]:
    buffer = model.replay_buffer
    seen: dict[int, float] = {}
    original = buffer.update_priorities

    def spy(indices, td_errors):
        for i, td in zip(np.asarray(indices).tolist(), np.abs(np.asarray(td_errors).reshape(-1)).tolist()):
            seen[int(i)] = td
        return original(indices, td_errors)

    monkeypatch.setattr(buffer, "update_priorities", spy)
    model.train(gradient_steps=1, batch_size=3)
    return seen


@pytest.mark.parametrize("double_q", [True, False])
def test_target_matches_hand_calculation(tmp_path, monkeypatch, double_q: bool) -> None:
    model = _hand_set_model(tmp_path, double_q)
    seen = _train_once_and_capture(model, monkeypatch)
    # equal priorities + stratified sampling: every row is drawn exactly once
    assert sorted(seen) == [0, 1, 2]
    np.testing.assert_allclose([seen[i] for i in range(3)], ABS_TD[double_q], rtol=1e-5, atol=1e-5)
    # p_i = (|delta_i| + eps) ** alpha with alpha = 1: the tree holds |delta| + 1e-6
    leaves = model.replay_buffer.tree.get(np.arange(3))
    np.testing.assert_allclose(leaves, np.array(ABS_TD[double_q]) + 1e-6, rtol=1e-5, atol=1e-5)
    assert model.replay_buffer.max_priority == pytest.approx(max(ABS_TD[double_q]) + 1e-6, rel=1e-5)
    # loss = mean(w * Huber(delta)) with w = 1 (equal priorities)
    logged = model.logger.name_to_value
    assert logged["train/loss"] == pytest.approx(LOSS[double_q], rel=1e-5)
    assert logged["train/beta"] == pytest.approx(0.4)  # progress remaining 1 -> beta_0
    # lr = 0 left the online network as set
    np.testing.assert_allclose(_only_linear(model.q_net).weight.detach().numpy(), ONLINE_W)


def test_double_target_differs_from_max_target(tmp_path, monkeypatch) -> None:
    double = _train_once_and_capture(_hand_set_model(tmp_path / "d", True), monkeypatch)
    plain = _train_once_and_capture(_hand_set_model(tmp_path / "m", False), monkeypatch)
    assert double[1] == pytest.approx(plain[1], rel=1e-6)  # terminal row: no bootstrap either way
    for i in (0, 2):  # bootstrapped rows: the online argmax (action 1) is not the target argmax (action 0)
        assert abs(double[i] - plain[i]) > 3.0


# ------------------------------------------------------------------------------------ annealed beta
def test_beta_anneals_linearly_from_beta_0_to_one() -> None:
    model = PCDQN("MlpPolicy", chain_vec_env(n_envs=1), learning_starts=10, batch_size=8, beta_0=0.4,
                  policy_kwargs={"net_arch": [16]}, seed=0)
    assert model.beta == pytest.approx(0.4)
    rec = StepRecorder()
    model.learn(total_timesteps=100, callback=rec)
    # the callback at timestep t sees beta of the training after step t - 1:
    # beta_0 + (1 - beta_0) * (1 - remaining) with remaining = 1 - (t - 1) / 100
    assert rec.betas[5] == pytest.approx(0.4)  # before learning starts
    assert rec.betas[11] == pytest.approx(0.4)  # first training happens after step 11
    assert rec.betas[12] == pytest.approx(0.4 + 0.6 * 0.11)  # 0.466
    assert rec.betas[51] == pytest.approx(0.7)
    assert rec.betas[76] == pytest.approx(0.85)
    betas = [rec.betas[t] for t in sorted(rec.betas)]
    assert all(b2 >= b1 for b1, b2 in zip(betas, betas[1:]))
    assert model._current_progress_remaining == pytest.approx(0.0)
    assert model.beta == pytest.approx(1.0)


def test_beta_follows_progress_remaining_formula() -> None:
    model = PCDQN("MlpPolicy", chain_vec_env(n_envs=1), learning_starts=0, batch_size=8, beta_0=0.25,
                  policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_timesteps=40)
    model._current_progress_remaining = 0.375
    model.train(gradient_steps=1, batch_size=8)
    assert model.beta == pytest.approx(0.25 + 0.75 * 0.625)  # 0.71875


def test_beta_0_out_of_range_is_refused() -> None:
    with pytest.raises(ValueError, match="beta_0"):
        PCDQN("MlpPolicy", chain_vec_env(n_envs=1), beta_0=1.5)


# ----------------------------------------------------------------------------------------- learning
CHAIN_KW = dict(learning_starts=100, buffer_size=5_000, batch_size=32, target_update_interval=100,
                exploration_fraction=0.3, learning_rate=1e-3, gamma=0.9, policy_kwargs={"net_arch": [32]})


def test_pcdqn_learns_the_chain_optimum() -> None:
    model = PCDQN("MlpPolicy", chain_vec_env(), seed=0, **CHAIN_KW)
    model.learn(total_timesteps=2_000)
    ret, steps = greedy_chain_return(model)
    assert steps == 5
    assert ret == pytest.approx(0.6, abs=1e-9)


def test_plain_dqn_config_runs_on_the_same_buffer_layout() -> None:
    model = PCDQN("MlpPolicy", chain_vec_env(), seed=0, dueling=False, double_q=False, prioritized=False,
                  **CHAIN_KW)
    assert not model.policy.q_net.q_net.dueling
    buffer = model.replay_buffer
    assert isinstance(buffer, PrioritizedReplayBuffer)
    assert not buffer.prioritized and buffer.tree is None
    model.learn(total_timesteps=2_000)
    # flat: every transition one row (capacity not reached), uniform weights
    assert buffer.size() == model.num_timesteps == 2_000
    batch = buffer.sample(16)
    assert th.equal(batch.weights, th.ones(16, 1))
    ret, steps = greedy_chain_return(model)
    assert (ret, steps) == (pytest.approx(0.6, abs=1e-9), 5)


def test_n_steps_with_prioritized_replay_stores_discounted_rows() -> None:
    gamma = 0.9
    model = PCDQN("MlpPolicy", chain_vec_env(n_envs=2), n_steps=3, prioritized=True, gamma=gamma,
                  learning_starts=50, batch_size=16, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_timesteps=600)
    buffer = model.replay_buffer
    size = buffer.size()
    assert 600 - 2 * 2 <= size <= 600  # at most n - 1 rows per slot still open
    disc = buffer.discounts[:size].astype(np.float64)
    rew = buffer.rewards[:size].astype(np.float64)
    done = buffer.dones[:size]
    k = np.rint(np.log(disc) / np.log(gamma)).astype(int)
    np.testing.assert_allclose(disc, gamma**k, rtol=1e-6)  # discount gamma^k ...
    assert set(k.tolist()) <= {1, 2, 3}  # ... for k <= n rewards
    assert (k[done == 0] == 3).sum() > 0  # full 3-step rows
    assert {1, 2, 3} <= set(k[done == 1].tolist())  # rows cut short by the goal
    # R = sum_{i<k} gamma^i r_i: -0.1 per step, +1 on the terminal step
    penalty = -0.1 * np.array([sum(gamma**i for i in range(j)) for j in range(4)])
    expect = np.where(done == 1, penalty[np.maximum(k - 1, 0)] + gamma ** (k - 1), penalty[k])
    np.testing.assert_allclose(rew, expect, rtol=1e-5, atol=1e-6)
    # terminal rows end at the goal cell
    goal = np.zeros(6, dtype=np.float32)
    goal[5] = 1.0
    assert (buffer.next_observations[:size][done == 1] == goal).all()
    # PER: every stored row has a positive priority, the unused leaves none
    leaves = buffer.tree.get(np.arange(buffer.buffer_size))
    assert (leaves[:size] > 0).all() and (leaves[size:] == 0).all()
    assert model._n_updates > 0


def _random_rates(env, n_trials: int, seed: int) -> dict[str, float]:
    class Uniform:
        def __init__(self) -> None:
            self.rng = np.random.default_rng(0)

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return self.rng.integers(0, env.action_space.n, size=len(observation)), None

    return outcome_rates(run_trials(Uniform(), env, n_trials, seed=seed))


def test_pcdqn_beats_random_on_a_small_minefield() -> None:
    env = make_minefield_vec_env(n_worlds=8, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, seed=0).learn(total_trials=1500)
    assert model.trials_done >= 1500
    trained = outcome_rates(run_trials(model, make_minefield_vec_env(n_worlds=8, seed=123, **SMALL_MF), 400,
                                       seed=123))
    rand = _random_rates(make_minefield_vec_env(n_worlds=8, seed=123, **SMALL_MF), 400, seed=123)
    assert rand["arrived"] < 0.2
    assert trained["arrived"] > rand["arrived"] + 0.3, (trained, rand)


# ------------------------------------------------------------------------------------ trial budgets
def test_learn_total_trials_stops_within_one_step() -> None:
    env = make_minefield_vec_env(n_worlds=4, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=100, batch_size=32, policy_kwargs={"net_arch": [32]}, seed=0)
    rec = StepRecorder()
    n = 50
    model.learn(total_trials=n, callback=rec)
    cum = np.cumsum(rec.trials_per_step)
    reach = int(np.argmax(cum >= n)) + 1  # 1-based step on which the n-th trial ended
    assert cum[-1] >= n
    steps = model.num_timesteps // env.num_envs
    assert steps == len(rec.trials_per_step)
    assert reach <= steps <= reach + 1
    assert n <= model.trials_done <= cum[steps - 1]
    # schedules ran on trials: the run ended at progress 0 and beta 1
    assert model._current_progress_remaining == pytest.approx(0.0)
    assert model.beta == pytest.approx(1.0)
    assert rec.started and rec.ended


def test_learn_total_trials_continues_counting() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_trials=10)
    first = model.trials_done
    assert first >= 10
    model.learn(total_trials=10, reset_num_timesteps=False)
    assert model.trials_done >= first + 10


def test_learn_stops_on_timesteps_before_trials() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_timesteps=40, total_trials=10_000)
    assert model.num_timesteps == 40
    assert model.trials_done < 10_000


def test_learn_without_budget_raises() -> None:
    model = PCDQN("MlpPolicy", make_minefield_vec_env(n_worlds=1, seed=0, **SMALL_MF), seed=0)
    with pytest.raises(ValueError):
        model.learn()


@pytest.mark.parametrize("kwargs", [{"total_trials": 0}, {"total_timesteps": -5}, {"total_trials": True},
                                    {"total_trials": 2.5}])
def test_learn_with_bad_budget_raises(kwargs: dict[str, Any]) -> None:
    model = PCDQN("MlpPolicy", make_minefield_vec_env(n_worlds=1, seed=0, **SMALL_MF), seed=0)
    with pytest.raises(ValueError):
        model.learn(**kwargs)


def test_progress_bar_with_trials(capfd) -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_trials=20, progress_bar=True)
    assert model.trials_done >= 20
    err = capfd.readouterr().err
    assert "20/20" in err and "trial" in err


def test_progress_bar_with_timesteps() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_timesteps=200, progress_bar=True)
    assert model.num_timesteps == 200


# ------------------------------------------------------------------------------------ SB3 plumbing
def test_custom_callback_is_called_every_step() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    rec = StepRecorder()
    model.learn(total_timesteps=400, callback=rec)
    assert rec.started and rec.ended
    assert rec.n_calls == 400 // env.num_envs == len(rec.trials_per_step)
    assert rec.rollout_starts >= 1
    # the same with a trial budget (the callback then rides along with the trial stopper)
    rec2 = StepRecorder()
    model.learn(total_trials=5, callback=[rec2])
    assert rec2.started and rec2.ended and rec2.n_calls == model.num_timesteps // env.num_envs


def test_checkpoint_callback_writes_loadable_zips(tmp_path) -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    model.learn(total_timesteps=400, callback=CheckpointCallback(save_freq=25, save_path=str(tmp_path),
                                                                 name_prefix="pc"))
    zips = sorted(glob.glob(str(tmp_path / "pc_*_steps.zip")))
    assert len(zips) == 4  # every 25 calls = 100 timesteps
    loaded = PCDQN.load(zips[-1], env=env)
    assert isinstance(loaded, PCDQN)


def test_eval_callback_runs(tmp_path) -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    eval_env = make_minefield_vec_env(n_worlds=2, seed=7, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=50, policy_kwargs={"net_arch": [16]}, seed=0)
    cb = EvalCallback(eval_env, eval_freq=50, n_eval_episodes=4, log_path=str(tmp_path), verbose=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.learn(total_timesteps=400, callback=cb)
    data = np.load(tmp_path / "evaluations.npz")
    assert data["timesteps"].tolist() == [200, 400]
    assert np.isfinite(data["results"]).all() and data["results"].shape == (2, 4)


def test_tensorboard_or_csv_logging(tmp_path) -> None:
    env = chain_vec_env(n_envs=2)
    kwargs = dict(learning_starts=20, batch_size=16, policy_kwargs={"net_arch": [16]}, seed=0)
    assert importlib.util.find_spec("tensorboard") is not None, "tensorboard is a test dependency"
    model = PCDQN("MlpPolicy", env, tensorboard_log=str(tmp_path), **kwargs)
    model.learn(total_timesteps=300, log_interval=1)
    events = glob.glob(str(tmp_path / "**" / "events.out.tfevents.*"), recursive=True)
    assert events and os.path.getsize(events[0]) > 0
    model = PCDQN("MlpPolicy", env, **kwargs)
    model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    model.learn(total_timesteps=300, log_interval=1)
    with open(tmp_path / "csv" / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows
    trained = [r for r in rows if r.get("train/loss")]
    assert trained, "train/loss never logged"
    losses = [float(r["train/loss"]) for r in trained]
    betas = [float(r["train/beta"]) for r in trained]
    assert all(np.isfinite(losses)) and all(x >= 0 for x in losses)
    assert all(0.4 <= b <= 1.0 for b in betas) and betas == sorted(betas) and betas[-1] > 0.4


# --------------------------------------------------------------------------------------- save / load
def _obs_batch(env, n_steps: int = 10) -> np.ndarray:
    rng = np.random.default_rng(1)
    rows = [np.asarray(env.reset())]
    for _ in range(n_steps):
        obs, _, _, _ = env.step(rng.integers(0, env.action_space.n, size=env.num_envs))
        rows.append(np.asarray(obs))
    rows.append(rng.uniform(-1, 1, size=(16, env.observation_space.shape[0])).astype(np.float32))
    return np.concatenate(rows)


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory):
    env = make_minefield_vec_env(n_worlds=2, seed=0, **SMALL_MF)
    model = PCDQN("MlpPolicy", env, learning_starts=100, seed=0)
    model.learn(total_timesteps=800)
    path = tmp_path_factory.mktemp("save") / "pcdqn.zip"
    model.save(path)
    return model, path


def test_save_load_gives_same_greedy_actions(saved_model) -> None:
    model, path = saved_model
    env = make_minefield_vec_env(n_worlds=2, seed=5, **SMALL_MF)
    obs = _obs_batch(env)
    before, _ = model.predict(obs, deterministic=True)
    loaded = PCDQN.load(path, env=env)
    after, _ = loaded.predict(obs, deterministic=True)
    assert before.shape == (len(obs),)
    np.testing.assert_array_equal(before, after)
    assert len(set(before.tolist())) > 1  # a real test: not one constant action
    no_env, _ = PCDQN.load(path).predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, no_env)
    # and the loaded model keeps learning on the env it was given
    loaded.learn(total_timesteps=40)


def test_load_keeps_the_flags(tmp_path) -> None:
    env = chain_vec_env(n_envs=2)
    model = PCDQN("MlpPolicy", env, dueling=False, double_q=False, prioritized=False, n_steps=2, alpha=0.7,
                  beta_0=0.5, learning_starts=10, policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(total_timesteps=40)
    model.save(tmp_path / "m.zip")
    loaded = PCDQN.load(tmp_path / "m.zip", env=env)
    assert (loaded.dueling, loaded.double_q, loaded.prioritized) == (False, False, False)
    assert (loaded.n_steps, loaded.alpha, loaded.beta_0) == (2, 0.7, 0.5)
    assert not loaded.policy.q_net.q_net.dueling
    assert loaded.replay_buffer.n_steps == 2 and loaded.replay_buffer.tree is None


def test_load_refuses_another_observation_space(saved_model) -> None:
    _, path = saved_model
    other = make_minefield_vec_env(n_worlds=2, seed=0, size=8, n_agents=3, n_mines=3)
    assert other.observation_space.shape == (33,)
    with pytest.raises(ValueError) as err:
        PCDQN.load(path, env=other)
    msg = str(err.value)
    assert "(32,)" in msg and "(33,)" in msg


def test_load_refuses_another_action_space(saved_model) -> None:
    _, path = saved_model
    other = make_minefield_vec_env(n_worlds=2, seed=0, actions="turn5", **SMALL_MF)
    with pytest.raises(ValueError) as err:
        PCDQN.load(path, env=other)
    msg = str(err.value)
    assert "Discrete(8)" in msg and "Discrete(5)" in msg


# ------------------------------------------------------------------------------------ padding, NaN
def test_padding_transitions_are_never_stored() -> None:
    env = make_minefield_vec_env(n_worlds=4, seed=0, size=8, n_agents=3, n_mines=3)
    model = PCDQN("MlpPolicy", env, learning_starts=300, buffer_size=50_000, batch_size=32,
                  policy_kwargs={"net_arch": [32]}, seed=0)
    rec = StepRecorder()
    model.learn(total_timesteps=3_000, callback=rec)
    assert sum(rec.padding_per_step) > 100  # the run did go through padding stretches
    buffer = model.replay_buffer
    assert buffer.size() == sum(rec.real_per_step) < model.num_timesteps
    # padding observations are all zeros; real ones never are (they carry the agent id)
    assert np.any(buffer.observations[: buffer.size()] != 0, axis=1).all()


@pytest.mark.parametrize("prioritized", [True, False])
def test_diverging_network_raises_instead_of_silent_nan(prioritized: bool) -> None:
    model = PCDQN("MlpPolicy", DummyVecEnv([BigRewardEnv]), learning_rate=1e20, learning_starts=10,
                  batch_size=8, seed=0, prioritized=prioritized)
    with pytest.raises(ValueError, match=r"non-finite loss .* at gradient step \d+ \(timestep \d+\)"):
        model.learn(total_timesteps=300)
