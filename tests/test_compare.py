"""``sb3-pcdqn compare``: cells of grid reports against a reference, checked against hand computation."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from cli_helpers import CLI

from sb3_pcdqn.experiments.reports.compare import compare, load_cell, markdown

T_975_1 = 12.706204736174707  # scipy.stats.t.ppf(0.975, 1)
SD_PAIR = 0.1 * math.sqrt(2)  # sample sd (ddof 1) of two values 0.2 apart

# variant -> run -> (success per interval of 100 trials, accumulated return at the end)
CURVES = {
    "ref": {"r0": ([0.0, 0.5, 0.8, 1.0], 10.0), "r1": ([0.2, 0.4, 0.6, 0.8], 20.0)},
    "x": {"x0": ([0.5, 1.0, 0.9, 0.9], 4.0), "x1": ([0.5, 1.0, 0.5, 0.7], 6.0)},
}


def _write_intervals(folder: Path, curves: dict, with_variant: bool = True) -> Path:
    rows = []
    for variant, runs in curves.items():
        for seed, (run_id, (success, final_return)) in enumerate(runs.items()):
            for i, value in enumerate(success):
                row = {"run_id": run_id, **({"variant": variant} if with_variant else {}), "seed": seed,
                       "interval": i, "trial_start": 100 * i, "trial_end": 100 * (i + 1), "success": value,
                       "hit_mine": 1 - value, "timeout": 0.0, "collision": 0.0, "mean_team_return": 0.0,
                       "accumulated_return": final_return * (i + 1) / len(success)}
                rows.append(row)
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(folder / "intervals.csv", index=False)
    return folder


def test_compare_matches_hand_computation(tmp_path: Path) -> None:
    folder = _write_intervals(tmp_path / "g", CURVES)
    table = compare([(f"{folder}:ref", load_cell(f"{folder}:ref")), (f"{folder}:x", load_cell(f"{folder}:x"))])
    ref, x = table.to_dict("records")
    assert ref["seeds"] == 2 and x["seeds"] == 2
    # finals: ref [1.0, 0.8], x [0.9, 0.7]
    assert ref["final_success_mean"] == pytest.approx(0.9)
    half = T_975_1 * SD_PAIR / math.sqrt(2)
    assert (ref["final_success_mean_ci_low"], ref["final_success_mean_ci_high"]) == pytest.approx((0.0, 1.0))  # clipped
    assert half == pytest.approx(1.27062, abs=1e-5)
    assert x["final_success_mean"] == pytest.approx(0.8)
    assert ref["diff_mean"] == 0 and math.isnan(ref["p_value"])
    assert x["diff_mean"] == pytest.approx(-0.1)
    # resampled means: each cell's takes 3 values with mass 1/4, 1/2, 1/4, so the difference is -0.3 or
    # +0.1 with mass 1/16 each (> 2.5%): the percentile interval is exactly [-0.3, +0.1]
    assert (x["diff_mean_ci_low"], x["diff_mean_ci_high"]) == pytest.approx((-0.3, 0.1))
    # Mann-Whitney, 2 vs 2: U = 1 (0.9 > 0.8 only); exact P(U <= 1) = 2/6, two-sided 2/3
    assert x["p_value"] == pytest.approx(2 / 3)
    # the last half of the intervals (2 and 3): ref means 0.9 and 0.7, sds 0.1414 and 0.1414
    assert ref["late_success"] == pytest.approx(0.8)
    assert ref["late_std"] == pytest.approx(SD_PAIR)
    # x: means 0.9 and 0.6, sds 0 and 0.1414
    assert x["late_success"] == pytest.approx(0.75)
    assert x["late_std"] == pytest.approx(SD_PAIR / 2)
    # mean curves: ref 0.1, 0.45, 0.7, 0.9 -> peak at 400; x 0.5, 1.0, 0.7, 0.8 -> peak at 200
    assert (ref["peak_success"], ref["peak_trial"]) == (pytest.approx(0.9), 400)
    assert (x["peak_success"], x["peak_trial"]) == (pytest.approx(1.0), 200)
    assert ref["final_return"] == pytest.approx(15.0)
    assert x["final_return"] == pytest.approx(5.0)


def test_compare_labels_name_the_mean_and_its_t_ci_and_the_bootstrap_ci_of_the_difference(tmp_path: Path) -> None:
    folder = _write_intervals(tmp_path / "g", CURVES)
    table = compare([(f"{folder}:ref", load_cell(f"{folder}:ref")), (f"{folder}:x", load_cell(f"{folder}:x"))])
    assert list(table.columns) == [
        "cell", "seeds", "final_success_mean", "final_success_mean_ci_low", "final_success_mean_ci_high",
        "diff_mean", "diff_mean_ci_low", "diff_mean_ci_high", "p_value", "late_success", "late_std",
        "peak_success", "peak_trial", "final_return"]
    header = markdown(table).splitlines()[0].strip("| ").split(" | ")
    assert header[2:4] == ["final success, mean [95% t CI]", "diff of means vs first [95% bootstrap CI]"]
    assert not any("IQM" in h for h in header)
    # x: mean 0.8 with its t CI 0.8 -+ 1.27 clipped to [0, 1]; difference of means -0.1, bootstrap [-0.3, +0.1]
    assert markdown(table).splitlines()[3].split(" | ")[2:4] == ["80.0 [0.0, 100.0]", "-10.0 [-30.0, +10.0]"]


def test_a_folder_alone_names_its_only_cell(tmp_path: Path) -> None:
    solo = _write_intervals(tmp_path / "solo", {"ref": CURVES["ref"]}, with_variant=False)
    assert len(load_cell(str(solo))) == 8
    both = _write_intervals(tmp_path / "both", CURVES)
    with pytest.raises(ValueError, match="names 2 cells"):
        load_cell(str(both))
    with pytest.raises(ValueError, match="no variant 'nope'"):
        load_cell(f"{both}:nope")
    with pytest.raises(ValueError, match="no .*intervals.csv"):
        load_cell(str(tmp_path / "missing"))


def test_cli_prints_the_table_and_writes_the_csv(tmp_path: Path) -> None:
    folder = _write_intervals(tmp_path / "g", CURVES)
    out = tmp_path / "compare.csv"
    done = subprocess.run(CLI + ["compare", f"{folder}:ref", f"{folder}:x", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("| cell | seeds | final success, mean [95% t CI] | diff of means vs first [95% ")
    assert lines[3].startswith(f"| {folder}:x | 2 | 80.0 [") and "| -10.0 [-30.0, +10.0] | 0.667 |" in lines[3]
    assert list(pd.read_csv(out)["cell"]) == [f"{folder}:ref", f"{folder}:x"]
    bad = subprocess.run(CLI + ["compare", f"{folder}:nope"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [f"sb3-pcdqn compare: error: {folder}:nope: no variant 'nope' in "
                                               f"{folder / 'intervals.csv'}"]


def test_metric_compares_another_rate_under_its_own_names(tmp_path: Path) -> None:
    folder = _write_intervals(tmp_path / "g", CURVES)  # hit_mine = 1 - success in every interval
    cells = [(f"{folder}:ref", load_cell(f"{folder}:ref")), (f"{folder}:x", load_cell(f"{folder}:x"))]
    table = compare(cells, metric="hit_mine")
    assert "final_hit_mine_mean" in table.columns and "late_hit_mine" in table.columns
    assert "final_success_mean" not in table.columns
    ref, x = table.to_dict("records")
    # finals: ref 1 - [1.0, 0.8] = [0.0, 0.2], x 1 - [0.9, 0.7] = [0.1, 0.3]
    assert (ref["final_hit_mine_mean"], x["final_hit_mine_mean"]) == pytest.approx((0.1, 0.2))
    assert x["diff_mean"] == pytest.approx(0.1)
    assert (x["diff_mean_ci_low"], x["diff_mean_ci_high"]) == pytest.approx((-0.1, 0.3))  # the mirror of -0.3..0.1
    # last half: ref [0.2, 0.0] and [0.4, 0.2] -> 0.2; the mean curve 0.9, 0.55, 0.3, 0.1 peaks first
    assert ref["late_hit_mine"] == pytest.approx(0.2)
    assert (ref["peak_hit_mine"], ref["peak_trial"]) == (pytest.approx(0.9), 100)
    text = markdown(table, "hit_mine").splitlines()
    assert text[0].startswith("| cell | seeds | final hit mine, mean [95% t CI] |")
    assert text[3].split(" | ")[2:4] == ["20.0 [0.0, 100.0]", "+10.0 [-10.0, +30.0]"]
    with pytest.raises(ValueError, match=r"^metric must be one of success, collision, hit_mine, timeout, got 'x'$"):
        compare(cells, metric="x")
    done = subprocess.run(CLI + ["compare", f"{folder}:ref", f"{folder}:x", "--metric", "hit_mine"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[3].startswith(f"| {folder}:x | 2 | 20.0 [")
