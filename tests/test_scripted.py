"""The scripted baseline: a fixed rule of each agent's own current observation row, and nothing else.

Hand-made rows check each part of the rule (docs/baselines.md); property tests check that the actions are a
function of the rows alone (the same row gives the same action in any batch, any world, with no simulator
at hand); a short run checks it plays a grid as a learner does and is strong on the paper's task.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_pcdqn.baselines.scripted import ScriptedPolicy
from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
from sb3_pcdqn.experiments.schema.grid_file import parse_grid
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Scripted

N, E, S, W = 0, 2, 4, 6
CONFIG = MinefieldConfig(pheromone=False)  # the paper's task: 4 agents, 16 x 16, one-hot ids
LAYOUT = ObservationLayout.of(CONFIG)


def _row(target=(0, 0), obstacles=(), agents=(), last=None, agent_id=0, attractor=None) -> np.ndarray:
    """An observation row: ``target`` (dx, dy) in cells, ``obstacles``/``agents`` as {ray: distance}."""
    row = np.zeros(CONFIG.obs_dim, dtype=np.float32)
    for ray, r in dict(obstacles).items():
        row[ray] = 1.0 / r
    for ray, r in dict(agents).items():
        row[8 + ray] = 1.0 / r
    row[16:18] = np.array(target) / (CONFIG.size - 1)
    if attractor is not None:
        row[18:20] = np.array(attractor) / CONFIG.sense_range
        row[20:22] = 0.5, 1.0
    if last is not None:
        row[22 + last] = 1.0
    row[30 + agent_id] = 1.0
    return row


def _act(*rows: np.ndarray) -> list[int]:
    return scripted_actions(np.stack(rows), LAYOUT).tolist()


def test_it_heads_for_its_target_and_around_a_mine() -> None:
    assert _act(_row(target=(0, 5))) == [N]
    assert _act(_row(target=(3, 3))) == [1]  # NE
    assert _act(_row(target=(-4, 0))) == [W]
    # a mine on the next cell north: the two diagonals are as near; clockwise of the goal wins (NE)
    assert _act(_row(target=(0, 5), obstacles={N: 1})) == [1]
    assert _act(_row(target=(0, 5), obstacles={N: 1, 1: 1})) == [7]  # NW
    assert _act(_row(target=(0, 5), obstacles={N: 2})) == [N]  # two cells away: not yet in the way


def test_it_keeps_clear_of_the_cells_seen_agents_could_take() -> None:
    # an agent two cells north could step onto the cell north; one cell NE could too
    assert _act(_row(target=(0, 5), agents={N: 2}))[0] != N
    assert _act(_row(target=(0, 5), agents={1: 1}))[0] not in (N, 1)
    # head-on, two cells apart: every cell ahead is contested, so each steps aside to its own right
    # (clockwise of its goal): the first (heading east) to (0, -1), the second (heading west, two cells
    # east of it) to (2, 1); they pass on opposite sides
    east, west = _act(_row(target=(6, 0), agents={E: 2}), _row(target=(-6, 0), agents={W: 2}))
    assert (east, west) == (S, N)
    # its own target is safe to step on (arrivals never collide), whoever is near it
    assert _act(_row(target=(0, 1), agents={N: 2})) == [N]


def test_without_a_target_it_follows_the_attractor_then_explores() -> None:
    hidden = (0, 0)
    assert _act(_row(target=hidden, attractor=(3, -3))) == [3]  # SE, to the attractor
    assert _act(_row(target=hidden, last=E)) == [E]  # on along its last move
    assert _act(_row(target=hidden, last=E, obstacles={E: 1}))[0] != E
    first = _act(*[_row(target=hidden, agent_id=i) for i in range(4)])
    assert first == [1, 3, 5, 7]  # the first move spreads the team by id


def test_turn5_turns_towards_the_best_move() -> None:
    config = MinefieldConfig(pheromone=False, actions="turn5")
    layout = ObservationLayout.of(config)
    row = _row(target=(5, 0), last=N)  # heading north, target east: turn right 90 degrees (action 4)
    assert scripted_actions(row[None], layout).tolist() == [4]
    row = _row(target=(0, -5), last=N)  # target behind: the sharpest turn it has
    assert scripted_actions(row[None], layout).tolist()[0] in (0, 4)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), order=st.permutations(range(16)))
def test_the_actions_are_a_function_of_each_row_alone(seed: int, order: list[int]) -> None:
    """The same rows in another order, alone or in another world's batch give the same actions: nothing but
    the row is read."""
    env = make_minefield_vec_env(n_worlds=4, seed=seed, pheromone=False)
    obs = env.reset()
    for _ in range(3):
        obs, *_ = env.step(scripted_actions(obs, LAYOUT))
    together = scripted_actions(obs, LAYOUT)
    assert scripted_actions(obs[order], LAYOUT).tolist() == together[order].tolist()
    assert [int(scripted_actions(obs[i : i + 1], LAYOUT)[0]) for i in range(16)] == together.tolist()


def test_the_baseline_reads_no_simulator() -> None:
    """The rule's module imports no world (only the config's sizes and the compass), and the baseline acts
    with its env taken away."""
    source = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "baselines" / "scripted_policy.py"
    imported = [(node.module, [a.name for a in node.names]) for node in ast.walk(ast.parse(source.read_text()))
                if isinstance(node, ast.ImportFrom)]
    assert ("sb3_pcdqn.envs.core", ["DX", "DY"]) in imported
    allowed = ("__future__", "dataclasses", "functools", "sb3_pcdqn.envs.config", "sb3_pcdqn.envs.core",
               "sb3_pcdqn.envs.neighbours")
    assert all(module in allowed for module, _ in imported), imported
    tables = source.parent.parent / "envs" / "neighbours.py"  # the sonar tables it shares with the observation
    assert [node.module for node in ast.walk(ast.parse(tables.read_text())) if isinstance(node, ast.ImportFrom)] == [
        "__future__", "functools", "sb3_pcdqn.envs.core"]
    assert ("sb3_pcdqn.envs.core", ["DX", "DY"]) == next(i for i in imported if i[0] == "sb3_pcdqn.envs.core")
    env = make_minefield_vec_env(n_worlds=2, seed=0, pheromone=False)
    policy = ScriptedPolicy("MlpPolicy", env)
    obs = env.reset()
    expected = scripted_actions(obs, LAYOUT)
    policy.env = None  # type: ignore[assignment]
    assert policy.act(obs).tolist() == expected.tolist()


def test_it_is_a_scripted_entry_of_the_registry_and_plays_a_grid_run(tmp_path) -> None:
    from sb3_pcdqn.experiments.running.runner import run_one

    assert isinstance(LEARNERS["scripted"], Scripted) and not LEARNERS["scripted"].has_network
    run = parse_grid({"name": "s", "env": {"pheromone": False}, "train": {"trials": 200, "interval": 100},
                      "variants": {"scripted": {"learner": "scripted"}}}).runs()[0]
    info = run_one(run, tmp_path / "run")
    assert info["trials"] == 200 and (tmp_path / "run" / "DONE").is_file()
    assert info["last_interval"]["rates"]["arrived"] >= 0.97  # the paper's task: about 99.5% over 2000 trials


@pytest.mark.parametrize("knobs", [{"pheromone": False}, {"patch_radius": 2, "presence": True},
                                   {"target_visibility": "radius", "target_radius": 3, "lambda_": 0.0}])
def test_it_plays_every_observation_layout(knobs) -> None:
    env = make_minefield_vec_env(n_worlds=2, seed=3, **knobs)
    layout = ObservationLayout.of(env.config)
    obs = env.reset()
    for _ in range(40):
        actions = scripted_actions(obs, layout)
        assert actions.shape == (env.num_envs,) and ((0 <= actions) & (actions < env.config.n_actions)).all()
        obs, *_ = env.step(actions)


def _intervals(cells: dict[str, dict[int, float]]) -> pd.DataFrame:
    """A one-interval table: variant -> {seed: final success}."""
    rows = [{"run_id": f"{v}__seed={s}", "variant": v, "seed": s, "interval": 0, "trial_start": 0, "trial_end": 99,
             "success": x, "hit_mine": 0.0, "timeout": 1.0 - x, "collision": 0.0, "mean_team_return": 0.0,
             "accumulated_return": 0.0} for v, seeds in cells.items() for s, x in seeds.items()]
    return pd.DataFrame(rows)


def test_the_summary_shares_a_cell_s_success_with_the_scripted_policy_on_its_own_observation(tmp_path) -> None:
    """``final_success_vs_scripted``: the cell's mean final success over the seeds it shares with the scripted
    cell of the same observation, divided by the scripted cell's; a scripted cell of another observation (the
    medium on) is not the reference of a learner without it, whatever their rewards."""
    import yaml

    from sb3_pcdqn.experiments.reports.ceiling import reference_layouts
    from sb3_pcdqn.experiments.reports.report import summary_markdown, summary_table

    (tmp_path / "grid.yaml").write_text(yaml.safe_dump({"env": {"size": 8}, "variants": {
        "d3qn": {"env": {"pheromone": False, "sigma": 0.5}}, "pcdqn": {"env": {"evaporation": 0.3}},
        "scripted": {"learner": "scripted", "env": {"pheromone": False, "evaporation": 0.9}},
        "scripted_pcdqn": {"learner": "scripted", "env": {"evaporation": 0.3}},
        "planner": {"learner": "planner"}}}))
    references = reference_layouts(tmp_path)
    assert set(references) == {"planner", "scripted"}
    table = _intervals({"d3qn": {0: 0.6, 1: 0.8}, "pcdqn": {0: 0.9, 1: 0.9, 2: 0.3},
                        "scripted": {0: 0.8, 1: 0.8}, "scripted_pcdqn": {0: 1.0, 1: 0.8},
                        "planner": {0: 1.0, 1: 1.0}})
    summary = summary_table(table, references).set_index("variant")
    assert summary.loc["d3qn", "final_success_vs_scripted"] == pytest.approx(1.4 / 1.6)
    assert summary.loc["pcdqn", "final_success_vs_scripted"] == pytest.approx(1.8 / 1.8)  # seeds 0, 1 only
    assert summary.loc["scripted", "final_success_vs_scripted"] == pytest.approx(1.0)
    assert summary.loc["d3qn", "final_success_vs_planner"] == pytest.approx(0.7)
    header = summary_markdown(summary.reset_index()).splitlines()[0]
    assert header.endswith("| of the planner's success | of the scripted policy's success |")


def test_a_scripted_variant_plays_the_learner_s_task_with_its_gamma_and_grid_yaml_keeps_it() -> None:
    """``extends`` a shaped learner's variant: its env, and the potential_gamma the learner's gamma sets (the
    64x64 shaped task is valid only at it), none of its algo keys; the resolved grid.yaml gives the same runs."""
    data = {"name": "g", "env": {"reward": "shaped", "size": 8, "n_mines": 3, "max_steps": 20},
            "train": {"trials": 10, "interval": 5},
            "variants": {"learn": {"env": {"sigma": 0.01}, "algo": {"gamma": 0.97, "batch_size": 8}},
                         "script": {"extends": "learn", "learner": "scripted"}}}
    grid = parse_grid(data)
    learn, script = grid.runs()
    assert (script.learner, dict(script.algo), script.env.sigma) == ("scripted", {}, 0.01)
    assert script.env.potential_gamma == learn.env.potential_gamma == 0.97
    again = parse_grid(grid.to_dict())
    assert [r.to_dict() for r in again.runs()] == [r.to_dict() for r in grid.runs()]
    with pytest.raises(Exception, match="does not apply to learner 'scripted'"):
        parse_grid({**data, "variants": {**data["variants"], "script": {"extends": "learn", "learner": "scripted",
                                                                         "algo": {"gamma": 0.9}}}})
