"""Tune files: reading and validating one into a :class:`TuneConfig`, the study that :mod:`.tune` runs.

A tune file is a grid file (see :mod:`.grid_file`) with a ``search:`` block and an optional ``tune:``
block::

    search:                          # default when absent: the five below
      env.sigma: {low: 0.0, high: 1.0}
      env.lambda_: {low: 0.0, high: 1.0}
      env.beta: {low: 0.0, high: 1.0}
      env.evaporation: {low: 0.001, high: 1.0}     # rho, in (0, 1]
      env.c: {low: 0.05, high: 1.0}
      algo.learning_rate: {low: 1.0e-4, high: 1.0e-2, log: true}
      algo.batch_size: {choices: [32, 64, 128]}
    tune: {sampler: tpe, pruner: median, seed: 0, objective_trials: 500, startup_trials: 5, heartbeat_s: 10}

The aliases ``sigma``, ``lambda``, ``beta``, ``rho`` and ``c`` name the env knobs. The file's
``grid`` may only list ``seed`` (and one ``variant``): every Optuna trial trains one run per seed.
Every range end and choice must be a value the knob allows with the file's other settings; a search
over several of the :data:`COUPLED_KNOBS` must fit together at every corner of its box.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_pcdqn.envs.config import PAPER_SYMBOLS, MinefieldConfig
from sb3_pcdqn.envs.reward import discount_follows_learner
from sb3_pcdqn.errors import ConfigError, SettingError, short_repr
from sb3_pcdqn.experiments.schema.config import MAX_SEED, GridConfig, RunConfig
from sb3_pcdqn.experiments.schema.grid_file import MAX_RUNS, merge_fragments, parse_grid
from sb3_pcdqn.experiments.schema.learners import ALGO_SCHEMA
from sb3_pcdqn.experiments.schema.yaml_reader import dotted, line_of, read_yaml

if TYPE_CHECKING:
    import optuna

ALIASES = {name: f"env.{PAPER_SYMBOLS.get(name, name)}" for name in ("sigma", "lambda", "beta", "rho", "c")}
DEFAULT_SEARCH: dict[str, dict[str, Any]] = {
    "env.sigma": {"low": 0.0, "high": 1.0},
    "env.lambda_": {"low": 0.0, "high": 1.0},
    "env.beta": {"low": 0.0, "high": 1.0},
    "env.evaporation": {"low": 0.001, "high": 1.0},
    "env.c": {"low": 0.05, "high": 1.0},
}
SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "none")
TUNE_KEYS = ("sampler", "pruner", "seed", "objective_trials", "startup_trials", "heartbeat_s")
MAX_HEARTBEAT_S = 3600
# env knobs whose allowed values depend on one another (n_targets <= n_agents, mines that fit the field,
# eps_0 <= eps_max, ...): a search over several of them is checked at every corner of its box
COUPLED_KNOBS = ("size", "n_agents", "n_targets", "n_mines", "min_start_distance", "eps_0", "eps_min", "eps_max",
                 # the bounds of reward="shaped" (each monotone in each of these; algo.gamma sets potential_gamma)
                 "max_steps", "turn_penalty", "stop_penalty", "sigma", "lambda_", "beta", "potential_gamma",
                 "timeout_penalty")


@dataclass(frozen=True)
class Param:
    """One searched knob: ``section.key`` with a float/int range or a list of choices."""

    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: optuna.Trial) -> Any:
        if self.choices:
            return trial.suggest_categorical(self.name, list(self.choices))
        assert self.low is not None and self.high is not None
        if self.integer:
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)


@dataclass(frozen=True)
class TuneConfig:
    """A validated tune file."""

    grid: GridConfig
    params: tuple[Param, ...]
    sampler: str = "tpe"
    pruner: str = "median"
    seed: int = 0
    objective_trials: int = 500
    startup_trials: int = 5
    heartbeat_s: int = 10
    seeds: tuple[int, ...] = (0,)
    base: RunConfig = field(default=None)  # type: ignore[assignment]


def load_tune(path: str | Path, max_runs: int = MAX_RUNS) -> TuneConfig:
    """Read and validate a tune file (a grid file plus ``search`` and ``tune``); its grid (one run a seed)
    may name at most ``max_runs`` runs (:func:`~.grid_file.parse_grid`)."""
    source = str(path)
    data, lines = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError("the top level must be a mapping", source, None, 1)
    data = merge_fragments(data, lines, source)
    search = data.pop("search", None)
    settings = data.pop("tune", None)
    grid = parse_grid(data, source=source, lines=lines, default_name=Path(path).stem, max_runs=max_runs)

    def fail(message: str, *key: Any) -> ConfigError:
        return ConfigError(message, source, dotted(key) or None, line_of(lines, key))

    extra = [axis for axis in grid.axes if axis not in ("seed", "variant")]
    if extra or len(grid.axes.get("variant", list(grid.variants)[:1])) != 1:
        raise fail("a tune file's grid lists only seeds (and at most one variant)", "grid")
    runs = grid.runs()
    if len({r.cell["variant"] for r in runs}) != 1:
        raise fail("a tune file needs exactly one variant (set grid.variant to one name)", "grid")
    params = _parse_search(search, fail, runs[0])
    settings = settings if settings is not None else {}
    if not isinstance(settings, dict):
        raise fail("must be a mapping", "tune")
    for key in settings:
        if key not in TUNE_KEYS:
            raise fail(f"unknown key; allowed: {', '.join(TUNE_KEYS)}", "tune", key)
    sampler = settings.get("sampler", "tpe")
    if not isinstance(sampler, str) or sampler not in SAMPLERS:
        raise fail(f"must be one of {', '.join(SAMPLERS)}, got {short_repr(sampler)}", "tune", "sampler")
    pruner = settings.get("pruner", "median")
    if not isinstance(pruner, str) or pruner not in PRUNERS:
        raise fail(f"must be one of {', '.join(PRUNERS)}, got {short_repr(pruner)}", "tune", "pruner")
    numbers = {}
    for key, default, low, high in (("seed", 0, 0, MAX_SEED), ("objective_trials", 500, 1, math.inf),
                                    ("startup_trials", 5, 0, math.inf), ("heartbeat_s", 10, 1, MAX_HEARTBEAT_S)):
        value = settings.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            allowed = f"an integer >= {low}" if high == math.inf else f"an integer in {low}..{high}"
            raise fail(f"must be {allowed}, got {short_repr(value)}", "tune", key)
        numbers[key] = value
    if numbers["objective_trials"] > runs[0].train.trials:
        raise fail(f"must be at most train.trials ({runs[0].train.trials})", "tune", "objective_trials")
    return TuneConfig(grid, params, sampler, pruner, numbers["seed"], numbers["objective_trials"],
                      numbers["startup_trials"], numbers["heartbeat_s"], tuple(r.seed for r in runs), runs[0])


def _parse_search(search: Any, fail: Any, run: RunConfig) -> tuple[Param, ...]:
    if search is None:
        search = DEFAULT_SEARCH
    if not isinstance(search, dict) or not search:
        raise fail("must be a mapping of knob: {low, high[, log]} or {choices: [...]}", "search")
    params = []
    raw_names: dict[str, Any] = {}  # the resolved name -> the name the file gives
    for raw_name, spec in search.items():
        name = str(ALIASES.get(raw_name, raw_name)) if isinstance(raw_name, str) else dotted((raw_name,))
        section, dot, key = str(name).partition(".")
        if not dot or section not in ("env", "algo"):
            raise fail("a searched knob is env.KNOB, algo.KEY or one of sigma, lambda, beta, rho, c",
                       "search", raw_name)
        if section == "env" and key not in MinefieldConfig.__dataclass_fields__:
            raise fail("unknown env knob", "search", raw_name)
        if section == "algo" and (key not in ALGO_SCHEMA or run.learner not in ALGO_SCHEMA[key].learners):
            raise fail(f"not an algo key of learner {run.learner!r}", "search", raw_name)
        if name in raw_names:
            raise fail(f"searched twice (also as {dotted((raw_names[name],))})", "search", raw_name)
        raw_names[name] = raw_name
        if not isinstance(spec, dict):
            raise fail("must be {low, high[, log]} or {choices: [...]}", "search", raw_name)
        unknown = [k for k in spec if k not in ("low", "high", "log", "choices")]
        if unknown:
            raise fail(f"unknown keys {', '.join(map(short_repr, unknown))}; allowed: low, high, log, choices",
                       "search", raw_name)
        if "choices" in spec:
            choices = spec["choices"]
            if set(spec) != {"choices"}:
                raise fail("choices go alone: give either {choices: [...]} or {low, high[, log]}", "search", raw_name)
            if not isinstance(choices, list) or not choices:
                raise fail("choices must be a non-empty list", "search", raw_name, "choices")
            if len({repr(v) for v in choices}) != len(choices):
                raise fail("choices list a value twice", "search", raw_name, "choices")
            param = Param(name, choices=tuple(choices))
            for value in choices:
                _check_value(param, value, run, fail, raw_name)
        else:
            low, high = spec.get("low"), spec.get("high")
            for end, value in (("low", low), ("high", high)):
                if not _finite(value):
                    raise fail(f"{end} must be a finite number, got {short_repr(value)}", "search", raw_name, end)
            if not low < high:  # type: ignore[operator]
                raise fail(f"inverted or empty range: low {short_repr(low)} must be below high {short_repr(high)}",
                           "search", raw_name)
            log = spec.get("log", False)
            if not isinstance(log, bool) or (log and low <= 0):  # type: ignore[operator]
                raise fail("log must be true or false, and a log range needs low > 0", "search", raw_name)
            integer = _integer_knob(section, key) and isinstance(low, int) and isinstance(high, int)
            param = Param(name, float(low), float(high), log, integer)  # type: ignore[arg-type]
            for value in (low, high):
                _check_value(param, value, run, fail, raw_name)
        params.append(param)
    _check_corners(params, run, fail, raw_names)
    return tuple(params)


def _finite(value: Any) -> bool:
    """A finite int or float (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond every float
        return False


def _check_corners(params: list[Param], run: RunConfig, fail: Any, raw_names: dict[str, Any]) -> None:
    """Refuse a search over coupled env knobs whose values clash somewhere in its box.

    Each coupled limit is monotone in every knob (more agents, fewer cells, a larger distance are all
    harder; so are larger weights, a longer trial and a smaller discount for the shaped reward's
    bounds), so the values that clash, if any, include a corner: the ends of every range, the smallest
    and largest of every list of choices.
    """
    coupled = [p for p in params if (p.name.partition(".")[0] == "env" and p.name.partition(".")[2] in COUPLED_KNOBS)
               or (p.name == "algo.gamma" and discount_follows_learner(run.spec.env))]
    if len(coupled) < 2:
        return
    ends: list[list[Any]] = []
    for p in coupled:
        if p.choices:
            ends.append(sorted({min(p.choices), max(p.choices)}))
        else:
            assert p.low is not None and p.high is not None
            ends.append([int(p.low), int(p.high)] if p.integer else [p.low, p.high])
    for corner in itertools.product(*ends):
        values = dict(zip((p.name for p in coupled), corner))
        try:
            apply_values(run, values)
        except SettingError as err:
            reason = str(err)
            blamed = next((f"{err.section}.{key}" for key in err.keys if f"{err.section}.{key}" in values),
                          coupled[0].name)
            shown = ", ".join(f"{name.partition('.')[2]}={short_repr(v)}" for name, v in values.items())
            raise fail(f"the searched values do not fit together at {shown}: {reason}", "search",
                       raw_names[blamed]) from None


def _integer_knob(section: str, key: str) -> bool:
    if section == "algo":
        return ALGO_SCHEMA[key].check.integer
    default = getattr(MinefieldConfig(), key)
    return isinstance(default, int) and not isinstance(default, bool)


def _check_value(param: Param, value: Any, run: RunConfig, fail: Any, raw_name: str) -> None:
    """Refuse a range end or choice the knob does not allow (with the file's other settings)."""
    try:
        apply_values(run, {param.name: int(value) if param.integer else value})
    except SettingError as err:
        reason = str(err)
        raise fail(f"{short_repr(value)} is outside the knob's range: {reason}", "search", raw_name) from None


def apply_values(run: RunConfig, values: dict[str, Any]) -> RunConfig:
    """``run`` with the searched ``section.key`` values laid over its spec and resolved again
    (:func:`~.config.resolve_run`): a trial's run, a range end, a corner; a ``SettingError`` if they do not
    fit. Under ``reward: shaped`` a searched ``algo.gamma`` sets ``env.potential_gamma`` too, unless the
    file or the search sets that (the resolver's rule, :func:`~sb3_pcdqn.envs.reward.with_learner_gamma`)."""
    return run.over(values)
