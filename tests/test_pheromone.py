"""The digital pheromone medium against hand-computed values of eq. 6-10 (docs/environment.md, Pheromone medium).

Every expected number below was worked out by hand from the equations and is written as a literal
(or literal arithmetic); the code under test is never used as its own oracle.

Conventions: ``field.eps[world, y, x]``; ``deposit(worlds, x, y)``; eq. 9 for nodes not in D(t):
``(eps_i(t) + kappa * sum of the 4 neighbours' eps(t)) * (1 - rho)``; eq. 10 for nodes in D(t):
``eps_j(t) + eps_0`` once; then clip to [eps_min, eps_max].
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_pcdqn import PheromoneField, gaussian_d


def grid(field: PheromoneField, world: int = 0) -> list[list[float]]:
    return field.eps[world].tolist()


# ---------------------------------------------------------------------------- deposit + steps
def test_deposit_on_empty_3x3_then_three_steps() -> None:
    f = PheromoneField(1, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    assert np.all(f.eps == 0.0)
    f.deposit(np.array([0]), np.array([1]), np.array([1]))
    # nothing happens before the step
    assert np.all(f.eps == 0.0)
    f.step()
    # t=1: the deposit node holds eps_0; its neighbours read eps(t)=0 -> (0 + 0.1*0) * 0.5 = 0
    np.testing.assert_allclose(grid(f), [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)
    f.step()
    # t=2: centre (1 + 0.1*0)*0.5 = 0.5; edges (0 + 0.1*1)*0.5 = 0.05; corners (0 + 0.1*(0+0))*0.5 = 0
    np.testing.assert_allclose(
        grid(f), [[0.0, 0.05, 0.0], [0.05, 0.5, 0.05], [0.0, 0.05, 0.0]], atol=1e-12
    )
    f.step()
    # t=3: centre (0.5 + 0.1*4*0.05)*0.5 = 0.26
    #      edge (1,0): (0.05 + 0.1*(0 + 0 + 0.5))*0.5 = 0.05
    #      corner (0,0): (0 + 0.1*(0.05 + 0.05))*0.5 = 0.005
    np.testing.assert_allclose(
        grid(f), [[0.005, 0.05, 0.005], [0.05, 0.26, 0.05], [0.005, 0.05, 0.005]], atol=1e-12
    )


def test_deposit_on_empty_4x4_corner_checks_x_y_order() -> None:
    # deposit at x=3, y=0 -> eps[0, 0, 3]; its neighbours are (x=2, y=0) and (x=3, y=1)
    f = PheromoneField(1, 4, rho=0.2, kappa=0.25, eps_0=2.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.deposit([0], [3], [0])
    f.step()
    expected1 = np.zeros((4, 4))
    expected1[0, 3] = 2.0
    np.testing.assert_allclose(f.eps[0], expected1, atol=1e-12)
    assert f.eps[0, 3, 0] == 0.0  # the transposed cell stays empty
    f.step()
    # node: 2 * 0.8 = 1.6; neighbours (0 + 0.25*2) * 0.8 = 0.4; the rest 0
    expected2 = np.zeros((4, 4))
    expected2[0, 3] = 1.6
    expected2[0, 2] = 0.4
    expected2[1, 3] = 0.4
    np.testing.assert_allclose(f.eps[0], expected2, atol=1e-12)


def test_deposit_reads_eps_t_and_neighbours_read_eps_t() -> None:
    # a deposit on (1,1) of a set field: the node gets 5 + 1; neighbours use eps(t)=5 for the centre
    f = PheromoneField(1, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[0], [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    f.deposit([0], [1], [1])
    f.step()
    # see test_one_step_evaporation_diffusion_on_set_values for the other 8 nodes
    np.testing.assert_allclose(
        grid(f), [[0.8, 1.45, 1.9], [2.65, 6.0, 3.85], [4.1, 5.05, 5.2]], atol=1e-12
    )


def test_one_step_evaporation_diffusion_on_set_values() -> None:
    """Eq. 9 on a field written directly (no deposit): corner (2 nbrs), edge (3), interior (4)."""
    f = PheromoneField(1, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[0], [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])  # eps[0, y, x]
    f.step()
    # corner (x0,y0)=1: (1 + 0.1*(2+4))*0.5 = 0.8       corner (x2,y0)=3: (3 + 0.1*(2+6))*0.5 = 1.9
    # edge (x1,y0)=2: (2 + 0.1*(1+3+5))*0.5 = 1.45       edge (x0,y1)=4: (4 + 0.1*(1+7+5))*0.5 = 2.65
    # interior (x1,y1)=5: (5 + 0.1*(2+4+6+8))*0.5 = 3.5  edge (x2,y1)=6: (6 + 0.1*(3+9+5))*0.5 = 3.85
    # corner (x0,y2)=7: (7 + 0.1*(4+8))*0.5 = 4.1        edge (x1,y2)=8: (8 + 0.1*(7+9+5))*0.5 = 5.05
    # corner (x2,y2)=9: (9 + 0.1*(6+8))*0.5 = 5.2
    np.testing.assert_allclose(
        grid(f), [[0.8, 1.45, 1.9], [2.65, 3.5, 3.85], [4.1, 5.05, 5.2]], atol=1e-12
    )


def test_one_step_on_set_values_in_one_world_of_several() -> None:
    """A set field evaporates even when other worlds hold nothing (worlds are independent)."""
    f = PheromoneField(2, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[1, 1, 1], 4.0)
    f.step()
    # centre 4*0.5 = 2; edges (0 + 0.1*4)*0.5 = 0.2; corners 0
    np.testing.assert_allclose(f.eps[1], [[0.0, 0.2, 0.0], [0.2, 2.0, 0.2], [0.0, 0.2, 0.0]], atol=1e-12)
    np.testing.assert_allclose(f.eps[0], np.zeros((3, 3)), atol=0)


def test_rho_one_wipes_everything_but_the_deposits() -> None:
    f = PheromoneField(1, 3, rho=1.0, kappa=0.5, eps_0=1.5, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.deposit([0], [0], [2])
    f.step()
    expected = np.zeros((3, 3))
    expected[2, 0] = 1.5
    np.testing.assert_allclose(f.eps[0], expected, atol=1e-12)
    f.deposit([0], [2], [0])
    f.step()
    # (x0,y2) is not in D: (1.5 + ...) * 0 = 0; (x2,y0) is: 0 + 1.5
    expected = np.zeros((3, 3))
    expected[0, 2] = 1.5
    np.testing.assert_allclose(f.eps[0], expected, atol=1e-12)


# ---------------------------------------------------------------------------- clipping
def test_clip_at_eps_max_for_a_deposit() -> None:
    f = PheromoneField(1, 3, rho=0.5, kappa=0.0, eps_0=1.0, eps_min=0.0, eps_max=1.5, sense_range=2)
    f.deposit([0], [1], [1])
    f.step()
    assert f.eps[0, 1, 1] == pytest.approx(1.0)
    f.deposit([0], [1], [1])
    f.step()
    # 1.0 + 1.0 = 2.0 > 1.5 -> 1.5
    assert f.eps[0, 1, 1] == pytest.approx(1.5)
    f.deposit([0], [1], [1])
    f.step()
    assert f.eps[0, 1, 1] == pytest.approx(1.5)


def test_clip_at_eps_max_for_a_deposit_on_a_set_node() -> None:
    f = PheromoneField(1, 3, rho=0.1, kappa=0.05, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[0, 2, 2], 9.5)
    f.deposit([0], [2], [2])
    f.step()
    assert f.eps[0, 2, 2] == pytest.approx(10.0)  # 9.5 + 1 = 10.5 -> 10


def test_clip_at_eps_max_for_diffusion() -> None:
    # kappa = 1, rho = 0.1: the 9s pile up past eps_max = 10 on nodes not in D(t)
    f = PheromoneField(1, 3, rho=0.1, kappa=1.0, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[0, 0, 0], 9.0)  # (x0, y0)
    f.set_levels(np.s_[0, 0, 1], 9.0)  # (x1, y0)
    f.set_levels(np.s_[0, 1, 0], 9.0)  # (x0, y1)
    f.deposit([0], [2], [2])
    f.step()
    # (x0,y0): (9 + 9 + 9)*0.9 = 24.3 -> 10     (x1,y0): (9 + 9 + 0 + 0)*0.9 = 16.2 -> 10
    # (x0,y1): (9 + 9 + 0 + 0)*0.9 = 16.2 -> 10  (x1,y1): (0 + 9 + 9 + 0 + 0)*0.9 = 16.2 -> 10
    # (x2,y0): (0 + 9 + 0)*0.9 = 8.1             (x0,y2): (0 + 9 + 0)*0.9 = 8.1
    # (x2,y1), (x1,y2): 0                        (x2,y2): in D, 0 + 1 = 1
    np.testing.assert_allclose(
        grid(f), [[10.0, 10.0, 8.1], [10.0, 10.0, 0.0], [8.1, 0.0, 1.0]], atol=1e-12
    )


def test_clip_at_positive_eps_min() -> None:
    f = PheromoneField(1, 3, rho=0.5, kappa=0.25, eps_0=1.0, eps_min=0.2, eps_max=10.0, sense_range=2)
    f.deposit([0], [1], [1])
    f.step()
    # t=1: centre 0.2 + 1 = 1.2; edge (0.2 + 0.25*0.6)*0.5 = 0.175 -> 0.2; corner (0.2+0.25*0.4)*0.5 = 0.15 -> 0.2
    np.testing.assert_allclose(grid(f), [[0.2, 0.2, 0.2], [0.2, 1.2, 0.2], [0.2, 0.2, 0.2]], atol=1e-12)
    f.step()
    # t=2: centre (1.2 + 0.25*0.8)*0.5 = 0.7; edge (0.2 + 0.25*(0.2+0.2+1.2))*0.5 = 0.3;
    #      corner (0.2 + 0.25*0.4)*0.5 = 0.15 -> 0.2
    np.testing.assert_allclose(grid(f), [[0.2, 0.3, 0.2], [0.3, 0.7, 0.3], [0.2, 0.3, 0.2]], atol=1e-12)


# ---------------------------------------------------------------------------- D(t) semantics
def test_node_named_twice_in_one_call_gets_eps_0_once() -> None:
    f = PheromoneField(1, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.deposit([0, 0, 0], [1, 1, 2], [1, 1, 0])
    f.step()
    assert f.eps[0, 1, 1] == pytest.approx(1.0)
    assert f.eps[0, 0, 2] == pytest.approx(1.0)


def test_node_named_in_two_calls_before_a_step_gets_eps_0_once() -> None:
    f = PheromoneField(1, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.set_levels(np.s_[0, 1, 1], 3.0)
    f.deposit([0], [1], [1])
    f.deposit([0], [1], [1])
    f.deposit([0], [1], [1])
    f.step()
    assert f.eps[0, 1, 1] == pytest.approx(4.0)  # 3 + 1, not 3 + 3


def test_worlds_are_independent() -> None:
    f = PheromoneField(3, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.deposit([0, 2], [0, 2], [0, 2])
    f.step()
    f.step()
    # world 0: node (0,0) = 0.5; its neighbours (x1,y0) and (x0,y1) = (0 + 0.1*1)*0.5 = 0.05
    np.testing.assert_allclose(f.eps[0], [[0.5, 0.05, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-12)
    # world 1: nothing was deposited there
    np.testing.assert_allclose(f.eps[1], np.zeros((3, 3)), atol=0)
    # world 2: node (2,2) = 0.5; neighbours (x1,y2) and (x2,y1) = 0.05
    np.testing.assert_allclose(f.eps[2], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.05, 0.5]], atol=1e-12)


def test_reset_one_world_keeps_the_others() -> None:
    f = PheromoneField(2, 3, rho=0.5, kappa=0.1, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=2)
    f.deposit([0, 1], [1, 1], [1, 1])
    f.step()
    f.deposit([0, 1], [0, 0], [0, 0])  # pending in both worlds
    f.reset(np.array([0]))
    f.step()
    np.testing.assert_allclose(f.eps[0], np.zeros((3, 3)), atol=0)
    # world 1: centre 1*0.5 = 0.5, (x0,y0) in D: 0 + 1 = 1, (x1,y0), (x0,y1): (0 + 0.1*1)*0.5 = 0.05 ...
    np.testing.assert_allclose(f.eps[1], [[1.0, 0.05, 0.0], [0.05, 0.5, 0.05], [0.0, 0.05, 0.0]], atol=1e-12)


# ---------------------------------------------------------------------------- attractors: argmax
def _field(size: int = 7, R: int = 3, rule: str = "argmax", eps_max: float = 50.0, eps_min: float = 0.0,
           a: float = 1.0, b: float = 0.0, c: float = 0.25, n_worlds: int = 1, seed: int | None = None
           ) -> PheromoneField:
    return PheromoneField(n_worlds, size, rho=0.1, kappa=0.05, eps_0=1.0, eps_min=eps_min, eps_max=eps_max,
                          sense_range=R, a=a, b=b, c=c, rule=rule, seed=seed)


def _select(f: PheromoneField, x: int, y: int, **kw):
    ax, ay, level, has = f.select_attractors(np.array([[x]]), np.array([[y]]), **kw)
    return int(ax[0, 0]), int(ay[0, 0]), float(level[0, 0]), bool(has[0, 0])


def test_argmax_nearer_weaker_beats_farther_stronger() -> None:
    f = _field()
    f.set_levels(np.s_[0, 3, 4], 1.0)   # (x4, y3): d = 1
    f.set_levels(np.s_[0, 5, 3], 10.0)  # (x3, y5): d = 2
    d1 = 1.0 * math.exp(-((1 / 3 - 0.0) ** 2) / (2 * 0.25**2))  # 0.4111
    d2 = 1.0 * math.exp(-((2 / 3 - 0.0) ** 2) / (2 * 0.25**2))  # 0.02857
    assert d1 * 1.0 > d2 * 10.0  # 0.411 > 0.286: the hand computation behind the expectation
    assert _select(f, 3, 3) == (4, 3, 1.0, True)


def test_argmax_farther_stronger_beats_nearer_weaker() -> None:
    f = _field()
    f.set_levels(np.s_[0, 3, 4], 1.0)   # d = 1
    f.set_levels(np.s_[0, 5, 3], 20.0)  # d = 2
    d1 = 1.0 * math.exp(-((1 / 3 - 0.0) ** 2) / (2 * 0.25**2))
    d2 = 1.0 * math.exp(-((2 / 3 - 0.0) ** 2) / (2 * 0.25**2))
    assert d2 * 20.0 > d1 * 1.0  # 0.571 > 0.411
    assert _select(f, 3, 3) == (3, 5, 20.0, True)


def test_argmax_with_shifted_gaussian_prefers_the_ring() -> None:
    # a=2, b=0.5, c=0.25, R=4: D peaks at d = 2 (D = 2); the own node has D(0) = 2 e^-2 = 0.2707
    f = _field(size=9, R=4, a=2.0, b=0.5, c=0.25)
    f.set_levels(np.s_[0, 4, 4], 5.0)  # own node: 5 * 0.2707 = 1.353
    f.set_levels(np.s_[0, 4, 6], 1.0)  # (x6, y4): d = 2 -> 1 * 2 = 2
    own = 2.0 * math.exp(-((0 / 4 - 0.5) ** 2) / (2 * 0.25**2))
    ring = 2.0 * math.exp(-((2 / 4 - 0.5) ** 2) / (2 * 0.25**2))
    assert ring * 1.0 > own * 5.0
    assert _select(f, 4, 4) == (6, 4, 1.0, True)
    f.set_levels(np.s_[0, 4, 4], 8.0)  # 8 * 0.2707 = 2.165 > 2
    assert own * 8.0 > ring * 1.0
    assert _select(f, 4, 4) == (4, 4, 8.0, True)


def test_argmax_own_node_is_a_candidate() -> None:
    f = _field()
    f.set_levels(np.s_[0, 2, 5], 0.3)
    assert _select(f, 5, 2) == (5, 2, pytest.approx(0.3), True)


def test_argmax_tie_goes_to_lowest_y_then_x() -> None:
    f = _field()
    # (x4, y2) and (x2, y4): both at d = sqrt 2 from (3, 3), both eps 2 -> equal scores
    f.set_levels(np.s_[0, 2, 4], 2.0)
    f.set_levels(np.s_[0, 4, 2], 2.0)
    assert _select(f, 3, 3) == (4, 2, 2.0, True)  # lowest y wins, although its x is larger
    # same y: lowest x
    f2 = _field()
    f2.set_levels(np.s_[0, 3, 2], 1.0)  # (x2, y3), d = 1
    f2.set_levels(np.s_[0, 3, 4], 1.0)  # (x4, y3), d = 1
    assert _select(f2, 3, 3) == (2, 3, 1.0, True)


def test_node_just_outside_the_disc_is_ignored() -> None:
    f = _field()
    # R = 3: (x6, y4) from (3, 3) is at d = sqrt(9 + 1) = 3.16 > 3
    f.set_levels(np.s_[0, 4, 6], 50.0)
    assert _select(f, 3, 3)[3] is False
    # (x3, y6) is at d = 3 exactly: inside (d <= R); D(3) = exp(-8) = 3.35e-4, score 3.35e-4 * 0.01
    f.set_levels(np.s_[0, 6, 3], 0.01)
    assert _select(f, 3, 3) == (3, 6, 0.01, True)


def test_no_candidate_means_no_attractor() -> None:
    f = _field()
    f.set_levels(np.s_[0, 0, 0], 5.0)  # far from (5, 5): d = sqrt 50
    ax, ay, level, has = f.select_attractors(np.array([[5, 0]]), np.array([[5, 1]]))
    assert has.tolist() == [[False, True]]
    assert (int(ax[0, 1]), int(ay[0, 1]), float(level[0, 1])) == (0, 0, 5.0)


def test_nodes_at_eps_min_are_not_candidates() -> None:
    f = _field(eps_min=0.5)
    f.set_levels(np.s_[0], 0.5)
    assert _select(f, 3, 3)[3] is False
    f.set_levels(np.s_[0, 0, 3], 0.6)  # (x3, y0): d = 3, just above eps_min
    assert _select(f, 3, 3) == (3, 0, pytest.approx(0.6), True)


def test_argmax_at_the_field_corner() -> None:
    f = _field()
    f.set_levels(np.s_[0, 0, 1], 1.0)  # (x1, y0), d = 1 from (0, 0)
    f.set_levels(np.s_[0, 2, 0], 4.0)  # (x0, y2), d = 2: 4 * 0.02857 = 0.114 < 0.411
    assert _select(f, 0, 0) == (1, 0, 1.0, True)


def test_select_many_agents_and_worlds_and_mask() -> None:
    f = _field(n_worlds=2)
    f.set_levels(np.s_[0, 3, 4], 1.0)   # world 0: (x4, y3)
    f.set_levels(np.s_[1, 6, 6], 2.0)   # world 1: (x6, y6)
    x = np.array([[3, 0], [5, 0]])
    y = np.array([[3, 0], [5, 0]])
    ax, ay, level, has = f.select_attractors(x, y)
    assert has.tolist() == [[True, False], [True, False]]
    assert (ax[0, 0], ay[0, 0], level[0, 0]) == (4, 3, 1.0)
    assert (ax[1, 0], ay[1, 0], level[1, 0]) == (6, 6, 2.0)
    mask = np.array([[False, True], [True, True]])
    _, _, _, has = f.select_attractors(x, y, mask=mask)
    assert has.tolist() == [[False, False], [True, False]]


# ---------------------------------------------------------------------------- attractors: proportional
def test_proportional_two_candidates_against_uniforms() -> None:
    f = _field(rule="proportional")
    f.set_levels(np.s_[0, 2, 3], 1.0)   # A (x3, y2): d = 1, first in (y, x) order
    f.set_levels(np.s_[0, 3, 5], 10.0)  # B (x5, y3): d = 2
    wa = 1.0 * math.exp(-((1 / 3) ** 2) / (2 * 0.25**2)) * 1.0    # 0.4111
    wb = 1.0 * math.exp(-((2 / 3) ** 2) / (2 * 0.25**2)) * 10.0   # 0.2857
    p = wa / (wa + wb)  # 0.590
    assert 0.58 < p < 0.60
    for u, expected in [(0.0, (3, 2, 1.0)), (p - 0.01, (3, 2, 1.0)), (p + 0.01, (5, 3, 10.0)),
                        (0.999, (5, 3, 10.0))]:
        ax, ay, level, has = f.select_attractors(np.array([[3]]), np.array([[3]]), uniforms=np.array([[u]]))
        assert bool(has[0, 0])
        assert (int(ax[0, 0]), int(ay[0, 0]), float(level[0, 0])) == expected, u


def test_proportional_three_candidates_cumulative() -> None:
    f = _field(rule="proportional")
    # from (3, 3); (y, x) order is P, Q, O
    f.set_levels(np.s_[0, 1, 3], 0.5)  # P (x3, y1): d = 2, y = 1 -> first
    f.set_levels(np.s_[0, 3, 1], 4.0)  # Q (x1, y3): d = 2, y = 3, x = 1 -> second
    f.set_levels(np.s_[0, 3, 3], 0.2)  # O (x3, y3): d = 0, y = 3, x = 3 -> third
    d2 = math.exp(-((2 / 3) ** 2) / (2 * 0.25**2))
    wp, wq, wo = 0.5 * d2, 4.0 * d2, 0.2 * 1.0
    total = wp + wq + wo
    c1, c2 = wp / total, (wp + wq) / total  # ~0.0435, ~0.3913
    us = np.array([[0.0, c1 - 0.005, c1 + 0.005, c2 - 0.005, c2 + 0.005, 0.99]])
    x = np.full((1, 6), 3)
    y = np.full((1, 6), 3)
    ax, ay, level, has = f.select_attractors(x, y, uniforms=us)
    assert has.all()
    assert list(zip(ax[0].tolist(), ay[0].tolist())) == [(3, 1), (3, 1), (1, 3), (1, 3), (3, 3), (3, 3)]
    np.testing.assert_allclose(level[0], [0.5, 0.5, 4.0, 4.0, 0.2, 0.2])


def test_proportional_single_candidate_always_chosen() -> None:
    f = _field(rule="proportional")
    f.set_levels(np.s_[0, 4, 4], 0.7)
    for u in (0.0, 0.5, 0.999999):
        assert _select(f, 3, 3, uniforms=np.array([[u]])) == (4, 4, pytest.approx(0.7), True)


def test_proportional_no_candidate() -> None:
    f = _field(rule="proportional")
    f.set_levels(np.s_[0, 0, 0], 1.0)
    assert _select(f, 6, 6, uniforms=np.array([[0.3]]))[3] is False


def test_proportional_statistics_with_own_generator() -> None:
    n = 20_000
    f = _field(rule="proportional", seed=12345)
    f.set_levels(np.s_[0, 2, 3], 1.0)   # A (x3, y2): d = 1
    f.set_levels(np.s_[0, 3, 5], 10.0)  # B (x5, y3): d = 2
    f.set_levels(np.s_[0, 4, 3], 3.0)   # C (x3, y4): d = 1
    d1 = math.exp(-((1 / 3) ** 2) / (2 * 0.25**2))
    d2 = math.exp(-((2 / 3) ** 2) / (2 * 0.25**2))
    w = np.array([1.0 * d1, 10.0 * d2, 3.0 * d1])
    p = w / w.sum()  # ~[0.213, 0.148, 0.639], from the formula, not the code
    x = np.full((1, n), 3)
    y = np.full((1, n), 3)
    ax, ay, _, has = f.select_attractors(x, y)
    assert has.all()
    picks = list(zip(ax[0].tolist(), ay[0].tolist()))
    freq = np.array([picks.count((3, 2)), picks.count((5, 3)), picks.count((3, 4))]) / n
    assert freq.sum() == pytest.approx(1.0)
    se = np.sqrt(p * (1 - p) / n)
    assert np.all(np.abs(freq - p) < 4 * se), (freq, p)
    # the same seed replays the same draws
    f2 = _field(rule="proportional", seed=12345)
    f2.set_levels(np.s_[0], f.eps[0])
    ax2, ay2, _, _ = f2.select_attractors(x, y)
    assert np.array_equal(ax, ax2) and np.array_equal(ay, ay2)


# ---------------------------------------------------------------------------- gaussian D
def test_gaussian_d_defaults() -> None:
    assert gaussian_d(0.0, 5) == pytest.approx(1.0)
    assert gaussian_d(5 * 0.25, 5) == pytest.approx(math.exp(-0.5))
    assert gaussian_d(5.0, 5) == pytest.approx(math.exp(-8.0))  # (1)^2 / (2 * 0.0625) = 8


def test_gaussian_d_non_default_a_c() -> None:
    a, c, R = 2.5, 0.4, 4.0
    assert gaussian_d(0.0, R, a, 0.0, c) == pytest.approx(2.5)
    assert gaussian_d(R * c, R, a, 0.0, c) == pytest.approx(2.5 * math.exp(-0.5))
    assert gaussian_d(R * 2 * c, R, a, 0.0, c) == pytest.approx(2.5 * math.exp(-2.0))


def test_gaussian_d_non_default_a_b_c() -> None:
    a, b, c, R = 2.0, 0.1, 0.3, 5.0
    # d = 0: 2 * exp(-(0.1)^2 / (2 * 0.09)) = 2 * exp(-0.01/0.18)
    assert gaussian_d(0.0, R, a, b, c) == pytest.approx(2.0 * math.exp(-0.01 / 0.18))
    assert gaussian_d(R * b, R, a, b, c) == pytest.approx(2.0)  # the peak sits at d = R b
    assert gaussian_d(R * (b + c), R, a, b, c) == pytest.approx(2.0 * math.exp(-0.5))
    # d = R c with b != 0: u = c - b = 0.2 -> 2 exp(-0.04/0.18)
    assert gaussian_d(R * c, R, a, b, c) == pytest.approx(2.0 * math.exp(-0.04 / 0.18))
    out = gaussian_d(np.array([0.0, 0.5, 2.0]), R, a, b, c)
    np.testing.assert_allclose(out, [2.0 * math.exp(-0.01 / 0.18), 2.0, 2.0 * math.exp(-0.5)])


@pytest.mark.parametrize("c", [0.0, -0.25])
def test_gaussian_d_rejects_non_positive_c(c: float) -> None:
    with pytest.raises(ValueError, match="c"):
        gaussian_d(1.0, 5, 1.0, 0.0, c)
    with pytest.raises(ValueError, match="c"):
        PheromoneField(1, 3, rho=0.1, c=c)


def test_eps_written_directly_is_seen_by_step_and_select() -> None:
    """``eps`` is public: a value written into it is a pheromone level like any deposit's.

    (eps_min = 0 and no deposit since construction: nothing may skip the world.)
    """
    f = PheromoneField(1, 3, rho=0.5, kappa=0.0, eps_0=1.0, eps_min=0.0, eps_max=10.0, sense_range=1)
    f.set_levels(np.s_[0, 1, 1], 2.0)
    assert _select(f, 1, 0) == (1, 1, 2.0, True)
    f.step()
    assert f.eps[0, 1, 1] == pytest.approx(1.0)  # 2 * (1 - 0.5)


def test_eps_is_read_only_and_set_levels_marks_the_world() -> None:
    f = PheromoneField(2, 3, rho=0.5, kappa=0.0)
    with pytest.raises(ValueError, match="read-only"):
        f.eps[0, 1, 1] = 1.0
    f.set_levels(np.s_[1, 1, 1], 2.0)
    f.step()
    assert f.eps[1, 1, 1] == pytest.approx(1.0)  # (2 + 0) * (1 - 0.5)
    assert f.eps[0].sum() == 0.0
