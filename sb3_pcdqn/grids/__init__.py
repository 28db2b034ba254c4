"""The grid and tune files shipped with the package, and how a command line names them.

======================  ======================================================================
``smoke.yaml``          two variants x two seeds on a tiny field: finishes in seconds
``paper.yaml``          the paper's ablation (8 variants x 10 seeds, 4 agents, 16x16, 15 mines)
``tan2008.yaml``        Tan et al.'s original task (turn-then-move actions), medium on and off
``scale.yaml``          4 / 16 / 64 agents on 16x16 / 32x32 / 64x64 fields, medium on and off
``findings.yaml``       the ablations behind the findings of the paper's report (deposit, beta, ...)
``tune.yaml``           an Optuna search over the pheromone and reward knobs and the learning rate
======================  ======================================================================

They are package data, so a command works from any folder: ``sb3-pcdqn grid smoke`` (a bare
name), ``sb3-pcdqn grid smoke.yaml`` and ``sb3-pcdqn grid grids/smoke.yaml`` all name the shipped
file, unless a file of that path exists where the command runs, which always wins.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path, PurePath


def shipped() -> dict[str, Path]:
    """The shipped files by name (``{"smoke": .../smoke.yaml, ...}``)."""
    folder = Path(str(resources.files(__name__)))
    return {path.stem: path for path in sorted(folder.glob("*.yaml"))}


def resolve(name: str | Path) -> Path:
    """The file a command line names: an existing path as it is, else the shipped file it names.

    ``smoke``, ``smoke.yaml`` and ``grids/smoke.yaml`` name the shipped ``smoke.yaml`` when no such
    path exists. Any other missing path is returned as it is (reading it reports it missing).
    """
    path = Path(name)
    if path.exists():
        return path
    parts = PurePath(name).parts
    if len(parts) == 2 and parts[0] == "grids" or len(parts) == 1:
        stem = parts[-1].removesuffix(".yaml")
        found = shipped().get(stem)
        if found is not None and parts[-1] in (stem, f"{stem}.yaml"):
            return found
    return path
