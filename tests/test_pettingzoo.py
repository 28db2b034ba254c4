"""PettingZoo conventions of ``minefield_v0`` and the SuperSuit path from it to SB3.

PettingZoo's own checks (``api_test``, ``parallel_api_test``, ``seed_test``, ``state_test``,
``max_cycles_test``) on both APIs, with their warnings counted as failures; what ``step()`` does with
invalid, unknown, missing and done agents' actions and out of order; and
``MinefieldParallelEnv`` -> ``black_death_v3`` -> ``pettingzoo_env_to_vec_env_v1`` ->
``concat_vec_envs_v1`` -> SB3's ``DQN``, with what SuperSuit does without ``black_death_v3``.
"""

from __future__ import annotations

import types
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from typing import Any

import numpy as np
import pytest
import supersuit as ss
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, seed_test, state_test
from stable_baselines3 import DQN
from stable_baselines3.common.utils import set_random_seed

from sb3_pcdqn.envs import minefield_v0
from sb3_pcdqn.envs.parallel_env import MinefieldParallelEnv

N_, E, W = 0, 2, 6
NO_MINES_ONE_AGENT = {"n_mines": 0, "n_agents": 1}  # a trial always lasts max_steps: nothing ends it early


@contextmanager
def no_api_warnings() -> Iterator[None]:
    """Fail on any warning PettingZoo's test functions raise (they warn, rather than fail, on most problems)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    problems = [f"{w.category.__name__}: {w.message}" for w in caught if issubclass(w.category, UserWarning)]
    assert not problems, problems


def random_episode(env: MinefieldParallelEnv, rng: np.random.Generator, seed: int | None = None) -> list[Any]:
    """Everything one trial returned, under actions drawn from ``rng``."""
    record: list[Any] = list(env.reset(seed=seed))
    while env.agents:
        record.append(env.step({a: int(rng.integers(env.config.n_actions)) for a in env.agents}))
    return record


def same(a: Any, b: Any) -> bool:
    """Deep equality over dicts, tuples, lists and arrays."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def all_live(env: MinefieldParallelEnv, action: Any = 0) -> dict[str, Any]:
    return {a: action for a in env.agents}


# ---------------------------------------------------------------------------- the module
def test_module_exports_pettingzoo_constructors() -> None:
    assert minefield_v0.__all__ == ["env", "parallel_env", "raw_env"]
    assert isinstance(minefield_v0.parallel_env(seed=0), MinefieldParallelEnv)
    for make in (minefield_v0.env, minefield_v0.raw_env):
        aec = make(seed=0, n_agents=3)
        assert isinstance(aec, AECEnv)
        assert isinstance(aec.unwrapped, MinefieldParallelEnv)
        assert aec.possible_agents == ["agent_0", "agent_1", "agent_2"]
        assert str(aec) == "minefield_v0"
    assert minefield_v0.parallel_env().metadata["name"] == "minefield_v0"


def test_constructors_pass_knobs_seed_and_render_mode() -> None:
    par = minefield_v0.parallel_env(seed=5, render_mode="rgb_array", size=8, n_mines=3, actions="turn5")
    assert (par.config.size, par.config.n_mines, par.render_mode) == (8, 3, "rgb_array")
    assert par.action_space("agent_0").n == 5
    aec = minefield_v0.env(seed=5, size=8, n_mines=3, actions="turn5")
    assert aec.unwrapped.config == par.config
    with pytest.raises(ValueError, match="unknown minefield knob"):
        minefield_v0.env(n_worlds=2)


def test_max_cycles_is_pettingzoo_name_for_max_steps() -> None:
    assert minefield_v0.parallel_env(max_cycles=7).config.max_steps == 7
    assert minefield_v0.env(max_cycles=7).unwrapped.config.max_steps == 7
    with pytest.raises(ValueError, match="max_cycles or max_steps, not both"):
        minefield_v0.parallel_env(max_cycles=7, max_steps=7)


def test_max_cycles_test_passes() -> None:
    mod = types.SimpleNamespace(env=partial(minefield_v0.env, **NO_MINES_ONE_AGENT),
                                parallel_env=partial(minefield_v0.parallel_env, **NO_MINES_ONE_AGENT))
    max_cycles_test(mod)


# ---------------------------------------------------------------------------- PettingZoo's checks
@pytest.mark.parametrize("knobs", [{}, {"actions": "turn5", "pheromone": False, "n_agents": 2}])
def test_aec_env_passes_api_test(knobs: dict) -> None:
    with no_api_warnings():
        api_test(minefield_v0.env(seed=0, **knobs), num_cycles=300)


@pytest.mark.parametrize(
    "knobs",
    [{}, {"n_agents": 1}, {"deposit": "trail", "id_encoding": "scalar", "n_targets": 2, "actions": "turn5"}],
)
def test_parallel_env_passes_parallel_api_test(knobs: dict) -> None:
    with no_api_warnings():
        parallel_api_test(minefield_v0.parallel_env(seed=0, **knobs), num_cycles=300)


def test_seed_tests_pass_for_both_apis() -> None:
    with no_api_warnings():
        seed_test(minefield_v0.env, num_cycles=100)
        parallel_seed_test(minefield_v0.parallel_env, num_cycles=100)


def test_state_test_passes() -> None:
    with no_api_warnings():
        state_test(minefield_v0.env(seed=0), minefield_v0.parallel_env(seed=0), num_cycles=40)


def test_same_seed_replays_every_trial_and_another_seed_differs() -> None:
    # PettingZoo's seed tests stop at the first done agent; this compares three whole trials
    def trials(seed: int) -> list[Any]:
        env, rng = minefield_v0.parallel_env(seed=seed), np.random.default_rng(0)
        return [random_episode(env, rng) for _ in range(3)]

    first = trials(3)
    assert same(first, trials(3))
    assert not same(first, trials(4))
    env = minefield_v0.parallel_env(seed=3)
    random_episode(env, np.random.default_rng(9))  # play some other trial, then seed again
    assert same(random_episode(env, np.random.default_rng(0), seed=3), first[0])


# ---------------------------------------------------------------------------- invalid actions
INVALID = [9, 8, -1, 2.5, 3.0, "a", None, True, np.float64(1.0), np.array([1]), np.array([[1]]),
           np.array(1.0), np.array(True), [1], object()]


@pytest.mark.parametrize("bad", INVALID, ids=lambda v: type(v).__name__ + "-" + str(v)[:10].replace(" ", ""))
def test_invalid_action_is_one_line_value_error_naming_agent_and_space(bad: Any) -> None:
    env = minefield_v0.parallel_env(seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"^agent_2: action .+ is not in Discrete\(8\)") as err:
        env.step({**all_live(env), "agent_2": bad})
    assert "\n" not in str(err.value)


def test_invalid_action_names_the_turn5_space() -> None:
    env = minefield_v0.parallel_env(seed=0, actions="turn5")
    env.reset()
    with pytest.raises(ValueError, match=r"^agent_0: action 5 is not in Discrete\(5\) \(an integer 0\.\.4\)$"):
        env.step({**all_live(env), "agent_0": 5})


@pytest.mark.parametrize("good", [7, np.int64(7), np.int32(7), np.uint8(7), np.array(7), np.array(7, dtype=np.uint16)])
def test_python_and_numpy_integers_are_valid_actions(good: Any) -> None:
    env, twin = minefield_v0.parallel_env(seed=0), minefield_v0.parallel_env(seed=0)
    env.reset()
    twin.reset()
    assert same(env.step(all_live(env, good)), twin.step(all_live(twin, 7)))


def test_invalid_action_leaves_the_world_unmoved() -> None:
    env, twin = minefield_v0.parallel_env(seed=0), minefield_v0.parallel_env(seed=0)
    env.reset()
    twin.reset()
    with pytest.raises(ValueError):
        env.step({**all_live(env, 1), "agent_3": 99})
    assert env.sim.core.t.tolist() == [0] and env.agents == env.possible_agents
    assert same(env.step(all_live(env, 1)), twin.step(all_live(twin, 1)))


def test_unknown_agents_are_a_value_error_naming_them() -> None:
    env = minefield_v0.parallel_env(seed=0)
    env.reset()
    actions: dict[Any, Any] = {**all_live(env), "agent_4": 0, 7: 0}
    with pytest.raises(ValueError, match=r"^unknown agent\(s\) 'agent_4', 7 in actions: this env's agents are "
                                         r"agent_0 \.\. agent_3$"):
        env.step(actions)


def test_missing_action_for_live_agent_is_a_value_error_naming_it() -> None:
    env = minefield_v0.parallel_env(seed=0)
    env.reset()
    actions = all_live(env)
    del actions["agent_1"]
    with pytest.raises(ValueError, match=r"^no action for live agent\(s\) 'agent_1': step\(\) needs one for every"):
        env.step(actions)
    with pytest.raises(ValueError, match=r"^no action for live agent\(s\) 'agent_0', 'agent_1', 'agent_2', 'agent_3'"):
        env.step({})


def test_non_dict_actions_are_a_value_error() -> None:
    env = minefield_v0.parallel_env(seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"^actions must be a dict \{agent: action\}, got \[0, 0, 0, 0\]$"):
        env.step([0, 0, 0, 0])  # type: ignore[arg-type]


def one_mine_north_of_agent_0(env: MinefieldParallelEnv) -> None:
    """agent_0 at (1, 1) below a mine; agent_1 at (5, 5); the target far off at (7, 0)."""
    env.sim.core.set_layout(0, mines=[(1, 2)], starts=[(1, 1), (5, 5)], targets=[(7, 0)])


def test_actions_of_done_agents_are_ignored_unchecked() -> None:
    knobs = {"size": 8, "n_agents": 2, "n_mines": 1, "pheromone": False}
    env, twin = minefield_v0.parallel_env(seed=0, **knobs), minefield_v0.parallel_env(seed=0, **knobs)
    for e in (env, twin):
        e.reset()
        one_mine_north_of_agent_0(e)
        _, _, terms, _, infos = e.step({"agent_0": N_, "agent_1": W})
        assert terms == {"agent_0": True, "agent_1": False} and infos["agent_0"]["outcome"] == "hit_mine"
        assert e.agents == ["agent_1"]
    assert same(env.step({"agent_0": "anything", "agent_1": E}), twin.step({"agent_1": E}))


def test_step_before_reset_is_a_runtime_error() -> None:
    with pytest.raises(RuntimeError, match=r"^step\(\) before reset\(\): call env.reset\(\) first$"):
        minefield_v0.parallel_env(seed=0).step({"agent_0": 0})
    with pytest.raises(AssertionError, match="reset\\(\\) needs to be called before step"):  # PettingZoo's order check
        minefield_v0.env(seed=0).step(0)


def test_step_after_every_agent_is_done_returns_empty_dicts_and_keeps_the_world() -> None:
    env = minefield_v0.parallel_env(seed=0, max_steps=3)
    env.reset()
    while env.agents:
        env.step(all_live(env, E))
    t, x = env.sim.core.t.copy(), env.sim.core.x.copy()
    assert env.step({}) == ({}, {}, {}, {}, {})
    assert env.step({"agent_0": 1}) == ({}, {}, {}, {}, {})  # a done agent's action is ignored
    assert np.array_equal(env.sim.core.t, t) and np.array_equal(env.sim.core.x, x)
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({"agent_9": 0})
    env.reset()
    assert env.agents == env.possible_agents and env.sim.core.t.tolist() == [0]


# ---------------------------------------------------------------------------- the AEC API
@pytest.mark.parametrize("bad", [9, -1, 2.5, "a", None, np.array([1])], ids=repr)
def test_aec_env_reports_invalid_action_when_it_is_given(bad: Any) -> None:
    env = minefield_v0.env(seed=0)
    env.reset()
    env.step(0)  # agent_0 acted; the check of agent_1's action does not wait for the end of the cycle
    assert env.agent_selection == "agent_1"
    with pytest.raises(ValueError, match=r"^agent_1: action .+ is not in Discrete\(8\)") as err:
        env.step(bad)
    assert "\n" not in str(err.value)
    assert env.agent_selection == "agent_1"
    env.step(np.int64(3))  # the env goes on
    assert env.agent_selection == "agent_2"


def test_aec_env_takes_only_none_from_a_done_agent() -> None:
    env = minefield_v0.env(seed=0, size=8, n_agents=2, n_mines=1, pheromone=False)
    env.reset()
    one_mine_north_of_agent_0(env.unwrapped)
    env.step(N_)
    env.step(W)
    assert env.agent_selection == "agent_0" and env.terminations["agent_0"]
    with pytest.raises(ValueError, match=r"^agent_0 is done: its only valid action is None, got 0$"):
        env.step(0)
    env.step(None)
    assert env.agents == ["agent_1"]


def test_raw_aec_env_reports_invalid_action_when_the_cycle_ends() -> None:
    env = minefield_v0.raw_env(seed=0)
    env.reset()
    env.step(99)
    env.step(0)
    env.step(0)
    with pytest.raises(ValueError, match=r"^agent_0: action 99 is not in Discrete\(8\)"):
        env.step(0)  # agent_3, the last of the cycle: the world moves (and checks) now


# ---------------------------------------------------------------------------- SuperSuit -> SB3
def supersuit_vec_env(copies: int, black_death: bool, **knobs: Any) -> Any:
    par: ParallelEnv = minefield_v0.parallel_env(seed=0, **knobs)
    if black_death:
        par = ss.black_death_v3(par)
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def test_supersuit_black_death_path_trains_sb3_dqn() -> None:
    vec = supersuit_vec_env(2, black_death=True)
    assert vec.num_envs == 2 * 4
    # SuperSuit 3.11 cannot take a seed through SB3 (DQN(seed=...) and vec.reset(seed=...) fail:
    # 'ConcatVecEnv' object has no attribute 'seed'); reset(seed) of the inner env keys copy i with seed i
    vec.venv.reset(seed=0)
    set_random_seed(0)
    model = DQN("MlpPolicy", vec, learning_starts=100, buffer_size=2_000, batch_size=32, train_freq=4)
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 400
    assert model._n_updates > 0  # gradient steps were taken on the minefield's transitions


def test_supersuit_without_black_death_refuses_agent_death() -> None:
    vec = supersuit_vec_env(1, black_death=False)
    vec.reset()
    rng = np.random.default_rng(0)
    with pytest.raises(AssertionError, match="MarkovVectorEnv does not support environments with varying "
                                             "numbers of active agents unless black_death is set to True"):
        for _ in range(30):  # one trial: some agent leaves the field before the others
            vec.step(rng.integers(8, size=vec.num_envs))


def test_black_death_keeps_done_agents_as_zero_slots_until_one_step_after_the_trial() -> None:
    # what the README says of the SuperSuit path: a done agent's slot is not done (no terminal
    # transition for it), observes zeros and gets reward 0 until the whole world is done, which
    # black_death_v3 sees one step after the trial's last agent left (it steps with no agents)
    knobs = {"size": 8, "n_agents": 2, "n_mines": 1, "pheromone": False, "max_steps": 4}
    par = minefield_v0.parallel_env(seed=0, **knobs)
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(par))
    vec.reset()
    one_mine_north_of_agent_0(par)
    obs, rew, term, trunc, _ = vec.step(np.array([N_, W]))  # agent_0 hits the mine
    assert rew[0] == -1.0 and not term[0] and not trunc[0] and par.agents == ["agent_1"]
    for _ in range(3):  # agent_1 walks on; it times out on the third of these steps
        obs, rew, term, trunc, _ = vec.step(np.array([N_, W]))
        assert not np.any(obs[0]) and rew[0] == 0.0 and not term.any() and not trunc.any()
    assert par.agents == []
    obs, rew, term, trunc, infos = vec.step(np.array([N_, W]))  # the extra step: now every slot is done
    assert term.all() and trunc.all() and not np.any(infos[0]["terminal_observation"])


def test_seeded_black_death_copies_play_different_worlds() -> None:
    vec = supersuit_vec_env(2, black_death=True)
    obs = vec.venv.reset(seed=0)[0]
    assert not np.array_equal(obs[:4], obs[4:])

