"""Put the rerun baselines (``baselines/intervals.csv``) in place of their old rows in ``intervals.csv``.

Run from the repository root after ``sb3-pcdqn grid reports/paper/baselines/baselines.yaml --out
reports/paper/baselines``: every row of a run of ``baselines/`` replaces the rows of the same run id
(``sb3_dqn__seed=S``, ``qrdqn__seed=S``), in the same place, so the other 60 runs and the order of the
file stay as they are. Then ``sb3-pcdqn report reports/paper`` rebuilds the summary and the plots.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from sb3_pcdqn.experiments.reports.intervals import FLOAT_FORMAT, read_intervals

HERE = Path(__file__).resolve().parent


def main() -> int:
    old = read_intervals(HERE / "intervals.csv")
    new = read_intervals(HERE / "baselines" / "intervals.csv")
    if list(old.columns) != list(new.columns):
        print(f"the columns differ: {list(old.columns)} and {list(new.columns)}", file=sys.stderr)
        return 1
    rerun = set(new["run_id"])
    if not rerun <= set(old["run_id"]):
        print(f"runs of baselines/ that intervals.csv does not have: {sorted(rerun - set(old['run_id']))}",
              file=sys.stderr)
        return 1
    pieces = []
    for run_id, rows in old.groupby("run_id", sort=False):
        pieces.append(new[new["run_id"] == run_id] if run_id in rerun else rows)
    merged = pd.concat(pieces, ignore_index=True)
    merged.to_csv(HERE / "intervals.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    print(f"intervals.csv: {len(rerun)} runs replaced, {merged['run_id'].nunique()} runs in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
