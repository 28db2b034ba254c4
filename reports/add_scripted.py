"""Add the scripted baseline's runs to a committed report folder, then rebuild its summary and plots.

Run from the repository root: ``python reports/add_scripted.py reports/paper --jobs 2`` (any folder whose
``grid.yaml`` and ``intervals.csv`` a grid wrote). For every observation the folder's learners get (their
resolved env, less the reward's knobs; docs/baselines.md), one variant ``scripted_<learner variant>`` plays
the same layouts: the same seeds, axes and training length, through ``sb3-pcdqn grid`` in a temporary
folder. Its rows are appended to ``intervals.csv``, its variants to ``grid.yaml``, and the summary, with its
``final_success_vs_scripted`` column, and the plots are rebuilt from ``intervals.csv``
(``write_report(from_intervals=True)``). A folder that has scripted runs already is refused.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import yaml

from sb3_pcdqn.experiments.reports.ceiling import observation_key
from sb3_pcdqn.experiments.reports.intervals import FLOAT_FORMAT, read_intervals
from sb3_pcdqn.experiments.reports.report import write_report
from sb3_pcdqn.experiments.schema.grid_file import parse_grid
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Scripted


def scripted_grid(grid_yaml: dict) -> dict:
    """The grid of the scripted variants a report's grid needs: one per observation of its learner variants."""
    grid = parse_grid(grid_yaml, source="grid.yaml")
    axes = {axis: list(values) for axis, values in grid.axes.items() if axis != "variant"}
    variants: dict[str, dict] = {}
    seen: set[tuple] = set()
    for run in grid.runs():
        if isinstance(LEARNERS[run.learner], Scripted):
            continue
        key = (observation_key(run.env.to_dict()), tuple((a, run.cell[a]) for a in run.cell if a != "variant"))
        if key in seen:
            continue
        seen.add(key)
        name = f"scripted_{run.cell['variant']}"
        if name not in variants:  # the variant's env, less what the axes set
            env = {k: v for k, v in run.env.to_dict().items() if f"env.{k}" not in axes}
            variants[name] = {"learner": "scripted", "env": env}
    return {"name": f"{grid.name}_scripted", "env": {}, "train": dict(grid.train), "variants": variants,
            "grid": {"variant": list(variants), **axes}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    folder: Path = args.folder
    grid_yaml = yaml.safe_load((folder / "grid.yaml").read_text())
    old = read_intervals(folder / "intervals.csv")
    if any(v.get("learner") == "scripted" for v in grid_yaml["variants"].values()):
        print(f"{folder}/grid.yaml has scripted variants already", file=sys.stderr)
        return 1
    extra = scripted_grid(grid_yaml)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scripted.yaml"
        path.write_text(yaml.safe_dump(extra, sort_keys=False))
        out = Path(tmp) / "out"
        subprocess.run(["sb3-pcdqn", "grid", str(path), "--out", str(out), "--jobs", str(args.jobs),
                        "--no-progress"], check=True)
        new = read_intervals(out / "intervals.csv")
    if list(new.columns) != list(old.columns):
        print(f"the scripted runs' columns {list(new.columns)} are not {folder}'s {list(old.columns)}", file=sys.stderr)
        return 1
    merged = pd.concat([old, new], ignore_index=True)
    merged.to_csv(folder / "intervals.csv", index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    grid_yaml["variants"].update({name: {"learner": "scripted", "env": variant["env"], "algo": {}}
                                  for name, variant in extra["variants"].items()})
    if "variant" in grid_yaml.get("grid", {}):
        grid_yaml["grid"]["variant"] = [*grid_yaml["grid"]["variant"], *extra["variants"]]
    (folder / "grid.yaml").write_text(yaml.safe_dump(grid_yaml, sort_keys=False))
    write_report(folder, from_intervals=True)
    print(f"{folder}: {new['run_id'].nunique()} scripted runs in {len(extra['variants'])} variants added, "
          f"{merged['run_id'].nunique()} runs in all; summary and plots rebuilt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
