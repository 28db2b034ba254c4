"""Optuna tuning of the pheromone and reward knobs (sigma, lambda, beta, rho, c) and any RL knob: the
objective and the worker processes that run a study.

The tune file is read by :mod:`.tune_config`; the study's outputs are written by :mod:`.tune_report`.

Objective: the mean success over the last ``objective_trials`` training trials, averaged over the
seeds. Every ``train.interval`` trials the success of that interval is reported (steps counted
across the seeds in order) to the pruner (median by default). The seeds of a trial of a learner that
packs train together in one process (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`; packs of at most
:data:`~.runner.MAX_PACK_SEEDS` seeds, one after another), with the same results, reports and pruning
as one by one.

Storage: ``sqlite:///OUT/study.db`` unless ``storage`` is given (any SQLAlchemy URL, e.g.
PostgreSQL), so that workers on several machines join one study. Workers together run the asked
number of COMPLETE trials: before it trains, a trial counts the COMPLETE trials and the RUNNING ones
numbered below it, and if the budget is already taken it ends as FAIL with user attribute
``surplus``; the worker then waits while other workers' trials run, since one that dies leaves its
part of the budget to the others (it stops waiting after two minutes in which those trials show no
progress: no interval reported, none ended). Heartbeats mark the trial of a killed worker FAIL; Optuna's
``RetryHeartbeatStaleTrialCallback`` (its name since Optuna 4.9, which deprecated
``RetryFailedTrialCallback``) queues it again, and the next worker to ask runs it. A trial's
heartbeat beats every ``heartbeat_s`` seconds and goes stale after three missed beats. A study that
reached its budget writes its outputs even if a local worker process died on the way (a note says
so); a server lost on the way is one :class:`~sb3_pcdqn.errors.StorageError` line. With the
embedded storage (no ``storage`` given) one tune process at a time works on the output folder (the
lock of :func:`~sb3_pcdqn.experiments.folders.workers.folder_lock`), so trials it finds RUNNING were left by
a killed process: :func:`~sb3_pcdqn.experiments.running.storage.retry_orphans` fails and queues them again at
once. Worker processes die with the tune process; a worker's error reaches the caller as one line
(:class:`~sb3_pcdqn.errors.TuneError`).
The pruner waits for the first half of the first seed's intervals before it prunes. A trial whose
training diverges (non-finite loss or network, :class:`~sb3_pcdqn.errors.DivergenceError`) ends
FAIL with user attribute ``diverged`` (never a best value); once the study holds ``max(10, 2 x
budget)`` such trials the worker stops with an error asking for a narrower search.

Progress: every trial a worker finishes is one line on stderr, with its number, state and value, the
best value so far and the COMPLETE count (:func:`trial_line`); surplus trials say nothing.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from sb3_pcdqn.dqn.trials import TrialRecorder
from sb3_pcdqn.envs.records import finished_trials, outcome_rates
from sb3_pcdqn.errors import ConfigError, DivergenceError, PCDQNError, SurplusTrial, TuneError
from sb3_pcdqn.experiments.folders.files import remove_temporaries
from sb3_pcdqn.experiments.folders.workers import brief_lock, folder_lock
from sb3_pcdqn.experiments.running.runner import MAX_PACK_SEEDS, build_model, build_pack, pack_key
from sb3_pcdqn.experiments.running.storage import retry_orphans, storage_faults, storage_for
from sb3_pcdqn.experiments.schema.grid_file import MAX_RUNS
from sb3_pcdqn.experiments.tuning.tune_config import TuneConfig, apply_values, load_tune
from sb3_pcdqn.experiments.tuning.tune_report import write_outputs
from sb3_pcdqn.lifeline import spawning_workers

MAX_DIVERGED = 10  # a worker gives up once the study holds max(this, 2 x budget) diverged trials
RUNNING_POLL_S = 1.0  # seconds between a waiting worker's looks at the trials other workers run
RUNNING_PATIENCE_S = 120.0  # a waiting worker stops after this long without progress of the trials it waits for


# --------------------------------------------------------------------------- the objective
class _IntervalReporter(TrialRecorder):
    """Reports each interval's success to the Optuna trial and stops training when it is pruned."""

    def __init__(self, trial: optuna.Trial, interval: int, step0: int) -> None:
        super().__init__()
        self.trial, self.interval, self.step0 = trial, interval, step0
        self.pruned = False

    def _on_step(self) -> bool:
        for record in finished_trials(self.locals["infos"]):
            self.records.append(record)
            if len(self.records) % self.interval == 0:
                k = len(self.records) // self.interval
                self.trial.report(outcome_rates(self.records[-self.interval:])["arrived"], self.step0 + k - 1)
                if self.trial.should_prune():
                    self.pruned = True
                    return False
        return True


def _objective(tune: TuneConfig, budget: int) -> Any:
    def objective(trial: optuna.Trial) -> float:
        _refuse_surplus(trial, budget)
        values = {p.name: p.suggest(trial) for p in tune.params}
        base = apply_values(tune.base, values)
        if len(tune.seeds) > 1 and pack_key(base) is not None:
            return _packed_objective(trial, tune, base)
        n_intervals = base.train.trials // base.train.interval
        scores = []
        for i, seed in enumerate(tune.seeds):
            run = replace(base, seed=seed)
            from sb3_pcdqn.envs.vec_env import MinefieldVecEnv

            env = MinefieldVecEnv(run.env, n_worlds=run.train.n_worlds, seed=seed)
            model = build_model(run, env)
            reporter = _IntervalReporter(trial, run.train.interval, i * n_intervals)
            try:
                model.learn(total_trials=run.train.trials, callback=reporter)  # type: ignore[call-arg]
            except DivergenceError as err:  # the trial ends FAIL (caught by the worker), never a best value
                _diverged(trial, seed, err)
            if reporter.pruned:
                raise optuna.TrialPruned(f"pruned at interval {len(reporter.records) // run.train.interval}")
            scores.append(outcome_rates(reporter.records[: run.train.trials][-tune.objective_trials:])["arrived"])
        return float(np.mean(scores))

    return objective


def _diverged(trial: optuna.Trial, seed: int, err: DivergenceError) -> None:
    trial.set_user_attr("diverged", f"seed {seed}: {err}")
    raise DivergenceError(f"trial {trial.number}, seed {seed}: {err}") from None


def _packed_objective(trial: optuna.Trial, tune: TuneConfig, base: Any) -> float:
    """The objective with the trial's seeds trained together (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`).

    Every seed trains as it does alone, and the intervals reach the pruner in the order of the sequential
    objective (all of seed 0's, then seed 1's, ...): a seed's reports wait until the seeds before it are
    done, so the trial is pruned, fails or completes exactly as it does when its seeds train one by one.
    """
    scores = []
    for first in range(0, len(tune.seeds), MAX_PACK_SEEDS):  # packs of at most MAX_PACK_SEEDS, one after another
        seeds = tune.seeds[first:first + MAX_PACK_SEEDS]
        pack = build_pack([replace(base, seed=seed) for seed in seeds])
        reports = _OrderedReports(trial, base.train.interval, base.train.trials // base.train.interval, pack.seeds,
                                  first)
        pack.learn(base.train.trials, on_step=reports.step)
        reports.step()  # seeds that finished on the last step
        if reports.pruned:
            raise optuna.TrialPruned(f"pruned at interval {reports.reported[reports.cursor]}")
        if reports.error is not None:
            _diverged(trial, seeds[reports.cursor], reports.error)
        scores += [outcome_rates(seed.records[: base.train.trials][-tune.objective_trials:])["arrived"]
                   for seed in pack.seeds]
    return float(np.mean(scores))


class _OrderedReports:
    """Reports a pack's intervals to the trial in seed order; :meth:`step` says whether training goes on.
    ``first`` is the position of the pack's first seed among the trial's seeds (its reports' steps follow
    those of the seeds before it)."""

    def __init__(self, trial: optuna.Trial, interval: int, n_intervals: int, seeds: list[Any], first: int = 0) -> None:
        self.trial, self.interval, self.n_intervals, self.seeds = trial, interval, n_intervals, seeds
        self.first = first
        self.reported = [0] * len(seeds)
        self.cursor = 0
        self.pruned = False
        self.error: DivergenceError | None = None

    def step(self) -> bool:
        while self.cursor < len(self.seeds) and not self.pruned and self.error is None:
            seed, c = self.seeds[self.cursor], self.cursor
            while (self.reported[c] + 1) * self.interval <= len(seed.records):
                k = self.reported[c] = self.reported[c] + 1
                success = outcome_rates(seed.records[(k - 1) * self.interval:k * self.interval])["arrived"]
                self.trial.report(success, (self.first + c) * self.n_intervals + k - 1)
                if self.trial.should_prune():
                    self.pruned = True
                    return False
            if not seed.done:
                return True
            if seed.error is not None:
                self.error = seed.error
                return False
            self.cursor += 1
        return not (self.pruned or self.error is not None)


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


def worker(tune_path: str, storage: str, name: str, budget: int, index: int = 0, progress: bool = False,
           max_runs: int = MAX_RUNS) -> int:
    """Run trials of the study until it holds ``budget`` COMPLETE trials; returns how many this ran.

    ``index`` numbers the worker processes of one ``tune`` call (see :func:`sampler_seed`); with
    ``progress`` each trial this worker finishes is one line on stderr (:func:`trial_line`);
    ``max_runs`` is the tune file's run limit (:func:`~.tune_config.load_tune`).
    """
    import torch

    torch.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.ERROR)  # a surplus trial is an expected FAIL, not news
    tune = load_tune(tune_path, max_runs)
    with storage_faults(storage):  # a full disk under an embedded study.db, a server lost: one line
        study = _study(tune, storage, name)
        study.sampler = _sampler(tune, sampler_seed(tune, index, len(study.get_trials(deepcopy=False))))
        return _work(study, _objective(tune, budget), budget, progress)


def _work(study: optuna.Study, objective: Any, budget: int, progress: bool = False) -> int:
    ran = 0
    mine: list[optuna.trial.FrozenTrial] = []  # this worker's trials (the study's last may be another's)
    while _count(study, optuna.trial.TrialState.COMPLETE) < budget:
        study.optimize(objective, n_trials=1, catch=(SurplusTrial, DivergenceError), gc_after_trial=False,
                       callbacks=[lambda _, trial: mine.append(trial)])
        last = mine[-1]
        if last.user_attrs.get("surplus"):
            if _wait_for_running(study, budget):  # others held the rest of the budget, and one of them ended
                continue
            break
        ran += 1
        if progress:
            print(trial_line(study, last, budget), file=sys.stderr, flush=True)
        diverged = sum(1 for t in study.get_trials(deepcopy=False) if t.user_attrs.get("diverged"))
        if diverged >= max(MAX_DIVERGED, 2 * budget):
            raise ConfigError(f"{diverged} trials of the study diverged (the last: {last.user_attrs.get('diverged')}); "
                              "narrow the search (e.g. algo.learning_rate)", key="search")
    return ran


def _wait_for_running(study: optuna.Study, budget: int) -> bool:
    """Wait while the study has fewer than ``budget`` COMPLETE trials and others are RUNNING, until one of them
    ends or its heartbeat goes stale (it is then failed and queued again, for this worker to take): True.

    False when the RUNNING trials show no progress (no trial ends, no interval is reported) for
    :data:`RUNNING_PATIENCE_S`: a worker killed before its trial's first heartbeat leaves a trial that no
    heartbeat check fails, and this worker then stops instead of waiting for it forever."""
    import time
    import warnings

    def running() -> dict[int, int]:
        return {t.number: len(t.intermediate_values)
                for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))}

    seen, since = running(), time.monotonic()
    while seen and _count(study, optuna.trial.TrialState.COMPLETE) < budget:
        time.sleep(RUNNING_POLL_S)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        now = running()
        if any(number not in now for number in seen):
            return True  # a trial ended (or went stale and is queued again)
        if now != seen:
            seen, since = now, time.monotonic()  # progress: an interval reported, or a new trial started
        elif time.monotonic() - since > RUNNING_PATIENCE_S:
            return False
    return True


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
             storage: str | None = None, study_name: str | None = None, progress: bool = True,
             max_runs: int = MAX_RUNS) -> dict[str, Any]:
    """Optimise the study with ``jobs`` local workers until it has ``n_trials`` COMPLETE trials; write outputs.

    A tune file whose grid names more than ``max_runs`` runs (seeds) is refused before it is expanded.
    """
    tune = load_tune(tune_path, max_runs)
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
    with folder_lock(out) if storage is None else contextlib.nullcontext(), storage_faults(url):
        study = _study(tune, url, name)  # create the study once, before the workers race for it
        if storage is None:
            remove_temporaries(out)
            retry_orphans(study)
        if jobs == 1:
            worker(str(tune_path), url, name, n_trials, progress=progress, max_runs=max_runs)
        else:
            _run_workers(jobs, str(tune_path), url, name, n_trials, progress, max_runs)
        study = optuna.load_study(study_name=name, storage=storage_for(url))
        with contextlib.nullcontext() if storage is None else brief_lock(out):
            return write_outputs(study, out, url)


def _run_workers(jobs: int, tune_path: str, url: str, name: str, budget: int, progress: bool = False,
                 max_runs: int = MAX_RUNS) -> None:
    """``jobs`` worker processes (they die with this one); raise the first one's error, if any."""
    context = multiprocessing.get_context("spawn")
    errors = context.SimpleQueue()
    procs = [context.Process(target=_worker_process,
                             args=(tune_path, url, name, budget, errors, i, progress, max_runs))
             for i in range(jobs)]
    with spawning_workers():
        for proc in procs:
            proc.start()
    for proc in procs:
        proc.join()
    failure = errors.get() if not errors.empty() else None
    codes = [proc.exitcode for proc in procs]
    if failure is None and not any(codes):
        return
    died = failure[0] if failure else (
        f"a tune worker process ended abnormally (exit codes {', '.join(map(str, codes))})")
    try:
        study = optuna.load_study(study_name=name, storage=storage_for(url))
        complete = _count(study, optuna.trial.TrialState.COMPLETE)
    except Exception:  # the storage itself is gone: the worker's error says so
        complete = 0
    if complete >= budget:  # the other workers finished the study: say so, and go on to the outputs
        print(f"sb3-pcdqn tune: note: {died}; the study reached its {budget} trials without it", file=sys.stderr)
        return
    raise TuneError(*failure) if failure else TuneError(died)


def _worker_process(tune_path: str, url: str, name: str, budget: int, errors: Any, index: int,
                    progress: bool, max_runs: int) -> None:
    try:
        worker(tune_path, url, name, budget, index, progress, max_runs)
    except Exception as err:  # one line for the parent to raise; no traceback on the worker's stderr
        status = err.exit_status if isinstance(err, PCDQNError) else 2 if isinstance(err, ValueError) else 1
        errors.put((str(err).splitlines()[0] if str(err) else type(err).__name__, status))
        sys.exit(1)
