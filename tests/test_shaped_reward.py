"""``reward="shaped"`` (docs/environment.md, "The shaped reward"): each term by hand, then the two properties
the form exists for, on random trajectories: the potential terms telescope to what the potential predicts,
and no trajectory that ends on a mine, in a collision or in a time-out earns more than one that arrives on
the same layout. Then ``observe_time`` and how the views report a shaped time-out (terminal, not truncated).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_step_rules import N_, E, S, W, _attractor_sim, cells, make_sim, step

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import ARRIVED, COLLISION, DX, DY, HIT_MINE, TIMEOUT
from sb3_pcdqn.envs.reward import SHAPED_MARGIN
from sb3_pcdqn.envs.sim import MinefieldSim


def _phi(lam: float, size: int, d: float) -> float:
    """Phi_range by hand: -lambda_ * d / (size sqrt 2)."""
    return -lam * d / (size * math.sqrt(2.0))


# ============================================================================ each term by hand
def test_range_term_pays_the_change_in_potential() -> None:
    sim = make_sim(reward="shaped", lambda_=0.5, potential_gamma=0.9)
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 4)])
    _, reward, _ = step(sim, E)  # d 4 -> 3
    assert reward[0, 0] == pytest.approx(0.9 * _phi(0.5, 9, 3) - _phi(0.5, 9, 4))
    _, reward, _ = step(sim, W)  # d 3 -> 4: going back costs what coming cost, and (1 - gamma) Phi more
    assert reward[0, 0] == pytest.approx(0.9 * _phi(0.5, 9, 4) - _phi(0.5, 9, 3))
    _, reward, _ = step(sim, N_)  # (4, 5): d sqrt(17)
    assert reward[0, 0] == pytest.approx(0.9 * _phi(0.5, 9, math.sqrt(17)) - _phi(0.5, 9, 4))


def test_terminal_potential_is_zero_on_arrival_mine_and_collision() -> None:
    sim = make_sim(reward="shaped", lambda_=0.5, potential_gamma=0.9)
    sim.core.set_layout(0, mines=[], starts=[(7, 4)], targets=[(8, 4)])
    _, reward, res = step(sim, E)
    assert res.outcome.tolist() == [[ARRIVED]]
    assert reward[0, 0] == pytest.approx(1.0 - _phi(0.5, 9, 1))

    sim = make_sim(reward="shaped", lambda_=0.5, potential_gamma=0.9)
    sim.core.set_layout(0, mines=[(3, 4)], starts=[(4, 4)], targets=[(8, 4)])
    _, reward, res = step(sim, W)  # onto the mine from d = 4: Phi(s') = 0, so F = -Phi(s) = +lambda d / diag
    assert res.outcome.tolist() == [[HIT_MINE]]
    assert reward[0, 0] == pytest.approx(-1.0 - _phi(0.5, 9, 4))

    sim = make_sim(reward="shaped", n_agents=2, n_mines=0, lambda_=0.5, potential_gamma=0.9)
    sim.core.set_layout(0, mines=[], starts=[(3, 4), (5, 4)], targets=[(8, 8)])
    _, reward, res = step(sim, E, W)  # both onto (4, 4)
    assert res.outcome.tolist() == [[COLLISION, COLLISION]]
    assert reward[0, 0] == pytest.approx(-1.0 - _phi(0.5, 9, math.hypot(5, 4)))
    assert reward[0, 1] == pytest.approx(-1.0 - _phi(0.5, 9, math.hypot(3, 4)))


def test_time_out_is_a_terminal_failure() -> None:
    """A time-out pays -timeout_penalty, and its potential is 0 like every terminal step's."""
    for penalty in (1.0, 0.25, 0.0):
        sim = make_sim(reward="shaped", lambda_=0.5, potential_gamma=0.9, max_steps=1, timeout_penalty=penalty)
        sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 4)])
        _, reward, res = step(sim, E)
        assert res.outcome.tolist() == [[TIMEOUT]]
        assert reward[0, 0] == pytest.approx(-penalty - _phi(0.5, 9, 4))


def test_the_step_costs_are_paid_on_a_time_out_step_too() -> None:
    sim = make_sim(reward="shaped", stop_penalty=0.3, max_steps=1, timeout_penalty=0.5)
    sim.core.set_layout(0, mines=[], starts=[(0, 4)], targets=[(8, 4)])
    _, reward, res = step(sim, W)  # blocked by the edge, and the time is up
    assert res.outcome.tolist() == [[TIMEOUT]]
    assert reward[0, 0] == pytest.approx(-0.5 - 0.3 / 1)


def test_the_paper_form_ignores_the_timeout_penalty() -> None:
    sim = make_sim(lambda_=0.5, max_steps=1, timeout_penalty=0.7)
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 4)])
    _, reward, res = step(sim, E)
    assert res.outcome.tolist() == [[TIMEOUT]]
    assert reward[0, 0] == pytest.approx(-0.5 * 3 / (9 * math.sqrt(2.0)))  # eq. 13 alone: d = 3 after the move


def test_step_costs_are_divided_by_max_steps() -> None:
    sim = make_sim(reward="shaped", stop_penalty=0.3, turn_penalty=0.2, max_steps=10)
    sim.core.set_layout(0, mines=[], starts=[(0, 4)], targets=[(8, 4)])
    _, reward, _ = step(sim, W)  # blocked by the edge: r_stop / max_steps
    assert reward[0, 0] == pytest.approx(-0.3 / 10)
    _, reward, _ = step(sim, E)  # a reversal: the full turn_penalty / max_steps
    assert reward[0, 0] == pytest.approx(-0.2 / 10)
    sim = make_sim(reward="shaped", sigma=0.4, max_steps=8)
    sim.core.set_layout(0, mines=[(4, 6)], starts=[(4, 4)], targets=[(8, 0)])
    _, reward, _ = step(sim, N_)  # (4, 5): the mine is adjacent, sonar 1
    assert reward[0, 0] == pytest.approx(-0.4 / 8)


def test_range_term_is_the_agent_s_own() -> None:
    """Unlike eq. 13's team sum, an agent's range term does not move when a team-mate moves."""
    rewards = []
    for other in (E, W):
        sim = make_sim(reward="shaped", n_agents=2, n_mines=0, lambda_=0.5, potential_gamma=0.9)
        sim.core.set_layout(0, mines=[], starts=[(2, 2), (6, 6)], targets=[(8, 2)])
        _, reward, _ = step(sim, E, other)
        rewards.append(reward[0, 0])
    assert rewards[0] == rewards[1] == pytest.approx(0.9 * _phi(0.5, 9, 5) - _phi(0.5, 9, 6))


def test_attractor_term_is_the_potential_form_whatever_attractor_reward_says() -> None:
    expected = [0.9 * 0.25 - 0.0, 0.9 * 0.5 - 0.25, 0.9 * 0.5 - 0.5]  # as test_step_rules' potential case
    for attractor_reward in ("paper", "potential"):
        sim = _attractor_sim(reward="shaped", attractor_reward=attractor_reward, potential_gamma=0.9)
        for r in expected:
            _, reward, _ = step(sim, E)
            assert reward[0, 0] == pytest.approx(r)
        assert cells(sim) == [(4, 4)]


def test_paper_form_is_unchanged_by_the_knob() -> None:
    a = make_sim(lambda_=0.5, stop_penalty=0.3)
    b = make_sim(lambda_=0.5, stop_penalty=0.3, reward="paper")
    for sim in (a, b):
        sim.core.set_layout(0, mines=[], starts=[(0, 4)], targets=[(8, 4)])
    for action in (W, E, S, E):
        assert step(a, action)[1].tobytes() == step(b, action)[1].tobytes()


@pytest.mark.parametrize(("knobs", "pattern"), [
    # 0.9 + 0.5 + 0.2 = 1.6 against 2 x 0.99^29 = 1.49
    (dict(turn_penalty=0.9, stop_penalty=0.5, sigma=0.2), r"turn_penalty \+ stop_penalty \+ sigma \(1.6, "),
    (dict(max_steps=400), r"potential_gamma \*\* \(max_steps - 1\) \* \(1 \+ timeout_penalty\)"),
    # 0.14 against 0.99^199 = 0.135 once a time-out costs nothing (2 x 0.135 passes)
    (dict(max_steps=200, timeout_penalty=0.0), r"\(1 \+ timeout_penalty\) \(0.1353"),
    (dict(max_steps=90, potential_gamma=0.95, lambda_=1.0, beta=1.0, pheromone=False, turn_penalty=0.0,
          stop_penalty=0.0, sigma=0.0), r"below 1 \+ timeout_penalty \(2\)"),
    # costs 0 against 2 x 0.9^249 = 8e-12: true, but float32 returns cannot resolve it: the margin refuses it
    (dict(max_steps=250, potential_gamma=0.9, lambda_=0.05, pheromone=False, turn_penalty=0.0, stop_penalty=0.0,
          sigma=0.0), r"\(0, the most .*\) at least 0.001 below potential_gamma \*\* \(max_steps - 1\) .*\(8.\d+e-12,"),
    # 0.1403 + 0.01 * 29 * (4.5279 + 0.16) = 1.4998 against 1 + 0.5: below it, but by less than the margin
    (dict(timeout_penalty=0.5, lambda_=4.5279), r"\(1.5\) at least 0.001 below 1 \+ timeout_penalty \(1.5\)"),
    (dict(reward="dense"), r"reward must be one of 'paper', 'shaped'"),
    (dict(timeout_penalty=1.5), r"timeout_penalty must be a number in \[0, 1\]"),
    (dict(observe_time="yes"), r"observe_time must be true or false"),
])
def test_shaped_bounds_are_checked(knobs, pattern) -> None:
    base = dict(reward="shaped")
    base.update(knobs)
    with pytest.raises(ValueError, match=pattern):
        MinefieldConfig.from_kwargs(**base)


def test_lambda_scales_a_potential_under_the_shaped_form_only() -> None:
    MinefieldConfig.from_kwargs(reward="shaped", lambda_=3.0)
    with pytest.raises(ValueError, match=r"lambda_ must be a number in \[0, 1\]"):
        MinefieldConfig.from_kwargs(lambda_=3.0)
    with pytest.raises(ValueError, match=r"below 1 \+ timeout_penalty"):  # 0.14 + 0.01 * 29 * 7 = 2.17 > 2
        MinefieldConfig.from_kwargs(reward="shaped", lambda_=7.0, pheromone=False)


def test_package_defaults_pass_the_shaped_bounds() -> None:
    MinefieldConfig.from_kwargs(reward="shaped")
    MinefieldConfig.from_kwargs(reward="shaped", max_steps=200)  # 2 x 0.99^199 = 0.27 > 0.14
    for size, steps in ((32, 60), (64, 120)):  # grids/scale.yaml's larger fields
        MinefieldConfig.from_kwargs(reward="shaped", size=size, max_steps=steps, n_mines=15)


# ============================================================================ properties on random trajectories
def _toward(sim: MinefieldSim, rng: np.random.Generator, greedy: np.ndarray) -> np.ndarray:
    """Actions: rows of ``greedy`` worlds step toward their own target (the compass move nearest to it),
    the others at random; every fifth greedy move is random too, so that greedy rows also fail."""
    core = sim.core
    dx, dy = np.sign(core.own_target_x - core.x), np.sign(core.own_target_y - core.y)
    best = np.argmax((DX[:, None, None] == dx[None]) & (DY[:, None, None] == dy[None]), axis=0)
    random = rng.integers(0, 8, size=best.shape)
    take_random = ~greedy[:, None] | (rng.random(best.shape) < 0.2)
    return np.where(take_random, random, best)


def _rollout(config: MinefieldConfig, seed: int, worlds: int, action_seed: int):
    """One trial of ``worlds`` copies of one layout (seed groups of one seed), each its own actions.

    Returns each agent's rewards on the steps it started on the field (worlds, N) lists, the agents'
    outcomes, their starts and the final simulation.
    """
    sim = MinefieldSim(config, worlds, seed=[seed] * worlds)
    sim.reset()
    starts = (sim.core.x.copy(), sim.core.y.copy())
    rng = np.random.default_rng(action_seed)
    greedy = np.arange(worlds) % 2 == 0
    paid: list[list[list[float]]] = [[[] for _ in range(config.n_agents)] for _ in range(worlds)]
    while sim.core.active.any():
        _, reward, res = sim.step(_toward(sim, rng, greedy))
        for w, k in zip(*np.nonzero(res.was_active)):
            paid[w][k].append(float(reward[w, k]))
    return paid, sim.core.outcome.copy(), starts, sim


def _returns(paid: list[float], gamma: float) -> tuple[float, float]:
    """(discounted at gamma, undiscounted) sums of one agent's rewards."""
    return sum(gamma**t * r for t, r in enumerate(paid)), sum(paid)


_TASK = dict(size=st.integers(4, 8), n_agents=st.integers(1, 4), n_mines=st.integers(0, 6),
             max_steps=st.integers(1, 40), min_start_distance=st.integers(0, 3))


def _config(task: dict, **knobs) -> MinefieldConfig:
    task = {**task, "min_start_distance": min(task["min_start_distance"], task["size"] - 1)}
    try:
        return MinefieldConfig(**task, reward="shaped", **knobs)  # validated on construction
    except ValueError:
        assume(False)
        raise


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(task=st.fixed_dictionaries(_TASK), lam=st.floats(0.0, 1.0), beta=st.floats(0.0, 1.0),
       gamma=st.floats(0.5, 1.0), pheromone=st.booleans(), penalty=st.floats(0.0, 1.0), seed=st.integers(0, 2**31),
       actions=st.integers(0, 99))
def test_potential_terms_telescope(task, lam, beta, gamma, pheromone, penalty, seed, actions) -> None:
    """With no step costs, an agent's discounted return is its terminal reward (discounted) minus Phi(s_0),
    Phi_range at its start (no attractor is held at the start): Phi(s_T) is 0 on every terminal step, a
    time-out's included, so the shaping of every trajectory from one start adds up to the same value."""
    config = _config(task, lambda_=lam, beta=beta, potential_gamma=gamma, pheromone=pheromone,
                     turn_penalty=0.0, stop_penalty=0.0, sigma=0.0, timeout_penalty=penalty)
    paid, outcome, (x0, y0), sim = _rollout(config, seed, 4, actions)
    core, size = sim.core, config.size
    assert sim.core.active.sum() == 0
    for w in range(4):
        for k in range(config.n_agents):
            steps = len(paid[w][k])
            discounted, _ = _returns(paid[w][k], gamma)
            terminal = {ARRIVED: 1.0, HIT_MINE: -1.0, COLLISION: -1.0, TIMEOUT: -penalty}[int(outcome[w, k])]
            tx, ty = core.own_target_x[w, k], core.own_target_y[w, k]
            phi_0 = _phi(lam, size, math.hypot(x0[w, k] - tx, y0[w, k] - ty))
            predicted = gamma ** (steps - 1) * terminal - phi_0
            assert discounted == pytest.approx(predicted, abs=1e-4), (w, k, int(outcome[w, k]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(task=st.fixed_dictionaries(_TASK), shares=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
       lam=st.floats(0.0, 1.0), beta=st.floats(0.0, 1.0), gamma=st.floats(0.8, 1.0), pheromone=st.booleans(),
       penalty=st.floats(0.0, 1.0), seed=st.integers(0, 2**31), actions=st.integers(0, 99))
def test_no_failure_earns_more_than_an_arrival_on_the_same_layout(task, shares, lam, beta, gamma, pheromone, penalty,
                                                                    seed, actions) -> None:
    """Every weight at any value the bounds allow (the step costs drawn as shares of their largest allowed
    sum): on one layout, each agent's worst arrival beats its best mine, collision or time-out, discounted
    (at potential_gamma) and undiscounted."""
    steps, beta_on, gap = task["max_steps"], beta if pheromone else 0.0, 1.0 + penalty
    allowed = min(gamma ** (steps - 1) * gap, gap - (1.0 - gamma) * (steps - 1) * (lam + beta_on)) - SHAPED_MARGIN
    assume(allowed > 0.0)
    total = shares[3] * allowed * (1.0 - 1e-9)
    split = np.array(shares[:3]) + 1e-12
    turn, stop, sigma = (total * split / split.sum()).tolist()
    config = _config(task, turn_penalty=turn, stop_penalty=stop, sigma=min(sigma, 1.0), lambda_=lam, beta=beta,
                     potential_gamma=gamma, pheromone=pheromone, timeout_penalty=penalty)
    paid, outcome, _, _ = _rollout(config, seed, 24, actions)
    compared = 0
    for k in range(config.n_agents):
        by_outcome: dict[int, list[tuple[float, float]]] = {}
        for w in range(24):
            by_outcome.setdefault(int(outcome[w, k]), []).append(_returns(paid[w][k], gamma))
        arrivals = by_outcome.get(ARRIVED, [])
        failures = by_outcome.get(HIT_MINE, []) + by_outcome.get(COLLISION, []) + by_outcome.get(TIMEOUT, [])
        if not arrivals:
            continue
        for i in (0, 1):
            worst = min(r[i] for r in arrivals)
            if failures:
                assert worst > max(r[i] for r in failures), ("discounted", "undiscounted")[i]
                compared += 1
    if not compared:  # no agent both arrived and failed on this layout: nothing was compared
        return


# ============================================================================ the discount follows the learner's
def test_a_grid_run_sets_potential_gamma_to_its_learner_s_gamma(tmp_path) -> None:
    from sb3_pcdqn.experiments.schema.grid_file import load_grid

    path = tmp_path / "g.yaml"
    path.write_text(
        "name: g\nenv: {size: 8, n_agents: 2, n_mines: 3, max_steps: 20, reward: shaped}\n"
        "train: {trials: 10, interval: 5}\n"
        "variants:\n  own: {algo: {gamma: 0.97}}\n  default: {}\n"
        "  fixed: {env: {potential_gamma: 0.98}, algo: {gamma: 0.97}}\n"
        "  paper: {env: {reward: paper}, algo: {gamma: 0.97}}\n"
    )
    runs = {run.cell["variant"]: run for run in load_grid(path).runs()}
    assert runs["own"].env.potential_gamma == 0.97
    assert runs["default"].env.potential_gamma == 0.99  # PCDQN's gamma
    assert runs["fixed"].env.potential_gamma == 0.98  # set by the grid: kept
    assert runs["paper"].env.potential_gamma == 0.99  # the paper form: the knob's own default


def test_a_searched_gamma_carries_the_shaping_discount() -> None:
    from sb3_pcdqn.experiments.schema.config import RunSpec, resolve_run
    from sb3_pcdqn.experiments.tuning.tune_config import apply_values

    task = {"size": 8, "n_agents": 2, "n_mines": 3}
    run = resolve_run(RunSpec("pcdqn", {**task, "reward": "shaped"}, {"gamma": 0.99}, {"trials": 10, "interval": 5}))
    assert run.env.potential_gamma == 0.99
    assert apply_values(run, {"algo.gamma": 0.97}).env.potential_gamma == 0.97
    assert apply_values(run, {"algo.gamma": 0.97, "env.potential_gamma": 0.98}).env.potential_gamma == 0.98
    paper = resolve_run(RunSpec("pcdqn", {**task, "reward": "paper"}, {"gamma": 0.99}))
    assert apply_values(paper, {"algo.gamma": 0.97}).env.potential_gamma == 0.99
    # a potential_gamma the file sets is the file's: a searched gamma does not move it
    fixed = resolve_run(RunSpec("pcdqn", {**task, "reward": "shaped", "potential_gamma": 0.98}))
    assert apply_values(fixed, {"algo.gamma": 0.97}).env.potential_gamma == 0.98


def test_a_tune_search_box_must_pass_the_shaped_bounds_at_every_corner(tmp_path) -> None:
    from sb3_pcdqn.errors import ConfigError
    from sb3_pcdqn.experiments.tuning.tune_config import load_tune

    path = tmp_path / "t.yaml"
    base = ("name: t\nenv: {n_agents: 4, size: 16, n_mines: 15, reward: shaped}\n"
            "train: {trials: 100, interval: 50}\ngrid: {seed: [0]}\ntune: {objective_trials: 50}\nsearch:\n")
    # each end passes alone; gamma 0.93 with a free time-out does not: 0.93^29 * (1 + 0) = 0.122 < 0.14
    path.write_text(base + "  algo.gamma: {low: 0.93, high: 0.999}\n  env.timeout_penalty: {low: 0.0, high: 1.0}\n")
    with pytest.raises(ConfigError, match=r"do not fit together at gamma=0.93, timeout_penalty=0"):
        load_tune(path)
    path.write_text(base + "  algo.gamma: {low: 0.95, high: 0.999}\n  env.timeout_penalty: {low: 0.5, high: 1.0}\n")
    assert {p.name for p in load_tune(path).params} == {"algo.gamma", "env.timeout_penalty"}


# ============================================================================ observe_time; a time-out in the views
def test_observe_time_adds_the_elapsed_share_of_the_trial_as_the_last_column() -> None:
    plain = make_sim(n_agents=2, n_mines=0, max_steps=4)
    timed = make_sim(n_agents=2, n_mines=0, max_steps=4, observe_time=True)
    assert timed.obs_dim == plain.obs_dim + 1 == 30 + 2 + 1
    for sim in (plain, timed):
        sim.core.set_layout(0, mines=[], starts=[(1, 1), (7, 7)], targets=[(4, 4)])
    first = timed.observe()
    assert first[0, :, -1].tolist() == [0.0, 0.0]
    assert np.array_equal(first[..., :-1], plain.observe())  # every other column, the ids included, in place
    for t in (1, 2, 3):
        obs_t, _, _ = step(timed, E, W)
        obs_p, _, _ = step(plain, E, W)
        assert obs_t[0, :, -1].tolist() == [t / 4, t / 4]
        assert np.array_equal(obs_t[..., :-1], obs_p)


def _time_out_step(reward: str):
    from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=0, max_steps=1, reward=reward,
                                 min_start_distance=3, pheromone=False)
    env.reset()
    _, rewards, dones, infos = env.step(np.zeros(2, dtype=np.int64))
    return rewards, dones, infos


def test_the_vec_env_reports_a_shaped_time_out_as_terminal_and_a_paper_one_as_truncated() -> None:
    for reward, truncated in (("shaped", False), ("paper", True)):
        _, dones, infos = _time_out_step(reward)
        timed_out = [i for i, info in enumerate(infos) if info.get("outcome") == "timeout"]
        assert timed_out and all(dones[i] for i in timed_out)
        assert {infos[i]["TimeLimit.truncated"] for i in timed_out} == {truncated}


def test_a_replay_buffer_bootstraps_a_paper_time_out_and_not_a_shaped_one() -> None:
    from gymnasium import spaces

    from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer

    for reward, terminal in (("shaped", 1.0), ("paper", 0.0)):
        rewards, dones, infos = _time_out_step(reward)
        buffer = PrioritizedReplayBuffer(16, spaces.Box(-1, 1, (32,)), spaces.Discrete(8), device="cpu", n_envs=2)
        obs = np.zeros((2, 32), dtype=np.float32)
        buffer.add(obs, obs, np.zeros(2), rewards, dones, infos)
        assert buffer.pos == 2 and buffer.dones[:2].tolist() == [terminal, terminal]


def test_the_pettingzoo_view_terminates_a_shaped_time_out_and_truncates_a_paper_one() -> None:
    from sb3_pcdqn.envs.minefield_v0 import parallel_env

    for reward, terminated in (("shaped", True), ("paper", False)):
        env = parallel_env(size=8, n_agents=2, n_mines=0, max_steps=1, reward=reward, min_start_distance=3,
                           pheromone=False)
        env.reset(seed=0)
        _, _, terms, truncs, infos = env.step({agent: 0 for agent in env.agents})
        timed_out = [a for a, info in infos.items() if info.get("outcome") == "timeout"]
        assert timed_out
        assert all(terms[a] is terminated and truncs[a] is (not terminated) for a in timed_out)
