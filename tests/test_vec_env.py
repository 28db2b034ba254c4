"""MinefieldVecEnv (docs/environment.md, VecEnv): slots, done/padding life cycle, trial records, seeding, SB3 API."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

N_, NE, E, SE, S, SW, W, NW = range(8)
QUIET = dict(turn_penalty=0.0, stop_penalty=0.0, sigma=0.0, lambda_=0.0, beta=0.0)


def test_num_envs_and_spaces() -> None:
    env = make_minefield_vec_env(n_worlds=3, seed=0, n_agents=4, size=8, n_mines=5)
    assert env.num_envs == 12
    obs = env.reset()
    assert obs.shape == (12, 34) and obs.dtype == np.float32
    assert env.action_space.n == 8


def test_slot_order_is_world_major() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, n_agents=2, size=8, n_mines=2, pheromone=False, **QUIET)
    obs = env.reset()
    # slot i is agent i % 2 of world i // 2: the id one-hot columns 30-31
    assert obs[:, 30:].tolist() == [[1, 0], [0, 1], [1, 0], [0, 1]]
    core = env.sim.core
    core.set_layout(0, mines=[], starts=[(1, 1), (1, 5)], targets=[(7, 7)])
    core.set_layout(1, mines=[], starts=[(5, 1), (6, 6)], targets=[(0, 0)])
    obs, rewards, dones, infos = env.step(np.array([N_, E, S, W]))
    # world 0 agent 0 (1,1) N -> (1,2); agent 1 (1,5) E -> (2,5); world 1 agent 0 (5,1) S -> (5,0);
    # agent 1 (6,6) W -> (5,6)
    assert core.x.tolist() == [[1, 2], [5, 5]] and core.y.tolist() == [[2, 5], [0, 6]]
    # target offsets / 7 and the last move one-hot (column 22 + direction) per slot
    np.testing.assert_allclose(obs[:, 16:18], [[6 / 7, 5 / 7], [5 / 7, 2 / 7], [-5 / 7, 0], [-5 / 7, -6 / 7]],
                               rtol=1e-6)
    assert [int(np.argmax(o[22:30])) for o in obs] == [N_, E, S, W]
    assert not dones.any() and rewards.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_done_slot_then_padding_then_restart() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, n_agents=2, size=8, n_mines=2, max_steps=4,
                                 pheromone=False, **QUIET)
    env.reset()
    core = env.sim.core
    # agent 0 (1,1) E onto the mine (2,1); agent 1 (5,1) goes N and times out at step 4
    core.set_layout(0, mines=[(2, 1)], starts=[(1, 1), (5, 1)], targets=[(7, 7)])

    obs, rewards, dones, infos = env.step(np.array([E, N_]))
    assert dones.tolist() == [True, False]
    assert infos[0]["outcome"] == "hit_mine" and infos[0]["TimeLimit.truncated"] is False
    term = infos[0]["terminal_observation"]
    assert term.shape == (32,)
    # the terminal observation is at the final cell (2,1): target offset (5/7, 6/7), last move E
    np.testing.assert_allclose(term[16:18], [5 / 7, 6 / 7], rtol=1e-6)
    assert term[22:30].tolist() == [0, 0, 1, 0, 0, 0, 0, 0]
    assert rewards[0] == pytest.approx(-1.0)
    assert not obs[0].any()  # the slot is padding from now on
    assert obs[1].any() and "outcome" not in infos[1] and not infos[1].get("padding", False)
    assert "trial" not in infos[0]

    for t in (2, 3):
        obs, rewards, dones, infos = env.step(np.array([W, N_]))  # slot 0's action is ignored
        assert (core.x[0, 0], core.y[0, 0]) == (2, 1)
        assert infos[0]["padding"] is True and infos[0].get("TimeLimit.truncated", False) is False
        assert "outcome" not in infos[0] and "trial" not in infos[0]
        assert dones.tolist() == [False, False]  # padding: done only when the trial ends
        assert rewards[0] == 0.0 and not obs[0].any()
        assert (core.x[0, 1], core.y[0, 1]) == (5, 1 + t)

    old_cells = (core.x.copy(), core.y.copy())
    obs, rewards, dones, infos = env.step(np.array([W, N_]))  # step 4 = max_steps
    assert dones.tolist() == [True, True]
    assert infos[0]["padding"] is True and rewards[0] == 0.0
    assert infos[1]["outcome"] == "timeout" and infos[1]["TimeLimit.truncated"] is True
    assert infos[1]["terminal_observation"][17] == pytest.approx((7 - 5) / 7)  # at (5,5)
    trial = infos[0]["trial"]
    assert "trial" not in infos[1]
    assert trial.steps == 4 and trial.world == 0 and trial.index == 0 and trial.world_trial == 0
    assert trial.outcomes == ("hit_mine", "timeout")
    assert (trial.arrived, trial.hit_mine, trial.collision, trial.timeout) == (0, 1, 0, 1)
    assert trial.team_return == pytest.approx(-1.0)
    # the world restarted: every slot observes the first state of trial 1
    assert core.trial.tolist() == [1] and core.t.tolist() == [0] and core.active.tolist() == [[True, True]]
    assert (core.x.tolist(), core.y.tolist()) != (old_cells[0].tolist(), old_cells[1].tolist())
    fresh = env.sim.observe()[0]
    np.testing.assert_array_equal(obs, fresh)
    assert obs[0].any() and obs[1].any()
    assert not obs[:, 22:30].any()  # no move yet in the new trial
    # the next step is an ordinary step for both slots again
    obs, rewards, dones, infos = env.step(np.array([N_, N_]))
    assert not any(info.get("padding", False) for info in infos)


def test_arrival_and_collision_outcomes_and_team_return() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, n_agents=3, size=8, n_mines=2, max_steps=10,
                                 pheromone=False, **{**QUIET, "stop_penalty": 0.25})
    env.reset()
    core = env.sim.core
    # target (4,4). agent 0 (3,4) E arrives; agents 1 (0,0) and 2 (2,0) meet on (1,0) on step 2
    core.set_layout(0, mines=[], starts=[(3, 4), (0, 0), (2, 0)], targets=[(4, 4)])
    # step 1: agent 0 arrives (+1); agent 1 tries S (not made: -0.25); agent 2 tries S (-0.25)
    _, r1, dones, infos = env.step(np.array([E, S, S]))
    assert dones.tolist() == [True, False, False] and infos[0]["outcome"] == "arrived"
    assert infos[0]["is_success"] is True
    assert r1.tolist() == pytest.approx([1.0, -0.25, -0.25])
    # step 2: agent 1 E and agent 2 W collide on (1,0)
    _, r2, dones, infos = env.step(np.array([N_, E, W]))
    assert dones.tolist() == [True, True, True]
    assert infos[1]["outcome"] == "collision" and infos[2]["outcome"] == "collision"
    assert infos[0]["padding"] is True
    assert r2.tolist() == pytest.approx([0.0, -1.0, -1.0])
    trial = infos[0]["trial"]
    assert trial.outcomes == ("arrived", "collision", "collision")
    assert (trial.arrived, trial.hit_mine, trial.collision, trial.timeout) == (1, 0, 2, 0)
    assert trial.steps == 2
    assert trial.team_return == pytest.approx(1.0 - 0.25 - 0.25 - 1.0 - 1.0)


def _run(env, n_steps: int, action_seed: int) -> list[tuple]:
    rng = np.random.default_rng(action_seed)
    out = []
    for _ in range(n_steps):
        obs, rew, dones, infos = env.step(rng.integers(0, env.action_space.n, size=env.num_envs))
        out.append((obs.copy(), rew.copy(), dones.copy(), [i.get("outcome") for i in infos]))
    return out


def test_random_play_bookkeeping() -> None:
    K, N, max_steps = 3, 3, 8
    env = make_minefield_vec_env(n_worlds=K, seed=4, n_agents=N, size=7, n_mines=6, max_steps=max_steps)
    env.reset()
    rng = np.random.default_rng(0)
    seen = [[[] for _ in range(N)] for _ in range(K)]  # outcomes of each slot in the current trial
    returns = np.zeros(K)
    steps = np.zeros(K, dtype=int)
    indices = []
    n_trials = 0
    padded_before = np.zeros(K * N, dtype=bool)  # the slot's agent is done in the current trial
    for _ in range(300):
        obs, rewards, dones, infos = env.step(rng.integers(0, 8, size=K * N))
        assert obs.shape == (K * N, 33) and rewards.shape == (K * N,) and dones.shape == (K * N,)
        returns += rewards.reshape(K, N).sum(axis=1)
        steps += 1
        ended_worlds = {w for w in range(K) if "trial" in infos[w * N]}
        for i, info in enumerate(infos):
            w, k = divmod(i, N)
            if i % N:
                assert "trial" not in info  # only the world's first slot carries the record
            if padded_before[i]:
                assert info.get("padding") is True and rewards[i] == 0.0
                assert dones[i] == (w in ended_worlds)  # the padding pseudo-episode ends with the trial
                assert info.get("TimeLimit.truncated", False) is False and "outcome" not in info
                if w not in ended_worlds:
                    assert not obs[i].any()
            else:
                assert not info.get("padding", False)
                if "outcome" in info:
                    assert dones[i]
                    seen[w][k].append(info["outcome"])
                    assert info["TimeLimit.truncated"] is (info["outcome"] == "timeout")
                    assert info["terminal_observation"].shape == (33,)
                    padded_before[i] = True
                else:
                    assert not dones[i]
        for w in ended_worlds:
            rec = infos[w * N]["trial"]
            assert all(len(s) == 1 for s in seen[w])  # one outcome per agent per trial
            outs = tuple(s[0] for s in seen[w])
            assert rec.outcomes == outs
            counts = Counter(outs)
            assert [getattr(rec, k) for k in ("arrived", "hit_mine", "collision", "timeout")] == [
                counts["arrived"], counts["hit_mine"], counts["collision"], counts["timeout"]]
            assert rec.arrived + rec.hit_mine + rec.collision + rec.timeout == N
            assert rec.team_return == pytest.approx(returns[w], abs=1e-5)
            assert rec.steps == steps[w] <= max_steps
            if counts["timeout"]:
                assert rec.steps == max_steps
            assert rec.world == w
            indices.append(rec.index)
            n_trials += 1
            seen[w] = [[] for _ in range(N)]
            returns[w] = 0.0
            steps[w] = 0
            padded_before[w * N:(w + 1) * N] = False
            assert obs[w * N:(w + 1) * N, 30:].any(axis=1).all()  # fresh observations, not padding
        # a world with agents left never ends early
        for w in range(K):
            if w not in ended_worlds:
                assert not padded_before[w * N:(w + 1) * N].all()
    assert n_trials >= 3 * K  # enough trials to mean something
    assert indices == list(range(n_trials))


def test_world_restart_gives_fresh_observation_for_all_slots_and_leaves_others_alone() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, n_agents=2, size=8, n_mines=2, max_steps=30,
                                 pheromone=False, **QUIET)
    env.reset()
    core = env.sim.core
    core.set_layout(0, mines=[(2, 1)], starts=[(1, 1), (4, 1)], targets=[(5, 1)])  # both leave on step 1
    core.set_layout(1, mines=[], starts=[(1, 1), (6, 6)], targets=[(0, 7)])
    obs, _, dones, infos = env.step(np.array([E, E, N_, N_]))
    assert dones.tolist() == [True, True, False, False]
    assert infos[0]["outcome"] == "hit_mine" and infos[1]["outcome"] == "arrived"
    assert "trial" in infos[0] and "trial" not in infos[2]
    assert core.trial.tolist() == [1, 0] and core.t.tolist() == [0, 1]
    np.testing.assert_array_equal(obs[:2], env.sim.observe()[0])
    assert not obs[:2, 22:30].any() and obs[:2, 30:].tolist() == [[1, 0], [0, 1]]
    # the terminal observations were taken before the restart: at (2,1) and (5,1)
    assert infos[0]["terminal_observation"][24] == 1.0 and infos[1]["terminal_observation"][24] == 1.0
    np.testing.assert_allclose(infos[1]["terminal_observation"][16:18], [0.0, 0.0], atol=1e-7)


def test_seed_then_reset_reproduces_the_stream() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=None, n_agents=3, size=8, n_mines=6, max_steps=10)
    env.seed(11)
    first = [env.reset().copy()] + _run(env, 60, action_seed=1)
    env.seed(11)
    second = [env.reset().copy()] + _run(env, 60, action_seed=1)
    np.testing.assert_array_equal(first[0], second[0])
    for a, b in zip(first[1:], second[1:]):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
        assert a[3] == b[3]
    assert any(d.any() for _, _, d, _ in first[1:])  # trials did end inside the compared stream
    # reset(seed=...) and a fresh env built with that seed give the same stream
    third = [env.reset(seed=11).copy()] + _run(env, 60, action_seed=1)
    fresh = make_minefield_vec_env(n_worlds=2, seed=11, n_agents=3, size=8, n_mines=6, max_steps=10)
    fourth = [fresh.reset().copy()] + _run(fresh, 60, action_seed=1)
    for other in (third, fourth):
        np.testing.assert_array_equal(first[0], other[0])
        for a, b in zip(first[1:], other[1:]):
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[1], b[1])


def test_different_seeds_differ() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=None, n_agents=3, size=8, n_mines=6, max_steps=10)
    env.seed(11)
    a = [env.reset().copy()] + [s[0] for s in _run(env, 20, action_seed=1)]
    env.seed(12)
    b = [env.reset().copy()] + [s[0] for s in _run(env, 20, action_seed=1)]
    assert not np.array_equal(a[0], b[0])
    assert any(not np.array_equal(x, y) for x, y in zip(a, b))


def test_worlds_get_different_layouts() -> None:
    env = make_minefield_vec_env(n_worlds=4, seed=3, n_agents=2, size=8, n_mines=6)
    env.reset()
    core = env.sim.core
    layouts = {(tuple(core.x[w]), tuple(core.y[w]), tuple(core.mine_x[w]), tuple(core.mine_y[w])) for w in range(4)}
    assert len(layouts) == 4


def test_get_attr_env_method_env_is_wrapped_lengths() -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=0, n_agents=3, size=8, n_mines=4)
    env.reset()
    assert env.get_attr("n_agents") == [3] * 6
    assert env.get_attr("n_agents", indices=[0, 4]) == [3, 3]
    assert env.get_attr("n_agents", indices=2) == [3]
    res = env.env_method("seed", 5)
    assert isinstance(res, list) and len(res) == 6
    assert len(env.env_method("seed", 5, indices=[1, 2])) == 2
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 6
    assert len(env.env_is_wrapped(gym.Wrapper, indices=[3])) == 1
    env.set_attr("render_mode", None)
    assert env.get_attr("render_mode") == [None] * 6


# ------------------------------------------------------------------------------------ seed groups
def test_seed_groups_step_each_group_as_if_alone() -> None:
    """Worlds [2g, 2g + 2) of a 6-world env seeded (7, 11, 13) replay a 2-world env seeded 7, 11 or 13."""
    task = dict(size=8, n_agents=3, n_mines=4, pheromone=True)
    seeds = (7, 11, 13)
    packed = make_minefield_vec_env(n_worlds=6, seed=list(seeds), **task)
    alone = [make_minefield_vec_env(n_worlds=2, seed=s, **task) for s in seeds]
    rng = np.random.default_rng(0)
    obs = packed.reset()
    for g, env in enumerate(alone):
        np.testing.assert_array_equal(obs[6 * g:6 * g + 6], env.reset())
    for _ in range(300):
        actions = rng.integers(0, packed.action_space.n, size=packed.num_envs)
        obs, rewards, dones, infos = packed.step(actions)
        for g, env in enumerate(alone):
            part = slice(6 * g, 6 * g + 6)  # 2 worlds x 3 agents
            o, r, d, i = env.step(actions[part])
            np.testing.assert_array_equal(obs[part], o)
            np.testing.assert_array_equal(rewards[part], r)
            np.testing.assert_array_equal(dones[part], d)
            # trial records agree but for the env-wide numbering: world 2g + w is world w alone
            packed_trials = [replace(x["trial"], index=0, world=x["trial"].world - 2 * g) for x in infos[part]
                             if "trial" in x]
            assert packed_trials == [replace(x["trial"], index=0) for x in i if "trial" in x]


@pytest.mark.parametrize("seed", [[1, 2, 3, 4], [], "12", [1, -1]])
def test_seed_groups_are_checked(seed) -> None:
    with pytest.raises(ValueError, match="seed"):
        make_minefield_vec_env(n_worlds=6, seed=seed, size=8, n_agents=2, n_mines=3)
