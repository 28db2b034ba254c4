"""Typed, validated experiment configuration: grid files, and the defaults ``sb3-pcdqn train`` uses.

A grid file (YAML, read with ``yaml.safe_load`` semantics; nothing in it is ever evaluated)::

    name: paper                      # default: the file's stem
    env: {n_agents: 4, size: 16, n_mines: 15}    # MinefieldConfig knobs, for every run
    algo: {learning_rate: 5.0e-4}    # learner keyword arguments, for every run
    train: {trials: 2000, interval: 100, n_worlds: 1}
    variants:                        # named overrides: learner (pcdqn, sb3_dqn, qrdqn), env, algo
      pcdqn: {}
      d3qn_per: {env: {pheromone: false}}
      sb3_dqn: {learner: sb3_dqn, env: {pheromone: false}}
    grid:                            # axes crossed into runs
      variant: [pcdqn, d3qn_per, sb3_dqn]
      seed: [0, 1, 2]
      env.n_mines: [10, 15]          # any env.KNOB, algo.KEY or train.KEY

Rules
    - Unknown keys, wrong types, out-of-range values, empty axes and malformed YAML are
      :class:`ConfigError` naming the file, the key and (where YAML gives one) the line.
    - Precedence: top-level ``env``/``algo``/``train`` < the variant's < a grid axis.
    - Without a ``variant`` axis every defined variant is crossed (just ``pcdqn`` when none is
      defined); without a ``seed`` axis the seed is 0.
    - Top-level ``algo`` keys that a variant's learner does not take (for example ``dueling`` for
      ``sb3_dqn``) are left out of that variant's runs; in a variant or a grid axis they are errors.
    - A float field also takes a string that reads as a float, since YAML 1.1 reads ``5e-4`` (no
      dot) as a string; nothing else is coerced.
    - Sizes that are allocated when a run is built have upper bounds (``buffer_size`` 10**8,
      ``batch_size`` 65536, ``n_steps`` and ``n_quantiles`` 1000, at most 64 layers of at most 4096
      units, the env's own bounds, ``n_worlds`` by the cells of all worlds); seeds are below 2**32;
      grid and variant names have at most 64 characters and run ids at most 200 (they name folders).
    - Refused before anything is loaded: a file that is not a regular file or is larger than 1 MiB,
      nesting deeper than 32 levels, aliases that expand to more than 100000 values, keys that are
      lists or mappings, and tags that would construct Python objects (``!!python/...``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig, check_n_worlds, short_repr
from sb3_pcdqn.errors import ConfigError
from sb3_pcdqn.experiments.checks import Check, integer, is_int
from sb3_pcdqn.experiments.learners import ALGO_SCHEMA, LEARNERS
from sb3_pcdqn.experiments.yaml_reader import dotted, line_of, read_yaml

TOP_KEYS = ("name", "include", "env", "algo", "train", "variants", "grid")
FRAGMENT_KEYS = ("env", "algo", "train")  # what an include or override file may hold
VARIANT_KEYS = ("learner", "env", "algo")
ENV_KNOBS = tuple(f.name for f in dataclasses.fields(MinefieldConfig))
MAX_SEED = 2**32 - 1  # numpy's and SB3's seeding take at most 32 bits
MAX_NAME = 64  # characters of a grid or variant name
MAX_RUN_ID = 200  # characters of a run id (a folder name; file systems allow 255 bytes)
_NAME = re.compile(r"[A-Za-z0-9._-]+")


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
        algo.setdefault("net_arch", LEARNERS[variant.learner].network_kwargs({})["net_arch"])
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


_RELATIONAL = ("n_targets", "min_start_distance", "eps_0", "eps_max")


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


def load_grid(path: str | Path, overrides: tuple[str | Path, ...] = ()) -> GridConfig:
    """Read and validate a grid file (every run is resolved once, so any bad value surfaces here).

    ``include: FILE`` (or a list) in the file, and each of ``overrides``, name fragment files holding
    ``env``, ``algo`` and ``train`` (such as a tuning run's ``best.yaml``). Included fragments lie
    beneath the file's own sections, in order; overrides lie on top of them. Variants and grid axes
    still apply over both.
    """
    data, lines = read_yaml(path)
    data = merge_fragments(data, lines, str(path), overrides)
    return parse_grid(data, source=str(path), lines=lines, default_name=Path(path).stem)


def read_fragment(path: str | Path) -> dict[str, Any]:
    """A validated fragment file: a mapping of ``env``, ``algo`` and ``train`` sections."""
    data, lines = read_yaml(path)
    source = str(path)
    if not isinstance(data, dict):
        raise ConfigError(f"a fragment is a mapping of {', '.join(FRAGMENT_KEYS)}", source, None, 1)
    for key in data:
        if key not in FRAGMENT_KEYS:
            raise ConfigError(f"unknown key in a fragment; allowed: {', '.join(FRAGMENT_KEYS)}", source,
                              dotted((key,)), line_of(lines, (key,)))
    parse_grid({k: data[k] for k in FRAGMENT_KEYS if k in data}, source=source, lines=lines)
    return {k: dict(data.get(k) or {}) for k in FRAGMENT_KEYS}


def _read_named_fragment(path: Path, source: str | None, key: str, line: int | None) -> dict[str, Any]:
    """:func:`read_fragment`, with a file that cannot be read blamed on the key that names it."""
    try:
        return read_fragment(path)
    except ConfigError as err:
        if err.key is None and err.line is None:  # no such file, not a regular file, cannot read, empty
            raise ConfigError(f"{err.source}: {err.reason}", source, key, line) from None
        raise


def merge_fragments(data: Any, lines: dict[tuple[Any, ...], int], source: str,
                    overrides: tuple[str | Path, ...] = ()) -> Any:
    """``data`` with its ``include`` fragments beneath and ``overrides`` on top (see :func:`load_grid`)."""
    if not isinstance(data, dict):
        return data
    data = dict(data)
    include = data.pop("include", [])
    includes = [include] if isinstance(include, str) else include
    line = line_of(lines, ("include",))
    if not isinstance(includes, list) or not all(isinstance(i, str) for i in includes):
        raise ConfigError("must be a file name or a list of file names", source, "include", line)
    base = Path(source).parent
    itself = False
    with contextlib.suppress(OSError, ValueError):  # a name that cannot be resolved fails when it is read
        itself = any((base / name).resolve() == Path(source).resolve() for name in includes)
    if itself:
        raise ConfigError("a file cannot include itself", source, "include", line)
    below = [_read_named_fragment(base / name, source, "include", line) for name in includes]
    above = [_read_named_fragment(Path(name), None, "--override", None) for name in overrides]
    for key in FRAGMENT_KEYS:
        own = data.get(key)
        if own is not None and not isinstance(own, dict):
            continue  # parse_grid reports it
        merged: dict[str, Any] = {}
        for fragment in below:
            merged.update(fragment[key])
        merged.update(own or {})
        for fragment in above:
            merged.update(fragment[key])
        if merged or key in data:
            data[key] = merged
    return data


def parse_grid(data: Any, source: str = "<config>", lines: dict[tuple[Any, ...], int] | None = None,
               default_name: str = "run") -> GridConfig:
    """Validate a grid mapping (as read from YAML) into a :class:`GridConfig`."""
    lines = lines or {}

    def fail(message: str, *path: Any) -> ConfigError:
        return ConfigError(message, source, dotted(path) or None, line_of(lines, path))

    if data is None:
        raise fail("the file is empty; a grid needs at least a name or a grid section")
    if not isinstance(data, dict):
        raise fail(f"the top level must be a mapping of {', '.join(TOP_KEYS)}, got {type(data).__name__}")
    for key in data:
        if key not in TOP_KEYS:
            raise fail(f"unknown key; allowed: {', '.join(TOP_KEYS)}", key)
    name = data.get("name", default_name)
    if not _is_name(name):
        raise fail(f"must be a name of at most {MAX_NAME} letters, digits, '.', '_' or '-' (not only dots), "
                   f"got {short_repr(name)}", "name")
    env = _env_section(data.get("env"), fail, ("env",))
    algo = _algo_section(data.get("algo"), fail, ("algo",), learner=None)
    train = _train_section(data.get("train"), fail, ("train",))
    variants = _variants_section(data.get("variants"), fail)
    axes = _grid_section(data.get("grid"), fail, variants)
    grid = GridConfig(name, env, algo, train, variants, axes, source, lines)
    if not grid.runs():  # pragma: no cover - every axis is non-empty
        raise fail("the grid expands to no runs", "grid")
    return grid


def _is_name(name: Any) -> bool:
    return isinstance(name, str) and len(name) <= MAX_NAME and bool(_NAME.fullmatch(name)) and name.strip(".") != ""


def _mapping(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise fail(f"must be a mapping, got {type(value).__name__}", *path)
    return value


def _env_section(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> dict[str, Any]:
    env = _mapping(value, fail, path)
    for key, v in env.items():
        _check_env_value(key, v, fail, (*path, key))
    try:
        MinefieldConfig.from_kwargs(**env)
    except ValueError as err:
        knob = knob_of(err)
        raise fail(str(err), *path, *((knob,) if knob in env else ())) from None
    except TypeError as err:  # pragma: no cover - keys are checked above
        raise fail(str(err), *path) from None
    return dict(env)


def _check_env_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> None:
    if key not in ENV_KNOBS:
        raise fail(f"unknown env knob; known: {', '.join(ENV_KNOBS)}", *path)
    try:
        MinefieldConfig.from_kwargs(**{key: value})
    except ValueError as err:
        # a type or range error of this knob alone; limits that depend on other knobs wait for the run
        if knob_of(err) == key and "must be" in str(err) and key not in _RELATIONAL:
            raise fail(str(err), *path) from None


def _algo_section(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...],
                  learner: str | None) -> dict[str, Any]:
    algo = _mapping(value, fail, path)
    out = {}
    for key, v in algo.items():
        out[key] = _check_algo_value(key, v, fail, (*path, key), learner)
    return out


def _check_algo_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...],
                      learner: str | None) -> Any:
    if key not in ALGO_SCHEMA:
        raise fail(f"unknown algo key; known: {', '.join(ALGO_SCHEMA)}", *path)
    (check, text), learners = ALGO_SCHEMA[key]
    if learner is not None and learner not in learners:
        raise fail(f"does not apply to learner {learner!r} (it applies to {', '.join(learners)})", *path)
    try:
        return check(value)
    except ValueError:
        raise fail(f"must be {text}, got {short_repr(value)}", *path) from None


def _train_section(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> dict[str, Any]:
    train = _mapping(value, fail, path)
    for key, v in train.items():
        _check_train_value(key, v, fail, (*path, key))
    return dict(train)


def _check_train_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> Any:
    if key not in TRAIN_SCHEMA:
        raise fail(f"unknown train key; known: {', '.join(TRAIN_SCHEMA)}", *path)
    check, text = TRAIN_SCHEMA[key]
    try:
        return check(value)
    except ValueError:
        raise fail(f"must be {text}, got {short_repr(value)}", *path) from None


def _variants_section(value: Any, fail: Callable[..., ConfigError]) -> dict[str, Variant]:
    if value is None:
        return {"pcdqn": Variant()}
    raw = _mapping(value, fail, ("variants",))
    if not raw:
        raise fail("must define at least one variant", "variants")
    variants = {}
    for vname, spec in raw.items():
        path = ("variants", vname)
        if not _is_name(vname):
            raise fail(f"a variant name is at most {MAX_NAME} letters, digits, '.', '_' or '-' (not only dots)",
                       *path)
        spec = _mapping(spec, fail, path)
        for key in spec:
            if key not in VARIANT_KEYS:
                raise fail(f"unknown key; allowed: {', '.join(VARIANT_KEYS)}", *path, key)
        learner = spec.get("learner", "pcdqn")
        if learner not in LEARNERS:
            raise fail(f"must be one of {', '.join(LEARNERS)}, got {short_repr(learner)}", *path, "learner")
        env = _env_section(spec.get("env"), fail, (*path, "env"))
        algo = _algo_section(spec.get("algo"), fail, (*path, "algo"), learner)
        variants[vname] = Variant(learner, env, algo)
    return variants


def _grid_section(value: Any, fail: Callable[..., ConfigError], variants: dict[str, Variant]) -> dict[str, list[Any]]:
    raw = _mapping(value, fail, ("grid",))
    axes: dict[str, list[Any]] = {}
    for axis, values in raw.items():
        path = ("grid", axis)
        if not isinstance(values, list):
            raise fail(f"an axis is a list of values, got {type(values).__name__}", *path)
        if not values:
            raise fail("an axis needs at least one value (empty grid)", *path)
        if len({repr(v) for v in values}) != len(values):
            raise fail("an axis lists a value twice", *path)
        if axis == "variant":
            for i, v in enumerate(values):
                if not isinstance(v, str) or v not in variants:
                    raise fail(f"unknown variant {short_repr(v)}; defined: {', '.join(variants)}", *path, i)
        elif axis == "seed":
            for i, v in enumerate(values):
                if not is_int(v) or not 0 <= v <= MAX_SEED:
                    raise fail(f"a seed is an integer in 0..{MAX_SEED} (2**32 - 1), got {short_repr(v)}", *path, i)
        else:
            section, dot, key = str(axis).partition(".")
            if not dot or section not in ("env", "algo", "train"):
                raise fail("an axis is variant, seed, env.KNOB, algo.KEY or train.KEY", *path)
            for i, v in enumerate(values):
                if section == "env":
                    _check_env_value(key, v, fail, (*path, i))
                elif section == "algo":
                    values[i] = _check_algo_value(key, v, fail, (*path, i), None)
                else:
                    values[i] = _check_train_value(key, v, fail, (*path, i))
        axes[str(axis)] = list(values)
    return axes


def default_grid(**env: Any) -> GridConfig:
    """The paper setup as a one-run grid: PCDQN, 4 agents, 16x16, 15 mines, 2000 trials, seed 0."""
    return parse_grid({"name": "pcdqn", "env": env}, source="<defaults>", default_name="pcdqn")
