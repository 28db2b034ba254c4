"""Add the planner's ceiling to this folder: the 10 planner runs of ``grids/paper.yaml``, run alone after the
80 learner runs here, appended to ``intervals.csv``, and the planner variant added to ``grid.yaml``.

Run from the repository root after ``sb3-pcdqn grid PLANNER.yaml --out DIR`` (``PLANNER.yaml`` is
``grids/paper.yaml`` with ``variant: [planner]``), as ``python reports/paper/packed/add_planner.py DIR``;
then ``sb3-pcdqn report reports/paper/packed`` rebuilds the summary (with its ``final_success_vs_planner``
column) and the plots. A trial's layout depends on the seed, the world and the trial's number only, so the
planner's runs played the same trials as the learners' runs of the same seeds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import yaml

from sb3_pcdqn.experiments.reports.intervals import FLOAT_FORMAT, read_intervals

HERE = Path(__file__).resolve().parent


def main(planner_dir: Path) -> int:
    old = read_intervals(HERE / "intervals.csv")
    new = read_intervals(planner_dir / "intervals.csv")
    if list(old.columns) != list(new.columns) or set(new["variant"]) != {"planner"}:
        print(f"{planner_dir}/intervals.csv is not the planner runs of this grid", file=sys.stderr)
        return 1
    if "planner" in set(old["variant"]):
        print("intervals.csv already has the planner's runs", file=sys.stderr)
        return 1
    grid = yaml.safe_load((HERE / "grid.yaml").read_text())
    planned = yaml.safe_load((planner_dir / "grid.yaml").read_text())
    grid["variants"]["planner"] = planned["variants"]["planner"]
    grid["grid"]["variant"] = [*grid["grid"]["variant"], "planner"]
    merged = pd.concat([old, new], ignore_index=True)
    merged.to_csv(HERE / "intervals.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    (HERE / "grid.yaml").write_text(yaml.safe_dump(grid, sort_keys=False))
    print(f"intervals.csv: {new['run_id'].nunique()} planner runs added, {merged['run_id'].nunique()} runs in all")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
