"""The typed experiment configs, the one run resolver, and a grid's expansion into runs.

:func:`resolve_run` makes a :class:`RunConfig` from a :class:`RunSpec` (a learner and the ``env``,
``algo`` and ``train`` keys a run sets) and checks it in full: the algo keys against the learner, the env
knobs together as a :class:`~sb3_pcdqn.envs.config.MinefieldConfig`, the field's layout, the worlds'
cells. Grid files, tune files and saved models' configs all resolve their runs through it.

:class:`GridConfig` is a validated grid (read from a grid file by :mod:`.grid_file`, whose docstring
documents the format); :meth:`GridConfig.runs` crosses its axes into runs (one per cell x seed, with its
run id), resolved once per grid. :class:`TrainConfig` and :data:`TRAIN_SCHEMA` are a run's training
settings and their checks; :class:`AlgoConfig` its learner's settings.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from itertools import product
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig, check_n_worlds
from sb3_pcdqn.envs.placement import check_placement
from sb3_pcdqn.envs.reward import with_learner_gamma
from sb3_pcdqn.errors import ConfigError, SettingError, short_repr
from sb3_pcdqn.experiments.schema.checks import Check, integer
from sb3_pcdqn.experiments.schema.learners import ALGO_SCHEMA, LEARNERS, Learner, check_algo
from sb3_pcdqn.experiments.schema.yaml_reader import dotted, line_of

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
    """A named override: which learner, and env / algo keys on top of the file's.

    ``task_gamma``: for a fixed-rule baseline that extends a learner's variant, that learner's gamma, which
    the task's potential terms follow as they do for the learner (:func:`~sb3_pcdqn.envs.reward.with_learner_gamma`),
    so that the baseline plays the learner's very task; None otherwise.
    """

    learner: str = "pcdqn"
    env: dict[str, Any] = field(default_factory=dict)
    algo: dict[str, Any] = field(default_factory=dict)
    task_gamma: float | None = None


@dataclass(frozen=True)
class AlgoConfig(Mapping[str, Any]):
    """A run's algorithm settings: the ``algo`` keys it sets, checked against its learner's schema; a
    read-only mapping of those keys, with :meth:`setting` for any key of the learner (its default where
    the run sets none)."""

    learner: str
    settings: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        return self.settings[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.settings)

    def __len__(self) -> int:
        return len(self.settings)

    def setting(self, key: str) -> Any:
        """The run's value of ``key``: its own, else the learner's default (:attr:`~.learners.Method.defaults`)."""
        return self.settings[key] if key in self.settings else LEARNERS[self.learner].default(key)


@dataclass(frozen=True)
class RunSpec:
    """What a run is made of before it is resolved: its learner and the ``env``, ``algo`` and ``train``
    keys it sets, each layer of a grid (file < variant < axis) already laid over the one beneath."""

    learner: str = "pcdqn"
    env: Mapping[str, Any] = field(default_factory=dict)
    algo: Mapping[str, Any] = field(default_factory=dict)
    train: Mapping[str, Any] = field(default_factory=dict)

    def over(self, values: Mapping[str, Any]) -> RunSpec:
        """This spec with ``section.key`` values laid on top (a tuning trial's, a search's corner)."""
        sections: dict[str, dict[str, Any]] = {"env": dict(self.env), "algo": dict(self.algo),
                                               "train": dict(self.train)}
        for name, value in values.items():
            section, _, key = name.partition(".")
            sections[section][key] = value
        return RunSpec(self.learner, sections["env"], sections["algo"], sections["train"])


@dataclass(frozen=True)
class RunConfig:
    """One fully resolved run (a grid cell x a seed), made by :func:`resolve_run`; ``to_dict`` is what
    ``config.yaml`` holds, and :meth:`from_dict` reads it back through the same resolver."""

    name: str
    run_id: str
    cell: dict[str, Any]
    seed: int
    learner: str
    env: MinefieldConfig
    algo: AlgoConfig
    train: TrainConfig
    spec: RunSpec = field(default_factory=RunSpec, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "run_id": self.run_id, "cell": dict(self.cell), "seed": self.seed,
            "learner": self.learner, "env": self.env.to_dict(), "algo": dict(self.algo),
            "train": dataclasses.asdict(self.train),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        """A run config as ``to_dict`` wrote it, resolved (so checked) again."""
        spec = RunSpec(data["learner"], dict(data["env"]), dict(data["algo"]), dict(data["train"]))
        return resolve_run(spec, name=data["name"], run_id=data["run_id"], cell=dict(data["cell"]),
                           seed=int(data["seed"]))

    def over(self, values: Mapping[str, Any]) -> RunConfig:
        """This run with ``section.key`` values laid over its spec, resolved (a tuning trial's run)."""
        return resolve_run(self.spec.over(values), self.name, self.run_id, self.cell, self.seed)


# --------------------------------------------------------------------------- the resolver
def resolve_run(spec: RunSpec, name: str = "run", run_id: str = "run", cell: Mapping[str, Any] | None = None,
                seed: int = 0) -> RunConfig:
    """The one resolver: a run from its spec, checked in full. Grid files (each cell x seed), tune files
    (each trial, range end and corner of a search) and saved models' configs all go through it.

    In order: the learner (:data:`~.learners.LEARNERS`); every ``algo`` key against it; the env knobs,
    with ``potential_gamma`` following the learner's gamma where the reward form says so
    (:func:`~sb3_pcdqn.envs.reward.with_learner_gamma`), as a :class:`MinefieldConfig` and a layout that
    fits (:func:`~sb3_pcdqn.envs.placement.check_placement`); the train keys and the worlds' cells. A
    failure is a :class:`~sb3_pcdqn.errors.SettingError` whose ``section`` and ``keys`` say what is at fault.
    """
    if not isinstance(spec.learner, str) or spec.learner not in LEARNERS:
        raise SettingError(f"learner must be one of {', '.join(LEARNERS)}, got {short_repr(spec.learner)}",
                           keys=("learner",))
    learner = LEARNERS[spec.learner]
    algo = {key: check_algo(key, value, spec.learner) for key, value in spec.algo.items()}
    gamma = algo["gamma"] if "gamma" in algo else learner.defaults.get("gamma")
    env = dict(spec.env) if gamma is None else with_learner_gamma(spec.env, gamma)
    try:
        task = MinefieldConfig.from_kwargs(**env)
        check_placement(task)
    except SettingError as err:
        err.section = "env"
        raise
    train = {key: check_train(key, value) for key, value in spec.train.items()}
    try:
        check_n_worlds(train.get("n_worlds", TrainConfig.n_worlds), task)
    except SettingError as err:
        err.section = "train"
        raise
    if isinstance(learner, Learner) and "net_arch" in learner.network:
        algo.setdefault("net_arch", learner.network_kwargs({})["net_arch"])
    return RunConfig(name, run_id, dict(cell or {}), int(seed), spec.learner, task, AlgoConfig(spec.learner, algo),
                     TrainConfig(**train), spec)


def check_train(key: Any, value: Any) -> Any:
    """``value`` of ``train`` key ``key`` through its check (:data:`TRAIN_SCHEMA`), or a ``SettingError``."""
    if not isinstance(key, str) or key not in TRAIN_SCHEMA:
        raise SettingError(f"unknown train key {short_repr(key)}", keys=(str(key),), section="train",
                           reason=f"unknown train key; known: {', '.join(TRAIN_SCHEMA)}")
    return TRAIN_SCHEMA[key].apply(key, value, section="train")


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
            "variants": {k: {"learner": v.learner, "env": self._variant_env(v), "algo": dict(v.algo)}
                         for k, v in self.variants.items()},
            "grid": {k: list(v) for k, v in self.axes.items()},
        }

    def _variant_env(self, variant: Variant) -> dict[str, Any]:
        """A variant's env as ``grid.yaml`` holds it: a fixed rule's task gamma written as the
        ``potential_gamma`` it sets, so that the file alone gives the same runs."""
        if variant.task_gamma is None:
            return dict(variant.env)
        taken = with_learner_gamma({**self.env, **variant.env}, variant.task_gamma)
        return {**variant.env, **({"potential_gamma": taken["potential_gamma"]} if "potential_gamma" in taken else {})}

    def runs(self) -> list[RunConfig]:
        """Every cell x seed, in axis order (the first axis varies slowest); each resolved and checked once
        (the first call resolves them; later calls return the same runs)."""
        return list(self._runs)

    @cached_property
    def _runs(self) -> tuple[RunConfig, ...]:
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
        return tuple(out)

    def spec(self, cell: Mapping[str, Any]) -> RunSpec:
        """The spec of ``cell``'s runs: the file's sections, under the variant's, under the cell's axes.
        Top-level ``algo`` keys its learner does not take are left out; an axis's are an error."""
        variant = self.variants[cell["variant"]]
        env = {**self.env, **variant.env}
        algo = {k: v for k, v in self.algo.items() if variant.learner in ALGO_SCHEMA[k].learners}
        algo.update(variant.algo)
        train = dict(self.train)
        for axis, value in cell.items():
            section, _, key = axis.partition(".")
            if section == "env":
                env[key] = value
            elif section == "algo":
                if variant.learner not in ALGO_SCHEMA[key].learners:
                    raise self._error(f"{key} does not apply to learner {variant.learner!r} "
                                      f"(variant {short_repr(cell['variant'])})", ("grid", axis))
                algo[key] = value
            elif section == "train":
                train[key] = value
        if variant.task_gamma is not None:
            env = with_learner_gamma(env, variant.task_gamma)
        return RunSpec(variant.learner, env, algo, train)

    def _resolve(self, cell: dict[str, Any], seed: int) -> RunConfig:
        run_id = _run_id(cell, seed)
        try:
            return resolve_run(self.spec(cell), self.name, run_id, cell, seed)
        except SettingError as err:
            raise self._error(f"run {run_id}: {err}", self._origin(cell, err)) from None

    def _origin(self, cell: dict[str, Any], err: SettingError) -> tuple[Any, ...]:
        """The config path that set the setting ``err`` blames first for this cell (for the error's line)."""
        section = err.section or "env"
        key = err.key
        if key is None:
            return (section,)
        if f"{section}.{key}" in cell:
            return ("grid", f"{section}.{key}")
        if section in ("env", "algo") and key in getattr(self.variants[cell["variant"]], section):
            return ("variants", cell["variant"], section, key)
        if key in getattr(self, section):
            return (section, key)
        own_axes = [axis for axis in cell if axis.startswith(f"{section}.")]  # the run's own change is the likely cause
        return ("grid", own_axes[0]) if own_axes else (section,)

    def _error(self, message: str, path: tuple[Any, ...]) -> ConfigError:
        return ConfigError(message, self.source, dotted(path), line_of(self.lines, path))


def _run_id(cell: Mapping[str, Any], seed: int) -> str:
    parts = [f"{k.split('.')[-1]}={_slug(v)}" if k != "variant" else _slug(v) for k, v in cell.items()]
    return "__".join([*parts, f"seed={seed}"])


def _slug(value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", str(value).lower() if isinstance(value, bool) else str(value))
