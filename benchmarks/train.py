"""Training throughput: environment steps per second of PCDQN.learn against SB3's DQN.learn.

Both learn on ``make_minefield_vec_env(n_worlds=K, n_agents=4, size=16, n_mines=15, seed=0)`` with a
fixed timestep budget (past ``learning_starts``, so that gradient steps are included), the same
network trunk (``policy_kwargs={"net_arch": [256]}``), seed 0, CPU, torch on one thread, and the same
settings: PCDQN's defaults, read from its ``__init__`` signature, passed to ``stable_baselines3.DQN``
too. PCDQN runs with all its flags on (dueling, double_q, prioritized). Every run builds a fresh
env and model (untimed) and times ``learn()``; the two alternate (A B A B) in one process, after one
untimed warm-up run each. Unit: ``model.num_timesteps / wall time of learn()``, a timestep being one
slot's transition (a VecEnv step of K worlds x 4 agents is 4K timesteps).

Cases: K = 1 (the paper's setup, 4 slots; the headline) and K = 64 (256 slots).

Two more rows (benchmarks/_train_parts.py): ``PackedPCDQN`` training 10 seeds of the headline task
together against one seed's ``PCDQN.learn`` (``packed_vs_single``, total timesteps/s of the pack over
one seed's), the breakdown of one VecEnv step of the headline run into its parts, in microseconds, and
one gradient step of 10 packed seeds per seed beside its floor (the multiply-adds it must do at this
machine's matrix-product rate).
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from benchmarks._common import Declaration, Target, alternate, distribution_versions, markdown_table, print_table
from benchmarks._train_parts import (
    DEFAULT_PACK_TRIALS,
    PACK_SEEDS,
    PARTS,
    packed_case,
    packed_step_floor,
    step_breakdown,
)

TASK: dict[str, Any] = {"n_agents": 4, "size": 16, "n_mines": 15}
NET_ARCH = [256]
SEED = 0
FLAGS_ON: dict[str, Any] = {"dueling": True, "double_q": True, "prioritized": True}
FLAGS_OFF: dict[str, Any] = {"dueling": False, "double_q": False, "prioritized": False}
HEADLINE_WORLDS, WIDE_WORLDS = 1, 64
DEFAULT_TIMESTEPS = 20_000
WIDE_FACTOR = 5  # the K=64 row's default budget, in multiples of --timesteps
WARMUP_EXTRA = 1_000  # warm-up runs: learning_starts + this many timesteps (at most --timesteps)
DISTRIBUTIONS = ("sb3-pcdqn", "stable-baselines3", "torch", "numpy", "gymnasium")


def shared_settings() -> dict[str, Any]:
    """PCDQN's default training settings that SB3's DQN also takes (name -> PCDQN's default): the registry's
    defaults of the ``sb3_dqn`` baseline, less the network (``net_arch`` goes to the policy)."""
    from sb3_pcdqn.experiments.schema.learners import LEARNERS

    return {key: value for key, value in LEARNERS["sb3_dqn"].defaults.items() if key != "net_arch"}


@dataclass
class Learner:
    """One algorithm to time: how to build it, and what its timed runs measured."""

    name: str
    build: Callable[[Any], Any]  # env -> model
    rates: list[float] = field(default_factory=list)
    updates: list[int] = field(default_factory=list)
    timesteps: list[int] = field(default_factory=list)

    def run(self, worlds: int, timesteps: int) -> float:
        """Build env and model (untimed), time ``learn(timesteps)``; returns timesteps per second."""
        import sb3_pcdqn

        env = sb3_pcdqn.make_minefield_vec_env(n_worlds=worlds, seed=SEED, **TASK)
        model = self.build(env)
        start = time.perf_counter()
        model.learn(total_timesteps=timesteps)
        wall = time.perf_counter() - start
        env.close()
        self.updates.append(int(model._n_updates))
        self.timesteps.append(int(model.num_timesteps))
        rate = model.num_timesteps / wall
        self.rates.append(rate)
        return rate


def learners(settings: dict[str, Any], ablation: bool) -> list[Learner]:
    """PCDQN (flags on), SB3's DQN, and with ``ablation`` PCDQN with every flag off."""
    from stable_baselines3 import DQN

    from sb3_pcdqn.experiments.schema.learners import LEARNERS

    def pcdqn(flags: dict[str, Any]) -> Callable[[Any], Any]:  # the learner registry's pcdqn, as grids build it
        algo = {**settings, **flags, "net_arch": list(NET_ARCH)}
        return lambda env: LEARNERS["pcdqn"].build(algo, env, SEED, device="cpu")

    common: dict[str, Any] = {
        "policy_kwargs": {"net_arch": list(NET_ARCH)},
        "seed": SEED,
        "device": "cpu",
        "verbose": 0,
        **settings,
    }
    out = [Learner("pcdqn", pcdqn(FLAGS_ON)), Learner("sb3_dqn", lambda env: DQN("MlpPolicy", env, **common))]
    if ablation:
        out.append(Learner("pcdqn_flags_off", pcdqn(FLAGS_OFF)))
    return out


def bench_case(worlds: int, timesteps: int, settings: dict[str, Any], repeats: int, ablation: bool) -> dict[str, Any]:
    """Alternating timed runs of every learner on K=``worlds``; returns the table row."""
    runs = learners(settings, ablation)
    rates = alternate({lr.name: functools.partial(lr.run, worlds, timesteps) for lr in runs}, repeats)
    ours, theirs = runs[0], runs[1]
    row: dict[str, Any] = {
        "worlds": worlds,
        "agents": TASK["n_agents"],
        "slots": worlds * TASK["n_agents"],
        "timesteps": ours.timesteps[-1],
        "pcdqn_updates": ours.updates[-1],
        "sb3_dqn_updates": theirs.updates[-1],
        "pcdqn_steps_per_s": rates["pcdqn"],
        "sb3_dqn_steps_per_s": rates["sb3_dqn"],
        "vs_sb3_dqn": rates["pcdqn"] / rates["sb3_dqn"],
    }
    if ablation:
        row["pcdqn_flags_off_steps_per_s"] = rates["pcdqn_flags_off"]
        row["flags_off_vs_sb3_dqn"] = rates["pcdqn_flags_off"] / rates["sb3_dqn"]
    return row


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks train``: budgets, ``--repeats``, ``--ablation``."""
    parser.add_argument(
        "--timesteps",
        type=int,
        default=DEFAULT_TIMESTEPS,
        help=f"timestep budget of one run at K={HEADLINE_WORLDS} (default {DEFAULT_TIMESTEPS})",
    )
    parser.add_argument(
        "--wide-timesteps",
        type=int,
        default=None,
        help=f"timestep budget of one run at K={WIDE_WORLDS} (default {WIDE_FACTOR} x --timesteps)",
    )
    parser.add_argument("--repeats", type=int, default=3, help="alternating runs per learner, median taken (default 3)")
    parser.add_argument(
        "--ablation", action="store_true", help="also time PCDQN with dueling, double_q and prioritized all off"
    )
    parser.add_argument(
        "--pack-trials",
        type=int,
        default=DEFAULT_PACK_TRIALS,
        help=f"trial budget of each seed in the packed-seeds case (default {DEFAULT_PACK_TRIALS})",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Time both learners at K=1 and K=64, print the table, return the JSON summary."""
    import torch

    torch.set_num_threads(1)
    settings = shared_settings()
    starts = int(settings["learning_starts"])
    wide = WIDE_FACTOR * args.timesteps if args.wide_timesteps is None else args.wide_timesteps
    if min(args.timesteps, wide) <= starts:
        raise SystemExit(
            f"--timesteps and --wide-timesteps must exceed learning_starts ({starts}) so that training is timed"
        )
    if args.repeats < 1:
        raise SystemExit("--repeats must be >= 1")

    warm = min(args.timesteps, starts + WARMUP_EXTRA)
    for learner in learners(settings, args.ablation):  # untimed: first-call costs of torch and SB3
        learner.run(HEADLINE_WORLDS, warm)

    if args.pack_trials < 1:
        raise SystemExit("--pack-trials must be >= 1")
    cases = [
        bench_case(HEADLINE_WORLDS, args.timesteps, settings, args.repeats, args.ablation),
        bench_case(WIDE_WORLDS, wide, settings, args.repeats, args.ablation),
    ]
    algo = {**settings, **FLAGS_ON, "net_arch": list(NET_ARCH)}
    packed = packed_case(TASK, algo, args.pack_trials, args.repeats)
    breakdown = step_breakdown(TASK, algo, args.timesteps, args.repeats)
    floor = packed_step_floor(TASK, algo, PACK_SEEDS, args.repeats)
    head = cases[0]
    print(
        f"training throughput, timesteps/s of learn() (median of {args.repeats} alternating runs each, "
        f"torch threads {torch.get_num_threads()})"
    )
    print_table(cases)
    print()
    print("settings (PCDQN's defaults, passed to both): " + ", ".join(f"{k}={v}" for k, v in settings.items()))
    print(f"network: net_arch {NET_ARCH}; PCDQN {FLAGS_ON} (dueling head: V and A from the trunk);")
    print("  SB3 DQN: plain Q head, uniform replay, single-network max targets. SB3's buffer stores padding")
    print("  slots' transitions too (ours drops them); a timestep is one slot transition in both.")
    print(f"pcdqn / sb3 dqn at K={head['worlds']} x {head['agents']} agents: {head['vs_sb3_dqn']:.2f}x")
    print()
    print(f"packed: {packed['seeds']} seeds x {packed['trials']} trials in one PackedPCDQN against one seed's learn()")
    print_table([packed])
    print(f"packed / single: {packed['packed_vs_single']:.2f}x")
    print()
    print("one VecEnv step of the K=1 run (one gradient step), microseconds per part (median of repeats):")
    print_table([breakdown])
    print()
    print(f"one gradient step of {floor['seeds']} packed seeds, per seed, against the multiply-adds it must do at "
          "this machine's rate on one 512 x 512 matrix product (the floor):")
    print_table([floor])
    return {
        "pcdqn_steps_per_s": head["pcdqn_steps_per_s"],
        "sb3_dqn_steps_per_s": head["sb3_dqn_steps_per_s"],
        "vs_sb3_dqn": head["vs_sb3_dqn"],
        "packed_vs_single": packed["packed_vs_single"],
        "packed": packed,
        "breakdown": breakdown,
        "floor": floor,
        "n_worlds": head["worlds"],
        "n_agents": head["agents"],
        "timesteps": args.timesteps,
        "wide_timesteps": wide,
        "repeats": args.repeats,
        "torch_threads": torch.get_num_threads(),
        "settings": settings,
        "net_arch": NET_ARCH,
        "versions": distribution_versions(*DISTRIBUTIONS),
        "cases": cases,
    }


# ------------------------------------------------------------------------------------------ report
def section(r: dict[str, Any], results: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's section: the headline sentence, every case's row and the shared settings."""
    columns = [
        "worlds",
        "agents",
        "slots",
        "timesteps",
        "pcdqn_updates",
        "sb3_dqn_updates",
        "pcdqn_steps_per_s",
        "sb3_dqn_steps_per_s",
        "vs_sb3_dqn",
    ]
    if r["cases"] and "flags_off_vs_sb3_dqn" in r["cases"][0]:
        columns += ["pcdqn_flags_off_steps_per_s", "flags_off_vs_sb3_dqn"]
    settings = ", ".join(f"{k}={v}" for k, v in r["settings"].items())
    extra: list[str] = []
    if "packed" in r:
        p, b = r["packed"], r["breakdown"]
        extra = [
            "",
            f"Packed seeds: **{p['packed_vs_single']:.2f}x** — {p['seeds']} seeds x {p['trials']} trials trained "
            f"together by `PackedPCDQN` do {p['packed_steps_per_s']:,.0f} timesteps/s in all, one seed's "
            f"`PCDQN.learn` {p['single_steps_per_s']:,.0f}.",
            "",
            markdown_table([p], tuple(p)),
            "",
            f"Where one VecEnv step of the K=1 run goes ({b['step']:,.0f} us, one gradient step), microseconds: "
            "sample and priorities are the replay buffer, forward / loss / backward / optimizer the gradient "
            "step, predict the action choice, env the VecEnv step, other the rest of `learn()`.",
            "",
            markdown_table([b], (*PARTS, "other", "step")),
        ]
    if "floor" in r:
        f = r["floor"]
        extra += [
            "",
            f"One gradient step of {f['seeds']} packed seeds (`Engine.train_round`, batch {f['batch']}) takes "
            f"**{f['step_per_seed_us']:,.0f} us per seed**; the {f['multiply_adds']:,} multiply-adds it must do "
            f"(forward over s and s', the target pass, the backward) take {f['floor_us']:,.0f} us at the "
            f"{f['gmacs_per_s']:.1f} G multiply-adds/s this machine's torch reaches on one 512 x 512 product: "
            f"the step is {f['step_vs_floor']:.1f}x its floor. With the autograd reference network instead of the "
            f"closed-form kernel the step takes {f.get('reference_step_per_seed_us', float('nan')):,.0f} us per seed; "
            f"one model alone {f.get('one_model_step_us', float('nan')):,.0f} us with the kernel, "
            f"{f.get('one_model_reference_step_us', float('nan')):,.0f} us with the reference.",
            "",
            markdown_table([f], tuple(f)),
        ]
    return [
        f"Headline: **{r['pcdqn_steps_per_s']:,.0f} timesteps/s**, **{r['vs_sb3_dqn']:.2f}x** SB3's DQN "
        f"({r['sb3_dqn_steps_per_s']:,.0f}) at {r['n_worlds']} world x {r['n_agents']} agents; median of "
        f"{r['repeats']} alternating `learn()` runs each, torch threads {r['torch_threads']}.",
        "",
        markdown_table(r["cases"], tuple(columns)),
        "",
        f"Both with net_arch {r['net_arch']} and PCDQN's defaults: {settings}.",
        *extra,
    ]


def _explain_ratio(result: dict[str, Any]) -> str:
    """Where PCDQN's extra time goes, and the wider case's ratio."""
    wide = [c for c in result.get("cases", []) if c.get("worlds") != result.get("n_worlds")]
    wide_note = f" At {wide[0]['worlds']} worlds the ratio is {wide[0]['vs_sb3_dqn']:.2f}x." if wide else ""
    return (
        "PCDQN pays for its dueling head, the double-Q target's extra forward pass and the sum tree's"
        " sampling and priority updates, which SB3's DQN does not, and since the learner engine for one"
        " autograd call per step (the loss's gradient: about 0.1 ms of fixed cost on this machine, the"
        " breakdown's loss column); the ratio moves by a few hundredths between runs." + wide_note
    )


def _explain_packed(result: dict[str, Any]) -> str:
    """What a pack still pays per seed."""
    floor = result.get("floor", {})
    where = (f" One stacked gradient step costs {floor['step_per_seed_us']:,.0f} us per seed,"
             f" {floor['step_vs_floor']:.1f}x the multiply-adds it must do (the floor row)." if floor else "")
    return (
        "A pack pays once per step for the env, the greedy pass and the gradient step's calls, but the"
        " matrix products of that step grow with the seeds, and every seed still runs its own Python"
        " bookkeeping each step (PCDQN.after_pack_step and begin/end_training: exploration draws, episode"
        " statistics, schedules, loss checks) and its own sampling draws." + where
    )


DECLARATION = Declaration(
    order=30,
    quick_args=("--timesteps", "1100", "--wide-timesteps", "1100", "--repeats", "1", "--pack-trials", "5"),
    title="Training throughput against SB3's DQN",
    section=section,
    targets=(
        Target(
            "PCDQN timesteps/s against SB3's DQN, 1 world x 4 agents",
            "vs_sb3_dqn",
            ">=",
            1.25,
            "{:.2f}x",
            explain=_explain_ratio,
        ),
        Target(
            "timesteps/s of 10 seeds packed in one process against one seed's learn()",
            "packed_vs_single",
            ">=",
            4.0,
            "{:.2f}x",
            explain=_explain_packed,
        ),
    ),
)
