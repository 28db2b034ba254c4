"""The planner ceiling of a grid report: which runs share layouts with a planner run, and each cell's
final success as a share of the planner's on those layouts (``summary.csv``'s ``final_success_vs_planner``).

A trial's layout depends on the seed, the world, the trial's number and the :data:`LAYOUT_KNOBS` only, so
a cell and a planner cell with the same layout knobs, the same values on every other grid axis and a seed
in common played the same trials of the same worlds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

__all__ = ["LAYOUT_KNOBS", "PlannerLayouts", "planner_layouts", "planner_shares"]

PlannerLayouts = tuple[set[str], dict[str, tuple[Any, ...]]]
"""The planner variants of a grid and every variant's layout key (:func:`planner_layouts`)."""

LAYOUT_KNOBS = ("size", "n_agents", "n_mines", "n_targets", "min_start_distance")
"""The env knobs that decide a trial's layout (with the seed, the world and the trial's number)."""


def planner_layouts(out_dir: str | Path) -> PlannerLayouts | None:
    """From a grid folder's ``grid.yaml``: its variants whose learner is ``planner``, and each variant's
    :data:`LAYOUT_KNOBS` (the grid's ``env`` under the variant's); None without a planner variant."""
    path = Path(out_dir) / "grid.yaml"
    if not path.is_file():
        return None
    try:
        grid = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError:
        return None
    variants = grid.get("variants") if isinstance(grid, dict) else None
    if not isinstance(variants, dict):
        return None
    top: dict[str, Any] = grid["env"] if isinstance(grid.get("env"), dict) else {}
    kinds, layouts = set(), {}
    for name, variant in variants.items():
        variant = variant if isinstance(variant, dict) else {}
        own: dict[str, Any] = variant["env"] if isinstance(variant.get("env"), dict) else {}
        env = {**top, **own}
        layouts[str(name)] = tuple(env.get(knob) for knob in LAYOUT_KNOBS)
        if variant.get("learner") == "planner":
            kinds.add(str(name))
    return (kinds, layouts) if kinds else None


def planner_shares(rows: list[dict[str, Any]], finals: list[dict[int, float]], axes: Sequence[str],
                   planners: PlannerLayouts) -> None:
    """Fill each row's ``final_success_vs_planner`` (rows and ``finals``, each seed's last-interval
    success, as :func:`~.report.summary_table` builds them): the mean final success over the seeds the row
    shares with the planner cell on the same layouts, divided by the planner's over those seeds."""
    kinds, layouts = planners
    others = [a for a in axes if a != "variant"]
    for row, final in zip(rows, finals):
        for candidate, planned in zip(rows, finals):
            if candidate["variant"] not in kinds or any(candidate[a] != row[a] for a in others):
                continue
            if layouts.get(candidate["variant"]) != layouts.get(row["variant"]):
                continue
            seeds = sorted(set(final) & set(planned))
            ceiling = sum(planned[s] for s in seeds)
            if seeds and ceiling > 0:
                row["final_success_vs_planner"] = sum(final[s] for s in seeds) / ceiling
            break
