"""The grid and tune files shipped in sb3_pcdqn/grids/ are valid and expand to the documented runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from sb3_pcdqn.experiments.grid_file import load_grid
from sb3_pcdqn.experiments.tune_config import load_tune

GRIDS = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids"


@pytest.mark.parametrize(("name", "n_runs"), [("smoke", 4), ("paper", 90), ("tan2008", 9), ("scale", 108),
                                            ("findings", 40)])
def test_shipped_grid_expands(name: str, n_runs: int) -> None:
    runs = load_grid(GRIDS / f"{name}.yaml").runs()
    assert len(runs) == n_runs
    assert len({r.run_id for r in runs}) == n_runs


def test_paper_grid_is_the_papers_setup() -> None:
    runs = load_grid(GRIDS / "paper.yaml").runs()
    variants = sorted({r.cell["variant"] for r in runs})
    assert variants == sorted(["dqn", "ddqn", "dueling", "per", "d3qn_per", "pcdqn", "sb3_dqn", "qrdqn", "planner"])
    assert {(r.env["n_agents"], r.env["size"], r.env["n_mines"], r.train.trials) for r in runs} == {(4, 16, 15, 2000)}
    assert sorted({r.seed for r in runs}) == list(range(10))
    pheromone = {r.cell["variant"]: r.env["pheromone"] for r in runs}
    assert pheromone["pcdqn"] and not any(v for k, v in pheromone.items() if k != "pcdqn")
    learners = {r.cell["variant"]: r.learner for r in runs}
    assert learners["sb3_dqn"] == "sb3_dqn" and learners["qrdqn"] == "qrdqn" and learners["dqn"] == "pcdqn"
    assert learners["planner"] == "planner"


def test_every_reproduction_grid_has_its_planner_ceiling_on_the_same_layouts() -> None:
    from sb3_pcdqn.experiments.ceiling import LAYOUT_KNOBS

    for name in ("paper", "tan2008", "scale"):
        runs = load_grid(GRIDS / f"{name}.yaml").runs()
        planned = {(tuple(r.env[k] for k in LAYOUT_KNOBS), r.seed) for r in runs if r.learner == "planner"}
        for run in runs:
            assert (tuple(run.env[k] for k in LAYOUT_KNOBS), run.seed) in planned, (name, run.run_id)


def test_shipped_tune_file_searches_the_papers_knobs() -> None:
    tune = load_tune(GRIDS / "tune.yaml")
    names = {p.name for p in tune.params}
    assert {"env.sigma", "env.lambda_", "env.beta", "env.evaporation", "env.c"} <= names
    assert tune.seeds == (0, 1) and tune.objective_trials == 500 and tune.base.train.trials == 2000
