"""The typed experiment configs and a grid's expansion into runs.

:class:`GridConfig` is a validated grid (read from a grid file by :mod:`.grid_file`, whose docstring
documents the format); :meth:`GridConfig.runs` crosses its axes into :class:`RunConfig` s (one per
cell x seed, with its run id), each checked in full: the env knobs together, the field's layout, the
worlds' cells. :class:`TrainConfig` and :data:`TRAIN_SCHEMA` are a run's training settings and their
checks; :func:`knob_of` and :func:`check_placement` are the env checks that grid files and tune files
share.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import product
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig, check_n_worlds, short_repr
from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.checks import Check, integer
from sb3_pcdqn.experiments.learners import ALGO_SCHEMA, LEARNERS
from sb3_pcdqn.experiments.yaml_reader import dotted, line_of

ENV_KNOBS = tuple(f.name for f in dataclasses.fields(MinefieldConfig))
MAX_SEED = 2**32 - 1  # numpy's and SB3's seeding take at most 32 bits
MAX_RUN_ID = 200  # characters of a run id (a folder name; file systems allow 255 bytes)


TRAIN_SCHEMA: dict[str, Check] = {
    "trials": integer(1),
    "interval": integer(1),
    "n_worlds": integer(1),
}


# --------------------------------------------------------------------------- typed results
@dataclass(frozen=True)
class TrainConfig:
    """How long a run trains and how its trials are reported."""

    trials: int = 2000
    interval: int = 100
    n_worlds: int = 1


@dataclass(frozen=True)
class Variant:
    """A named override: which learner, and env / algo keys on top of the file's."""

    learner: str = "pcdqn"
    env: dict[str, Any] = field(default_factory=dict)
    algo: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunConfig:
    """One fully resolved run (a grid cell x a seed); ``to_dict`` is what ``config.yaml`` holds."""

    name: str
    run_id: str
    cell: dict[str, Any]
    seed: int
    learner: str
    env: dict[str, Any]
    algo: dict[str, Any]
    train: TrainConfig

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "run_id": self.run_id, "cell": dict(self.cell), "seed": self.seed,
            "learner": self.learner, "env": dict(self.env), "algo": dict(self.algo),
            "train": dataclasses.asdict(self.train),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        return cls(name=data["name"], run_id=data["run_id"], cell=dict(data["cell"]), seed=int(data["seed"]),
                   learner=data["learner"], env=dict(data["env"]), algo=dict(data["algo"]),
                   train=TrainConfig(**data["train"]))


@dataclass(frozen=True)
class GridConfig:
    """A validated grid file; :meth:`runs` expands it into :class:`RunConfig` s."""

    name: str
    env: dict[str, Any]
    algo: dict[str, Any]
    train: dict[str, Any]
    variants: dict[str, Variant]
    axes: dict[str, list[Any]]
    source: str = "<defaults>"
    lines: dict[tuple[Any, ...], int] = field(default_factory=dict, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The grid as a plain mapping (what a resolved ``grid.yaml`` holds)."""
        return {
            "name": self.name, "env": dict(self.env), "algo": dict(self.algo), "train": dict(self.train),
            "variants": {k: {"learner": v.learner, "env": dict(v.env), "algo": dict(v.algo)}
                         for k, v in self.variants.items()},
            "grid": {k: list(v) for k, v in self.axes.items()},
        }

    def runs(self) -> list[RunConfig]:
        """Every cell x seed, in axis order (the first axis varies slowest); validated in full."""
        axes = dict(self.axes)
        if "variant" not in axes:
            axes = {"variant": list(self.variants), **axes}
        seeds = axes.pop("seed", [0])
        names = list(axes)
        out: list[RunConfig] = []
        seen: dict[str, dict[str, Any]] = {}
        for values in product(*(axes[n] for n in names)):
            cell = dict(zip(names, values))
            for seed in seeds:
                run = self._resolve(cell, seed)
                if run.run_id in seen:
                    raise self._error(f"cells {short_repr(seen[run.run_id])} and {short_repr(cell)} both name their "
                                      f"runs {short_repr(run.run_id)}; make the axis values distinct", ("grid",))
                if len(run.run_id) > MAX_RUN_ID:
                    raise self._error(f"the run id {short_repr(run.run_id)} is {len(run.run_id)} characters long (at "
                                      f"most {MAX_RUN_ID}: it names a folder); use shorter variant names or axis "
                                      "values", ("grid",))
                seen[run.run_id] = cell
                out.append(run)
        return out

    def _resolve(self, cell: dict[str, Any], seed: int) -> RunConfig:
        variant = self.variants[cell["variant"]]
        env = {**self.env, **variant.env}
        algo = {k: v for k, v in self.algo.items() if variant.learner in ALGO_SCHEMA[k][1]}
        algo.update(variant.algo)
        train = dict(self.train)
        for axis, value in cell.items():
            section, _, key = axis.partition(".")
            if section == "env":
                env[key] = value
            elif section == "algo":
                if variant.learner not in ALGO_SCHEMA[key][1]:
                    raise self._error(f"{key} does not apply to learner {variant.learner!r} "
                                      f"(variant {short_repr(cell['variant'])})", ("grid", axis))
                algo[key] = value
            elif section == "train":
                train[key] = value
        if env.get("reward") == "shaped" and "potential_gamma" not in env:  # shaping keeps the optimum at gamma
            env["potential_gamma"] = algo.get("gamma", _pcdqn_gamma())
        try:
            checked = MinefieldConfig.from_kwargs(**env)
            check_placement(checked)
            env = checked.to_dict()
        except ValueError as err:
            knob = knob_of(err)
            path = self._origin(cell, knob)
            raise self._error(f"run {_run_id(cell, seed)}: {err}", path) from None
        try:
            check_n_worlds(train.get("n_worlds", TrainConfig.n_worlds), checked)
        except ValueError as err:
            path = ("grid", "train.n_worlds") if "train.n_worlds" in cell else ("train", "n_worlds")
            raise self._error(f"run {_run_id(cell, seed)}: {err}", path) from None
        run_id = _run_id(cell, seed)
        network = LEARNERS[variant.learner].network_kwargs({})
        if "net_arch" in network:
            algo.setdefault("net_arch", network["net_arch"])
        return RunConfig(self.name, run_id, dict(cell), int(seed), variant.learner, env, algo, TrainConfig(**train))

    def _origin(self, cell: dict[str, Any], knob: str | None) -> tuple[Any, ...]:
        """The config path that set env knob ``knob`` for this cell (for the error's line)."""
        if knob is None:
            return ("env",)
        if f"env.{knob}" in cell:
            return ("grid", f"env.{knob}")
        if knob in self.variants[cell["variant"]].env:
            return ("variants", cell["variant"], "env", knob)
        if knob in self.env:
            return ("env", knob)
        env_axes = [axis for axis in cell if axis.startswith("env.")]  # the run's own change is the likely cause
        return ("grid", env_axes[0]) if env_axes else ("env",)

    def _error(self, message: str, path: tuple[Any, ...]) -> ConfigError:
        return ConfigError(message, self.source, dotted(path), line_of(self.lines, path))


def _pcdqn_gamma() -> float:
    """PCDQN's default gamma, which every learner of the registry takes unless its ``algo`` sets one."""
    import inspect

    from sb3_pcdqn.dqn.pcdqn import PCDQN

    return float(inspect.signature(PCDQN.__init__).parameters["gamma"].default)


def knob_of(err: Exception) -> str | None:
    """The knob a MinefieldConfig / MinefieldCore error is about (its messages start with it)."""
    match = re.match(r"(\w+)", str(err))
    return match.group(1) if match and match.group(1) in ENV_KNOBS else None


_FEASIBLE: set[MinefieldConfig] = set()


def check_placement(config: MinefieldConfig) -> None:
    """Raise the core's ValueError for a field too crowded to lay out (checked once per config)."""
    if config not in _FEASIBLE:
        from sb3_pcdqn.envs.core import MinefieldCore

        MinefieldCore(config, 1, seed=0)
        _FEASIBLE.add(config)


def _run_id(cell: Mapping[str, Any], seed: int) -> str:
    parts = [f"{k.split('.')[-1]}={_slug(v)}" if k != "variant" else _slug(v) for k, v in cell.items()]
    return "__".join([*parts, f"seed={seed}"])


def _slug(value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", str(value).lower() if isinstance(value, bool) else str(value))
