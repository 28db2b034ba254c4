"""Report of a grid folder: a fake grid written by hand, checked against numbers computed by hand."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
import yaml
from matplotlib.figure import Figure

from sb3_pcdqn.experiments.reports import report
from sb3_pcdqn.experiments.reports.intervals import interval_table, load_runs, read_intervals
from sb3_pcdqn.experiments.reports.report import has_finished_runs, summary_markdown, summary_table, write_report

HEADER = "trial,world,steps,arrived,hit_mine,collision,timeout,team_return"

# (arrived, hit_mine, collision, timeout, team_return) per trial; n_agents = 2, interval = 2
TRIALS = {
    ("dqn", 0): [(0, 1, 0, 1, -1.0), (1, 0, 1, 0, 0.5), (1, 1, 0, 0, 0.0),
                 (2, 0, 0, 0, 2.0), (2, 0, 0, 0, 2.0), (2, 0, 0, 0, 2.0)],
    ("dqn", 1): [(2, 0, 0, 0, 1.5), (2, 0, 0, 0, 2.5), (0, 2, 0, 0, -2.0),
                 (1, 0, 0, 1, 0.0), (2, 0, 0, 0, 1.0), (1, 0, 1, 0, 0.5)],
    ("pcdqn", 0): [(1, 0, 0, 1, 0.0), (1, 1, 0, 0, -0.5), (2, 0, 0, 0, 1.0),
                   (2, 0, 0, 0, 1.0), (2, 0, 0, 0, 1.0), (1, 0, 1, 0, 0.25)],
    # never reaches 90%; a 7th trial makes a partial last interval, which is dropped
    ("pcdqn", 1): [(0, 0, 0, 2, -1.0), (1, 0, 0, 1, -0.5), (1, 0, 1, 0, 0.0),
                   (1, 1, 0, 0, -0.5), (2, 0, 0, 0, 1.0), (1, 0, 0, 1, 0.5), (2, 0, 0, 0, 9.0)],
}

# hand computation: per interval (success, hit_mine, timeout, collision, mean_team_return, accumulated_return)
EXPECTED_INTERVALS = {
    ("dqn", 0): [(0.25, 0.25, 0.25, 0.25, -0.25, -0.5), (0.75, 0.25, 0.0, 0.0, 1.0, 1.5),
                 (1.0, 0.0, 0.0, 0.0, 2.0, 5.5)],
    ("dqn", 1): [(1.0, 0.0, 0.0, 0.0, 2.0, 4.0), (0.25, 0.5, 0.25, 0.0, -1.0, 2.0),
                 (0.75, 0.0, 0.0, 0.25, 0.75, 3.5)],
    ("pcdqn", 0): [(0.5, 0.25, 0.25, 0.0, -0.25, -0.5), (1.0, 0.0, 0.0, 0.0, 1.0, 1.5),
                   (0.75, 0.0, 0.0, 0.25, 0.625, 2.75)],
    ("pcdqn", 1): [(0.25, 0.0, 0.75, 0.0, -0.75, -1.5), (0.5, 0.25, 0.0, 0.25, -0.25, -2.0),
                   (0.75, 0.0, 0.25, 0.0, 0.75, -0.5)],
}


def _write_run(root: Path, run_id: str, variant: str, seed: int, rows: list[tuple], done: bool = True) -> None:
    folder = root / "runs" / run_id
    folder.mkdir(parents=True)
    config = {
        "name": "fake", "run_id": run_id, "cell": {"variant": variant, "env.n_agents": 2}, "seed": seed,
        "learner": variant, "env": {"n_agents": 2, "size": 8}, "algo": {"gamma": 0.9},
        "train": {"trials": len(rows), "interval": 2},
    }
    (folder / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    lines = [HEADER] + [f"{i},{i % 2},{10 + i},{a},{h},{c},{t},{r}" for i, (a, h, c, t, r) in enumerate(rows)]
    (folder / "trials.csv").write_text("\n".join(lines) + "\n")
    if done:
        (folder / "DONE").write_text("")


@pytest.fixture
def grid(tmp_path: Path) -> Path:
    # run ids do not sort like the cells, so the test also checks load_runs' ordering
    for k, ((variant, seed), rows) in enumerate(reversed(TRIALS.items())):
        _write_run(tmp_path, f"run{k:02d}", variant, seed, rows)
    _write_run(tmp_path, "run99", "dqn", 2, [(0, 0, 0, 2, -5.0)] * 4, done=False)  # unfinished: ignored
    return tmp_path


def test_load_runs_ignores_unfinished_and_sorts_by_cell_then_seed(grid: Path) -> None:
    runs = load_runs(grid)
    assert [(r.cell["variant"], r.seed) for r in runs] == [("dqn", 0), ("dqn", 1), ("pcdqn", 0), ("pcdqn", 1)]
    assert all(r.interval == 2 and r.n_agents == 2 for r in runs)
    assert runs[0].cell == {"variant": "dqn", "env.n_agents": 2}


def test_cells_follow_the_order_of_the_folders_grid_yaml(grid: Path) -> None:
    (grid / "grid.yaml").write_text("grid:\n  variant: [pcdqn, dqn]\n  seed: [0, 1]\n")
    runs = load_runs(grid)
    assert [(r.cell["variant"], r.seed) for r in runs] == [("pcdqn", 0), ("pcdqn", 1), ("dqn", 0), ("dqn", 1)]
    assert list(summary_table(interval_table(runs))["variant"]) == ["pcdqn", "dqn"]


def test_intervals_csv_matches_hand_computation(grid: Path) -> None:
    write_report(grid)
    table = pd.read_csv(grid / "intervals.csv")
    assert list(table.columns) == [
        "run_id", "variant", "env.n_agents", "seed", "interval", "trial_start", "trial_end",
        "success", "hit_mine", "timeout", "collision", "mean_team_return", "accumulated_return",
    ]
    assert len(table) == 12  # 4 runs x 3 complete intervals; pcdqn seed 1's 7th trial is dropped
    assert (table["env.n_agents"] == 2).all()
    for (variant, seed), expected in EXPECTED_INTERVALS.items():
        rows = table[(table["variant"] == variant) & (table["seed"] == seed)]
        assert rows["interval"].tolist() == [0, 1, 2]
        assert rows["trial_start"].tolist() == [0, 2, 4]
        assert rows["trial_end"].tolist() == [2, 4, 6]
        got = rows[["success", "hit_mine", "timeout", "collision", "mean_team_return", "accumulated_return"]]
        np.testing.assert_allclose(got.to_numpy(), np.array(expected), atol=1e-12, err_msg=f"{variant} {seed}")


def test_summary_csv_matches_hand_computation(grid: Path) -> None:
    write_report(grid)
    summary = pd.read_csv(grid / "summary.csv")
    assert list(summary.columns) == [
        "variant", "env.n_agents", "seeds", "trials_to_90", "seeds_at_90", "final_success_iqm",
        "final_success_iqm_ci_low", "final_success_iqm_ci_high", "final_hit_mine", "final_collision", "final_timeout",
        "final_team_return", "final_success_vs_planner", "final_success_vs_scripted",
    ]
    dqn, pcdqn = (summary[summary["variant"] == v].iloc[0] for v in ("dqn", "pcdqn"))
    assert dqn["seeds"] == 2 and pcdqn["seeds"] == 2
    # dqn: seeds reach 90% at trial_end 6 and 2 -> median 4
    assert dqn["trials_to_90"] == 4
    assert dqn["seeds_at_90"] == 2 and pcdqn["seeds_at_90"] == 1
    # pcdqn: seed 0 at 4, seed 1 never -> the median (4 + inf) / 2 falls on a never -> empty
    assert math.isnan(pcdqn["trials_to_90"])
    # final success [1.0, 0.75]: trim_mean cuts floor(0.25 * 2) = 0 values, so the plain mean
    assert dqn["final_success_iqm"] == pytest.approx(0.875)
    assert pcdqn["final_success_iqm"] == pytest.approx(0.75)
    # the bootstrap IQMs of 2 seeds are 0.75, 0.875 or 1.0 with mass 1/4, 1/2, 1/4
    assert (dqn["final_success_iqm_ci_low"], dqn["final_success_iqm_ci_high"]) == pytest.approx((0.75, 1.0))
    assert (pcdqn["final_success_iqm_ci_low"], pcdqn["final_success_iqm_ci_high"]) == pytest.approx((0.75, 0.75))
    assert (dqn["final_hit_mine"], dqn["final_collision"], dqn["final_timeout"]) == pytest.approx((0, 0.125, 0))
    assert (pcdqn["final_hit_mine"], pcdqn["final_collision"], pcdqn["final_timeout"]) == pytest.approx(
        (0, 0.125, 0.125))
    assert dqn["final_team_return"] == pytest.approx(1.375)
    assert pcdqn["final_team_return"] == pytest.approx(0.6875)
    assert summary["final_success_vs_planner"].isna().all()  # no planner in this grid


def test_success_as_a_share_of_the_planner_s_on_the_same_layouts(grid: Path) -> None:
    """With pcdqn declared the planner in grid.yaml: dqn's final success [1.0, 0.75] over the planner's
    [0.75, 0.75] on seeds 0 and 1 is 1.75 / 1.5; a variant whose layouts differ gets no share."""
    (grid / "grid.yaml").write_text("env: {size: 8}\nvariants:\n  dqn: {}\n  pcdqn: {learner: planner}\n")
    write_report(grid)
    summary = pd.read_csv(grid / "summary.csv").set_index("variant")
    assert summary.loc["dqn", "final_success_vs_planner"] == pytest.approx(1.75 / 1.5)
    assert summary.loc["pcdqn", "final_success_vs_planner"] == pytest.approx(1.0)
    assert "of the planner's success" in (grid / "summary.md").read_text()
    layouts_differ = "env: {size: 8}\nvariants:\n  dqn: {env: {n_mines: 3}}\n  pcdqn: {learner: planner}\n"
    (grid / "grid.yaml").write_text(layouts_differ)
    write_report(grid)
    summary = pd.read_csv(grid / "summary.csv").set_index("variant")
    assert math.isnan(summary.loc["dqn", "final_success_vs_planner"])


def _fake_intervals(cells: dict[str, list[list[float]]]) -> pd.DataFrame:
    """An interval table (interval size 100) from per-seed success curves."""
    rows = []
    for variant, seeds in cells.items():
        for seed, curve in enumerate(seeds):
            for i, success in enumerate(curve):
                rows.append({"run_id": f"{variant}-{seed}", "variant": variant, "seed": seed, "interval": i,
                             "trial_start": 100 * i, "trial_end": 100 * (i + 1), "success": success,
                             "hit_mine": 1 - success, "timeout": 0.0, "collision": 0.0,
                             "mean_team_return": success, "accumulated_return": 0.0})
    return pd.DataFrame(rows)


def test_summary_iqm_of_four_seeds_and_its_bootstrap_ci() -> None:
    finals = [0.5, 0.6, 0.9, 1.0]
    summary = summary_table(_fake_intervals({"a": [[0.0, f] for f in finals]})).iloc[0]
    # trim_mean(x, 0.25) with 4 seeds drops floor(0.25 * 4) = 1 value from each end: (0.6 + 0.9) / 2
    assert summary["final_success_iqm"] == pytest.approx(0.75)
    low, high = summary["final_success_iqm_ci_low"], summary["final_success_iqm_ci_high"]
    assert min(finals) <= low <= summary["final_success_iqm"] <= high <= max(finals)
    assert low < high
    assert summary["final_hit_mine"] == pytest.approx(1 - np.mean(finals))


def test_trials_to_90_median_with_never_reaching_seeds() -> None:
    summary = summary_table(_fake_intervals({
        "one_never_of_3": [[0.95, 1.0], [0.5, 0.9], [0.1, 0.2]],  # 100, 200, never -> median 200
        "two_never_of_3": [[0.95, 1.0], [0.1, 0.2], [0.1, 0.2]],  # 100, never, never -> never
        "one_never_of_4": [[0.95, 1.0], [0.95, 1.0], [0.5, 0.9], [0.1, 0.2]],  # (100 + 200) / 2 = 150
        "two_never_of_4": [[0.95, 1.0], [0.5, 0.9], [0.1, 0.2], [0.1, 0.2]],  # (200 + never) / 2 -> never
        "dips_later": [[0.9, 0.5]],  # the first interval counts even if success drops after it
    })).set_index("variant")["trials_to_90"]
    assert summary["one_never_of_3"] == 200
    assert math.isnan(summary["two_never_of_3"])
    assert summary["one_never_of_4"] == 150
    assert math.isnan(summary["two_never_of_4"])
    assert summary["dips_later"] == 100


def test_two_reports_are_byte_identical_and_pngs_are_valid(grid: Path) -> None:
    paths = write_report(grid)
    first = {key: paths[key].read_bytes() for key in ("intervals", "summary")}
    again = write_report(grid)
    assert again == paths
    assert {key: again[key].read_bytes() for key in ("intervals", "summary")} == first
    for key in ("fig8", "fig9"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = matplotlib.image.imread(paths[key])
        assert image.shape[0] > 200 and image.shape[1] > 200
    assert not list(grid.glob(".*.tmp-*"))  # no temporary file left behind


def test_interval_table_drops_a_partial_interval_and_shorter_runs(grid: Path) -> None:
    runs = load_runs(grid)
    table = interval_table(runs)
    assert table.groupby("run_id").size().tolist() == [3, 3, 3, 3]
    assert interval_table([]).empty


def test_no_finished_runs_raises(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no finished runs"):
        write_report(tmp_path)
    _write_run(tmp_path, "r0", "dqn", 0, TRIALS[("dqn", 0)], done=False)
    with pytest.raises(ValueError, match="no finished runs"):
        write_report(tmp_path)


def test_counts_that_do_not_sum_to_n_agents_are_rejected(tmp_path: Path) -> None:
    _write_run(tmp_path, "r0", "dqn", 0, [(1, 0, 0, 0, 0.0)] * 2)
    with pytest.raises(ValueError, match="n_agents"):
        load_runs(tmp_path)


# --- labels: every interval names the statistic it belongs to ----------------------------------------------


def test_summary_labels_name_the_iqm_and_its_bootstrap_ci(grid: Path) -> None:
    write_report(grid)
    columns = pd.read_csv(grid / "summary.csv").columns
    assert [c for c in columns if c.startswith("final_success")] == [
        "final_success_iqm", "final_success_iqm_ci_low", "final_success_iqm_ci_high", "final_success_vs_planner",
        "final_success_vs_scripted"]
    header = (grid / "summary.md").read_text().splitlines()[0].split(" | ")
    assert "final success, IQM [95% bootstrap CI]" in header
    assert not any("CI" in h and ("mean" in h or "t CI" in h) for h in header)
    first = (grid / "summary.md").read_text().splitlines()[2]
    assert "| 87.5% [75.0, 100.0] |" in first  # dqn: IQM 0.875, bootstrap CI [0.75, 1.0]


def test_plot_titles_say_the_bands_are_t_cis_of_the_mean(grid: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    titles: list[str] = []

    def keep_titles(fig: Figure, path: str | Path) -> Path:
        titles.extend(ax.get_title() for ax in fig.axes)
        return Path(path)

    monkeypatch.setattr(report, "save_figure", keep_titles)
    report.plot_accumulated_reward(interval_table(load_runs(grid)), grid / "fig9.png")
    assert titles == ["accumulated reward (mean over seeds, 95% t CI)"]


# --- a report rebuilt from intervals.csv alone ------------------------------------------------------------

REBUILT = ("summary", "summary_md", "fig8", "fig9")

# team returns with more digits than the CSV keeps (%.10g): a summary of the unrounded intervals would
# differ in its last digits from one of intervals.csv
LONG_RETURNS = {("dqn", 0): 1 / 3, ("dqn", 1): 2 / 7, ("pcdqn", 0): 1 / 9, ("pcdqn", 1): math.pi}


@pytest.fixture
def long_grid(tmp_path: Path) -> Path:
    for k, ((variant, seed), rows) in enumerate(TRIALS.items()):
        extra = LONG_RETURNS[(variant, seed)]
        longer = [(*row[:4], row[4] + extra * (i + 1)) for i, row in enumerate(rows)]
        _write_run(tmp_path, f"run{k:02d}", variant, seed, longer)
    return tmp_path


@pytest.mark.parametrize("fixture", ["grid", "long_grid"])
def test_report_from_intervals_is_byte_identical_to_the_report_of_the_runs(
        fixture: str, request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> None:
    folder: Path = request.getfixturevalue(fixture)
    (folder / "grid.yaml").write_text("grid:\n  variant: [pcdqn, dqn]\n")  # an order only the runs' report knows
    of_runs = write_report(folder)
    expected = {key: of_runs[key].read_bytes() for key in ("intervals", *REBUILT)}
    shutil.rmtree(folder / "runs")
    (folder / "grid.yaml").unlink()
    for key in REBUILT:
        of_runs[key].unlink()
    assert not has_finished_runs(folder)

    rebuilt = write_report(folder, from_intervals=True)
    assert rebuilt == {key: of_runs[key] for key in REBUILT}  # intervals.csv is read, not written
    assert {key: rebuilt[key].read_bytes() for key in REBUILT} == {key: expected[key] for key in REBUILT}
    assert (folder / "intervals.csv").read_bytes() == expected["intervals"]
    assert pd.read_csv(folder / "summary.csv")["variant"].tolist() == ["pcdqn", "dqn"]

    elsewhere = tmp_path_factory.mktemp("dest")
    again = write_report(folder, elsewhere, from_intervals=True)
    assert {key: again[key].read_bytes() for key in REBUILT} == {key: expected[key] for key in REBUILT}
    assert sorted(p.name for p in elsewhere.iterdir()) == sorted(of_runs[key].name for key in REBUILT)


def test_has_finished_runs(grid: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    assert has_finished_runs(grid)
    empty = tmp_path_factory.mktemp("empty")
    assert not has_finished_runs(empty)
    _write_run(empty, "r0", "dqn", 0, TRIALS[("dqn", 0)], done=False)
    assert not has_finished_runs(empty)


GOOD_HEADER = ("run_id,variant,seed,interval,trial_start,trial_end,success,hit_mine,timeout,collision,"
               "mean_team_return,accumulated_return")
GOOD_ROW = "r0,dqn,0,0,0,2,0.5,0.5,0,0,1.0,2.0"


@pytest.mark.parametrize(("text", "reason"), [
    (None, "no such file"),
    ("", "not a readable CSV file"),
    (b"\xff\xfe\x00garbage\n\x00", "not a readable CSV file"),
    ('run_id,"seed\n', "not a readable CSV file"),
    (GOOD_HEADER + "\n", "no intervals"),
    (GOOD_HEADER.replace(",success", "") + "\n" + GOOD_ROW.replace(",0.5,0.5", ",0.5") + "\n", "header is"),
    ("variant," + GOOD_HEADER.replace(",variant", "") + "\n" + "dqn,r0,0,0,0,2,0.5,0.5,0,0,1,2\n", "header is"),
    (GOOD_HEADER.replace("variant", "interval_size") + "\n" + GOOD_ROW + "\n", None),  # an axis may be any name ...
    (GOOD_HEADER.replace("variant", "final_success_iqm") + "\n" + GOOD_ROW + "\n", "clash"),  # ... not a column
    (GOOD_HEADER + "\n" + GOOD_ROW.replace(",0.5,0.5", ",half,0.5") + "\n", "column success"),
    (GOOD_HEADER + "\n" + GOOD_ROW.replace(",1.0,2.0", ",1.0,") + "\n", "column accumulated_return"),
    (GOOD_HEADER + "\n" + GOOD_ROW + "\n" + GOOD_ROW.replace("dqn,0,0,0,2", "dqn,1,1,2,4") + "\n", "more than one"),
])
def test_a_missing_or_malformed_intervals_csv_is_one_line_naming_it(
        tmp_path: Path, text: str | bytes | None, reason: str | None) -> None:
    path = tmp_path / "intervals.csv"
    if isinstance(text, bytes):
        path.write_bytes(text)
    elif text is not None:
        path.write_text(text)
    if reason is None:
        assert len(read_intervals(path)) == 1
        return
    for call in (lambda: read_intervals(path), lambda: write_report(tmp_path, from_intervals=True)):
        with pytest.raises(ValueError) as caught:
            call()
        message = str(caught.value)
        assert message.startswith(f"{path}: ") and reason in message, message
        assert "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if text is None else ["intervals.csv"])


def test_summary_markdown_of_a_rebuilt_report_matches_summary_table(grid: Path) -> None:
    write_report(grid)
    intervals = read_intervals(grid / "intervals.csv")
    assert (grid / "summary.md").read_text() == summary_markdown(summary_table(intervals))
