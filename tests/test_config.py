"""Bad knobs are a ``ValueError`` that names the knob and its allowed range, before any world is built.

Checked through the three public entry points: ``make_minefield_vec_env(**knobs)``,
``MinefieldParallelEnv(**knobs)`` and ``MinefieldConfig.from_kwargs(**knobs)``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import sb3_pcdqn
from sb3_pcdqn import MinefieldConfig, MinefieldParallelEnv
from sb3_pcdqn.envs.core import MinefieldCore
from sb3_pcdqn.envs.placement import Placement

ENTRY_POINTS: dict[str, Callable[..., Any]] = {
    "make_minefield_vec_env": lambda **kw: sb3_pcdqn.make_minefield_vec_env(**kw),
    "MinefieldParallelEnv": lambda **kw: MinefieldParallelEnv(**kw),
    "MinefieldConfig.from_kwargs": lambda **kw: MinefieldConfig.from_kwargs(**kw),
}
ENV_ENTRY_POINTS = {k: v for k, v in ENTRY_POINTS.items() if k != "MinefieldConfig.from_kwargs"}

# (id, knobs, regex naming the knob, regex for the allowed range)
BAD_KNOBS: list[tuple[str, dict[str, Any], str, str]] = [
    ("n_mines-cannot-fit", dict(size=4, n_agents=4, n_targets=1, n_mines=12, min_start_distance=0),
     r"\bn_mines\b", r"\b11\b"),
    # agents + targets alone overflow the field: the error must blame them, not n_mines=0
    ("agents-and-targets-cannot-fit", dict(size=2, n_agents=3, n_targets=2, n_mines=0, min_start_distance=0),
     r"\bn_agents\b|\bn_targets\b", r"at most|<=|\b4\b"),
    ("size-1", dict(size=1), r"\bsize\b", r">= ?2|at least 2|\[2,"),
    ("size-0", dict(size=0), r"\bsize\b", r">= ?2|at least 2|\[2,"),
    ("size-negative", dict(size=-3), r"\bsize\b", r">= ?2|at least 2|\[2,"),
    ("n_agents-0", dict(n_agents=0), r"\bn_agents\b", r">= ?1|at least 1|\[1,"),
    ("n_targets-gt-n_agents", dict(n_agents=4, n_targets=5), r"\bn_targets\b", r"n_agents|1\.\.4|\[1, ?4\]"),
    ("n_targets-0", dict(n_targets=0), r"\bn_targets\b", r"n_agents|1\.\.4|\[1, ?4\]"),
    ("evaporation-0", dict(evaporation=0), r"\bevaporation\b", r"\(0, ?1\]"),
    ("evaporation-0.0", dict(evaporation=0.0), r"\bevaporation\b", r"\(0, ?1\]"),
    ("evaporation-negative", dict(evaporation=-0.1), r"\bevaporation\b", r"\(0, ?1\]"),
    ("evaporation-1.5", dict(evaporation=1.5), r"\bevaporation\b", r"\(0, ?1\]"),
    ("diffusion-negative", dict(diffusion=-0.1), r"\bdiffusion\b", r"\[0, ?1\]"),
    ("diffusion-1.5", dict(diffusion=1.5), r"\bdiffusion\b", r"\[0, ?1\]"),
    ("c-0", dict(c=0.0), r"^c\b", r"\(0, ?inf\)|> ?0"),
    ("c-negative", dict(c=-0.25), r"^c\b", r"\(0, ?inf\)|> ?0"),
    ("sigma-negative", dict(sigma=-0.1), r"\bsigma\b", r"\[0, ?1\]"),
    ("sigma-1.1", dict(sigma=1.1), r"\bsigma\b", r"\[0, ?1\]"),
    ("lambda_-negative", dict(lambda_=-0.1), r"\blambda_", r"\[0, ?1\]"),
    ("lambda_-1.1", dict(lambda_=1.1), r"\blambda_", r"\[0, ?1\]"),
    ("beta-negative", dict(beta=-0.1), r"\bbeta\b", r"\[0, ?1\]"),
    ("beta-1.1", dict(beta=1.1), r"\bbeta\b", r"\[0, ?1\]"),
    ("actions-unknown", dict(actions="north"), r"\bactions\b", r"compass8.*turn5|turn5.*compass8"),
    ("deposit-unknown", dict(deposit="everywhere"), r"\bdeposit\b", r"arrival.*trail|trail.*arrival"),
    ("attractor_rule-unknown", dict(attractor_rule="softmax"), r"\battractor_rule\b",
     r"argmax.*proportional|proportional.*argmax"),
    ("attractor_reward-unknown", dict(attractor_reward="linear"), r"\battractor_reward\b",
     r"paper.*potential|potential.*paper"),
    ("potential_gamma-1.5", dict(potential_gamma=1.5), r"\bpotential_gamma\b", r"\[0, ?1\]"),
    ("id_encoding-unknown", dict(id_encoding="binary"), r"\bid_encoding\b", r"onehot.*scalar|scalar.*onehot"),
    ("eps_0-gt-eps_max", dict(eps_0=11.0, eps_max=10.0), r"\beps_0\b", r"eps_max|\b10"),
    ("eps_0-0", dict(eps_0=0.0), r"\beps_0\b", r"\(0,"),
    ("eps_min-eq-eps_max", dict(eps_min=10.0, eps_max=10.0), r"\beps_max\b", r"eps_min"),
    ("eps_min-gt-eps_max", dict(eps_min=5.0, eps_max=3.0), r"\beps_max\b", r"eps_min"),
    ("eps_min-negative", dict(eps_min=-1.0), r"\beps_min\b", r"\[0,|>= ?0"),
    ("min_start_distance-gt-size-1", dict(size=4, n_mines=0, min_start_distance=4), r"\bmin_start_distance\b",
     r"size-1|size - 1|0\.\.3|\[0, ?3\]"),
    ("min_start_distance-negative", dict(min_start_distance=-1), r"\bmin_start_distance\b",
     r"size-1|size - 1|0\.\.15|\[0, ?15\]"),
    ("unknown-knob-mines", dict(mines=3), r"\bmines\b", r"n_mines"),
    ("unknown-knob-rho", dict(rho=0.5), r"\brho\b", r"evaporation"),
    ("size-float", dict(size=2.5), r"\bsize\b", r"integer"),
    ("size-float-integral", dict(size=16.0), r"\bsize\b", r"integer"),
    ("n_agents-str", dict(n_agents="4"), r"\bn_agents\b", r"integer"),
    ("n_mines-bool", dict(n_mines=True), r"\bn_mines\b", r"integer"),
    ("pheromone-str", dict(pheromone="yes"), r"\bpheromone\b", r"true|false|bool"),
    ("pheromone-int", dict(pheromone=1), r"\bpheromone\b", r"true|false|bool"),
    ("evaporation-str", dict(evaporation="0.5"), r"\bevaporation\b", r"\(0, ?1\]"),
    ("sigma-nan", dict(sigma=float("nan")), r"\bsigma\b", r"\[0, ?1\]"),
    # found by tests/test_fuzz.py: an int beyond every float was an OverflowError
    ("sigma-huge-int", dict(sigma=10**400), r"\bsigma\b", r"\[0, ?1\]"),
    ("potential_gamma-huge-int", dict(potential_gamma=-(10**400)), r"\bpotential_gamma\b", r"\[0, ?1\]"),
    # ... and sizes whose world could never be built (memory): upper bounds
    ("size-huge", dict(size=100_000), r"\bsize\b", r"\[2, 256\]"),
    ("sense_range-huge", dict(sense_range=100_000), r"\bsense_range\b", r"\[1, 256\]"),
    ("n_agents-huge", dict(size=64, n_agents=2000, n_targets=2000, n_mines=0), r"\bn_agents\b", r"\[1, 1024\]"),
    # ... and a trial length no run needs, which made an evaluation of a saved config run for ever
    ("max_steps-huge", dict(max_steps=1_000_000_000), r"^max_steps\b", r"\[1, 10000\]"),
    ("max_steps-just-beyond", dict(max_steps=10_001), r"^max_steps\b", r"\[1, 10000\]"),
    ("max_steps-0", dict(max_steps=0), r"^max_steps\b", r"\[1, 10000\]"),
    # ... and a choice knob given an array (it compared equal element-wise, and was taken)
    ("actions-array", dict(actions=np.array(["compass8"])), r"\bactions\b", r"compass8.*turn5"),
]

# a field on which start-to-target distance 3 can (almost) never be met: on 4x4 the target must sit
# on the rim and all 4 starts on the far rows/columns (about 0.3 % of draws succeed)
CROWDED = dict(size=4, n_agents=8, n_targets=1, n_mines=0, min_start_distance=3)  # 7 cells at most are far enough


@pytest.fixture(autouse=True)
def _no_world_is_built(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any layout placement during these tests fails loudly (validation must come first)."""

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("a world layout was built before the knobs were validated")

    monkeypatch.setattr(MinefieldCore, "_place", refuse, raising=False)
    monkeypatch.setattr(MinefieldCore, "_set_layout", refuse, raising=False)


@pytest.mark.parametrize("entry", list(ENTRY_POINTS), ids=list(ENTRY_POINTS))
@pytest.mark.parametrize(("knobs", "name_re", "range_re"), [c[1:] for c in BAD_KNOBS], ids=[c[0] for c in BAD_KNOBS])
def test_bad_knob_raises_value_error_naming_knob_and_range(entry: str, knobs: dict, name_re: str,
                                                           range_re: str) -> None:
    with pytest.raises(ValueError, match=name_re) as info:
        ENTRY_POINTS[entry](**knobs)
    assert re.search(range_re, str(info.value)), f"range missing from: {info.value}"


@pytest.mark.parametrize("entry", list(ENV_ENTRY_POINTS), ids=list(ENV_ENTRY_POINTS))
def test_crowded_field_min_start_distance_raises(entry: str) -> None:
    with pytest.raises(ValueError, match=r"\bmin_start_distance\b"):
        ENV_ENTRY_POINTS[entry](seed=0, **CROWDED)


def test_crowded_field_min_start_distance_raises_for_core() -> None:
    config = MinefieldConfig.from_kwargs(**CROWDED)
    with pytest.raises(ValueError, match=r"\bmin_start_distance\b"):
        MinefieldCore(config, n_worlds=1, seed=0)


@pytest.mark.parametrize("n_worlds", [0, -1, 1.5, True, 10**9, 10**400])
def test_bad_n_worlds_raises(n_worlds: Any) -> None:
    with pytest.raises(ValueError, match=r"\bn_worlds\b"):
        sb3_pcdqn.make_minefield_vec_env(n_worlds=n_worlds, seed=0)


@pytest.mark.parametrize("seed", [-1, 1.5, True, 2**63, 2**70])
def test_bad_seed_raises(seed: Any) -> None:
    # found by tests/test_fuzz.py: a seed of 64 bits or more was an OverflowError
    with pytest.raises(ValueError, match=r"^seed must be an integer in \[0, 2\*\*63 - 1\] or None"):
        sb3_pcdqn.make_minefield_vec_env(seed=seed)


@pytest.mark.parametrize("entry", list(ENTRY_POINTS), ids=list(ENTRY_POINTS))
@pytest.mark.parametrize("knobs", [dict(actions="x" * 5000), dict(sigma="a\nb" * 1000), dict(size=10**5000),
                                   dict(pheromone=[[[[[1]]]]] * 100), dict(colour_of_the_field_knob="x" * 5000)],
                         ids=["long-string", "lines", "long-int", "nested", "long-unknown-name"])
def test_bad_knob_message_is_one_short_line(entry: str, knobs: dict) -> None:
    # found by tests/test_fuzz.py: the messages repeated the whole value
    with pytest.raises(ValueError) as info:
        ENTRY_POINTS[entry](**knobs)
    text = str(info.value)
    assert len(text.splitlines()) == 1 and len(text) < 400, text


def test_n_worlds_is_not_a_parallel_env_knob() -> None:
    with pytest.raises(ValueError, match=r"\bn_worlds\b"):
        MinefieldParallelEnv(n_worlds=2)


def test_near_counts_match_the_whole_field_count() -> None:
    """The crowded-field placement counts the cells too near a target in closed form (no size^2 arrays)."""
    for size in range(2, 10):
        cells = np.arange(size * size)
        for distance in range(size):
            layout = Placement(MinefieldConfig.from_kwargs(size=size, n_agents=1, n_mines=0,
                                                           min_start_distance=distance))
            cheb = np.maximum(np.abs(cells[None] % size - cells[:, None] % size),
                              np.abs(cells[None] // size - cells[:, None] // size))
            assert (layout.near_count(cells) == (cheb < distance).sum(axis=1)).all(), (size, distance)


# found by tests/test_fuzz.py: greedy one-by-one starts could fill every cell far enough from a pending
# agent's target, and the placement gave up with a RuntimeError (here 39 of 200 seeds within 6 trials)
GREEDY_DEAD_END = dict(size=5, n_agents=6, n_targets=2, n_mines=0, min_start_distance=3, max_steps=1)


def test_crowded_starts_that_reach_a_dead_end_start_over(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.undo()  # placement is allowed here
    config = MinefieldConfig.from_kwargs(**GREEDY_DEAD_END)
    for seed in range(40):
        core = MinefieldCore(config, n_worlds=2, seed=seed)
        core.reset(seed)
        for _ in range(6):
            for w in range(2):
                starts = list(zip(core.x[w].tolist(), core.y[w].tolist()))
                targets = list(zip(core.target_x[w].tolist(), core.target_y[w].tolist()))
                assert len(set(starts + targets)) == len(starts) + len(targets)
                for i, (x, y) in enumerate(starts):
                    tx, ty = targets[i % config.n_targets]
                    assert max(abs(x - tx), abs(y - ty)) >= config.min_start_distance
            core.next_trial(np.arange(2))


def test_a_crowded_large_team_is_placed_quickly(monkeypatch: pytest.MonkeyPatch) -> None:
    # found by tests/test_fuzz.py: counting the room of every target over every cell took 42 s and 10 GB here
    monkeypatch.undo()
    env = sb3_pcdqn.make_minefield_vec_env(n_worlds=1, seed=0, size=64, n_agents=200, n_targets=200, n_mines=0)
    assert env.reset().shape[0] == 200


VALID_EDGES: list[tuple[str, dict[str, Any]]] = [
    ("smallest-field", dict(size=2, n_agents=1, n_targets=1, n_mines=0, min_start_distance=1)),
    ("rho-1", dict(evaporation=1.0)),
    ("diffusion-0", dict(diffusion=0.0)),
    ("diffusion-1", dict(diffusion=1.0)),
    ("weights-0", dict(sigma=0.0, lambda_=0.0, beta=0.0)),
    ("weights-1", dict(sigma=1.0, lambda_=1.0, beta=1.0)),
    ("eps_0-eq-eps_max", dict(eps_0=10.0, eps_max=10.0)),
    ("mines-fill-the-field", dict(size=4, n_agents=4, n_targets=1, n_mines=11, min_start_distance=0)),
    ("min_start_distance-size-1", dict(size=4, n_agents=1, n_mines=0, min_start_distance=3)),
    ("one-target-each", dict(n_agents=4, n_targets=4)),
    ("max_steps-at-the-bound", dict(max_steps=10_000)),
]


@pytest.mark.parametrize("entry", list(ENTRY_POINTS), ids=list(ENTRY_POINTS))
@pytest.mark.parametrize("knobs", [c[1] for c in VALID_EDGES], ids=[c[0] for c in VALID_EDGES])
def test_valid_edge_cases_construct(entry: str, knobs: dict) -> None:
    obj = ENTRY_POINTS[entry](**knobs)
    config = obj if isinstance(obj, MinefieldConfig) else obj.config
    for key, value in knobs.items():
        assert getattr(config, key) == value


@pytest.mark.parametrize("knobs", [c[1] for c in VALID_EDGES], ids=[c[0] for c in VALID_EDGES])
def test_valid_edge_cases_reset_and_step(knobs: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.undo()  # placement is allowed here
    env = sb3_pcdqn.make_minefield_vec_env(n_worlds=2, seed=0, **knobs)
    obs = env.reset()
    assert obs.shape == (env.num_envs, env.observation_space.shape[0])
    core = env.sim.core
    S = env.config.size
    for w in range(2):
        cells = list(zip(core.mine_x[w].tolist(), core.mine_y[w].tolist()))
        cells += list(zip(core.x[w].tolist(), core.y[w].tolist()))
        cells += list(zip(core.target_x[w].tolist(), core.target_y[w].tolist()))
        assert len(set(cells)) == len(cells)
        assert all(0 <= x < S and 0 <= y < S for x, y in cells)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.integers(0, env.action_space.n, env.num_envs))
