"""``learn(total_trials=N)`` of the learners with :class:`~sb3_pcdqn.dqn.trials.TrialBudgetMixin`: it refuses an
env that reports no trials (instead of running without end), still stops on MinefieldVecEnv's trials, and the
rollout logs carry the four outcome rates of the last 100 trials."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import supersuit as ss
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_pcdqn import PCDQN
from sb3_pcdqn.baselines import TrialDQN, TrialQRDQN
from sb3_pcdqn.dqn.trials import OUTCOME_WINDOW, RATE_KEYS, TrialRecorder
from sb3_pcdqn.envs import minefield_v0
from sb3_pcdqn.envs.records import outcome_rates
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

TASK: dict[str, Any] = {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20}
SMALL: dict[str, Any] = {"learning_starts": 50, "buffer_size": 2_000, "batch_size": 16,
                         "policy_kwargs": {"net_arch": [16]}}
LEARNERS = {"pcdqn": PCDQN, "dqn": TrialDQN, "qrdqn": TrialQRDQN}
NO_TRIALS = r"^total_trials needs an env that reports finished trials in infos\['trial'\] .*use total_timesteps$"
BACKSTOP = 20_000  # a total_timesteps that ends learn if the refusal never comes: the test fails, it never hangs


class EpisodeCounter(BaseCallback):
    """Each step's dones per slot and trial records, as the callbacks see them (before the model counts)."""

    def __init__(self) -> None:
        super().__init__()
        self.dones: list[np.ndarray] = []
        self.trials_after: dict[int, int] = {}  # num_timesteps -> trial records seen up to that step
        self.trials = 0

    def _on_step(self) -> bool:
        self.dones.append(np.asarray(self.locals["dones"], dtype=bool).copy())
        self.trials += sum(1 for info in self.locals["infos"] if "trial" in info)
        self.trials_after[self.num_timesteps] = self.trials
        return True

    def second_episode_step(self) -> int:
        """The 1-based step on which some slot first ended its second episode."""
        ended = np.cumsum(np.stack(self.dones), axis=0)
        return int(np.argmax(ended.max(axis=1) >= 2)) + 1


def _refuses_within_two_episodes(model: Any, n_envs: int) -> None:
    counter = EpisodeCounter()
    with pytest.raises(ValueError, match=NO_TRIALS) as raised:
        model.learn(total_timesteps=BACKSTOP, total_trials=5, callback=counter)
    assert "\n" not in str(raised.value)
    assert counter.trials == 0
    # on the step where a slot ended its second episode: not one step later, not at the backstop
    assert model.num_timesteps == counter.second_episode_step() * n_envs < BACKSTOP
    assert model.trials_done == 0


# ------------------------------------------------------------------ envs without trial records: refused
@pytest.mark.parametrize("learner", ["dqn", "pcdqn"])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_cartpole_is_refused_at_a_slots_second_episode(learner: str, n_envs: int) -> None:
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)
    model = LEARNERS[learner]("MlpPolicy", env, seed=0, **SMALL)
    _refuses_within_two_episodes(model, n_envs)


def test_cartpole_with_dueling_off_is_refused_too() -> None:
    model = PCDQN("MlpPolicy", make_vec_env("CartPole-v1", n_envs=1, seed=1), dueling=False, seed=1, **SMALL)
    _refuses_within_two_episodes(model, 1)


def test_the_refusal_is_caught_as_value_error_and_a_timestep_budget_still_runs() -> None:
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    model = TrialDQN("MlpPolicy", env, seed=0, **SMALL)
    with pytest.raises(ValueError, match=NO_TRIALS):
        model.learn(total_trials=5)  # no timestep budget at all: before the fix this never returned
    model.learn(total_timesteps=300)  # the same model and env without a trial budget: SB3's learn
    assert model.num_timesteps == 300 and model.total_trials is None


def _supersuit_vec_env(copies: int, **knobs: Any) -> Any:
    par = minefield_v0.parallel_env(seed=0, **knobs)
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(par))
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=0)  # SuperSuit 3.11 takes no seed through SB3 (README)
    return vec


@pytest.mark.parametrize("learner", ["dqn", "pcdqn"])
def test_supersuit_vec_env_is_refused_at_a_worlds_second_trial(learner: str) -> None:
    vec = _supersuit_vec_env(2, **TASK)
    model = LEARNERS[learner]("MlpPolicy", vec, **SMALL)  # no seed: SuperSuit refuses DQN(seed=...)
    _refuses_within_two_episodes(model, vec.num_envs)
    # every slot of a world ends its episode together: at most two trials of a copy, max_steps + 1 steps each
    assert model.num_timesteps <= 2 * (TASK["max_steps"] + 1) * vec.num_envs


# ------------------------------------------------------------------ MinefieldVecEnv: never refused
@pytest.mark.parametrize(("n_worlds", "knobs"), [
    (2, {"n_agents": 1}),  # one agent: its episode is the trial
    (1, {}),  # two agents: an agent that leaves first ends an episode with no record
    (3, {"n_agents": 4, "n_mines": 6, "max_steps": 12}),  # padding slots in several worlds at once
    (2, {"reward": "shaped"}),
])
def test_minefield_vec_env_learns_its_trial_budget(n_worlds: int, knobs: dict[str, Any]) -> None:
    env = make_minefield_vec_env(n_worlds=n_worlds, seed=0, **{**TASK, **knobs})
    model = PCDQN("MlpPolicy", env, seed=0, **SMALL)
    counter = EpisodeCounter()
    n = 40
    model.learn(total_trials=n, callback=counter)
    steps = model.num_timesteps // env.num_envs
    counted = counter.trials_after[(steps - 1) * env.num_envs]  # the last step the model counted
    assert model.trials_done == counted
    assert n <= model.trials_done < n + n_worlds  # the step that reached n may end one trial of every world
    assert model.total_trials == n
    # with several agents, slots ended episodes on steps that carried no trial record (an agent that left the
    # field before the rest of its world): a rule that refused such a step would trip; with one agent, every
    # episode end is a trial's
    after = [counter.trials_after[(i + 1) * env.num_envs] for i in range(len(counter.dones))]
    lone = [d.any() and now == before for d, now, before in zip(counter.dones, after, [0, *after])]
    assert any(lone) == (env.n_agents > 1)


def test_minefield_vec_env_learns_on_from_mid_trial() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, **{**TASK, "n_agents": 3})
    model = TrialDQN("MlpPolicy", env, seed=0, **SMALL)
    model.learn(total_timesteps=7 * env.num_envs)  # stops mid-trial: some slots are padding now
    first = model.trials_done
    model.learn(total_trials=6, reset_num_timesteps=False)
    assert model.total_trials == first + 6 and model.trials_done >= first + 6


def test_every_learner_learns_a_trial_budget_on_one_agent_worlds() -> None:
    for cls in LEARNERS.values():
        env = make_minefield_vec_env(n_worlds=2, seed=0, **{**TASK, "n_agents": 1})
        model = cls("MlpPolicy", env, seed=0, **SMALL)
        recorder = TrialRecorder()
        model.learn(total_trials=15, callback=recorder)
        assert 15 <= model.trials_done <= 16
        assert model.trials_done <= len(recorder.records) <= model.trials_done + 2


# ------------------------------------------------------------------ the four outcome rates in the logs
def _logged_rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "progress.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("learner", list(LEARNERS))
def test_rollout_logs_hold_the_four_outcome_rates_of_the_last_100_trials(learner: str, tmp_path: Path) -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, **{**TASK, "max_steps": 6})
    model = LEARNERS[learner]("MlpPolicy", env, seed=0, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    recorder, counter = TrialRecorder(), EpisodeCounter()
    n = OUTCOME_WINDOW + 30
    model.learn(total_trials=n, callback=[recorder, counter], log_interval=1)
    rows = _logged_rows(tmp_path)
    assert set(RATE_KEYS.values()) <= set(rows[0])
    checked = beyond_window = 0
    for row in rows:
        seen = counter.trials_after[int(row["time/total_timesteps"])]
        if seen == 0:  # no trial yet: no trial rates (SB3's own success rate may be there)
            assert all(row[key] == "" for key in RATE_KEYS.values() if key != "rollout/success_rate")
            continue
        expected = outcome_rates(recorder.records[:seen][-OUTCOME_WINDOW:])
        for name, key in RATE_KEYS.items():
            assert float(row[key]) == pytest.approx(expected[name], rel=1e-12, abs=1e-15), (row, name)
        assert sum(float(row[key]) for key in RATE_KEYS.values()) == pytest.approx(1.0)
        checked += 1
        beyond_window += seen > OUTCOME_WINDOW
    assert checked > OUTCOME_WINDOW and beyond_window > 0
    # the window the model keeps is the one logged
    assert model.recent_trials == tuple(recorder.records[:model.trials_done][-OUTCOME_WINDOW:])


def test_success_rate_is_the_trials_arrival_share_with_several_agents(tmp_path: Path) -> None:
    # SB3's own success_rate is over its last 100 agent episodes; once trials end it is the trial rate,
    # taken over the same agents as the other three rates
    env = make_minefield_vec_env(n_worlds=2, seed=1, **{**TASK, "n_agents": 4, "n_mines": 1, "max_steps": 8})
    model = TrialDQN("MlpPolicy", env, seed=1, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_trials=OUTCOME_WINDOW + 20, log_interval=1)
    last = _logged_rows(tmp_path)[-1]
    window = model.recent_trials
    assert len(window) == OUTCOME_WINDOW
    arrived = sum(r.arrived for r in window) / sum(r.n_agents for r in window)
    assert float(last["rollout/success_rate"]) == pytest.approx(arrived, rel=1e-12)
    assert model.ep_success_buffer is not None and len(model.ep_success_buffer) > 1  # SB3's own buffer is kept


def test_env_without_trials_logs_sb3s_keys_only(tmp_path: Path) -> None:
    model = TrialDQN("MlpPolicy", make_vec_env("CartPole-v1", n_envs=1, seed=0), seed=0, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(total_timesteps=300, log_interval=1)
    rows = _logged_rows(tmp_path)
    assert rows and "rollout/ep_rew_mean" in rows[0]
    assert not set(RATE_KEYS.values()) & set(rows[0])
