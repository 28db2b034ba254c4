"""Optuna tuning of the pheromone and reward knobs (sigma, lambda, beta, rho, c) and any RL knob.

A tune file is a grid file (see :mod:`.config`) with a ``search:`` block and an optional ``tune:``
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

Objective: the mean success over the last ``objective_trials`` training trials, averaged over the
seeds. Every ``train.interval`` trials the success of that interval is reported (steps counted
across the seeds in order) to the pruner (median by default).

Storage: ``sqlite:///OUT/study.db`` unless ``storage`` is given (any SQLAlchemy URL, e.g.
PostgreSQL), so that workers on several machines join one study. Workers together run the asked
number of COMPLETE trials: before it trains, a trial counts the COMPLETE trials and the RUNNING ones
numbered below it, and if the budget is already taken it ends as FAIL with user attribute
``surplus``. Heartbeats mark the trial of a killed worker FAIL; Optuna's
``RetryHeartbeatStaleTrialCallback`` (its name since Optuna 4.9, which deprecated
``RetryFailedTrialCallback``) queues it again, and the next worker to ask runs it. A trial's
heartbeat beats every ``heartbeat_s`` seconds and goes stale after three missed beats. With the
embedded storage (no ``storage`` given) one tune process at a time works on the output folder (the
lock of :func:`~sb3_pcdqn.experiments.grid.folder_lock`), so trials it finds RUNNING were left by a
killed process: :func:`retry_orphans` fails and queues them again at once. Worker processes die with
the tune process; a worker's error reaches the caller as one line (:class:`TuneError`).
The pruner waits for the first half of the first seed's intervals before it prunes. A trial whose
training diverges (non-finite loss or network, :class:`~sb3_pcdqn.dqn.trials.DivergenceError`) ends
FAIL with user attribute ``diverged`` (never a best value); once the study holds ``max(10, 2 x
budget)`` such trials the worker stops with an error asking for a narrower search.

Progress: every trial a worker finishes is one line on stderr, with its number, state and value, the
best value so far and the COMPLETE count (:func:`trial_line`); surplus trials say nothing.

Outputs in OUT: ``trials.csv`` (number, state, params, value, duration), ``best.yaml`` (the best
trial's values as a fragment that ``grid`` and ``train`` take with ``--override`` or ``include:``),
``optimization_history.png`` and ``param_importances.png``.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import multiprocessing
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pcdqn.envs.config import MinefieldConfig, short_repr
from sb3_pcdqn.envs.records import finished_trials
from sb3_pcdqn.errors import ConfigError, DivergenceError, PCDQNError, SurplusTrial, TuneError
from sb3_pcdqn.experiments.config import (
    ALGO_SCHEMA,
    MAX_SEED,
    GridConfig,
    RunConfig,
    check_placement,
    knob_of,
    merge_fragments,
    parse_grid,
)
from sb3_pcdqn.experiments.files import remove_temporaries, write_atomic
from sb3_pcdqn.experiments.runner import build_model
from sb3_pcdqn.experiments.storage import hide_password, retry_orphans, storage_for
from sb3_pcdqn.experiments.workers import brief_lock, die_with_parent, folder_lock
from sb3_pcdqn.experiments.yaml_reader import dotted, line_of, read_yaml

ALIASES = {"sigma": "env.sigma", "lambda": "env.lambda_", "beta": "env.beta", "rho": "env.evaporation",
           "c": "env.c"}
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
COUPLED_KNOBS = ("size", "n_agents", "n_targets", "n_mines", "min_start_distance", "eps_0", "eps_min", "eps_max")
MAX_DIVERGED = 10  # a worker gives up once the study holds max(this, 2 x budget) diverged trials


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


def load_tune(path: str | Path) -> TuneConfig:
    """Read and validate a tune file (a grid file plus ``search`` and ``tune``)."""
    source = str(path)
    data, lines = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError("the top level must be a mapping", source, None, 1)
    data = merge_fragments(data, lines, source)
    search = data.pop("search", None)
    settings = data.pop("tune", None)
    grid = parse_grid(data, source=source, lines=lines, default_name=Path(path).stem)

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
        if section == "algo" and (key not in ALGO_SCHEMA or run.learner not in ALGO_SCHEMA[key][1]):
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
    harder), so the values that clash, if any, include a corner: the ends of every range, the smallest
    and largest of every list of choices.
    """
    coupled = [p for p in params if p.name.partition(".")[0] == "env" and p.name.partition(".")[2] in COUPLED_KNOBS]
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
            _apply(run, values)
        except (ConfigError, ValueError) as err:
            reason = err.reason if isinstance(err, ConfigError) else str(err)
            knob = knob_of(err)
            blamed = f"env.{knob}" if f"env.{knob}" in values else coupled[0].name
            shown = ", ".join(f"{name.partition('.')[2]}={short_repr(v)}" for name, v in values.items())
            raise fail(f"the searched values do not fit together at {shown}: {reason}", "search",
                       raw_names[blamed]) from None


def _integer_knob(section: str, key: str) -> bool:
    if section == "algo":
        return ALGO_SCHEMA[key][0][1].startswith("an integer")
    default = getattr(MinefieldConfig(), key)
    return isinstance(default, int) and not isinstance(default, bool)


def _check_value(param: Param, value: Any, run: RunConfig, fail: Any, raw_name: str) -> None:
    """Refuse a range end or choice the knob does not allow (with the file's other settings)."""
    try:
        _apply(run, {param.name: int(value) if param.integer else value})
    except (ConfigError, ValueError) as err:
        reason = err.reason if isinstance(err, ConfigError) else str(err)
        raise fail(f"{short_repr(value)} is outside the knob's range: {reason}", "search", raw_name) from None


def _apply(run: RunConfig, values: dict[str, Any]) -> RunConfig:
    """``run`` with the searched values set (validated)."""
    env, algo = dict(run.env), dict(run.algo)
    for name, value in values.items():
        section, _, key = name.partition(".")
        if section == "env":
            env[key] = value
        else:
            (check, text), _ = ALGO_SCHEMA[key]
            try:
                algo[key] = check(value)
            except ValueError:
                raise ConfigError(f"must be {text}, got {short_repr(value)}", key=name) from None
    config = MinefieldConfig.from_kwargs(**env)
    check_placement(config)
    return replace(run, env=config.to_dict(), algo=algo)


# --------------------------------------------------------------------------- the objective
class _IntervalReporter(BaseCallback):
    """Reports each interval's success to the Optuna trial and stops training when it is pruned."""

    def __init__(self, trial: optuna.Trial, interval: int, n_agents: int, step0: int) -> None:
        super().__init__()
        self.trial, self.interval, self.n_agents, self.step0 = trial, interval, n_agents, step0
        self.arrived: list[int] = []
        self.pruned = False

    def _on_step(self) -> bool:
        for record in finished_trials(self.locals["infos"]):
            self.arrived.append(record.arrived)
            if len(self.arrived) % self.interval == 0:
                k = len(self.arrived) // self.interval
                window = self.arrived[-self.interval:]
                self.trial.report(sum(window) / (self.interval * self.n_agents), self.step0 + k - 1)
                if self.trial.should_prune():
                    self.pruned = True
                    return False
        return True


def _objective(tune: TuneConfig, budget: int) -> Any:
    def objective(trial: optuna.Trial) -> float:
        _refuse_surplus(trial, budget)
        values = {p.name: p.suggest(trial) for p in tune.params}
        base = _apply(tune.base, values)
        n_intervals = base.train.trials // base.train.interval
        scores = []
        for i, seed in enumerate(tune.seeds):
            run = replace(base, seed=seed)
            from sb3_pcdqn.envs.vec_env import make_minefield_vec_env

            env = make_minefield_vec_env(n_worlds=run.train.n_worlds, seed=seed, **run.env)
            model = build_model(run, env)
            reporter = _IntervalReporter(trial, run.train.interval, run.env["n_agents"], i * n_intervals)
            try:
                model.learn(total_trials=run.train.trials, callback=reporter)  # type: ignore[call-arg]
            except DivergenceError as err:  # the trial ends FAIL (caught by the worker), never a best value
                trial.set_user_attr("diverged", f"seed {seed}: {err}")
                raise DivergenceError(f"trial {trial.number}, seed {seed}: {err}") from None
            if reporter.pruned:
                raise optuna.TrialPruned(f"pruned at interval {len(reporter.arrived) // run.train.interval}")
            last = reporter.arrived[: run.train.trials][-tune.objective_trials:]
            scores.append(sum(last) / (len(last) * run.env["n_agents"]))
        return float(np.mean(scores))

    return objective


def _refuse_surplus(trial: optuna.Trial, budget: int) -> None:
    """Raise :class:`SurplusTrial` when COMPLETE trials plus earlier RUNNING ones fill the budget."""
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.RUNNING)
    taken = sum(1 for t in trial.study.get_trials(deepcopy=False, states=states)
                if t.state == optuna.trial.TrialState.COMPLETE or t.number < trial.number)
    if taken >= budget:
        trial.set_user_attr("surplus", True)
        raise SurplusTrial(f"the study already has its {budget} trials")


# --------------------------------------------------------------------------- running a study
def _sampler(tune: TuneConfig, seed: int) -> optuna.samplers.BaseSampler:
    if tune.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=tune.startup_trials)


def _study(tune: TuneConfig, storage: str, name: str) -> optuna.Study:
    """The study (created if new), its sampler seeded ``tune.seed``."""
    warmup = (tune.base.train.trials // tune.base.train.interval) // 2
    sampler = _sampler(tune, tune.seed)
    pruner: optuna.pruners.BasePruner = (
        optuna.pruners.MedianPruner(n_startup_trials=tune.startup_trials, n_warmup_steps=warmup)
        if tune.pruner == "median"
        else optuna.pruners.NopPruner()
    )
    return optuna.create_study(study_name=name, storage=storage_for(storage, tune.heartbeat_s), sampler=sampler,
                               pruner=pruner,
                               direction="maximize", load_if_exists=True)


def sampler_seed(tune: TuneConfig, index: int, existing: int) -> int:
    """The sampler seed of worker ``index`` joining a study that holds ``existing`` trials.

    The first worker of a new study uses ``tune.seed``, so one worker on a new study gives the same
    trials every time. Any other worker (a second process, a rerun resuming the study, a worker on
    another machine) draws its own seed from ``tune.seed``, its index, the trials so far and its
    process id: with one seed for all, every worker's sampler would propose the same points (the
    random sampler, and TPE's startup trials), and a resumed study would repeat its first ones.
    """
    if index == 0 and existing == 0:
        return tune.seed
    entropy = [tune.seed, index, existing, os.getpid()]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def worker(tune_path: str, storage: str, name: str, budget: int, index: int = 0, progress: bool = False) -> int:
    """Run trials of the study until it holds ``budget`` COMPLETE trials; returns how many this ran.

    ``index`` numbers the worker processes of one ``tune`` call (see :func:`sampler_seed`); with
    ``progress`` each trial this worker finishes is one line on stderr (:func:`trial_line`).
    """
    import torch

    torch.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # a surplus trial is an expected FAIL, not news
    import sqlalchemy.exc

    tune = load_tune(tune_path)
    try:
        study = _study(tune, storage, name)
        study.sampler = _sampler(tune, sampler_seed(tune, index, len(study.get_trials(deepcopy=False))))
        return _work(study, _objective(tune, budget), budget, progress)
    except sqlalchemy.exc.SQLAlchemyError as err:  # e.g. the disk under an embedded study.db is full
        reason = str(getattr(err, "orig", None) or err).splitlines()[0]
        raise TuneError(f"storage {hide_password(storage)}: {type(err).__name__}: {reason}") from None


def _work(study: optuna.Study, objective: Any, budget: int, progress: bool = False) -> int:
    ran = 0
    mine: list[optuna.trial.FrozenTrial] = []  # this worker's trials (the study's last may be another's)
    while _count(study, optuna.trial.TrialState.COMPLETE) < budget:
        study.optimize(objective, n_trials=1, catch=(SurplusTrial, DivergenceError), gc_after_trial=False,
                       callbacks=[lambda _, trial: mine.append(trial)])
        last = mine[-1]
        if last.user_attrs.get("surplus"):
            break
        ran += 1
        if progress:
            print(trial_line(study, last, budget), file=sys.stderr, flush=True)
        diverged = sum(1 for t in study.get_trials(deepcopy=False) if t.user_attrs.get("diverged"))
        if diverged >= max(MAX_DIVERGED, 2 * budget):
            raise ConfigError(f"{diverged} trials of the study diverged (the last: {last.user_attrs.get('diverged')}); "
                              "narrow the search (e.g. algo.learning_rate)", key="search")
    return ran


def trial_line(study: optuna.Study, trial: optuna.trial.FrozenTrial, budget: int) -> str:
    """One line on a finished trial: its number, state and value, the best so far, the COMPLETE count::

        tune paper: trial 7 COMPLETE, value 0.5120; best 0.5300 (trial 3); 5/60 complete
    """
    state = trial.state.name
    if trial.state == optuna.trial.TrialState.COMPLETE and trial.value is not None:
        what = f"{state}, value {trial.value:.4f}"
    elif trial.user_attrs.get("diverged"):
        what = f"{state} (diverged)"
    elif trial.state == optuna.trial.TrialState.PRUNED:
        steps = trial.intermediate_values
        what = f"{state} after {len(steps)} intervals" if steps else state
    else:
        what = state
    complete = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
                if t.value is not None]
    best = max(complete, key=lambda t: t.value, default=None)  # type: ignore[arg-type, return-value]
    shown = f"best {best.value:.4f} (trial {best.number})" if best is not None else "no COMPLETE trial yet"
    return f"tune {study.study_name}: trial {trial.number} {what}; {shown}; {len(complete)}/{budget} complete"


def _count(study: optuna.Study, state: optuna.trial.TrialState) -> int:
    return len(study.get_trials(deepcopy=False, states=(state,)))


def run_tune(tune_path: str | Path, out_dir: str | Path, n_trials: int = 20, jobs: int = 1,
             storage: str | None = None, study_name: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Optimise the study with ``jobs`` local workers until it has ``n_trials`` COMPLETE trials; write outputs."""
    tune = load_tune(tune_path)
    if n_trials < 1 or jobs < 1:
        raise ConfigError("must be positive integers", key="--trials/--jobs")
    out = Path(out_dir)
    url = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    name = study_name or tune.grid.name
    if storage:
        storage_for(url)  # fail early on a bad URL, before anything is written
    out.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # errors are one line; "study created" is not news
    # With the embedded storage one tune process at a time works on a folder (and so on its study): trials
    # left RUNNING are a killed process's, failed and queued again here. With a shared storage, workers
    # share the folder too and hold the lock only to write the outputs; heartbeats retry their trials.
    with folder_lock(out) if storage is None else contextlib.nullcontext():
        study = _study(tune, url, name)  # create the study once, before the workers race for it
        if storage is None:
            remove_temporaries(out)
            retry_orphans(study)
        if jobs == 1:
            worker(str(tune_path), url, name, n_trials, progress=progress)
        else:
            _run_workers(jobs, str(tune_path), url, name, n_trials, progress)
        study = optuna.load_study(study_name=name, storage=storage_for(url))
        with contextlib.nullcontext() if storage is None else brief_lock(out):
            return write_outputs(study, tune, out, url)


def _run_workers(jobs: int, tune_path: str, url: str, name: str, budget: int, progress: bool = False) -> None:
    """``jobs`` worker processes (they die with this one); raise the first one's error, if any."""
    context = multiprocessing.get_context("spawn")
    errors = context.SimpleQueue()
    procs = [context.Process(target=_worker_process, args=(tune_path, url, name, budget, errors, i, progress))
             for i in range(jobs)]
    for proc in procs:
        proc.start()
    for proc in procs:
        proc.join()
    if not errors.empty():
        raise TuneError(*errors.get())
    if any(proc.exitcode for proc in procs):
        codes = ", ".join(str(proc.exitcode) for proc in procs)
        raise TuneError(f"a tune worker process ended abnormally (exit codes {codes})")


def _worker_process(tune_path: str, url: str, name: str, budget: int, errors: Any, index: int,
                    progress: bool) -> None:
    die_with_parent()
    try:
        worker(tune_path, url, name, budget, index, progress)
    except Exception as err:  # one line for the parent to raise; no traceback on the worker's stderr
        status = err.exit_status if isinstance(err, PCDQNError) else 2 if isinstance(err, ValueError) else 1
        errors.put((str(err).splitlines()[0] if str(err) else type(err).__name__, status))
        sys.exit(1)


def write_outputs(study: optuna.Study, tune: TuneConfig, out: Path, url: str) -> dict[str, Any]:
    """trials.csv, best.yaml and the two PNGs; returns their paths and the best value."""
    import pandas as pd

    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict[str, Any] = {"number": t.number, "state": t.state.name}
        row.update({f"params_{k}": v for k, v in t.params.items()})
        row["value"] = t.value
        row["duration_s"] = t.duration.total_seconds() if t.duration else None
        rows.append(row)
    frame = pd.DataFrame(rows)
    paths: dict[str, Any] = {"trials": out / "trials.csv"}
    write_atomic(paths["trials"], frame.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    result: dict[str, Any] = {"paths": paths, "complete": len(complete), "dashboard": dashboard_hint(url)}
    if complete:
        best = study.best_trial
        fragment: dict[str, dict[str, Any]] = {"env": {}, "algo": {}}
        for name, value in best.params.items():
            section, _, key = name.partition(".")
            fragment[section][key] = value
        text = (f"# best trial {best.number} of study {study.study_name!r}: mean success {best.value:.4f}\n"
                f"# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)\n")
        paths["best"] = out / "best.yaml"
        write_atomic(paths["best"], text + yaml.safe_dump({k: v for k, v in fragment.items() if v}, sort_keys=True))
        result["best_value"], result["best_params"] = best.value, dict(best.params)
        paths.update(_plots(study, out))
    return result


def dashboard_hint(url: str) -> str:
    """How to browse the study in ``optuna-dashboard`` (and how to install it, where it is not installed)."""
    import importlib.util

    command = f"optuna-dashboard {hide_password(url)}"
    if importlib.util.find_spec("optuna_dashboard") is None:
        command += ' (install it with: pip install "sb3-pcdqn[dashboard]")'
    return command


def _plots(study: optuna.Study, out: Path) -> dict[str, Path]:
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    from optuna.visualization import matplotlib as ovm

    paths = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna marks its matplotlib plots experimental
        ax = ovm.plot_optimization_history(study)
        ax.set_xlabel("trial")
        ax.set_ylabel("mean success (last trials of training)")
        paths["history"] = _save(ax.figure, out / "optimization_history.png")
        complete = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
        if len(complete) >= 2 and len(study.best_trial.params) >= 1:
            try:
                ax = ovm.plot_param_importances(study)
                paths["importances"] = _save(ax.figure, out / "param_importances.png")
            except (RuntimeError, ValueError, ZeroDivisionError) as err:  # e.g. every value equal
                print(f"parameter importances not plotted: {err}", file=sys.stderr)
    return paths


def _save(figure: Any, path: Path) -> Path:
    import io

    figure.set_size_inches(6.4, 4.0)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=150)
    write_atomic(path, buffer.getvalue())
    import matplotlib.pyplot as plt

    plt.close(figure)
    return path
