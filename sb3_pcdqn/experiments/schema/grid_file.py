"""Grid files: reading and validating one into a :class:`~.config.GridConfig`; the defaults ``train`` uses.

A grid file (YAML, read with ``yaml.safe_load`` semantics; nothing in it is ever evaluated)::

    name: paper                      # default: the file's stem
    env: {n_agents: 4, size: 16, n_mines: 15}    # MinefieldConfig knobs, for every run
    algo: {learning_rate: 5.0e-4}    # learner keyword arguments, for every run
    train: {trials: 2000, interval: 100, n_worlds: 1}
    variants:                        # named overrides: learner (pcdqn, sb3_dqn, qrdqn), extends, env, algo
      pcdqn: {}
      d3qn_per: {env: {pheromone: false}}
      d3qn_per_fast: {extends: d3qn_per, algo: {learning_rate: 1.0e-3}}
      sb3_dqn: {learner: sb3_dqn, env: {pheromone: false}}
    grid:                            # axes crossed into runs
      variant: [pcdqn, d3qn_per, sb3_dqn]
      seed: [0, 1, 2]
      env.n_mines: [10, 15]          # any env.KNOB, algo.KEY or train.KEY

Rules
    - Unknown keys, wrong types, out-of-range values, empty axes and malformed YAML are
      :class:`ConfigError` naming the file, the key and (where YAML gives one) the line.
    - Precedence: top-level ``env``/``algo``/``train`` < the variant's < a grid axis.
    - ``extends: OTHER`` starts a variant from another variant of the file (which may extend a third):
      its ``learner`` unless the variant names one, and its ``env`` and ``algo`` keys, over which the
      variant's own keys lie. A fixed-rule baseline (``planner``, ``scripted``) inherits the ``env`` only:
      ``scripted_pcdqn: {extends: pcdqn, learner: scripted}`` is the scripted policy on pcdqn's task, with
      pcdqn's observation. An unknown name and a loop of extends are errors.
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
    - A file may expand to at most :data:`MAX_RUNS` runs (10000; ``max_runs=``, ``--max-runs N`` on
      the command line, raises it): the count, the product of the axes' lengths, is taken from the
      file before any run is resolved, so a file crossing large axes is refused at once.
    - Refused before anything is loaded: a file that is not a regular file or is larger than 1 MiB,
      nesting deeper than 32 levels, aliases that expand to more than 100000 values, keys that are
      lists or mappings, and tags that would construct Python objects (``!!python/...``).
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sb3_pcdqn.envs.config import check_knob
from sb3_pcdqn.errors import ConfigError, SettingError, short_repr
from sb3_pcdqn.experiments.schema.checks import is_int
from sb3_pcdqn.experiments.schema.config import ENV_KNOBS, MAX_SEED, GridConfig, Variant, check_train
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Scripted, check_algo
from sb3_pcdqn.experiments.schema.limits import MAX_RUNS
from sb3_pcdqn.experiments.schema.yaml_reader import dotted, line_of, read_yaml

TOP_KEYS = ("name", "include", "env", "algo", "train", "variants", "grid")
FRAGMENT_KEYS = ("env", "algo", "train")  # what an include or override file may hold
VARIANT_KEYS = ("learner", "extends", "env", "algo")
MAX_NAME = 64  # characters of a grid or variant name
SHOWN_RUNS = 10**15  # run counts above this are written as "more than 10**15" (see runs_text)
_NAME = re.compile(r"[A-Za-z0-9._-]+")


def load_grid(path: str | Path, overrides: tuple[str | Path, ...] = (), max_runs: int = MAX_RUNS) -> GridConfig:
    """Read and validate a grid file (every run is resolved once, so any bad value surfaces here).

    A file naming more than ``max_runs`` runs is refused before any run is resolved (:func:`count_runs`).

    ``include: FILE`` (or a list) in the file, and each of ``overrides``, name fragment files holding
    ``env``, ``algo`` and ``train`` (such as a tuning run's ``best.yaml``). Included fragments lie
    beneath the file's own sections, in order; overrides lie on top of them. Variants and grid axes
    still apply over both.
    """
    data, lines = read_yaml(path)
    data = merge_fragments(data, lines, str(path), overrides)
    return parse_grid(data, source=str(path), lines=lines, default_name=Path(path).stem, max_runs=max_runs)


def count_runs(axes: Any, n_variants: int) -> int:
    """How many runs a ``grid`` section (as read from YAML) names, without expanding it: the product of
    its axes' lengths, times ``n_variants`` (the variants a grid without a ``variant`` axis crosses).
    Anything that is not an axis (a malformed section) counts as one; the count stops above
    :data:`SHOWN_RUNS`."""
    lengths = [len(values) for values in axes.values() if isinstance(values, list)] if isinstance(axes, dict) else []
    if not (isinstance(axes, dict) and "variant" in axes):
        lengths.append(n_variants)
    n = 1
    for length in lengths:
        n = min(n * max(1, length), SHOWN_RUNS + 1)
    return n


def runs_text(n: int) -> str:
    """A count of :func:`count_runs` in words."""
    return "more than 10**15" if n > SHOWN_RUNS else str(n)


def read_fragment(path: str | Path) -> dict[str, Any]:
    """A validated fragment file: a mapping of ``env``, ``algo`` and ``train`` sections."""
    data, lines = read_yaml(path)
    source = str(path)
    if not isinstance(data, dict):
        raise ConfigError(f"a fragment is a mapping of {', '.join(FRAGMENT_KEYS)}", source, None, 1)
    for key in data:
        if key not in FRAGMENT_KEYS:  # named only if it reads as a key: a fragment may be any file, not to be quoted
            named = isinstance(key, str) and _is_name(key)
            raise ConfigError(f"{'unknown key' if named else 'a key that is no config name'} in a fragment; allowed: "
                              f"{', '.join(FRAGMENT_KEYS)}", source, dotted((key,)) if named else None,
                              line_of(lines, (key,)))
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
               default_name: str = "run", max_runs: int = MAX_RUNS) -> GridConfig:
    """Validate a grid mapping (as read from YAML) into a :class:`GridConfig` of at most ``max_runs`` runs."""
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
    n_runs = count_runs(data.get("grid"), len(variants))
    if n_runs > max_runs:
        raise fail(f"the grid expands to {runs_text(n_runs)} runs (the product of its axes' lengths), more than the "
                   f"limit of {max_runs}; split it, or raise the limit with --max-runs N (max_runs= in Python)", "grid")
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
    """A section's env knobs, each checked on its own (its type and range); the limits between knobs are
    the run's (:func:`~.config.resolve_run`), since another section may set the other knob."""
    env = _mapping(value, fail, path)
    for key, v in env.items():
        _check_env_value(key, v, fail, (*path, key))
    return dict(env)


def _check_env_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> None:
    if key not in ENV_KNOBS:
        raise fail(f"unknown env knob; known: {', '.join(ENV_KNOBS)}", *path)
    try:
        check_knob(key, value)
    except SettingError as err:
        raise fail(str(err), *path) from None


def _algo_section(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...],
                  learner: str | None) -> dict[str, Any]:
    algo = _mapping(value, fail, path)
    out = {}
    for key, v in algo.items():
        out[key] = check_algo_value(key, v, fail, (*path, key), learner)
    return out


def check_algo_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...],
                     learner: str | None) -> Any:
    """``value`` of ``algo`` key ``key`` through its check (:func:`~.learners.check_algo`); with a
    ``learner``, the key must be one of its. ``fail(message, *path)`` makes the error."""
    try:
        return check_algo(key, value, learner)
    except SettingError as err:
        raise fail(err.reason, *path) from None


def _train_section(value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> dict[str, Any]:
    train = _mapping(value, fail, path)
    for key, v in train.items():
        check_train_value(key, v, fail, (*path, key))
    return dict(train)


def check_train_value(key: Any, value: Any, fail: Callable[..., ConfigError], path: tuple[Any, ...]) -> Any:
    """``value`` of ``train`` key ``key`` through its check (:func:`~.config.check_train`)."""
    try:
        return check_train(key, value)
    except SettingError as err:
        raise fail(err.reason, *path) from None


def _variants_section(value: Any, fail: Callable[..., ConfigError]) -> dict[str, Variant]:
    if value is None:
        return {"pcdqn": Variant()}
    raw = _mapping(value, fail, ("variants",))
    if not raw:
        raise fail("must define at least one variant", "variants")
    variants = {}
    for vname, own in raw.items():
        path = ("variants", vname)
        if not _is_name(vname):
            raise fail(f"a variant name is at most {MAX_NAME} letters, digits, '.', '_' or '-' (not only dots)",
                       *path)
        own = _mapping(own, fail, path)
        for key in own:
            if key not in VARIANT_KEYS:
                raise fail(f"unknown key; allowed: {', '.join(VARIANT_KEYS)}", *path, key)
        spec = _extended(vname, raw, fail)
        learner = spec.get("learner", "pcdqn")
        if learner not in LEARNERS:
            raise fail(f"must be one of {', '.join(LEARNERS)}, got {short_repr(learner)}", *path, "learner")
        env = _env_section(spec.get("env"), fail, (*path, "env"))
        algo = _algo_section(spec.get("algo"), fail, (*path, "algo"), learner)
        variants[vname] = Variant(learner, env, algo, spec.get("task_gamma"))
    return variants


def _extended(name: str, raw: dict[Any, Any], fail: Callable[..., ConfigError]) -> dict[str, Any]:
    """Variant ``name``'s spec with the variants it ``extends`` beneath it: ``learner`` from the nearest that
    sets it, ``env`` and ``algo`` merged key by key (the variant's own keys win)."""
    chain = [name]
    while isinstance(raw[chain[-1]], dict) and "extends" in raw[chain[-1]]:
        parent = raw[chain[-1]]["extends"]
        path = ("variants", chain[-1], "extends")
        if not isinstance(parent, str) or parent not in raw:
            raise fail(f"must name a variant of this file ({', '.join(map(str, raw))}), got {short_repr(parent)}",
                       *path)
        if parent in chain:
            raise fail(f"variants extend each other in a loop: {' -> '.join([*chain, parent])}", *path)
        chain.append(parent)
    spec: dict[str, Any] = {}
    for vname in reversed(chain):  # the furthest ancestor first
        own = raw[vname] if isinstance(raw[vname], dict) else {}
        if "learner" in own:
            spec["learner"] = own["learner"]
        for section in ("env", "algo"):
            if isinstance(own.get(section), dict):
                spec[section] = {**spec.get(section, {}), **own[section]}
            elif own.get(section) is not None:
                spec[section] = own[section]  # not a mapping: _env_section / _algo_section say so
    learner = spec.get("learner", "pcdqn")
    if len(chain) > 1 and isinstance(learner, str) and isinstance(LEARNERS.get(learner), Scripted):
        itself = raw[name] if isinstance(raw[name], dict) else {}
        inherited: dict[Any, Any] = spec["algo"] if isinstance(spec.get("algo"), dict) else {}
        spec["algo"] = itself.get("algo")  # a fixed rule inherits the task only, and the gamma its potentials take
        spec["task_gamma"] = _task_gamma(chain, raw, inherited)
    return spec


def _task_gamma(chain: list[str], raw: dict[Any, Any], algo: dict[Any, Any]) -> float | None:
    """The gamma of the nearest learner a fixed-rule variant's ``chain`` extends: the merged ``algo``'s, else
    that learner's default; None when no learner is extended."""
    for vname in chain[1:]:
        own = raw[vname] if isinstance(raw[vname], dict) else {}
        learner = own.get("learner", "pcdqn") if "learner" in own or vname == chain[-1] else None
        if learner is None:
            continue
        entry = LEARNERS.get(learner) if isinstance(learner, str) else None
        if entry is None or isinstance(entry, Scripted):
            return None
        gamma = algo.get("gamma", entry.defaults.get("gamma"))
        return float(gamma) if isinstance(gamma, (int, float)) and not isinstance(gamma, bool) else None
    return None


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
                    values[i] = check_algo_value(key, v, fail, (*path, i), None)
                else:
                    values[i] = check_train_value(key, v, fail, (*path, i))
        axes[str(axis)] = list(values)
    return axes


def default_grid(**env: Any) -> GridConfig:
    """The paper setup as a one-run grid: PCDQN, 4 agents, 16x16, 15 mines, 2000 trials, seed 0."""
    return parse_grid({"name": "pcdqn", "env": env}, source="<defaults>", default_name="pcdqn")
