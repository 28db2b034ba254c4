"""The references of a grid report: each cell's final success as a share of the planner's (what the task
allows) and of the scripted policy's (what the same observation allows) on the same layouts, the
``summary.csv`` columns ``final_success_vs_planner`` and ``final_success_vs_scripted``.

A trial's layout depends on the seed, the world, the trial's number and the :data:`LAYOUT_KNOBS` only, so
a cell and a reference cell with the same layout knobs, the same values on every other grid axis and a seed
in common played the same trials of the same worlds. The planner reads the whole world, so the layout is
all it must share with a cell; the scripted policy reads the observation, so its cell must also share every
knob that shapes what an agent observes (:data:`REWARD_KNOBS` are the only ones it may differ in: the
reward changes what a learner learns, not what it sees; with the medium off, neither do :data:`MEDIUM_KNOBS`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.experiments.folders.run_folder import read_grid_file

__all__ = ["LAYOUT_KNOBS", "MEDIUM_KNOBS", "REFERENCES", "REWARD_KNOBS", "References", "observation_key",
           "reference_layouts", "reference_shares"]

LAYOUT_KNOBS = ("size", "n_agents", "n_mines", "n_targets", "min_start_distance")
"""The env knobs that decide a trial's layout (with the seed, the world and the trial's number)."""
REWARD_KNOBS = ("turn_penalty", "stop_penalty", "sigma", "lambda_", "beta", "attractor_reward", "potential_gamma",
                "reward", "timeout_penalty")
"""The env knobs that change the reward only: a scripted cell may differ from the cells it is matched with
in these."""
REFERENCES = {"planner": "final_success_vs_planner", "scripted": "final_success_vs_scripted"}
"""The reference learners and the summary column of each."""

References = dict[str, tuple[set[str], dict[str, tuple[Any, ...]]]]
"""Per reference learner: its variants in the grid and every variant's matching key (:func:`reference_layouts`)."""

MEDIUM_KNOBS = ("deposit", "evaporation", "diffusion", "eps_0", "eps_min", "eps_max", "gauss_a", "gauss_b", "c",
                "attractor_rule", "presence", "presence_evaporation", "patch_radius")
"""The knobs of the medium: with ``pheromone: false`` they change nothing an agent observes (the patch's
columns are then all 0)."""
_OBSERVED = tuple(k for k in MinefieldConfig.__dataclass_fields__ if k not in REWARD_KNOBS)


def observation_key(env: Mapping[str, Any]) -> tuple[Any, ...]:
    """What an agent of a run with the env knobs ``env`` (every knob) observes: each knob but the reward's, the
    medium's as None without the medium. Two runs with the same key observe alike."""
    moot = not env.get("pheromone", True)
    return tuple(None if moot and knob in MEDIUM_KNOBS else env.get(knob) for knob in _OBSERVED)


def reference_layouts(out_dir: str | Path) -> References:
    """From a grid folder's ``grid.yaml``: for each reference learner with a variant in the grid, those variants
    and every variant's key (its :data:`LAYOUT_KNOBS` for the planner; every knob but :data:`REWARD_KNOBS`
    for the scripted policy; the grid's ``env`` under the variant's, defaults for the rest); empty without."""
    grid = read_grid_file(out_dir)
    variants = grid.get("variants")
    if not isinstance(variants, dict):
        return {}
    top: dict[str, Any] = grid["env"] if isinstance(grid.get("env"), dict) else {}
    defaults = MinefieldConfig().to_dict()
    out: References = {}
    for learner in REFERENCES:
        kinds, keys = set(), {}
        for name, variant in variants.items():
            variant = variant if isinstance(variant, dict) else {}
            own: dict[str, Any] = variant["env"] if isinstance(variant.get("env"), dict) else {}
            env = {**defaults, **top, **own}
            keys[str(name)] = tuple(env[k] for k in LAYOUT_KNOBS) if learner == "planner" else observation_key(env)
            if variant.get("learner") == learner:
                kinds.add(str(name))
        if kinds:
            out[learner] = (kinds, keys)
    return out


def reference_shares(rows: list[dict[str, Any]], finals: list[dict[int, float]], axes: Sequence[str],
                     references: References) -> None:
    """Fill each row's reference columns (rows and ``finals``, each seed's last-interval success, as
    :func:`~.report.summary_table` builds them): the mean final success over the seeds the row shares with
    the first matching reference cell, divided by the reference's over those seeds."""
    others = [a for a in axes if a != "variant"]
    for learner, (kinds, keys) in references.items():
        column = REFERENCES[learner]
        for row, final in zip(rows, finals):
            for candidate, reference in zip(rows, finals):
                if candidate["variant"] not in kinds or any(candidate[a] != row[a] for a in others):
                    continue
                if keys.get(candidate["variant"]) != keys.get(row["variant"]):
                    continue
                seeds = sorted(set(final) & set(reference))
                total = sum(reference[s] for s in seeds)
                if seeds and total > 0:
                    row[column] = sum(final[s] for s in seeds) / total
                break
