"""Command line: ``sb3-pcdqn VERB ...``; a thin layer over functions callable from Python."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.vec_env import make_minefield_vec_env


def run_random_demo(trials: int = 1000, n_worlds: int = 32, seed: int = 0, progress: bool = True,
                    **knobs: object) -> dict[str, float]:
    """Random agents on the minefield for ``trials`` trials; returns the four outcome rates.

    Actions are uniform and drawn from a generator seeded with ``seed``, so a seed gives the same rates.
    """
    from tqdm import tqdm

    env = make_minefield_vec_env(n_worlds=n_worlds, seed=seed, **knobs)  # type: ignore[arg-type]
    env.reset()
    rng = np.random.default_rng(seed)
    counts = dict.fromkeys(OUTCOMES, 0)
    done_trials = 0
    bar = tqdm(total=trials, unit="trial", disable=not progress, file=sys.stderr)
    while done_trials < trials:
        actions = rng.integers(0, env.config.n_actions, size=env.num_envs)
        _, _, _, infos = env.step(actions)
        for w in range(env.n_worlds):
            record = infos[w * env.n_agents].get("trial")
            if record is not None and done_trials < trials:
                for name in OUTCOMES:
                    counts[name] += record[name]
                done_trials += 1
                bar.update(1)
    bar.close()
    total = sum(counts.values())
    return {name: counts[name] / total for name in OUTCOMES}


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3-pcdqn", description=__doc__)
    from sb3_pcdqn import __version__

    parser.add_argument("--version", action="version", version=f"sb3-pcdqn {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    demo = verbs.add_parser("demo", help="random agents on the minefield; prints the four outcome rates")
    demo.add_argument("--trials", type=_positive_int, default=1000, help="trials to run (default 1000)")
    demo.add_argument("--worlds", type=_positive_int, default=32, help="worlds stepped together (default 32)")
    demo.add_argument("--seed", type=_non_negative_int, default=0, help="seed of worlds and actions (default 0)")
    demo.add_argument("--size", type=_positive_int, default=16, help="field side (default 16)")
    demo.add_argument("--agents", type=_positive_int, default=4, help="agents per world (default 4)")
    demo.add_argument("--mines", type=_non_negative_int, default=15, help="mines per world (default 15)")
    demo.add_argument("--no-pheromone", action="store_true", help="switch the pheromone medium off")
    demo.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.verb == "demo":
        try:
            rates = run_random_demo(
                trials=args.trials, n_worlds=args.worlds, seed=args.seed, progress=not args.no_progress,
                size=args.size, n_agents=args.agents, n_mines=args.mines, pheromone=not args.no_pheromone,
            )
        except ValueError as err:
            print(f"sb3-pcdqn demo: error: {err}", file=sys.stderr)
            return 2
        print(f"random agents, {args.agents} per world, {args.size}x{args.size} field, {args.mines} mines, "
              f"{args.trials} trials (seed {args.seed})")
        for name in OUTCOMES:
            print(f"  {name:<10} {rates[name]:7.2%}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
