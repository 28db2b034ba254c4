"""``target_visibility`` and ``target_radius``: when an agent observes the offset to its own target
(observation columns 16-17, docs/environment.md, Observation), by hand and as a property."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_step_rules import E, make_sim, step

from sb3_pcdqn.envs.config import MinefieldConfig

OFFSET = slice(16, 18)


def _sims(**knobs):
    """The same hand-drawn layout under the three visibilities: one agent at (1, 1), its target at (4, 3),
    a 9x9 field (offsets are divided by size - 1 = 8), no mines."""
    sims = [make_sim(n_mines=0, target_visibility=v, **knobs) for v in ("always", "radius", "never")]
    for sim in sims:
        sim.core.set_layout(0, mines=[], starts=[(1, 1)], targets=[(4, 3)])
    return sims


def test_always_observes_the_offset_as_the_paper_does() -> None:
    always, _, _ = _sims(target_radius=3)
    assert always.observe()[0, 0, OFFSET].tolist() == [3 / 8, 2 / 8]


def test_radius_hides_the_target_beyond_it_and_shows_it_within() -> None:
    always, radius, _ = _sims(target_radius=3)
    assert radius.observe()[0, 0, OFFSET].tolist() == [0.0, 0.0]  # distance sqrt(13) = 3.61 > 3
    obs_a, _, _ = step(always, E)
    obs_r, _, _ = step(radius, E)  # now at (2, 1): distance sqrt(8) = 2.83 <= 3
    assert obs_r[0, 0, OFFSET].tolist() == obs_a[0, 0, OFFSET].tolist() == [2 / 8, 2 / 8]


def test_the_radius_is_inclusive_and_euclidean() -> None:
    for radius, seen in ((4, True), (3, False)):  # (1, 1) to (4, 3): 3.61 cells; Chebyshev would say 3
        _, sim, _ = _sims(target_radius=radius)
        assert sim.observe()[0, 0, OFFSET].tolist() == ([3 / 8, 2 / 8] if seen else [0.0, 0.0])
    sim = make_sim(n_mines=0, target_visibility="radius", target_radius=3)
    sim.core.set_layout(0, mines=[], starts=[(1, 1)], targets=[(4, 1)])  # exactly 3 cells
    assert sim.observe()[0, 0, OFFSET].tolist() == [3 / 8, 0.0]


def test_never_hides_it_everywhere_and_changes_no_other_column() -> None:
    always, _, never = _sims()
    for _ in range(3):
        a, n = always.observe(), never.observe()
        assert n[0, 0, OFFSET].tolist() == [0.0, 0.0]
        assert np.array_equal(np.delete(a, [16, 17], axis=-1), np.delete(n, [16, 17], axis=-1))
        step(always, E)
        step(never, E)


def test_radius_zero_never_shows_an_active_agent_its_target() -> None:
    sim = make_sim(n_mines=0, target_visibility="radius", target_radius=0)
    sim.core.set_layout(0, mines=[], starts=[(3, 3)], targets=[(4, 3)])
    assert sim.observe()[0, 0, OFFSET].tolist() == [0.0, 0.0]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), radius=st.integers(0, 12), agents=st.integers(1, 6))
def test_radius_observes_exactly_the_targets_within_it(seed: int, radius: int, agents: int) -> None:
    """On random layouts: columns 16-17 under ``radius`` are those of ``always`` where the own target lies
    within the radius and 0 elsewhere; every other column is the same."""
    knobs = dict(size=12, n_agents=agents, n_targets=1, n_mines=10, min_start_distance=0, pheromone=False)
    always = make_sim(**knobs)
    hidden = make_sim(target_visibility="radius", target_radius=radius, **knobs)
    for sim in (always, hidden):
        sim.core.reset(seed)
    a, h = always.observe()[0], hidden.observe()[0]
    core = always.core
    d = np.hypot(core.own_target_x[0] - core.x[0], core.own_target_y[0] - core.y[0])
    within = d <= radius
    assert np.array_equal(h[:, 16:18], np.where(within[:, None], a[:, 16:18], 0.0))
    assert np.array_equal(np.delete(a, [16, 17], axis=-1), np.delete(h, [16, 17], axis=-1))


def test_bad_visibility_knobs_are_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match=r"^target_visibility must be one of 'always', 'radius', 'never', got 'x'$"):
        MinefieldConfig.from_kwargs(target_visibility="x")
    for bad in (-1, 257, 2.5, True):
        with pytest.raises(ValueError, match=r"^target_radius must be an integer in \[0, 256\]"):
            MinefieldConfig.from_kwargs(target_radius=bad)


def test_an_unknown_knob_names_the_close_known_ones() -> None:
    with pytest.raises(ValueError, match=r"^unknown minefield knob\(s\) 'target_visiblity'; did you mean "
                                         r"(\w+, )*target_visibility(, \w+)*\? \(the \d+ knobs: MinefieldConfig's"):
        MinefieldConfig.from_kwargs(target_visiblity="never")
    with pytest.raises(ValueError, match=r"'rho'; did you mean evaporation\?"):  # the paper's symbol
        MinefieldConfig.from_kwargs(rho=0.5)
