"""Command line: ``sb3-pcdqn VERB ...``; a thin layer over functions callable from Python."""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence

import numpy as np

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.records import RATE_COLUMNS, TrialRecord, finished_trials, outcome_rates
from sb3_pcdqn.errors import PCDQNError
from sb3_pcdqn.experiments.schema.limits import MAX_AGENT_STEPS, MAX_RUNS
from sb3_pcdqn.grids import shipped
from sb3_pcdqn.lifeline import SIGNAL_STATUS, Terminated, signals_handled


def run_random_demo(trials: int = 1000, n_worlds: int = 32, seed: int = 0, progress: bool = True,
                    **knobs: object) -> dict[str, float]:
    """Random agents on the minefield for ``trials`` trials; returns the four outcome rates.

    Actions are uniform and drawn from a generator seeded with ``seed``, so a seed gives the same rates.
    """
    from sb3_pcdqn.envs.vec_env import make_minefield_vec_env
    from sb3_pcdqn.progress import Progress

    env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)  # type: ignore[arg-type]
    env.reset()
    rng = np.random.default_rng(seed)
    records: list[TrialRecord] = []
    bar = Progress(trials, "trial", desc="demo", enabled=progress)
    while len(records) < trials:
        actions = rng.integers(0, env.config.n_actions, size=env.num_envs)
        _, _, _, infos = env.step(actions)
        records.extend(finished_trials(infos)[: trials - len(records)])
        bar.update(len(records))
    bar.close()
    return outcome_rates(records)


def _int_at_least(low: int, what: str, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer >= ``low`` (and <= ``high``), else a message saying what was expected."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_non_negative_int = _int_at_least(0, "a non-negative integer")
_env_seed = _int_at_least(0, "an integer in 0..2**63 - 1 (the env's seeds)", 2**63 - 1)
_run_seed = _int_at_least(0, "an integer in 0..2**32 - 1 (a run's seeds)", 2**32 - 1)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-pcdqn", description=__doc__)
    from sb3_pcdqn import __version__

    parser.add_argument("--version", action="version", version=f"sb3-pcdqn {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")

    demo = verbs.add_parser("demo", help="random agents on the minefield; prints the four outcome rates")
    demo.add_argument("--trials", type=_positive_int, default=1000, help="trials to run (default 1000)")
    demo.add_argument("--worlds", type=_positive_int, default=32, help="worlds stepped together (default 32)")
    demo.add_argument("--seed", type=_env_seed, default=0, help="seed of worlds and actions (default 0)")
    demo.add_argument("--size", type=_positive_int, default=16, help="field side (default 16)")
    demo.add_argument("--agents", type=_positive_int, default=4, help="agents per world (default 4)")
    demo.add_argument("--mines", type=_non_negative_int, default=15, help="mines per world (default 15)")
    demo.add_argument("--no-pheromone", action="store_true", help="switch the pheromone medium off")
    demo.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    train = verbs.add_parser("train", help="train one run (default: PCDQN on the paper setup, 2000 trials)")
    train.add_argument("config", nargs="?", help="a grid-style YAML file, or the name of a shipped grid "
                                                 f"({_SHIPPED}; default: the paper setup)")
    train.add_argument("--variant", help="the variant to train (default: the file's first)")
    train.add_argument("--seed", type=_run_seed, default=None, help="seed (default: the file's first, or 0)")
    train.add_argument("--trials", type=_positive_int, default=None, help="trials to train (default 2000)")
    train.add_argument("--out", help="run folder (default: runs/<run id>)")
    train.add_argument("--force", action="store_true", help="replace a finished run folder")
    train.add_argument("--no-progress", action="store_true", help="hide the progress display")
    train.add_argument("--override", action="append", default=[], metavar="FILE",
                       help="a fragment (env/algo/train, e.g. a tuning best.yaml) laid over the config")
    _add_max_runs(train)
    _add_training_arguments(train)

    grid = verbs.add_parser("grid", help="run every cell x seed of a grid file, resumably, then report")
    grid.add_argument("config", help=f"a grid YAML file, or the name of a shipped grid ({_SHIPPED})")
    grid.add_argument("--override", action="append", default=[], metavar="FILE",
                      help="a fragment (env/algo/train, e.g. a tuning best.yaml) laid over the file")
    grid.add_argument("--out", help="output folder (default: reports/<grid name>)")
    grid.add_argument("--jobs", type=_positive_int, default=1, help="runs in parallel processes (default 1)")
    grid.add_argument("--storage", help="SQLAlchemy URL (e.g. PostgreSQL) of a grid shared by several workers")
    grid.add_argument("--study", help="study name in the storage (default: grid-<name>)")
    grid.add_argument("--no-progress", action="store_true", help="hide the progress display")
    grid.add_argument("--no-pack", action="store_true",
                      help="train every run in its own process (default: a cell's seeds together, same results)")
    _add_max_runs(grid)
    _add_training_arguments(grid)

    tune = verbs.add_parser("tune", help="Optuna search over sigma, lambda, beta, rho, c (and RL knobs)")
    tune.add_argument("config", help="a tune YAML file (a grid file with a search: block), or a shipped one (tune)")
    tune.add_argument("--out", required=True, help="output folder (study.db, trials.csv, best.yaml, PNGs)")
    tune.add_argument("--trials", type=_positive_int, default=20, help="COMPLETE trials the study needs (default 20)")
    tune.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes (default 1)")
    tune.add_argument("--storage", help="SQLAlchemy URL of a shared study (default: sqlite under --out)")
    tune.add_argument("--study", help="study name (default: the file's name)")
    tune.add_argument("--no-progress", action="store_true", help="no line per finished trial")
    _add_max_runs(tune)

    report = verbs.add_parser("report", help="intervals.csv, summary.csv and plots from a grid folder")
    report.add_argument("folder", help="a grid output folder")

    compare = verbs.add_parser("compare", help="final success or another rate against a reference cell, stability")
    compare.add_argument("cells", nargs="+", metavar="DIR[:VARIANT]",
                         help="cells of grid report folders; the first is the reference")
    compare.add_argument("--out", help="also write the table to this CSV file")
    compare.add_argument("--metric", choices=RATE_COLUMNS, default="success",
                         help="the rate to compare (default: success)")

    evaluate = verbs.add_parser("evaluate", help="greedy trials of a saved model zip; prints the four rates")
    evaluate.add_argument("zip", help="a model.zip written by train or grid")
    evaluate.add_argument("--trials", type=_positive_int, default=100, help="trials to run (default 100)")
    evaluate.add_argument("--seed", type=_env_seed, default=0, help="env seed (default 0)")
    evaluate.add_argument("--csv", help="write the trial records to this CSV file")
    evaluate.add_argument("--gif", help="write an animated GIF of the first trials of world 0, numbered as in the CSV")
    evaluate.add_argument("--config", metavar="FILE",
                          help="a run's config.yaml or a grid file (or a shipped grid's name), for a zip saved by "
                               "PCDQN.save(); wins over the zip's own config")
    evaluate.add_argument("--variant", metavar="V",
                          help="with a grid file as --config: its variant (default: the file's first); it must name "
                               "one cell")
    evaluate.add_argument("--max-agent-steps", type=_positive_int, default=MAX_AGENT_STEPS, metavar="N",
                          help="refuse an evaluation that may take more agent-steps (trials / worlds x max_steps x "
                               f"agents; default {MAX_AGENT_STEPS})")
    evaluate.add_argument("--trust", action="store_true",
                          help="load the zip with SB3's full loader, which unpickles it: this can run "
                               "arbitrary code, use it only for files you trust")
    return parser


def _add_max_runs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--max-runs", type=_positive_int, default=MAX_RUNS, metavar="N",
                        help=f"refuse a file that expands to more runs, before expanding it (default {MAX_RUNS})")


def _add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """``--device`` and ``--tensorboard-log``, as rl-zoo3's ``train`` takes them."""
    parser.add_argument("--device", default="auto",
                        help="torch device of the learners: auto (CUDA if available), cpu, cuda, cuda:1, ... "
                             "(default auto; results are bit for bit reproducible on the CPU)")
    parser.add_argument("-tb", "--tensorboard-log", metavar="DIR", default=None,
                        help="write SB3's tensorboard logs of each run into DIR/<run id>_1 (needs tensorboard)")


def _training_options(args: argparse.Namespace) -> tuple[str, str | None]:
    """The ``device`` and ``tensorboard_log`` of a command line, checked before any run starts."""
    import torch

    try:
        device = str(torch.device(args.device)) if args.device != "auto" else "auto"
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"--device {args.device}: {err}") from None
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {args.device}: no CUDA device is available here; use cpu or auto")
    if args.tensorboard_log is not None:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise ValueError('--tensorboard-log needs tensorboard: pip install "sb3-pcdqn[tensorboard]"')
    return device, args.tensorboard_log


def _config_path(text: str) -> str:
    """A config named on the command line: an existing file, or a shipped grid's name (see :mod:`.grids`)."""
    from sb3_pcdqn.errors import ConfigError
    from sb3_pcdqn.grids import resolve

    path = resolve(text)
    if not path.exists():
        raise ConfigError(f"no such file, and not the name of a shipped grid ({_SHIPPED})", text)
    return str(path)


_SHIPPED = ", ".join(shipped())  # the shipped grids' names, for help texts and messages


INCOMPLETE_STATUS = 5
"""The exit status of a shared grid's worker that stopped with runs unfinished (:mod:`.experiments.running.grid`)."""


def _fail(verb: str, message: object, status: int) -> int:
    print(f"sb3-pcdqn {verb}: error: {message}", file=sys.stderr)
    return status


def _os_error(err: OSError) -> str:
    """``PATH: reason`` for an operating-system error (the folder, for a writer's temporary file)."""
    import os
    from pathlib import Path

    from sb3_pcdqn.experiments.folders.files import is_temporary

    if err.filename is None:
        return str(err)
    path = Path(os.fsdecode(err.filename))
    return f"{path.parent if is_temporary(path) else path}: {err.strerror or err}"


def _print_rates(rates: dict[str, float]) -> None:
    for name in OUTCOMES:
        print(f"  {name:<10} {rates[name]:7.2%}")


def _train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sb3_pcdqn.experiments.folders.run_folder import is_finished
    from sb3_pcdqn.experiments.running.runner import run_one
    from sb3_pcdqn.experiments.schema.grid_file import default_grid, load_grid

    device, tensorboard_log = _training_options(args)
    if args.config:
        grid = load_grid(_config_path(args.config), overrides=tuple(args.override), max_runs=args.max_runs)
    else:
        grid = default_grid()
        if args.override:
            from sb3_pcdqn.experiments.schema.grid_file import merge_fragments, parse_grid

            data = merge_fragments({"name": "pcdqn"}, {}, "<defaults>", tuple(args.override))
            grid = parse_grid(data, source="<defaults>", default_name="pcdqn")
    runs = grid.runs()
    variant = args.variant or runs[0].cell["variant"]
    seed = args.seed if args.seed is not None else runs[0].seed
    chosen = [r for r in runs if r.cell["variant"] == variant and r.seed == seed]
    if not chosen:
        known = sorted({r.cell["variant"] for r in runs})
        raise ValueError(f"--variant {variant!r} with --seed {seed} is not in the config; variants: {', '.join(known)}")
    if len(chosen) > 1:
        raise ValueError(f"the config has {len(chosen)} cells for variant {variant!r}; train runs one: use grid")
    run = chosen[0]
    if args.trials is not None:
        run = run.over({"train.trials": args.trials})  # resolved again: the run is checked as a whole
    out = Path(args.out) if args.out else Path("runs") / run.run_id
    if is_finished(out) and not args.force:
        raise ValueError(f"{out} holds a finished run; use --force to replace it or --out for another folder")
    print(f"training {run.learner} ({run.run_id}) for {run.train.trials} trials -> {out}", file=sys.stderr)
    info = run_one(run, out, progress=not args.no_progress, device=device, tensorboard_log=tensorboard_log)
    last = info["last_interval"]
    print(f"finished {info['trials']} trials, {info['timesteps']} timesteps in {info['wall_time_s']:.1f} s: {out}")
    print(f"last {last['last'] - last['first'] + 1} trials ({last['first']}-{last['last']}), share of agents:")
    _print_rates(last["rates"])
    print(f"next: sb3-pcdqn evaluate {out / 'model.zip'} --trials 100 --seed 0")
    return 0


def _grid(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from pathlib import Path

    from sb3_pcdqn.experiments.running.grid import run_grid
    from sb3_pcdqn.experiments.schema.grid_file import load_grid

    device, tensorboard_log = _training_options(args)
    grid = load_grid(_config_path(args.config), overrides=tuple(args.override), max_runs=args.max_runs)
    out = Path(args.out) if args.out else Path("reports") / grid.name
    result = run_grid(grid, out, jobs=args.jobs, progress=not args.no_progress, command=["sb3-pcdqn", *argv],
                      storage=args.storage, study_name=args.study, device=device, tensorboard_log=tensorboard_log,
                      pack=not args.no_pack)
    print(f"{out}: {len(result.done)} runs done, {len(result.skipped)} already finished, {len(result.failed)} failed")
    for run_id, error in sorted(result.failed.items()):
        print(f"  failed {run_id}: {error}", file=sys.stderr)
    if result.missing:
        more = len(result.missing) - 5
        shown = ", ".join(result.missing[:5]) + (f" and {more} more" if more > 0 else "")
        print(f"sb3-pcdqn grid: {len(result.missing)} runs of the shared grid are unfinished ({shown}): they failed "
              "in another worker or were retried too often; no report was written", file=sys.stderr)
    for path in result.report.values():
        print(f"  wrote {path}")
    return 1 if result.failed else INCOMPLETE_STATUS if result.missing else 0


def _tune(args: argparse.Namespace) -> int:
    from sb3_pcdqn.experiments.tuning.tune import run_tune

    result = run_tune(_config_path(args.config), args.out, n_trials=args.trials, jobs=args.jobs,
                      storage=args.storage, study_name=args.study, progress=not args.no_progress,
                      max_runs=args.max_runs)
    print(f"{args.out}: {result['complete']} COMPLETE trials")
    if "best_value" in result:
        print(f"  best mean success {result['best_value']:.4f}: {result['best_params']}")
    for path in result["paths"].values():
        print(f"  wrote {path}")
    print(f"  browse the study: {result['dashboard']}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sb3_pcdqn.experiments.folders.workers import folder_lock
    from sb3_pcdqn.experiments.reports.report import has_finished_runs, write_report

    folder = Path(args.folder)
    if not folder.is_dir():
        raise ValueError(f"{args.folder}: no such folder")
    from_intervals = not has_finished_runs(folder) and (folder / "intervals.csv").is_file()
    if from_intervals:
        print(f"{folder} holds no finished runs: rebuilding the summary and plots from its intervals.csv",
              file=sys.stderr)
    if not from_intervals and not has_finished_runs(folder):
        write_report(folder)  # refuses: nothing to report (and no lock file left behind)
    with folder_lock(folder):  # never while a grid writes the same folder (GridBusyError, status 4)
        paths = write_report(folder, from_intervals=from_intervals)
    for path in paths.values():
        print(f"wrote {path}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sb3_pcdqn.experiments.folders.files import write_atomic
    from sb3_pcdqn.experiments.reports.compare import compare, load_cell, markdown

    table = compare([(name, load_cell(name)) for name in args.cells], args.metric)
    if args.out:
        write_atomic(Path(args.out), table.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    print(markdown(table, args.metric), end="")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from sb3_pcdqn.experiments.evaluation.evaluate import evaluate

    result = evaluate(args.zip, trials=args.trials, seed=args.seed, csv_path=args.csv, gif_path=args.gif,
                      trust=args.trust, config=_config_path(args.config) if args.config else None,
                      variant=args.variant, max_agent_steps=args.max_agent_steps)
    print(f"{args.zip}: {args.trials} greedy trials (seed {args.seed})")
    _print_rates(result["rates"])
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    with signals_handled():
        return _main(args, argv)


def _main(args: argparse.Namespace, argv: list[str]) -> int:
    try:
        if args.verb == "demo":
            rates = run_random_demo(
                trials=args.trials, n_worlds=args.worlds, seed=args.seed, progress=not args.no_progress,
                size=args.size, n_agents=args.agents, n_mines=args.mines, pheromone=not args.no_pheromone,
            )
            print(f"random agents, {args.agents} per world, {args.size}x{args.size} field, {args.mines} mines, "
                  f"{args.trials} trials (seed {args.seed})")
            _print_rates(rates)
            return 0
        if args.verb == "train":
            return _train(args)
        if args.verb == "grid":
            return _grid(args, argv)
        if args.verb == "report":
            return _report(args)
        if args.verb == "tune":
            return _tune(args)
        if args.verb == "compare":
            return _compare(args)
        return _evaluate(args)
    except PCDQNError as err:  # each kind with its status (sb3_pcdqn.errors)
        return _fail(args.verb, err, err.exit_status)
    except ValueError as err:  # bad input refused below the package's own checks: a usage error
        return _fail(args.verb, err, 2)
    except FileNotFoundError as err:  # an input that is not there: a usage error
        return _fail(args.verb, _os_error(err), 2)
    except OSError as err:  # a full disk, a read-only or forbidden folder
        return _fail(args.verb, _os_error(err), 1)
    except MemoryError:
        return _fail(args.verb, "out of memory; lower algo.buffer_size, train.n_worlds or the network's size", 1)
    except KeyboardInterrupt as err:
        terminated = isinstance(err, Terminated)
        print(f"sb3-pcdqn {args.verb}: {'terminated (SIGTERM)' if terminated else 'interrupted'}", file=sys.stderr)
        return SIGNAL_STATUS[signal.SIGTERM if terminated else signal.SIGINT]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
