"""One step of the world (docs/environment.md, Rules of a step; Rewards): move, hit, arrive, collide,
time out, and each reward term.

Every expectation is computed by hand from a hand-drawn field. Unless a test says otherwise every
reward weight is 0 and pheromone is off, so the shaped branch of eq. 11 is 0 and only the term under
test is left.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.sim import MinefieldSim

N_, NE, E, SE, S, SW, W, NW = range(8)  # compass8 actions


def make_sim(**knobs) -> MinefieldSim:
    base = dict(size=9, n_agents=1, n_mines=4, n_targets=1, sense_range=3, max_steps=30, min_start_distance=0,
                turn_penalty=0.0, stop_penalty=0.0, sigma=0.0, lambda_=0.0, beta=0.0, pheromone=False)
    base.update(knobs)
    sim = MinefieldSim(MinefieldConfig(**base), 1, seed=0)
    sim.reset()
    return sim


def step(sim: MinefieldSim, *actions: int):
    obs, reward, res = sim.step(np.array([list(actions)]))
    return obs, reward, res


def cells(sim: MinefieldSim) -> list[tuple[int, int]]:
    return list(zip(sim.core.x[0].tolist(), sim.core.y[0].tolist()))


# ============================================================================ move / resolve order
def test_move_off_the_field_is_not_made_and_gets_r_stop() -> None:
    sim = make_sim(stop_penalty=0.3)
    sim.core.set_layout(0, mines=[], starts=[(0, 4)], targets=[(8, 4)])
    _, reward, res = step(sim, W)
    assert cells(sim) == [(0, 4)]
    assert res.outcome.tolist() == [[0]] and sim.core.active.tolist() == [[True]]
    assert not res.world_done[0]
    assert reward[0, 0] == pytest.approx(-0.3)


def test_corner_moves_off_the_field_are_not_made() -> None:
    sim = make_sim(stop_penalty=0.3)
    sim.core.set_layout(0, mines=[], starts=[(8, 8)], targets=[(0, 0)])
    for a in (N_, NE, E, SE, NW):  # each leaves the 9x9 field from its north-east corner
        _, reward, res = step(sim, a)
        assert cells(sim) == [(8, 8)], a
        assert reward[0, 0] == pytest.approx(-0.3), a
    _, reward, _ = step(sim, SW)  # a move that stays inside is made and costs nothing
    assert cells(sim) == [(7, 7)]
    assert reward[0, 0] == pytest.approx(0.0)


def test_moving_onto_a_mine_hits_it() -> None:
    sim = make_sim()
    sim.core.set_layout(0, mines=[(2, 1)], starts=[(1, 1)], targets=[(8, 8)])
    _, reward, res = step(sim, E)
    assert cells(sim) == [(2, 1)]
    assert res.outcome.tolist() == [[2]] and sim.core.outcome.tolist() == [[2]]
    assert sim.core.active.tolist() == [[False]] and bool(res.world_done[0])
    assert reward[0, 0] == pytest.approx(-1.0)


def test_moving_onto_own_target_arrives() -> None:
    sim = make_sim()
    sim.core.set_layout(0, mines=[], starts=[(1, 1)], targets=[(2, 2)])
    _, reward, res = step(sim, NE)
    assert cells(sim) == [(2, 2)]
    assert res.outcome.tolist() == [[1]] and sim.core.active.tolist() == [[False]]
    assert bool(res.world_done[0])
    assert reward[0, 0] == pytest.approx(1.0)


def test_two_agents_onto_one_cell_both_collide() -> None:
    sim = make_sim(n_agents=3)
    # agents 0 (1,2) E and 1 (3,2) W meet on (2,2); agent 2 (6,6) moves N to (6,7)
    sim.core.set_layout(0, mines=[], starts=[(1, 2), (3, 2), (6, 6)], targets=[(8, 0)])
    _, reward, res = step(sim, E, W, N_)
    assert cells(sim) == [(2, 2), (2, 2), (6, 7)]
    assert res.outcome.tolist() == [[3, 3, 0]]
    assert sim.core.active.tolist() == [[False, False, True]] and not res.world_done[0]
    assert reward[0].tolist() == pytest.approx([-1.0, -1.0, 0.0])


def test_blocked_agent_collides_with_agent_moving_into_its_cell() -> None:
    sim = make_sim(n_agents=2)
    # agent 0 at (0,2) tries W (not made, stays); agent 1 (1,2) moves W onto (0,2)
    sim.core.set_layout(0, mines=[], starts=[(0, 2), (1, 2)], targets=[(8, 8)])
    _, reward, res = step(sim, W, W)
    assert cells(sim) == [(0, 2), (0, 2)]
    assert res.outcome.tolist() == [[3, 3]] and bool(res.world_done[0])
    assert reward[0].tolist() == pytest.approx([-1.0, -1.0])


def test_two_agents_arriving_at_a_shared_target_both_arrive() -> None:
    sim = make_sim(n_agents=2, n_targets=1)
    sim.core.set_layout(0, mines=[], starts=[(1, 2), (3, 2)], targets=[(2, 2)])
    _, reward, res = step(sim, E, W)
    assert res.outcome.tolist() == [[1, 1]]
    assert sim.core.active.tolist() == [[False, False]] and bool(res.world_done[0])
    assert reward[0].tolist() == pytest.approx([1.0, 1.0])


def test_arrival_comes_before_collision() -> None:
    sim = make_sim(n_agents=2, n_targets=2)
    # target 0 at (2,2) is agent 0's; agent 1 (target 1 at (8,8)) enters the same cell: agent 0 arrives
    # and leaves, agent 1 is then alone among the remaining agents on (2,2) and stays on the field
    sim.core.set_layout(0, mines=[], starts=[(1, 2), (3, 2)], targets=[(2, 2), (8, 8)])
    _, reward, res = step(sim, E, W)
    assert res.outcome.tolist() == [[1, 0]]
    assert sim.core.active.tolist() == [[False, True]]
    assert reward[0].tolist() == pytest.approx([1.0, 0.0])


def test_two_agents_entering_a_mine_cell_both_hit_the_mine() -> None:
    sim = make_sim(n_agents=2)
    sim.core.set_layout(0, mines=[(2, 2)], starts=[(1, 2), (3, 2)], targets=[(8, 8)])
    _, reward, res = step(sim, E, W)
    assert res.outcome.tolist() == [[2, 2]] and bool(res.world_done[0])
    assert reward[0].tolist() == pytest.approx([-1.0, -1.0])


def test_three_agents_on_one_cell_all_collide() -> None:
    sim = make_sim(n_agents=4)
    # 0 (1,2) E, 1 (3,2) W, 2 (2,3) S all reach (2,2); 3 (6,6) moves S to (6,5)
    sim.core.set_layout(0, mines=[], starts=[(1, 2), (3, 2), (2, 3), (6, 6)], targets=[(8, 0)])
    _, reward, res = step(sim, E, W, S, S)
    assert cells(sim) == [(2, 2), (2, 2), (2, 2), (6, 5)]
    assert res.outcome.tolist() == [[3, 3, 3, 0]]
    assert sim.core.active.tolist() == [[False, False, False, True]] and not res.world_done[0]
    assert reward[0].tolist() == pytest.approx([-1.0, -1.0, -1.0, 0.0])


def test_agents_swapping_cells_do_not_collide() -> None:
    sim = make_sim(n_agents=2)
    sim.core.set_layout(0, mines=[], starts=[(1, 2), (2, 2)], targets=[(8, 8)])
    _, reward, res = step(sim, E, W)
    assert cells(sim) == [(2, 2), (1, 2)]
    assert res.outcome.tolist() == [[0, 0]] and sim.core.active.tolist() == [[True, True]]
    assert reward[0].tolist() == pytest.approx([0.0, 0.0])


def test_timeout_at_max_steps_and_arrival_on_the_last_step() -> None:
    sim = make_sim(n_agents=3, max_steps=2, stop_penalty=0.3)
    # target (3,3). agent 0 (3,1) goes N, N: arrives on step 2. agent 1 (0,0) goes N, then S back:
    # on the field at the end. agent 2 (8,0) tries S twice (not made): on the field, r_stop each step
    sim.core.set_layout(0, mines=[], starts=[(3, 1), (0, 0), (8, 0)], targets=[(3, 3)])
    _, reward, res = step(sim, N_, N_, S)
    assert res.outcome.tolist() == [[0, 0, 0]] and not res.world_done[0]
    assert sim.core.t.tolist() == [1]
    _, reward, res = step(sim, N_, S, S)
    assert cells(sim) == [(3, 3), (0, 0), (8, 0)]
    assert res.outcome.tolist() == [[1, 4, 4]] and sim.core.outcome.tolist() == [[1, 4, 4]]
    assert sim.core.active.tolist() == [[False, False, False]] and bool(res.world_done[0])
    # a timed-out agent is in the shaped branch of eq. 11, not +-1
    assert reward[0].tolist() == pytest.approx([1.0, 0.0, -0.3])


def test_outcome_is_kept_and_done_agents_ignore_actions() -> None:
    sim = make_sim(n_agents=2)
    sim.core.set_layout(0, mines=[(2, 1)], starts=[(1, 1), (5, 5)], targets=[(8, 8)])
    step(sim, E, N_)  # agent 0 hits the mine
    _, reward, res = step(sim, W, N_)
    assert cells(sim) == [(2, 1), (5, 7)]  # the done agent did not move back
    assert res.outcome.tolist() == [[0, 0]]  # outcome codes are those reached this step
    assert sim.core.outcome.tolist() == [[2, 0]]  # the trial record keeps hit_mine
    assert reward[0, 0] == 0.0


def test_agent_i_heads_for_target_i_mod_n_targets() -> None:
    sim = make_sim(n_agents=3, n_targets=2)
    # target 0 (2,2), target 1 (6,6). agent 0 (2,4), agent 1 (6,4), agent 2 (5,6) -> heads for target 0
    sim.core.set_layout(0, mines=[], starts=[(2, 4), (6, 4), (5, 6)], targets=[(2, 2), (6, 6)])
    assert sim.core.agent_target.tolist() == [0, 1, 0]
    # step 1: agent 2 steps E onto target 1, not its own: it stays on the field
    obs, _, res = step(sim, S, N_, E)
    assert res.outcome.tolist() == [[0, 0, 0]]
    # its target offset points at target 0 (2,2) from (6,6): (-4/8, -4/8); agent 1 at (6,5) -> (0, 1/8)
    assert obs[0, 2, 16:18].tolist() == pytest.approx([-4 / 8, -4 / 8])
    assert obs[0, 1, 16:18].tolist() == pytest.approx([0.0, 1 / 8])
    # step 2: agent 0 S onto (2,2) and agent 1 N onto (6,6) arrive; agent 2 moves SW to (5,5)
    _, reward, res = step(sim, S, N_, SW)
    assert res.outcome.tolist() == [[1, 1, 0]]
    assert reward[0].tolist() == pytest.approx([1.0, 1.0, 0.0])


# ============================================================================ reward terms
def test_r_turn_compass8() -> None:
    sim = make_sim(turn_penalty=0.2)
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 0)])
    expected = [
        (N_, 0.0),  # first move: no turn
        (E, -0.2 * 2 / 4),  # N -> E: 2 steps
        (W, -0.2 * 4 / 4),  # E -> W: 4 steps (reversal)
        (SW, -0.2 * 1 / 4),  # W -> SW: 1 step
        (N_, -0.2 * 3 / 4),  # SW -> N: 3 steps (the short way round)
        (NW, -0.2 * 1 / 4),  # N -> NW: 1 step across the 0/7 wrap
        (NW, 0.0),  # straight on
    ]
    for a, r in expected:
        _, reward, res = step(sim, a)
        assert res.outcome[0, 0] == 0
        assert reward[0, 0] == pytest.approx(r), a
    assert cells(sim) == [(1, 7)]  # via (4,5) (5,5) (4,5) (3,4) (3,5) (2,6) (1,7)


def test_turn5_starts_facing_nearest_compass_direction_and_turns_from_heading() -> None:
    sim = make_sim(actions="turn5", turn_penalty=0.2)
    # from (4,4) the target (6,8) lies at bearing ~26.6 degrees: nearest compass direction NE
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(6, 8)])
    _, reward, _ = step(sim, 2)  # straight on: NE to (5,5); no turn
    assert cells(sim) == [(5, 5)]
    assert reward[0, 0] == pytest.approx(0.0)
    _, reward, _ = step(sim, 0)  # -90 degrees: NE -> NW, to (4,6)
    assert cells(sim) == [(4, 6)]
    assert reward[0, 0] == pytest.approx(-0.2 * 2 / 4)
    _, reward, _ = step(sim, 3)  # +45: NW -> N, to (4,7)
    assert cells(sim) == [(4, 7)]
    assert reward[0, 0] == pytest.approx(-0.2 * 1 / 4)
    _, reward, _ = step(sim, 4)  # +90: N -> E, to (5,7)
    assert cells(sim) == [(5, 7)]
    assert reward[0, 0] == pytest.approx(-0.2 * 2 / 4)
    _, reward, _ = step(sim, 1)  # -45: E -> NE, to (6,8): the target
    assert cells(sim) == [(6, 8)]
    assert reward[0, 0] == pytest.approx(1.0)


def test_turn5_first_move_has_no_turn_penalty() -> None:
    # r_turn counts the 45-degree steps between this move and the last; the first move has no last one
    sim = make_sim(actions="turn5", turn_penalty=0.2)
    # target (8,4) due east of (4,4): heading E; action 0 turns -90 to N and moves to (4,5)
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 4)])
    _, reward, _ = step(sim, 0)
    assert cells(sim) == [(4, 5)]
    assert reward[0, 0] == pytest.approx(0.0)


def test_r_close_wall_adjacent() -> None:
    sim = make_sim(sigma=0.5)
    # (1,4) -> W to (0,4): edge adjacent on W (also SW, NW): max signal 1
    sim.core.set_layout(0, mines=[], starts=[(1, 4)], targets=[(8, 4)])
    _, reward, _ = step(sim, W)
    assert reward[0, 0] == pytest.approx(-0.5 * 1)


def test_r_close_takes_max_over_both_sonar_arrays_at_the_new_cell() -> None:
    sim = make_sim(n_agents=2, sigma=0.5)
    # agent 0 (4,4) N -> (4,5): mine (7,5) E r=3 (1/3), agent 1 at (4,7) N r=2 (1/2), edges out of range.
    # agent 1 (4,8) S -> (4,7): edge N, NE, NW at r=2 (1/2), agent 0 S r=2 (1/2).
    # Before the move agent 0 had no signal at all and agent 1 had the edge at r=1.
    sim.core.set_layout(0, mines=[(7, 5)], starts=[(4, 4), (4, 8)], targets=[(0, 0)])
    _, reward, _ = step(sim, N_, S)
    assert cells(sim) == [(4, 5), (4, 7)]
    assert reward[0].tolist() == pytest.approx([-0.5 * (1 / 2), -0.5 * (1 / 2)])


def test_r_close_obstacle_max_when_larger() -> None:
    sim = make_sim(n_agents=2, sigma=0.4)
    # agent 0 (4,4) E -> (5,4): mine (6,4) E r=1 -> 1; agent 1 (5,8) S -> (5,7): agent 0 S r=3 (1/3),
    # edge N r=2 (1/2) -> 1/2
    sim.core.set_layout(0, mines=[(6, 4)], starts=[(4, 4), (5, 8)], targets=[(0, 0)])
    _, reward, _ = step(sim, E, S)
    assert reward[0].tolist() == pytest.approx([-0.4 * 1, -0.4 * (1 / 2)])


def test_r_stop_only_when_cell_unchanged() -> None:
    sim = make_sim(n_agents=2, stop_penalty=0.3)
    sim.core.set_layout(0, mines=[], starts=[(0, 4), (5, 5)], targets=[(8, 0)])
    _, reward, _ = step(sim, W, N_)
    assert cells(sim) == [(0, 4), (5, 6)]
    assert reward[0].tolist() == pytest.approx([-0.3, 0.0])


def test_r_range_min_over_all_targets_averaged_over_agents_on_field() -> None:
    sim = make_sim(n_agents=2, n_targets=2, lambda_=0.5)
    # targets (0,0), (8,8). agent 0 (6,5) N -> (6,6): nearest target (8,8) at 2*sqrt(2);
    # agent 1 (2,4) S -> (2,3): nearest (0,0) at sqrt(13). r_range is the same team term for both.
    sim.core.set_layout(0, mines=[], starts=[(6, 5), (2, 4)], targets=[(0, 0), (8, 8)])
    _, reward, _ = step(sim, N_, S)
    r = -0.5 * (1 / 2) * (2 * math.sqrt(2) + math.sqrt(13)) / (9 * math.sqrt(2))
    assert reward[0].tolist() == pytest.approx([r, r])


def test_r_range_counts_only_agents_still_on_the_field() -> None:
    sim = make_sim(n_agents=3, lambda_=0.5)
    # target (0,0). agent 0 (3,4) S -> (3,3): 3*sqrt(2); agent 1 (5,1) W -> (4,1): sqrt(17);
    # agent 2 (7,7) E onto the mine (8,7): leaves the field and is not counted (n = 2)
    sim.core.set_layout(0, mines=[(8, 7)], starts=[(3, 4), (5, 1), (7, 7)], targets=[(0, 0)])
    _, reward, res = step(sim, S, W, E)
    assert res.outcome.tolist() == [[0, 0, 2]]
    r = -0.5 * (1 / 2) * (3 * math.sqrt(2) + math.sqrt(17)) / (9 * math.sqrt(2))
    assert reward[0].tolist() == pytest.approx([r, r, -1.0])


def test_all_shaped_terms_add_up() -> None:
    sim = make_sim(turn_penalty=0.2, stop_penalty=0.3, sigma=0.5, lambda_=0.4)
    # target (8,4). step 1: (1,4) N -> (1,5): no turn, no stop; sonar at (1,5): edge W r=2 (1/2);
    # distance to target sqrt(49 + 1)
    sim.core.set_layout(0, mines=[], starts=[(1, 4)], targets=[(8, 4)])
    _, reward, _ = step(sim, N_)
    assert reward[0, 0] == pytest.approx(-0.5 * (1 / 2) - 0.4 * math.sqrt(50) / (9 * math.sqrt(2)))
    # step 2: SW -> (0,4): N -> SW is 3 steps; edge adjacent W (1); distance 8
    _, reward, _ = step(sim, SW)
    assert cells(sim) == [(0, 4)]
    assert reward[0, 0] == pytest.approx(-0.2 * 3 / 4 - 0.5 * 1 - 0.4 * 8 / (9 * math.sqrt(2)))


def test_no_attractor_reward_with_pheromone_off_even_with_beta() -> None:
    sim = make_sim(beta=1.0, pheromone=False)
    sim.core.set_layout(0, mines=[], starts=[(4, 4)], targets=[(8, 0)])
    for a in (N_, N_, E):
        _, reward, _ = step(sim, a)
        assert reward[0, 0] == pytest.approx(0.0)


def _attractor_sim(**knobs) -> MinefieldSim:
    """One agent at (1,4), target (5,4), no mines, pheromone 2.0 on node (4,4) only; it halves each step
    (rho 0.5, no diffusion), so (4,4) is the only candidate and always the attractor within 3 cells."""
    sim = make_sim(pheromone=True, beta=0.5, evaporation=0.5, diffusion=0.0, **knobs)
    sim.core.set_layout(0, mines=[], starts=[(1, 4)], targets=[(5, 4)])
    assert sim.field is not None
    sim.field.set_levels(np.s_[0, 4, 4], 2.0)  # eps[world, y, x]
    return sim


def test_r_attractor_eq14_paid_every_step_near_the_attractor() -> None:
    sim = _attractor_sim()
    _, reward, _ = step(sim, E)  # (2,4); no attractor was held when it moved
    assert reward[0, 0] == 0.0
    assert (sim.att_x[0, 0], sim.att_y[0, 0], bool(sim.att_has[0, 0])) == (4, 4, True)
    expected = [(E, (3, 4), 0.5 / 1),  # d = 1
                (E, (4, 4), 0.5 / 1),  # d = 0 -> beta / max(1, 0)
                (N_, (4, 5), 0.5 / 1),  # d = 1
                (N_, (4, 6), 0.5 / 2)]  # d = 2
    for action, cell, r in expected:
        _, reward, _ = step(sim, action)
        assert cells(sim) == [cell]
        assert reward[0, 0] == pytest.approx(r)


def test_r_attractor_potential_form_pays_for_getting_closer_only() -> None:
    sim = _attractor_sim(attractor_reward="potential", potential_gamma=0.9)
    # Phi = 0.5 / max(1, d); F = 0.9 * Phi(new cell, new attractor) - Phi(old cell, held attractor)
    expected = [(E, (2, 4), 0.9 * 0.25 - 0.0),  # nothing held before; then (4,4) at d = 2
                (E, (3, 4), 0.9 * 0.5 - 0.25),  # d 2 -> 1
                (E, (4, 4), 0.9 * 0.5 - 0.5),  # d 1 -> 0: staying near the medium costs (gamma - 1) Phi
                (N_, (4, 5), 0.9 * 0.5 - 0.5),  # d 0 -> 1
                (S, (4, 4), 0.9 * 0.5 - 0.5)]  # d 1 -> 0
    for action, cell, r in expected:
        _, reward, _ = step(sim, action)
        assert cells(sim) == [cell]
        assert reward[0, 0] == pytest.approx(r)
    # arriving: +1 of eq. 11 plus F = 0 - Phi(s), Phi of the terminal state being 0
    _, reward, res = step(sim, E)
    assert res.outcome.tolist() == [[1]]
    assert reward[0, 0] == pytest.approx(1.0 - 0.5)


def test_r_attractor_potential_form_adds_to_the_other_terms() -> None:
    sim = _attractor_sim(attractor_reward="potential", potential_gamma=0.9, stop_penalty=0.3)
    step(sim, E)  # (2,4), attractor (4,4) held
    _, reward, _ = step(sim, S)  # (2,3): d from (2,4) = 2, from (2,3) = sqrt(5)
    assert reward[0, 0] == pytest.approx(0.9 * 0.5 / math.sqrt(5) - 0.25)
    _, reward, _ = step(sim, S)  # (2,2): d = sqrt(8)
    assert reward[0, 0] == pytest.approx(0.9 * 0.5 / math.sqrt(8) - 0.5 / math.sqrt(5))
    sim.core.set_layout(0, mines=[], starts=[(0, 4)], targets=[(5, 4)])
    sim.field.set_levels(np.s_[0, 4, 2], 1.0)  # a fresh layout: nothing is held until the next selection
    sim.att_has[:] = False
    _, reward, _ = step(sim, W)  # off the field: not made, r_stop; then (2,4) at d = 2 is the attractor
    assert reward[0, 0] == pytest.approx(-0.3 + 0.9 * 0.5 / 2)


# ============================================================================ observation layout
def test_observation_layout_onehot() -> None:
    sim = make_sim(n_agents=3, n_mines=2)
    # 9x9, range 3, target (8,8), mine (1,3). agents 0 (1,1), 1 (4,4), 2 (7,2)
    sim.core.set_layout(0, mines=[(1, 3)], starts=[(1, 1), (4, 4), (7, 2)], targets=[(8, 8)])
    obs = sim.observe()
    assert obs.shape == (1, 3, 33) and obs.dtype == np.float32
    # agent 0 at (1,1): obstacles N mine r=2; SE, S, SW, W, NW edge r=2; agent 1 on NE r=3;
    # target offset (7/8, 7/8); no attractor; no move yet; id one-hot [1,0,0]
    expected0 = ([1 / 2, 0, 0, 1 / 2, 1 / 2, 1 / 2, 1 / 2, 1 / 2] + [0, 1 / 3, 0, 0, 0, 0, 0, 0]
                 + [7 / 8, 7 / 8] + [0, 0, 0, 0] + [0] * 8 + [1, 0, 0])
    np.testing.assert_allclose(obs[0, 0], expected0, rtol=1e-6)
    # step: agent 0 E -> (2,1), agent 1 S -> (4,3), agent 2 NW -> (6,3)
    obs, _, _ = step(sim, E, S, NW)
    # agent 1 at (4,3): mine (1,3) W r=3; edges out of range; agent 0 SW r=2, agent 2 E r=2;
    # target offset (4/8, 5/8); last move S one-hot (column 26); id [0,1,0]
    expected1 = ([0, 0, 0, 0, 0, 0, 1 / 3, 0] + [0, 0, 1 / 2, 0, 0, 1 / 2, 0, 0]
                 + [4 / 8, 5 / 8] + [0, 0, 0, 0] + [0, 0, 0, 0, 1, 0, 0, 0] + [0, 1, 0])
    np.testing.assert_allclose(obs[0, 1], expected1, rtol=1e-6)
    # last-move one-hot of agents 0 (E: column 24) and 2 (NW: column 29); id columns
    assert obs[0, 0, 22:30].tolist() == [0, 0, 1, 0, 0, 0, 0, 0]
    assert obs[0, 2, 22:30].tolist() == [0, 0, 0, 0, 0, 0, 0, 1]
    assert obs[0, 0, 30:].tolist() == [1, 0, 0] and obs[0, 2, 30:].tolist() == [0, 0, 1]
    # agent 2 at (6,3): target offset (2/8, 5/8)
    assert obs[0, 2, 16:18].tolist() == pytest.approx([2 / 8, 5 / 8])


def test_observation_layout_scalar_id() -> None:
    sim = make_sim(n_agents=3, id_encoding="scalar")
    sim.core.set_layout(0, mines=[], starts=[(1, 1), (4, 4), (7, 2)], targets=[(8, 8)])
    obs = sim.observe()
    assert obs.shape == (1, 3, 31)
    assert obs[0, :, 30].tolist() == pytest.approx([0.0, 0.5, 1.0])


def test_observation_scalar_id_single_agent_is_zero() -> None:
    sim = make_sim(n_agents=1, id_encoding="scalar")
    assert sim.observe().shape == (1, 1, 31)
    assert sim.observe()[0, 0, 30] == 0.0
