"""Sonar (docs/environment.md, Sonar) on small hand-drawn fields, every expected 16-vector written out by hand.

Row order of ``core.sonar()``: 0-7 obstacle rays N, NE, E, SE, S, SW, W, NW (north is +y), 8-15 agent
rays in the same order. Signal 1/r, r = cells to the first obstacle (1 = adjacent), 0 beyond
sense_range. The first cell outside the field is the edge obstacle.
"""

from __future__ import annotations

import numpy as np
import pytest

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import MinefieldCore

Z8 = [0.0] * 8  # no agent seen on any ray


def make_core(size: int, n_agents: int = 1, n_mines: int = 4, n_targets: int = 1, sense_range: int = 3,
              n_worlds: int = 1) -> MinefieldCore:
    config = MinefieldConfig(size=size, n_agents=n_agents, n_mines=n_mines, n_targets=n_targets,
                             sense_range=sense_range, min_start_distance=0)
    core = MinefieldCore(config, n_worlds=n_worlds, seed=0)
    core.reset()
    return core


def assert_sonar(core: MinefieldCore, agent: int, expected: list[float], world: int = 0) -> None:
    got = core.sonar()
    assert got.shape == (16, core.n_worlds, core.N)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got[:, world, agent], np.array(expected, dtype=np.float64), rtol=1e-6, atol=0)


# ---------------------------------------------------------------------------- the field's edge
@pytest.mark.parametrize(
    ("start", "expected"),
    [
        # (0,0), south-west corner of 5x5, range 5: N/NE/E reach the edge after 5 cells, the rest at once
        ((0, 0), [1 / 5, 1 / 5, 1 / 5, 1, 1, 1, 1, 1] + Z8),
        # (4,4), north-east corner: N, NE, E, SE and NW leave the field at once; S, SW, W after 5 cells
        ((4, 4), [1, 1, 1, 1, 1 / 5, 1 / 5, 1 / 5, 1] + Z8),
        # (4,0), south-east corner: N, W, NW run 5 cells; NE, E, SE, S, SW leave at once
        ((4, 0), [1 / 5, 1, 1, 1, 1, 1, 1 / 5, 1 / 5] + Z8),
        # (0,4), north-west corner: E, SE, S run 5 cells; N, NE, SW, W, NW leave at once
        ((0, 4), [1, 1, 1 / 5, 1 / 5, 1 / 5, 1, 1, 1] + Z8),
        # (2,2), centre of 5x5: every ray leaves the field on its 3rd cell
        ((2, 2), [1 / 3] * 8 + Z8),
    ],
)
def test_edges_and_corners_of_a_5x5_field(start: tuple[int, int], expected: list[float]) -> None:
    core = make_core(size=5, n_mines=2, sense_range=5)
    core.set_layout(0, mines=[], starts=[start], targets=[(1, 3)])  # a target is not an obstacle
    assert_sonar(core, 0, expected)


def test_edges_at_different_distances_on_each_side() -> None:
    # 6x6, range 6, agent at (1,3):
    # N (1,4),(1,5) then edge r=3; NE (2,4),(3,5) r=3; E x=2..5 r=5; SE (2,2),(3,1),(4,0) r=4;
    # S (1,2),(1,1),(1,0) r=4; SW (0,2) r=2; W (0,3) r=2; NW (0,4) r=2
    core = make_core(size=6, n_mines=2, sense_range=6)
    core.set_layout(0, mines=[], starts=[(1, 3)], targets=[(5, 5)])
    assert_sonar(core, 0, [1 / 3, 1 / 3, 1 / 5, 1 / 4, 1 / 4, 1 / 2, 1 / 2, 1 / 2] + Z8)


# ---------------------------------------------------------------------------- mines
def test_mine_two_cells_east_and_mines_on_diagonals() -> None:
    # 9x9, range 3, agent at (4,4): every edge is 5 cells away (out of range).
    # mine (6,4): E r=2; mine (3,3): SW r=1; mine (2,6): NW r=2; mine (5,6) is on no ray
    core = make_core(size=9, sense_range=3)
    core.set_layout(0, mines=[(6, 4), (3, 3), (2, 6), (5, 6)], starts=[(4, 4)], targets=[(8, 8)])
    assert_sonar(core, 0, [0, 0, 1 / 2, 0, 0, 1, 0, 1 / 2] + Z8)


def test_first_mine_on_a_ray_counts_not_the_one_behind() -> None:
    # 9x9, range 3, agent (4,4): N mines at (4,6) r=2 and (4,7) r=3 -> 1/2;
    # W mines at (3,4) r=1 and (1,4) r=3 -> 1; SE mines at (6,2) r=2 and (7,1) r=3 -> 1/2
    core = make_core(size=9, n_mines=6, sense_range=3)
    core.set_layout(0, mines=[(4, 7), (4, 6), (1, 4), (3, 4), (7, 1), (6, 2)], starts=[(4, 4)], targets=[(8, 8)])
    assert_sonar(core, 0, [1 / 2, 0, 0, 1 / 2, 0, 0, 1, 0] + Z8)


def test_mine_in_front_of_the_edge_counts_first() -> None:
    # 5x5, range 5, agent (2,2): mine (2,3) N r=1 before the edge (r=3); all other rays edge at r=3
    core = make_core(size=5, n_mines=2, sense_range=5)
    core.set_layout(0, mines=[(2, 3)], starts=[(2, 2)], targets=[(0, 4)])
    assert_sonar(core, 0, [1, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3] + Z8)


def test_target_is_not_an_obstacle() -> None:
    # 9x9, range 3, agent (4,4), target (4,5) right north, no mines: nothing within range
    core = make_core(size=9, sense_range=3)
    core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(4, 5)])
    assert_sonar(core, 0, [0.0] * 16)


# ---------------------------------------------------------------------------- range cut-off
def test_mines_at_exactly_sense_range_seen_one_further_not() -> None:
    # 10x10, range 3, agent (4,4): edges are 5 or 6 cells away (out of range).
    # at r=3: (4,7) N, (7,7) NE, (7,4) E -> 1/3; at r=4: (4,0) S, (0,0) SW, (0,4) W -> 0
    core = make_core(size=10, n_mines=6, sense_range=3)
    core.set_layout(0, mines=[(4, 7), (7, 7), (7, 4), (4, 0), (0, 0), (0, 4)], starts=[(4, 4)], targets=[(9, 0)])
    assert_sonar(core, 0, [1 / 3, 1 / 3, 1 / 3, 0, 0, 0, 0, 0] + Z8)


def test_edge_at_exactly_sense_range_seen_one_further_not() -> None:
    core = make_core(size=10, sense_range=2)
    # agent (1,8), range 2: N (1,9),(1,10)=edge r=2; NE (2,9),(3,10) r=2; SW (0,7),(-1,6) r=2;
    # W (0,8),(-1,8) r=2; NW (0,9),(-1,10) r=2; E, SE, S far
    core.set_layout(0, mines=[], starts=[(1, 8)], targets=[(9, 0)])
    assert_sonar(core, 0, [1 / 2, 1 / 2, 0, 0, 0, 1 / 2, 1 / 2, 1 / 2] + Z8)
    # agent (2,7): the nearest edges (N, NE, W, NW, SW) are 3 cells away, one beyond range 2
    core.set_layout(0, mines=[], starts=[(2, 7)], targets=[(9, 0)])
    assert_sonar(core, 0, [0.0] * 16)


# ---------------------------------------------------------------------------- agents
def _four_agents() -> MinefieldCore:
    # 9x9, range 3, no mines. agent 0 (4,4); agent 1 (4,6); agent 2 (4,7); agent 3 (6,2); target (0,8)
    core = make_core(size=9, n_agents=4, sense_range=3)
    core.set_layout(0, mines=[], starts=[(4, 4), (4, 6), (4, 7), (6, 2)], targets=[(0, 8)])
    return core


def test_agent_rays_of_agent_0() -> None:
    # (4,4): edges out of range; agent 1 N r=2; agent 2 behind it (ignored); agent 3 SE r=2
    assert_sonar(_four_agents(), 0, Z8 + [1 / 2, 0, 0, 1 / 2, 0, 0, 0, 0])


def test_agents_are_not_obstacles_and_the_first_agent_blocks_the_ray() -> None:
    core = _four_agents()
    # agent 1 (4,6): obstacle N passes agent 2 at (4,7) and meets the edge at r=3; NE (5,7),(6,8) edge r=3;
    # NW (3,7),(2,8) edge r=3; E, W edge r=5, south far. Agent rays: N agent 2 r=1, S agent 0 r=2
    assert_sonar(core, 1, [1 / 3, 1 / 3, 0, 0, 0, 0, 0, 1 / 3] + [1, 0, 0, 0, 1 / 2, 0, 0, 0])
    # agent 2 (4,7): edge N, NE, NW at r=2. Agent rays: S agent 1 at r=1 (agent 0 behind it at r=3 unseen)
    assert_sonar(core, 2, [1 / 2, 1 / 2, 0, 0, 0, 0, 0, 1 / 2] + [0, 0, 0, 0, 1, 0, 0, 0])
    # agent 3 (6,2): edges at r=3 on NE (7,3),(8,4); E (7,2),(8,2); SE (7,1),(8,0); S (6,1),(6,0);
    # SW (5,1),(4,0). Agent rays: NW (5,3), then agent 0 at (4,4) r=2
    assert_sonar(core, 3, [0, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 0, 0] + [0, 0, 0, 0, 0, 0, 0, 1 / 2])


def test_agent_beyond_sense_range_is_not_seen() -> None:
    # 9x9, range 3: agent 1 at (4,7) is 3 cells north of agent 0 (4,4) -> 1/3; agent 2 at (0,4) is 4 west -> 0
    core = make_core(size=9, n_agents=3, sense_range=3)
    core.set_layout(0, mines=[], starts=[(4, 4), (4, 7), (0, 4)], targets=[(8, 0)])
    assert_sonar(core, 0, Z8 + [1 / 3, 0, 0, 0, 0, 0, 0, 0])


def test_mines_do_not_show_on_agent_rays() -> None:
    # 9x9, range 3, agent (4,4) with a mine adjacent on every ray: obstacle rays all 1, agent rays all 0
    ring = [(4, 5), (5, 5), (5, 4), (5, 3), (4, 3), (3, 3), (3, 4), (3, 5)]
    core = make_core(size=9, n_mines=8, sense_range=3)
    core.set_layout(0, mines=ring, starts=[(4, 4)], targets=[(8, 8)])
    assert_sonar(core, 0, [1.0] * 8 + Z8)


def test_agent_that_arrived_is_no_longer_seen() -> None:
    # 9x9, range 3, 2 targets. agent 0 (4,4) -> target 0 at (0,8); agent 1 (4,6) -> target 1 at (4,7).
    # mine (6,5). Before: agent 0 sees agent 1 N r=2.
    core = make_core(size=9, n_agents=2, n_targets=2, sense_range=3)
    core.set_layout(0, mines=[(6, 5)], starts=[(4, 4), (4, 6)], targets=[(0, 8), (4, 7)])
    assert_sonar(core, 0, Z8 + [1 / 2, 0, 0, 0, 0, 0, 0, 0])
    # both move N: agent 1 arrives at (4,7) and leaves; agent 0 at (4,5) would see it at N r=2 but must not.
    # agent 0 at (4,5): mine (6,5) E r=2; edges N r=4, E/W r=5, S r=6 -> out of range
    res = core.step(np.array([[0, 0]]))
    assert res.outcome.tolist() == [[0, 1]]
    assert_sonar(core, 0, [0, 0, 1 / 2, 0, 0, 0, 0, 0] + Z8)
    np.testing.assert_allclose(res.sonar[:, 0, 0], [0, 0, 1 / 2, 0, 0, 0, 0, 0] + Z8, rtol=1e-6)


def test_agent_that_hit_a_mine_is_gone_and_the_mine_stays() -> None:
    # 9x9, range 3. agent 0 (4,4), agent 1 (4,6); mine (4,7). target (8,0)
    core = make_core(size=9, n_agents=2, sense_range=3)
    core.set_layout(0, mines=[(4, 7)], starts=[(4, 4), (4, 6)], targets=[(8, 0)])
    # both move N: agent 1 hits the mine at (4,7). agent 0 at (4,5): obstacle N the mine r=2; no agents
    res = core.step(np.array([[0, 0]]))
    assert res.outcome.tolist() == [[0, 2]]
    assert_sonar(core, 0, [1 / 2, 0, 0, 0, 0, 0, 0, 0] + Z8)


def test_moved_agent_is_seen_at_its_new_cell_only() -> None:
    # 9x9, range 3. agent 0 (4,4), agent 1 (6,4) (E r=2). target (0,8)
    core = make_core(size=9, n_agents=2, sense_range=3)
    core.set_layout(0, mines=[], starts=[(4, 4), (6, 4)], targets=[(0, 8)])
    assert_sonar(core, 0, Z8 + [0, 0, 1 / 2, 0, 0, 0, 0, 0])
    # agent 0 N -> (4,5); agent 1 NW -> (5,5): now E r=1 of agent 0; its old cell (6,4) is empty
    core.step(np.array([[0, 7]]))
    assert (core.x[0].tolist(), core.y[0].tolist()) == ([4, 5], [5, 5])
    assert_sonar(core, 0, Z8 + [0, 0, 1, 0, 0, 0, 0, 0])
    # agent 1 at (5,5): agent 0 W r=1; edges: N (5,6),(5,7),(5,8) r=4 out; E (6..8) r=4 out; NE (6,6),(7,7),(8,8) r=4
    assert_sonar(core, 1, Z8 + [0, 0, 0, 0, 0, 0, 1, 0])


def test_worlds_are_sensed_separately() -> None:
    # two 5x5 worlds, range 5, 2 agents each; the agents of world 1 are where world 0 has mines
    core = make_core(size=5, n_agents=2, n_mines=2, sense_range=5, n_worlds=2)
    core.set_layout(0, mines=[(2, 3)], starts=[(2, 2), (4, 2)], targets=[(0, 0)])
    core.set_layout(1, mines=[], starts=[(2, 2), (2, 3)], targets=[(0, 0)])
    # world 0, agent 0 at (2,2): mine N r=1, edges r=3 elsewhere; agent 1 E r=2
    assert_sonar(core, 0, [1, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3, 1 / 3] + [0, 0, 1 / 2, 0, 0, 0, 0, 0], world=0)
    # world 1, agent 0 at (2,2): no mine, edges r=3; agent 1 N r=1
    assert_sonar(core, 0, [1 / 3] * 8 + [1, 0, 0, 0, 0, 0, 0, 0], world=1)
