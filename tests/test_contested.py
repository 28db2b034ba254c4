"""The ``observe_contested`` columns: per compass move, whether an agent the sonar shows can reach its destination."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_step_rules import make_sim

from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.envs.core import DX, DY
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

MOVES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")


def _columns(starts: list[tuple[int, int]], **knobs) -> list[list[float]]:
    """The 8 contested columns of every agent, for agents at ``starts`` on an empty 9x9 field."""
    sim = make_sim(n_agents=len(starts), n_mines=0, observe_contested=True, id_encoding="scalar", **knobs)
    sim.core.set_layout(0, mines=[], starts=starts, targets=[(8, 8)])
    obs = sim.observe()[0]
    assert obs.shape[-1] == 31 + 8
    return obs[:, 31:39].tolist()


def _named(row: list[float]) -> set[str]:
    return {MOVES[m] for m, v in enumerate(row) if v == 1.0}


def test_an_agent_two_cells_north_contests_the_three_northern_moves() -> None:
    cols = _columns([(4, 4), (4, 6)])  # the second agent is 2 cells N of the first
    assert _named(cols[0]) == {"NW", "N", "NE"}  # (3, 5), (4, 5), (5, 5) are one step from (4, 6)
    assert _named(cols[1]) == {"SW", "S", "SE"}


def test_an_adjacent_agent_contests_its_own_cell_and_the_cells_beside_it() -> None:
    cols = _columns([(4, 4), (5, 5)])  # NE, adjacent
    # the destinations within one step of (5, 5): N (4, 5), NE (5, 5) itself, E (5, 4); NW (3, 5) and SE (5, 3)
    # are 2 away in x or y
    assert _named(cols[0]) == {"N", "NE", "E"}
    cols = _columns([(4, 4), (4, 5)])  # N, adjacent: it reaches NW, N, NE and W (3, 4), E (5, 4)
    assert _named(cols[0]) == {"W", "NW", "N", "NE", "E"}


def test_two_neighbours_contest_the_union_of_their_moves() -> None:
    cols = _columns([(4, 4), (4, 6), (6, 4)])  # 2 N and 2 E
    assert _named(cols[0]) == {"NW", "N", "NE", "E", "SE"}


def test_agents_the_sonar_does_not_show_or_that_are_too_far_contest_nothing() -> None:
    assert _columns([(4, 4), (5, 6)])[0] == [0.0] * 8  # a knight's move: on no ray, though it could reach N
    assert _columns([(4, 4), (4, 7)])[0] == [0.0] * 8  # 3 cells N: seen, but 2 steps from every destination
    assert _columns([(4, 4), (7, 7)])[0] == [0.0] * 8  # 3 cells NE


def _brute_force(x: np.ndarray, y: np.ndarray, on: np.ndarray, k: int, sense_range: int) -> list[float]:
    """Agent k's columns from the positions alone: the nearest agent on each ray, if 1 or 2 cells away."""
    row = [0.0] * 8
    for ray in range(8):
        for r in range(1, sense_range + 1):
            cx, cy = x[k] + r * DX[ray], y[k] + r * DY[ray]
            seen = [j for j in range(len(x)) if j != k and on[j] and (x[j], y[j]) == (cx, cy)]
            if seen:
                if r <= 2:
                    for m in range(8):
                        if max(abs(cx - (x[k] + DX[m])), abs(cy - (y[k] + DY[m]))) <= 1:
                            row[m] = 1.0
                break
    return row


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_agents=st.integers(2, 8), steps=st.integers(0, 6))
def test_the_columns_are_those_of_the_positions_the_sonar_sees(seed: int, n_agents: int, steps: int) -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=seed, size=8, n_agents=n_agents, n_mines=3,
                                 observe_contested=True, id_encoding="scalar", pheromone=False)
    obs = env.reset()
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, _, _, infos = env.step(rng.integers(0, 8, n_agents))
        if any("trial" in info for info in infos):
            return  # a new trial was laid out: the positions below are its, the observation the old one's
    core = env.sim.core
    x, y, on = core.x[0], core.y[0], core.active[0]
    for k in np.flatnonzero(on).tolist():
        assert obs[k, -8:].tolist() == _brute_force(x, y, on, k, env.config.sense_range)


def test_the_knob_adds_columns_and_changes_no_other() -> None:
    plain = make_minefield_vec_env(n_worlds=3, seed=5, patch_radius=1, presence=True)
    more = make_minefield_vec_env(n_worlds=3, seed=5, patch_radius=1, presence=True, observe_contested=True)
    a, b = plain.reset(), more.reset()
    start = plain.config.obs_dim
    assert b.shape[-1] == start + 8 and more.observation_space.shape == (start + 8,)
    layout = ObservationLayout.of(plain.config)
    for _ in range(20):
        assert np.array_equal(a, b[:, :start])
        actions = scripted_actions(a, layout)
        assert np.array_equal(actions, scripted_actions(b, ObservationLayout.of(more.config)))
        a, b = plain.step(actions)[0], more.step(actions)[0]
