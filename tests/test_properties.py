"""Property tests (hypothesis) of placement, trial bookkeeping, padding, determinism and observations."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st

from sb3_pcdqn import MinefieldConfig, make_minefield_vec_env
from sb3_pcdqn.envs.core import MinefieldCore
from sb3_pcdqn.envs.placement import placement

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
OUTCOME_NAMES = {"arrived", "hit_mine", "collision", "timeout"}


# ---------------------------------------------------------------------------- strategies
@st.composite
def world_knobs(draw: st.DrawFn, max_size: int = 9, max_agents: int = 5) -> dict[str, Any]:
    size = draw(st.integers(2, max_size))
    n_agents = draw(st.integers(1, min(max_agents, size * size - 1)))
    n_targets = draw(st.integers(1, min(n_agents, size * size - n_agents)))
    free = size * size - n_agents - n_targets
    n_mines = draw(st.integers(0, max(0, min(free, size * size // 3))))
    msd = draw(st.integers(0, max(0, min(size - 1, (size - 1) // 2 + 1))))
    return dict(size=size, n_agents=n_agents, n_targets=n_targets, n_mines=n_mines, min_start_distance=msd)


def _core_or_reject(knobs: dict[str, Any], n_worlds: int, seed: int) -> MinefieldCore:
    config = MinefieldConfig.from_kwargs(**knobs)
    try:
        return MinefieldCore(config, n_worlds, seed)
    except ValueError as exc:  # too crowded for min_start_distance (docs/environment.md, Field and placement)
        if "min_start_distance" in str(exc):
            reject()
        raise


@st.composite
def env_knobs(draw: st.DrawFn) -> dict[str, Any]:
    size = draw(st.integers(3, 8))
    n_agents = draw(st.integers(1, 4))
    n_targets = draw(st.integers(1, n_agents))
    n_mines = draw(st.integers(0, min(size, size * size - n_agents - n_targets)))
    return dict(
        size=size,
        n_agents=n_agents,
        n_targets=n_targets,
        n_mines=n_mines,
        min_start_distance=draw(st.integers(0, min(2, size - 1))),
        max_steps=draw(st.integers(3, 30)),
        sense_range=draw(st.integers(1, 5)),
        actions=draw(st.sampled_from(["compass8", "turn5"])),
        id_encoding=draw(st.sampled_from(["onehot", "scalar"])),
        pheromone=draw(st.booleans()),
        deposit=draw(st.sampled_from(["arrival", "trail"])),
        attractor_rule=draw(st.sampled_from(["argmax", "proportional"])),
        evaporation=draw(st.sampled_from([0.05, 0.3, 1.0])),
        diffusion=draw(st.sampled_from([0.0, 0.05, 0.25])),
    )


def _env_or_reject(knobs: dict[str, Any], n_worlds: int, seed: int):
    try:
        return make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)
    except ValueError as exc:
        if "min_start_distance" in str(exc):
            reject()
        raise


# ---------------------------------------------------------------------------- placement
def _check_layouts(core: MinefieldCore, knobs: dict[str, Any], worlds: range | np.ndarray) -> None:
    S, N, T, M = knobs["size"], knobs["n_agents"], knobs["n_targets"], knobs["n_mines"]
    for w in worlds:
        mines = list(zip(core.mine_x[w].tolist(), core.mine_y[w].tolist()))
        starts = list(zip(core.x[w].tolist(), core.y[w].tolist()))
        targets = list(zip(core.target_x[w].tolist(), core.target_y[w].tolist()))
        assert (len(mines), len(starts), len(targets)) == (M, N, T)
        every = mines + starts + targets
        assert all(0 <= x < S and 0 <= y < S for x, y in every), every
        assert len(set(every)) == len(every), every  # distinct: no target on a mine or a start
        assert not set(targets) & set(mines) and not set(targets) & set(starts)
        for i, (sx, sy) in enumerate(starts):
            tx, ty = targets[i % T]
            assert max(abs(sx - tx), abs(sy - ty)) >= knobs["min_start_distance"], (i, starts, targets)
        assert core.active[w].all() and core.t[w] == 0


@SETTINGS
@given(knobs=world_knobs(), n_worlds=st.integers(1, 4), seed=st.integers(0, 2**32), data=st.data())
def test_placement_invariants(knobs: dict[str, Any], n_worlds: int, seed: int, data: st.DataObject) -> None:
    core = _core_or_reject(knobs, n_worlds, seed)
    core.reset()
    _check_layouts(core, knobs, range(n_worlds))
    for _ in range(4):
        worlds = np.array(sorted(data.draw(st.sets(st.integers(0, n_worlds - 1), min_size=1))), dtype=np.int64)
        before = core.trial.copy()
        core.next_trial(worlds)
        assert (core.trial[worlds] == before[worlds] + 1).all()
        _check_layouts(core, knobs, worlds)


def test_placement_is_not_constant_over_trials() -> None:
    # guards the property above against a placement that ignores trial / seed
    core = MinefieldCore(MinefieldConfig.from_kwargs(size=16, n_mines=15), 1, seed=0)
    core.reset()
    first = (core.x.copy(), core.mine_x.copy(), core.target_x.copy())
    core.next_trial(np.array([0]))
    second = (core.x.copy(), core.mine_x.copy(), core.target_x.copy())
    assert any(not np.array_equal(a, b) for a, b in zip(first, second))
    other = MinefieldCore(MinefieldConfig.from_kwargs(size=16, n_mines=15), 1, seed=1)
    other.reset()
    assert any(not np.array_equal(a, b) for a, b in zip(first, (other.x, other.mine_x, other.target_x)))


# ---------------------------------------------------------------------------- VecEnv runs
def _check_sonar(obs: np.ndarray, sense_range: int) -> None:
    allowed = np.array([0.0] + [1.0 / r for r in range(1, sense_range + 1)], dtype=np.float32)
    sonar = obs[:, :16]
    ok = np.isclose(sonar[..., None], allowed[None, None, :], rtol=0, atol=1e-6).any(axis=-1)
    assert ok.all(), sonar[~ok]


def _check_in_space(env, obs: np.ndarray) -> None:
    D = env.observation_space.shape[0]
    assert obs.shape == (env.num_envs, D) and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    low, high = env.observation_space.low, env.observation_space.high
    assert ((obs >= low) & (obs <= high)).all(), obs[~((obs >= low) & (obs <= high)).all(axis=1)]
    assert env.observation_space.contains(obs[0])


@SETTINGS
@given(knobs=env_knobs(), n_worlds=st.integers(1, 3), seed=st.integers(0, 2**32),
       action_seed=st.integers(0, 2**32))
def test_vec_env_run_invariants(knobs: dict[str, Any], n_worlds: int, seed: int, action_seed: int) -> None:
    env = _env_or_reject(knobs, n_worlds, seed)
    K, N, R = n_worlds, knobs["n_agents"], knobs["sense_range"]
    rng = np.random.default_rng(action_seed)
    obs = env.reset()
    _check_in_space(env, obs)
    _check_sonar(obs, R)
    # per world: the outcomes its slots reported during the current trial, and the return they collected
    seen: list[dict[int, str]] = [dict() for _ in range(K)]
    returns = np.zeros(K)
    n_records = 0
    for _ in range(250):
        padding_before = env.padding_mask.copy()
        actions = rng.integers(0, env.action_space.n, env.num_envs)
        obs, rewards, dones, infos = env.step(actions)
        _check_in_space(env, obs)
        _check_sonar(obs, R)
        assert rewards.shape == (env.num_envs,) and dones.shape == (env.num_envs,)
        ended = {w for w in range(K) if "trial" in infos[w * N]}
        for i, info in enumerate(infos):
            w, k = divmod(i, N)
            if info.get("padding"):
                assert padding_before[i], i
                assert rewards[i] == 0.0, (i, rewards[i])
                assert dones[i] == (w in ended), i  # padding ends (done) with its world's trial
                assert "outcome" not in info
                if "terminal_observation" in info:  # optional for padding; zeros when given
                    assert not np.any(info["terminal_observation"]), i
                if w not in ended:  # the slot observes the next trial's first state once its world restarts
                    assert not np.any(obs[i]), (i, obs[i])
            else:
                assert not padding_before[i], i
            if "outcome" in info:
                assert dones[i] and info["outcome"] in OUTCOME_NAMES
                assert k not in seen[w], "an agent finished twice in one trial"
                seen[w][k] = info["outcome"]
                term = np.asarray(info["terminal_observation"])
                assert env.observation_space.contains(term)
                _check_sonar(term[None], R)
            elif not info.get("padding"):
                assert not dones[i], i
        returns += rewards.reshape(K, N).sum(axis=1)
        for i, info in enumerate(infos):
            if "trial" not in info:
                continue
            rec = info["trial"]
            w = rec.world
            assert i == w * N
            assert rec.index == n_records
            n_records += 1
            assert 1 <= rec.steps <= knobs["max_steps"]
            outcomes = tuple(rec.outcomes)
            assert len(outcomes) == N and set(outcomes) <= OUTCOME_NAMES
            counts = [getattr(rec, name) for name in ("arrived", "hit_mine", "collision", "timeout")]
            assert sum(counts) == N
            assert counts == [outcomes.count(name) for name in ("arrived", "hit_mine", "collision", "timeout")]
            # the record agrees with what the slots reported during the trial
            assert seen[w] == dict(enumerate(outcomes))
            if rec.steps < knobs["max_steps"]:
                assert rec.timeout == 0
            assert rec.team_return == pytest.approx(returns[w], abs=1e-4)
            seen[w] = {}
            returns[w] = 0.0
        # slots never carry "trial" except a world's first slot
        assert all("trial" not in infos[i] for i in range(env.num_envs) if i % N)
    assert n_records == env.trials_done
    assert n_records >= 250 // knobs["max_steps"] * K  # every world finishes a trial at least every max_steps


# ---------------------------------------------------------------------------- determinism
def _rollout(knobs: dict[str, Any], n_worlds: int, seed: int, actions: np.ndarray):
    env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)
    traj = [env.reset().copy()]
    fields = [env.sim.field.eps.copy()]
    for a in actions:
        obs, rew, done, infos = env.step(a)
        traj += [obs.copy(), rew.copy(), done.copy()]
        traj.append([sorted((k, str(v)) for k, v in info.items() if k not in ("episode", "terminal_observation"))
                     for info in infos])
        fields.append(env.sim.field.eps.copy())
    return env, traj, fields


def _same(a: list, b: list) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.parametrize("deposit", ["arrival", "trail"])
@pytest.mark.parametrize("rule", ["argmax", "proportional"])
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32), action_seed=st.integers(0, 2**32), n_worlds=st.integers(1, 3))
def test_same_seed_same_trajectory_and_field(deposit: str, rule: str, seed: int, action_seed: int,
                                             n_worlds: int) -> None:
    knobs = dict(size=6, n_agents=3, n_mines=3, min_start_distance=2, max_steps=15, sense_range=3,
                 deposit=deposit, attractor_rule=rule, n_targets=1)
    actions = np.random.default_rng(action_seed).integers(0, 8, (120, n_worlds * 3))
    env_a, traj_a, fields_a = _rollout(knobs, n_worlds, seed, actions)
    env_b, traj_b, fields_b = _rollout(knobs, n_worlds, seed, actions)
    assert _same(traj_a, traj_b)
    assert _same(fields_a, fields_b)
    if deposit == "trail":  # the field is really exercised
        assert any(f.max() > 0 for f in fields_a)
    # the same env reset with the same seed replays it too
    traj_c = [env_a.reset(seed=seed).copy()]
    for a in actions:
        obs, rew, done, infos = env_a.step(a)
        traj_c += [obs.copy(), rew.copy(), done.copy()]
        traj_c.append([sorted((k, str(v)) for k, v in info.items() if k not in ("episode", "terminal_observation"))
                       for info in infos])
    assert _same(traj_a, traj_c)


def test_different_seeds_differ() -> None:
    # guards the determinism property against an env that ignores its seed
    knobs = dict(size=16, n_agents=4, n_mines=15, deposit="trail")
    actions = np.random.default_rng(0).integers(0, 8, (30, 4))
    _, traj_a, _ = _rollout(knobs, 1, 0, actions)
    _, traj_b, _ = _rollout(knobs, 1, 1, actions)
    assert not _same(traj_a, traj_b)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_agents=st.sampled_from([48, 64, 100]), n_targets=st.sampled_from([1, 4]))
def test_crowded_fields_place_starts_one_by_one_with_the_invariants(seed: int, n_agents: int, n_targets: int) -> None:
    config = MinefieldConfig(n_agents=n_agents, n_targets=n_targets, id_encoding="scalar")
    core = MinefieldCore(config, n_worlds=3, seed=seed)
    assert placement(config).one_by_one  # whole-layout rejection would almost never succeed here
    core.reset()
    core.next_trial(np.array([0, 2]))
    S = config.size
    for w in range(3):
        cells = np.concatenate([core.y[w] * S + core.x[w], core.target_y[w] * S + core.target_x[w],
                                core.mine_y[w] * S + core.mine_x[w]])
        assert len(set(cells.tolist())) == cells.size  # starts, targets and mines all distinct
        cheb = np.maximum(np.abs(core.x[w] - core.own_target_x[w]), np.abs(core.y[w] - core.own_target_y[w]))
        assert (cheb >= config.min_start_distance).all()
