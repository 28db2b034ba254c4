"""The scaling report of a grid with an ``env.n_agents`` axis, against numbers computed by hand."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image
import pandas as pd
import pytest
import yaml
from matplotlib.figure import Figure

from sb3_pcdqn.experiments.reports import scaling
from sb3_pcdqn.experiments.reports.report import write_report

HEADER = "trial,world,steps,arrived,hit_mine,collision,timeout,team_return"
T_975_1 = 12.706204736174707  # scipy.stats.t.ppf(0.975, 1)

# run id -> (n_agents, pheromone, seed, n_worlds, trials as (arrived, hit, collision, timeout), wall_s, timesteps)
RUNS = {
    "a": (2, True, 0, 1, [(2, 0, 0, 0), (1, 0, 1, 0)], 10.0, 600),  # success 3/4; 60 agent-steps/s; 30 steps/s
    "b": (2, True, 1, 1, [(1, 1, 0, 0), (1, 0, 0, 1)], 20.0, 600),  # 2/4; 30; 15
    "c": (4, True, 0, 1, [(4, 0, 0, 0), (2, 2, 0, 0)], 10.0, 1200),  # 6/8; 120; 30
    "d": (4, True, 1, 2, [(4, 0, 0, 0), (4, 0, 0, 0)], 40.0, 2400),  # 8/8; 60; 60 / 8 slots = 7.5
    "e": (2, False, 0, 1, [(0, 0, 0, 2), (2, 0, 0, 0)], 5.0, 100),  # 2/4; 20; 10
}


def _write_run(root: Path, run_id: str, spec: tuple, timing: bool = True) -> None:
    n_agents, pheromone, seed, n_worlds, rows, wall, timesteps = spec
    folder = root / "runs" / run_id
    folder.mkdir(parents=True)
    config = {
        "name": "fake", "run_id": run_id, "seed": seed,
        "cell": {"variant": "f", "env.n_agents": n_agents, "env.pheromone": pheromone},
        "learner": "pcdqn", "env": {"n_agents": n_agents}, "algo": {},
        "train": {"trials": len(rows), "interval": 2, "n_worlds": n_worlds},
    }
    (folder / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    lines = [HEADER] + [f"{i},0,30,{a},{h},{c},{t},0.0" for i, (a, h, c, t) in enumerate(rows)]
    (folder / "trials.csv").write_text("\n".join(lines) + "\n")
    if timing:
        (folder / "run.json").write_text(json.dumps({"wall_time_s": wall, "timesteps": timesteps}))
    (folder / "DONE").write_text("")


@pytest.fixture
def grid(tmp_path: Path) -> Path:
    for run_id, spec in RUNS.items():
        _write_run(tmp_path, run_id, spec)
    return tmp_path


def test_scaling_csv_matches_hand_computation(grid: Path) -> None:
    paths = write_report(grid)
    table = pd.read_csv(paths["scaling"])
    assert list(table.columns) == ["variant", "env.n_agents", "env.pheromone", "seeds", "final_success_mean",
                                   "final_success_mean_ci_half_width", "wall_time_s", "agent_steps_per_s",
                                   "steps_per_s", "us_per_agent_step"]
    rows = {(r["env.n_agents"], bool(r["env.pheromone"])): r for r in table.to_dict("records")}
    half = T_975_1 * 0.25 / 2**0.5 / 2**0.5  # sd of two values 0.25 apart = 0.25 / sqrt 2; / sqrt(n = 2)
    assert rows[(2, True)]["seeds"] == 2
    assert rows[(2, True)]["final_success_mean"] == pytest.approx(0.625)
    assert rows[(2, True)]["final_success_mean_ci_half_width"] == pytest.approx(half)
    assert rows[(2, True)]["wall_time_s"] == pytest.approx(15.0)
    assert rows[(2, True)]["agent_steps_per_s"] == pytest.approx(45.0)
    assert rows[(2, True)]["steps_per_s"] == pytest.approx(22.5)
    assert rows[(2, True)]["us_per_agent_step"] == pytest.approx(1e6 / 45)
    assert rows[(4, True)]["final_success_mean"] == pytest.approx(0.875)
    assert rows[(4, True)]["final_success_mean_ci_half_width"] == pytest.approx(half)
    assert rows[(4, True)]["wall_time_s"] == pytest.approx(25.0)
    assert rows[(4, True)]["agent_steps_per_s"] == pytest.approx(90.0)
    assert rows[(4, True)]["steps_per_s"] == pytest.approx(18.75)
    assert rows[(2, False)]["seeds"] == 1
    assert rows[(2, False)]["final_success_mean"] == pytest.approx(0.5)
    assert rows[(2, False)]["final_success_mean_ci_half_width"] == 0.0
    assert rows[(2, False)]["agent_steps_per_s"] == pytest.approx(20.0)
    image = matplotlib.image.imread(paths["scaling_plot"])
    assert image.shape[0] > 300 and image.shape[1] > 600


def test_no_scaling_files_without_an_n_agents_axis(tmp_path: Path) -> None:
    for run_id in ("a", "b"):
        _write_run(tmp_path, run_id, RUNS[run_id])
    paths = write_report(tmp_path)
    assert "scaling" not in paths
    assert not (tmp_path / "scaling.csv").exists()


def test_a_run_without_timing_is_named(tmp_path: Path) -> None:
    _write_run(tmp_path, "a", RUNS["a"])
    _write_run(tmp_path, "c", RUNS["c"], timing=False)
    with pytest.raises(ValueError, match=r"runs/c: run.json"):
        write_report(tmp_path)
    assert not (tmp_path / "scaling.csv").exists()


def test_the_success_panel_says_mean_over_seeds_and_t_ci(grid: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    labels: list[str] = []

    def keep_labels(fig: Figure, path: str | Path) -> Path:
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        return Path(path)

    monkeypatch.setattr(scaling, "save_figure", keep_labels)
    write_report(grid)
    assert labels == ["final success (mean over seeds, 95% t CI)", "training agent-steps / s"]


def test_a_report_from_intervals_leaves_the_scaling_files_alone(grid: Path) -> None:
    paths = write_report(grid)
    before = {key: paths[key].read_bytes() for key in ("scaling", "scaling_plot", "summary")}
    for run_json in grid.glob("runs/*/run.json"):
        run_json.unlink()  # without them the scaling table cannot be made
    rebuilt = write_report(grid, from_intervals=True)
    assert sorted(rebuilt) == ["fig8", "fig9", "summary", "summary_md"]
    assert {key: paths[key].read_bytes() for key in before} == before
