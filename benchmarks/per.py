"""Prioritized replay: one sample + priority update, ours against cpprb, in microseconds.

Both buffers hold the same random rows (obs and next_obs of shape (34,), an action in 0..7, reward,
done), filled to capacity untimed, alpha 0.6. One timed unit is ``sample(batch, beta=0.4)`` followed
by an update of the sampled rows' priorities with pre-generated random |TD| errors (cycled):

- ours: ``sb3_pcdqn.PrioritizedReplayBuffer(capacity, Box(34,), Discrete(8), device="cpu", alpha=0.6,
  seed=0)``, filled with ``add_transitions``; ``sample`` returns torch tensors (SB3-style samples),
  ``update_priorities(samples.indices, td)``;
- cpprb: ``cpprb.PrioritizedReplayBuffer(capacity, {obs, next_obs, act, rew, done}, alpha=0.6,
  eps=1e-6)`` filled with ``add``; ``sample`` returns numpy arrays,
  ``update_priorities(samples["indexes"], td)``.

The two are timed alternately (A B A B) in one process, at batch sizes 32, 64, 128 and 256 by default.
The headline is batch 64 (PCDQN's default ``batch_size``) at 1,000,000 rows, with the target of at most
cpprb's time. Also timed, per capacity: adding 1024 rows (one VecEnv step of 256 worlds x 4 agents) to
the full buffer.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmarks._common import (
    Declaration,
    Target,
    add_timing_arguments,
    distribution_versions,
    markdown_table,
    measure_alternating,
    print_table,
)

OBS_DIM, N_ACTIONS = 34, 8  # the 16x16 task's observation and action spaces
ALPHA, BETA = 0.6, 0.4
PRIO_EPS = 1e-6  # ours' default prio_eps; cpprb's eps is set to the same
CAPACITIES = (10_000, 100_000, 1_000_000)
BATCH_SIZES = (32, 64, 128, 256)
HEADLINE_BATCH = 64  # PCDQN's default batch_size
HEADLINE_CAPACITY = 1_000_000  # the target's case, with HEADLINE_BATCH
TRAINING_BATCHES = (32, 64, 128)  # the batch sizes training uses: the second target is the worst of them
FLOOR_CAPACITY, FLOOR_BATCH = 100, 1  # the per-call floor: a buffer in cache, one row
ADD_ROWS = 1024  # one VecEnv step of 256 worlds x 4 agents
FILL_CHUNK = 65_536
TD_POOL = 64  # pre-generated |TD| vectors per batch size, cycled
DATA_SEED = 0
DISTRIBUTIONS = ("sb3-pcdqn", "cpprb", "numpy", "torch", "stable-baselines3")


def random_rows(rng: np.random.Generator, m: int) -> dict[str, np.ndarray]:
    """``m`` random transitions (float32 observations in [-1, 1], 5% terminal)."""
    return {
        "obs": rng.uniform(-1.0, 1.0, (m, OBS_DIM)).astype(np.float32),
        "next_obs": rng.uniform(-1.0, 1.0, (m, OBS_DIM)).astype(np.float32),
        "act": rng.integers(0, N_ACTIONS, m, dtype=np.int64),
        "rew": rng.standard_normal(m).astype(np.float32),
        "done": (rng.random(m) < 0.05).astype(np.float32),
    }


def make_buffers(capacity: int) -> tuple[Any, Any]:
    """Both buffers at ``capacity``, filled to capacity with the same random rows (untimed)."""
    import cpprb
    from gymnasium import spaces

    import sb3_pcdqn

    ours = sb3_pcdqn.PrioritizedReplayBuffer(
        capacity,
        spaces.Box(-1.0, 1.0, (OBS_DIM,), np.float32),
        spaces.Discrete(N_ACTIONS),
        device="cpu",
        n_envs=ADD_ROWS,  # slots of one VecEnv step, used by add() only
        alpha=ALPHA,
        prio_eps=PRIO_EPS,
        seed=0,
    )
    theirs = cpprb.PrioritizedReplayBuffer(
        capacity,
        {
            "obs": {"shape": (OBS_DIM,)},
            "next_obs": {"shape": (OBS_DIM,)},
            "act": {"dtype": np.int64},
            "rew": {},
            "done": {},
        },
        alpha=ALPHA,
        eps=PRIO_EPS,
    )
    rng = np.random.default_rng(DATA_SEED)
    for start in range(0, capacity, FILL_CHUNK):
        rows = random_rows(rng, min(FILL_CHUNK, capacity - start))
        ours.add_transitions(
            rows["obs"],
            rows["next_obs"],
            rows["act"],
            rows["rew"],
            rows["done"],
            np.full(len(rows["act"]), 0.99, dtype=np.float32),
        )
        theirs.add(**rows)
    assert ours.size() == capacity and theirs.get_stored_size() == capacity
    return ours, theirs


class Cycle:
    """Pre-generated items handed out in turn."""

    def __init__(self, items: list[Any]) -> None:
        self.items, self.i = items, 0

    def next(self) -> Any:
        item = self.items[self.i]
        self.i = (self.i + 1) % len(self.items)
        return item


def bench_capacity(
    capacity: int, batch_sizes: tuple[int, ...], seconds: float, repeats: int
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Sample + update rows (one per batch size) and the add row of one capacity."""
    ours, theirs = make_buffers(capacity)
    rng = np.random.default_rng(DATA_SEED + 1)
    rows = []
    for batch in batch_sizes:
        td = Cycle([np.abs(rng.standard_normal(batch)) for _ in range(TD_POOL)])

        def ours_step(batch: int = batch, td: Cycle = td) -> int:
            s = ours.sample(batch, beta=BETA)
            ours.update_priorities(s.indices, td.next())
            return 1

        def cpprb_step(batch: int = batch, td: Cycle = td) -> int:
            s = theirs.sample(batch, beta=BETA)
            theirs.update_priorities(s["indexes"], td.next())
            return 1

        rates = measure_alternating({"ours": ours_step, "cpprb": cpprb_step}, seconds, repeats)
        ours_us, cpprb_us = 1e6 / rates["ours"], 1e6 / rates["cpprb"]
        rows.append(
            {
                "capacity": capacity,
                "batch": batch,
                "ours_us": ours_us,
                "cpprb_us": cpprb_us,
                "vs_cpprb": ours_us / cpprb_us,
            }
        )

    # add: one VecEnv step of ADD_ROWS slots into the full buffer (it wraps round, overwriting)
    steps = Cycle([random_rows(rng, ADD_ROWS) for _ in range(8)])
    infos: list[dict[str, Any]] = [{} for _ in range(ADD_ROWS)]
    discounts = np.full(ADD_ROWS, 0.99, dtype=np.float32)

    def ours_add() -> int:
        r = steps.next()
        ours.add(r["obs"], r["next_obs"], r["act"], r["rew"], r["done"], infos)
        return 1

    def ours_add_transitions() -> int:
        r = steps.next()
        ours.add_transitions(r["obs"], r["next_obs"], r["act"], r["rew"], r["done"], discounts)
        return 1

    def cpprb_add() -> int:
        theirs.add(**steps.next())
        return 1

    rates = measure_alternating(
        {"add": ours_add, "add_transitions": ours_add_transitions, "cpprb": cpprb_add}, seconds, repeats
    )
    add_us, rows_us, cpprb_add_us = (1e6 / rates[k] for k in ("add", "add_transitions", "cpprb"))
    add_row = {
        "capacity": capacity,
        "rows": ADD_ROWS,
        "ours_add_us": add_us,
        "ours_add_transitions_us": rows_us,
        "cpprb_add_us": cpprb_add_us,
        "add_vs_cpprb": add_us / cpprb_add_us,
        "add_transitions_vs_cpprb": rows_us / cpprb_add_us,
    }
    return rows, add_row


def bench_floor(seconds: float, repeats: int) -> dict[str, Any]:
    """The cost of one call pair that does almost no work (FLOOR_BATCH rows of a FLOOR_CAPACITY buffer, all in
    cache): what each side pays per call, whatever the batch."""
    ours, theirs = make_buffers(FLOOR_CAPACITY)
    td = np.ones(FLOOR_BATCH)

    def ours_step() -> int:
        ours.update_priorities(ours.sample(FLOOR_BATCH, beta=BETA).indices, td)
        return 1

    def cpprb_step() -> int:
        theirs.update_priorities(theirs.sample(FLOOR_BATCH, beta=BETA)["indexes"], td)
        return 1

    rates = measure_alternating({"ours": ours_step, "cpprb": cpprb_step}, seconds, repeats)
    return {"capacity": FLOOR_CAPACITY, "batch": FLOOR_BATCH, "ours_us": 1e6 / rates["ours"],
            "cpprb_us": 1e6 / rates["cpprb"], "vs_cpprb": rates["cpprb"] / rates["ours"]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks per``: capacities, batch sizes, ``--seconds``, ``--repeats``."""
    add_timing_arguments(parser, seconds=1.0, repeats=3)
    parser.add_argument(
        "--capacity",
        type=int,
        nargs="+",
        default=list(CAPACITIES),
        help="buffer capacities; the largest is the headline (default: %(default)s)",
    )
    parser.add_argument(
        "--batch-size",
        type=int,
        nargs="+",
        default=list(BATCH_SIZES),
        help=f"batch sizes; {HEADLINE_BATCH} (else the largest) is the headline (default: %(default)s)",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every capacity and batch size, print the tables, return the JSON summary."""
    import torch

    torch.set_num_threads(1)  # ours builds torch tensors; keep it on one thread like the rest
    capacities = sorted(set(args.capacity))
    batch_sizes = tuple(sorted(set(args.batch_size)))
    if min(capacities) < 1 or min(batch_sizes) < 1:
        raise SystemExit("capacities and batch sizes must be positive")
    cases, adds = [], []
    for capacity in capacities:
        rows, add_row = bench_capacity(capacity, batch_sizes, args.seconds, args.repeats)
        cases += rows
        adds.append(add_row)

    floor = bench_floor(args.seconds, args.repeats)
    head_batch = HEADLINE_BATCH if HEADLINE_BATCH in batch_sizes else batch_sizes[-1]
    head = next(r for r in cases if r["capacity"] == capacities[-1] and r["batch"] == head_batch)
    training = [r for r in cases if r["batch"] in TRAINING_BATCHES] or cases
    worst = max(training, key=lambda r: r["vs_cpprb"])
    print(
        f"prioritized replay, microseconds per sample(batch, beta={BETA}) + update_priorities "
        f"(median of {args.repeats} x {args.seconds:g} s, alternating)"
    )
    print_table(cases)
    print()
    print(f"add {ADD_ROWS} rows (one VecEnv step of 256 worlds x 4 agents) to the full buffer, microseconds")
    print_table(adds)
    print()
    print(f"per-call floor: one sample({FLOOR_BATCH}) + update_priorities of a {FLOOR_CAPACITY}-row buffer, "
          "microseconds")
    print_table([floor])
    print()
    print("notes: ours returns torch tensors (SB3-style samples: observations, actions, next_observations,")
    print("  dones, rewards, discounts, weights) plus numpy indices; cpprb returns a dict of numpy arrays")
    print("  (obs, next_obs, act, rew, done, weights, indexes). ours' add() is the SB3 VecEnv-step path that")
    print("  PCDQN calls (1024 info dicts, padding and timeouts checked); add_transitions() appends ready rows.")
    print(f"  alpha={ALPHA}, eps={PRIO_EPS:g} for both; torch threads 1; vs_cpprb = ours time / cpprb time.")
    print(f"ours / cpprb at capacity {head['capacity']:,} x batch {head['batch']}: {head['vs_cpprb']:.2f}x the time")
    print(f"worst at batches {', '.join(map(str, TRAINING_BATCHES))}: {worst['vs_cpprb']:.2f}x the time "
          f"(capacity {worst['capacity']:,} x batch {worst['batch']})")
    return {
        "ours_us": head["ours_us"],
        "cpprb_us": head["cpprb_us"],
        "vs_cpprb": head["vs_cpprb"],
        "capacity": head["capacity"],
        "batch_size": head["batch"],
        "alpha": ALPHA,
        "beta": BETA,
        "seconds": args.seconds,
        "repeats": args.repeats,
        "versions": distribution_versions(*DISTRIBUTIONS),
        "worst_vs_cpprb": worst["vs_cpprb"],
        "worst_capacity": worst["capacity"],
        "worst_batch": worst["batch"],
        "worst_batches": [b for b in TRAINING_BATCHES if b in batch_sizes],
        "floor": floor,
        "cases": cases,
        "add_cases": adds,
    }


# ------------------------------------------------------------------------------------------ report
def section(r: dict[str, Any], results: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's section: the headline sentence, the sample + update rows and the add rows."""
    return [
        f"Headline: **{r['ours_us']:.0f} us** against cpprb's **{r['cpprb_us']:.0f} us** for one "
        f"`sample({r['batch_size']}, beta={r['beta']})` + `update_priorities` at {r['capacity']:,} rows: "
        f"**{r['vs_cpprb']:.2f}x** cpprb's time. Median of {r['repeats']} x {r['seconds']:g} s, alternating, alpha "
        f"{r['alpha']}.",
        "",
        markdown_table(r["cases"], ("capacity", "batch", "ours_us", "cpprb_us", "vs_cpprb")),
        "",
        f"Worst at the batch sizes training uses: **{r['worst_vs_cpprb']:.2f}x** ({r['worst_capacity']:,} rows x "
        f"batch {r['worst_batch']}). Per-call floor (one `sample({r['floor']['batch']})` + `update_priorities` of "
        f"a {r['floor']['capacity']}-row buffer, everything in cache): ours {r['floor']['ours_us']:.1f} us, "
        f"cpprb {r['floor']['cpprb_us']:.1f} us.",
        "",
        "Adding 1,024 rows (one VecEnv step of 256 worlds x 4 agents) to the full buffer, microseconds "
        "(`add`: the VecEnv-step path PCDQN calls; `add_transitions`: ready rows, like cpprb's `add`):",
        "",
        markdown_table(
            r["add_cases"],
            (
                "capacity",
                "rows",
                "ours_add_us",
                "ours_add_transitions_us",
                "cpprb_add_us",
                "add_vs_cpprb",
                "add_transitions_vs_cpprb",
            ),
        ),
    ]


def _headline_case(result: dict[str, Any]) -> str | None:
    """Why the target does not apply: the headline was measured at another capacity or batch size."""
    case = (result["capacity"], result["batch_size"])
    if case == (HEADLINE_CAPACITY, HEADLINE_BATCH):
        return None
    return f"measured at {case[0]:,} x {case[1]}; the target is for {HEADLINE_CAPACITY:,} x {HEADLINE_BATCH}"


def _training_batches(result: dict[str, Any]) -> str | None:
    """Why the second target does not apply: not every training batch size was measured."""
    missing = [b for b in TRAINING_BATCHES if b not in result.get("worst_batches", ())]
    return f"batch sizes {missing} were not measured" if missing else None


def _floor_sentence(r: dict[str, Any]) -> str:
    """The per-call floor behind a miss: what one call pair costs each side with almost no work."""
    f = r["floor"]
    return (
        f"With almost no work ({f['batch']} row of a {f['capacity']}-row buffer) one call pair costs ours "
        f"{f['ours_us']:.0f} us and cpprb {f['cpprb_us']:.0f} us: ours' search, gather and update are one "
        "compiled loop each, but it returns seven torch tensors, computes the weights and priorities with "
        "numpy's power (the numbers of the reference implementation) and makes the numpy and numba calls around "
        "them, where cpprb returns numpy arrays from C++; at small batches that fixed cost decides."
    )


DECLARATION = Declaration(
    order=20,
    quick_args=("--capacity", "10000", "--seconds", "0.05", "--repeats", "1"),
    title="Prioritized replay against cpprb",
    section=section,
    targets=(
        Target(
            f"time of sample({HEADLINE_BATCH}) + update_priorities against cpprb, {HEADLINE_CAPACITY:,} rows",
            "vs_cpprb",
            "<=",
            1.0,
            "{:.2f}x",
            applies=_headline_case,
            explain=lambda r: (
                f"Ours takes {r['ours_us']:.0f} us, cpprb {r['cpprb_us']:.0f} us. " + _floor_sentence(r)
            ),
        ),
        Target(
            "worst time of sample + update_priorities against cpprb at the batch sizes training uses "
            "(32, 64, 128), any capacity",
            "worst_vs_cpprb",
            "<=",
            1.0,
            "{:.2f}x",
            applies=_training_batches,
            explain=lambda r: (
                f"The worst case is {r['worst_capacity']:,} rows x batch {r['worst_batch']}. "
                + _floor_sentence(r)
            ),
        ),
    ),
)

