"""The medium options that carry information: ``deposit="path"`` (the return trail), the presence channel
and the egocentric patch observation (docs/environment.md, Observation; Pheromone medium), by hand-computed
cases and as properties.

Layouts are hand-drawn on a 9x9 field without mines; every expected level is worked out from eq. 9-10 by
hand and written as a literal. Patch node (x + dx, y + dy) of radius r is column
``patch start + (dy + r) * (2r + 1) + (dx + r)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_step_rules import N_ as N
from test_step_rules import E, W, make_sim

from sb3_pcdqn import make_minefield_vec_env
from sb3_pcdqn.envs.config import MinefieldConfig

MEDIUM = dict(pheromone=True, evaporation=0.5, diffusion=0.0, eps_0=1.0, eps_min=0.0, eps_max=10.0, beta=0.0)


def _levels(sim, cells):
    return [float(sim.field.eps[0, y, x]) for x, y in cells]


def _step(sim, *actions):
    return sim.step(np.array([list(actions)]))


# ---------------------------------------------------------------------------- deposit="path"
def test_path_marks_every_cell_walked_when_the_agent_arrives() -> None:
    sim = make_sim(n_mines=0, deposit="path", **MEDIUM)
    sim.set_layout(0, mines=[], starts=[(1, 1)], targets=[(4, 1)])
    walked = [(1, 1), (2, 1), (3, 1), (4, 1)]
    for _ in range(2):
        _step(sim, E)
        assert sim.field.eps.sum() == 0.0  # nothing is laid before the arrival
    _, _, res = _step(sim, E)
    assert res.outcome[0, 0] == 1  # arrived
    # eq. 10 on each node of the path, start and target included: 0 + eps_0
    assert _levels(sim, walked) == [1.0, 1.0, 1.0, 1.0]
    assert sim.field.eps.sum() == 4.0  # and nowhere else


def test_arrival_marks_only_the_target_on_the_same_walk() -> None:
    sim = make_sim(n_mines=0, deposit="arrival", **MEDIUM)
    sim.set_layout(0, mines=[], starts=[(1, 1)], targets=[(4, 1)])
    for _ in range(3):
        _step(sim, E)
    assert _levels(sim, [(1, 1), (2, 1), (3, 1), (4, 1)]) == [0.0, 0.0, 0.0, 1.0]


def test_a_cell_walked_twice_is_marked_once_and_the_trail_then_evaporates() -> None:
    sim = make_sim(n_mines=0, n_agents=2, deposit="path", **MEDIUM)
    sim.set_layout(0, mines=[], starts=[(1, 1), (1, 7)], targets=[(4, 1)])  # agent 1 heads for the same target
    for a0 in (E, W, E, E, E):  # (2,1) (1,1) (2,1) (3,1) (4,1): arrives at step 5
        _step(sim, a0, E)
    assert _levels(sim, [(1, 1), (2, 1), (3, 1), (4, 1)]) == [1.0, 1.0, 1.0, 1.0]  # D(t) is a set
    _step(sim, N, E)  # agent 0 has left; eq. 9 with kappa = 0: 1.0 x (1 - 0.5)
    assert _levels(sim, [(1, 1), (2, 1), (3, 1), (4, 1)]) == [0.5, 0.5, 0.5, 0.5]


def test_the_path_of_a_new_trial_starts_at_its_own_start() -> None:
    sim = make_sim(n_mines=0, deposit="path", **MEDIUM)
    sim.set_layout(0, mines=[], starts=[(1, 1)], targets=[(3, 1)])
    _step(sim, E)
    sim.set_layout(0, mines=[], starts=[(5, 5)], targets=[(5, 7)])  # restarts the trial, the medium empty
    assert sim.field.eps.sum() == 0.0
    _step(sim, N)
    _step(sim, N)
    assert _levels(sim, [(5, 5), (5, 6), (5, 7)]) == [1.0, 1.0, 1.0]
    assert sim.field.eps.sum() == 3.0  # nothing of the first trial's (1,1), (2,1)


def test_path_memory_is_bounded_with_a_clear_error() -> None:
    config = MinefieldConfig.from_kwargs(deposit="path", max_steps=10_000, n_agents=1024, size=64, n_mines=0)
    with pytest.raises(ValueError, match=r"^n_worlds must be at most 3 with deposit='path', 1024 agents"):
        make_minefield_vec_env(n_worlds=4, **config.to_dict())


# ---------------------------------------------------------------------------- the patch and presence
def _patch(obs, sim, agent, channel=0):
    c = sim.config
    start = 30 + c.id_dim + channel * c.patch_cells
    side = 2 * c.patch_radius + 1
    return obs[0, agent, start : start + c.patch_cells].reshape(side, side)  # [dy + r, dx + r]


def test_the_layout_puts_the_patch_after_the_id_and_before_the_time() -> None:
    config = MinefieldConfig.from_kwargs(n_agents=2, patch_radius=1, presence=True, observe_time=True)
    assert (config.patch_cells, config.patch_dim, config.obs_dim) == (9, 18, 30 + 2 + 18 + 1)
    assert MinefieldConfig().obs_dim == 34  # the paper's task is unchanged
    sim = make_sim(n_agents=2, n_mines=0, patch_radius=1, presence=True, observe_time=True, **MEDIUM)
    obs = sim.set_layout(0, mines=[], starts=[(1, 1), (6, 6)], targets=[(7, 1)])
    assert obs[0, :, 30:32].tolist() == [[1.0, 0.0], [0.0, 1.0]]  # the one-hot id stays at 30-
    obs, _, _ = _step(sim, E, E)
    assert obs[0, 0, -1] == pytest.approx(1 / 30)  # the time stays last


def test_the_patch_shows_the_target_mark_by_offset_and_off_field_nodes_at_eps_min() -> None:
    sim = make_sim(n_agents=2, n_mines=0, deposit="arrival", patch_radius=2, **{**MEDIUM, "eps_min": 0.5})
    sim.set_layout(0, mines=[], starts=[(3, 1), (1, 1)], targets=[(4, 1)])
    obs, _, res = _step(sim, E, N)  # agent 0 arrives at (4, 1); agent 1 walks to (1, 2)
    assert res.outcome[0].tolist() == [1, 0]
    patch = _patch(obs, sim, agent=1)
    # the mark: eps_0 + eps(t) = 1.0 + 0.5 at dx = +3 (outside radius 2: not shown); the rest at eps_min
    assert np.allclose(patch, 0.5 / 10.0)
    obs, _, _ = _step(sim, N, E)  # agent 1 at (2, 2): the mark at dx = +2, dy = -1
    # eq. 9, kappa = 0: the mark 1.5 x 0.5 = 0.75, clipped from below to eps_min 0.5 everywhere else
    patch = _patch(obs, sim, agent=1)
    assert patch[-1 + 2, 2 + 2] == pytest.approx(0.75 / 10.0)
    # dx = -2 is x = 0 (on the field), dx <= -3 would be off it; dy = -2 is y = 0, on the field
    assert np.count_nonzero(~np.isclose(patch, 0.05)) == 1


def test_the_patch_reads_off_field_nodes_as_eps_min() -> None:
    sim = make_sim(n_agents=1, n_mines=0, patch_radius=1, **{**MEDIUM, "eps_min": 0.5})
    obs = sim.set_layout(0, mines=[], starts=[(0, 0)], targets=[(8, 8)])
    assert np.allclose(_patch(obs, sim, agent=0), 0.05)  # the padding is eps_min, like the field's floor


def test_presence_lets_an_agent_sense_a_neighbour_the_sonar_cannot_see() -> None:
    sim = make_sim(n_agents=2, n_targets=2, n_mines=0, patch_radius=2, presence=True, presence_evaporation=0.5,
                   **MEDIUM)
    obs = sim.set_layout(0, mines=[], starts=[(2, 2), (3, 4)], targets=[(8, 0), (8, 8)])
    assert _patch(obs, sim, agent=0, channel=1).sum() == 0.0  # empty before the first step
    obs, _, _ = _step(sim, E, E)  # agent 0 at (3, 2); agent 1 at (4, 4): a knight's move away (+1, +2)
    assert obs[0, 0, 8:16].tolist() == [0.0] * 8  # no agent sonar ray meets it
    presence = _patch(obs, sim, agent=0, channel=1)
    expected = np.zeros((5, 5))
    expected[0 + 2, 0 + 2] = 1.0  # its own cell: eq. 10, 0 + 1 (clipped to 1)
    expected[2 + 2, 1 + 2] = 1.0  # the neighbour's cell
    assert presence.tolist() == expected.tolist()
    obs, _, _ = _step(sim, E, E)  # agent 0 at (4, 2), agent 1 at (5, 4): each leaves a fading trace
    presence = _patch(obs, sim, agent=0, channel=1)
    expected = np.zeros((5, 5))
    expected[2, 2] = expected[4, 3] = 1.0
    expected[0 + 2, -1 + 2] = 0.5  # its own last cell (3, 2): 1 x (1 - 0.5)
    expected[2 + 2, 0 + 2] = 0.5  # the neighbour's last cell (4, 4): the direction it moves in
    assert presence.tolist() == expected.tolist()
    assert _patch(obs, sim, agent=0, channel=0).sum() == 0.0  # the target-mark channel holds nothing yet


def test_presence_marks_only_agents_on_the_field() -> None:
    sim = make_sim(n_agents=2, n_targets=2, n_mines=0, patch_radius=1, presence=True, presence_evaporation=0.25,
                   **MEDIUM)
    sim.set_layout(0, mines=[], starts=[(3, 1), (3, 3)], targets=[(4, 1), (8, 8)])
    _step(sim, E, E)  # agent 0 arrives and leaves the field at (4, 1)
    assert sim.presence.eps[0, 1, 4] == 0.0 and sim.presence.eps[0, 3, 4] == 1.0
    _step(sim, E, E)
    assert sim.presence.eps[0, 3, 4] == 0.75  # 1 x (1 - 0.25), no diffusion into (4, 2) or (5, 3)
    assert sim.presence.eps[0, 2, 4] == 0.0


def test_with_pheromone_off_the_patch_columns_are_there_and_zero() -> None:
    sim = make_sim(n_agents=2, n_targets=2, n_mines=0, patch_radius=1, presence=True, **{**MEDIUM, "pheromone": False})
    sim.set_layout(0, mines=[], starts=[(3, 1), (3, 3)], targets=[(4, 1), (8, 8)])
    for _ in range(3):
        obs, _, _ = _step(sim, E, E)
        assert obs.shape[-1] == 30 + 2 + 18
        assert not obs[0, :, 32:].any()


def test_the_new_knobs_are_validated_naming_the_knob() -> None:
    with pytest.raises(ValueError, match=r"^presence needs patch_radius >= 1"):
        MinefieldConfig.from_kwargs(presence=True)
    with pytest.raises(ValueError, match=r"^patch_radius must be an integer in 0..sense_range \(here 0..5\), got 6$"):
        MinefieldConfig.from_kwargs(patch_radius=6)
    with pytest.raises(ValueError, match=r"^presence_evaporation must be a number in \(0, 1\], got 0$"):
        MinefieldConfig.from_kwargs(presence_evaporation=0)
    with pytest.raises(ValueError, match=r"^presence must be true or false, got 1$"):
        MinefieldConfig.from_kwargs(presence=1)
    with pytest.raises(ValueError, match=r"^deposit must be one of 'arrival', 'trail', 'path', got 'ant'$"):
        MinefieldConfig.from_kwargs(deposit="ant")


# ---------------------------------------------------------------------------- properties
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), radius=st.integers(1, 3), deposit=st.sampled_from(["arrival", "path"]),
       fade=st.floats(0.05, 1.0), n_agents=st.integers(1, 4))
def test_patch_centres_and_paths_agree_with_the_world(seed: int, radius: int, deposit: str, fade: float,
                                                      n_agents: int) -> None:
    """Along random walks: the patch's centre is the level at the agent's own cell (both channels); a live
    agent's presence centre is 1; on an arrival under ``path`` every cell the agent visited holds at least
    eps_0, and under ``arrival`` its target does."""
    sim = make_sim(size=7, n_agents=n_agents, n_mines=3, patch_radius=radius, presence=True,
                   presence_evaporation=fade, deposit=deposit, sense_range=3, **{**MEDIUM, "evaporation": 0.3})
    sim.reset(seed)
    rng = np.random.default_rng(seed)
    visited = [[(int(sim.core.x[0, k]), int(sim.core.y[0, k]))] for k in range(n_agents)]
    centre = radius * (2 * radius + 1) + radius
    c = sim.config
    for _ in range(c.max_steps):
        active = sim.core.active[0].copy()
        obs, _, res = sim.step(rng.integers(0, 8, (1, n_agents)))
        for k in range(n_agents):
            x, y = int(sim.core.x[0, k]), int(sim.core.y[0, k])
            if active[k]:
                visited[k].append((x, y))
            start = 30 + c.id_dim
            assert obs[0, k, start + centre] == np.float32(sim.field.eps[0, y, x] / c.eps_max)
            assert obs[0, k, start + c.patch_cells + centre] == np.float32(sim.presence.eps[0, y, x])
            if res.otherwise[0, k]:
                assert sim.presence.eps[0, y, x] == 1.0
            if res.outcome[0, k] == 1:
                marked = visited[k] if deposit == "path" else visited[k][-1:]
                assert all(sim.field.eps[0, cy, cx] >= c.eps_0 for cx, cy in marked)
        if res.world_done[0]:
            break


def test_the_pheromone_shade_is_a_log_scale_that_shows_faint_tails() -> None:
    from sb3_pcdqn.envs.render import pheromone_shade

    eps = np.array([10.0, 1.0, 1e-2, 1e-5, 1e-6, 0.0])  # eps_max 10: 0, 1, 3, 6, 7 decades below it, then the floor
    assert pheromone_shade(eps, 0.0, 10.0).tolist() == pytest.approx([1.0, 5 / 6, 3 / 6, 0.0, 0.0, 0.0])
    assert pheromone_shade(np.array([0.5, 0.6]), 0.5, 10.0)[0] == 0.0  # at eps_min: no shade
