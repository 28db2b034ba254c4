"""Environment throughput: agent-steps per second of MinefieldVecEnv against the SuperSuit path.

Unit: *slot steps*. Every slot (agent) of every world counts on every vector step, padding
included, because that is what an SB3 learner consumes; *active* agent-steps count only the slots
whose agent is on the field (``~env.padding_mask`` before the step). Actions are uniform random,
pre-generated with a fixed numpy seed (not timed) and cycled.

Cases (same 16x16 task, 4 agents, 15 mines):

- ours: ``make_minefield_vec_env`` with K = 1, 16, 64, 256 worlds (pheromone on, arrival deposit),
  and at K = 256 also pheromone off, trail deposit, and the medium options of docs/environment.md
  (path deposit, a patch of radius 1, a patch of radius 2 with the presence channel, a target seen
  only within 5 cells), each alone on the default task;
- supersuit: ``MinefieldParallelEnv`` -> ``black_death_v3`` -> ``pettingzoo_env_to_vec_env_v1`` ->
  ``concat_vec_envs_v1(num_vec_envs=SUPERSUIT_COPIES, num_cpus=0, base_class="stable_baselines3")``.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

import numpy as np

from benchmarks._common import Declaration, Target, add_timing_arguments, markdown_table, measure, print_table

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

TASK: dict[str, Any] = {"n_agents": 4, "size": 16, "n_mines": 15}
SUPERSUIT_COPIES = 16  # its rate is flat in copies (a Python loop over them); 16 keeps setup short
ACTION_SEED = 0
ACTION_ROWS = 512  # pre-generated vector steps of actions, cycled
DISTRIBUTIONS = ("sb3-pcdqn", "supersuit", "pettingzoo", "gymnasium", "stable-baselines3")


@dataclass(frozen=True)
class Case:
    """One measured configuration: which path, how many worlds, which pheromone setting."""

    path: str  # "ours" or "supersuit"
    worlds: int  # K worlds (ours) or copies of the one-world env (supersuit)
    pheromone: bool = True
    deposit: str = "arrival"
    options: tuple[tuple[str, Any], ...] = ()  # further knobs, as (name, value) pairs

    def make(self) -> VecEnv:
        """Build and reset the VecEnv of this case (seed 0; world / copy i keyed apart)."""
        import supersuit as ss

        import sb3_pcdqn

        knobs = {**TASK, "pheromone": self.pheromone, "deposit": self.deposit, **dict(self.options)}
        if self.path == "ours":
            env = sb3_pcdqn.make_minefield_vec_env(n_worlds=self.worlds, seed=0, **knobs)
            env.reset()
            return env
        par = sb3_pcdqn.MinefieldParallelEnv(seed=0, **knobs)
        env = ss.concat_vec_envs_v1(
            ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(par)),
            num_vec_envs=self.worlds,
            num_cpus=0,
            base_class="stable_baselines3",
        )
        # SB3VecEnvWrapper.reset(seed=...) calls ConcatVecEnv.seed, which gymnasium 1.x vector envs no
        # longer have; reset the inner ConcatVecEnv instead, which seeds copy i with seed + i.
        env.venv.reset(seed=0)
        return env


class RandomDriver:
    """Steps a VecEnv with pre-generated uniform random actions, counting slot and active agent-steps.

    Calling it makes one vector step and returns ``num_envs`` (slot steps). On a ``MinefieldVecEnv`` it
    also adds the slots that are not padding before the step (``~env.padding_mask``) to ``active``.
    """

    def __init__(self, env: VecEnv) -> None:
        from gymnasium import spaces

        import sb3_pcdqn

        assert isinstance(env.action_space, spaces.Discrete)
        self.env = env
        self.counts_active = isinstance(env, sb3_pcdqn.MinefieldVecEnv)  # only ours has a padding mask
        rng = np.random.default_rng(ACTION_SEED)
        self.actions = rng.integers(0, env.action_space.n, size=(ACTION_ROWS, env.num_envs), dtype=np.int64)
        self.row = 0
        self.slots = 0
        self.active = 0

    def __call__(self) -> int:
        env = self.env
        if self.counts_active:
            self.active += env.num_envs - int(np.count_nonzero(env.padding_mask))  # type: ignore[attr-defined]
        env.step(self.actions[self.row])
        self.row = (self.row + 1) % ACTION_ROWS
        self.slots += env.num_envs
        return env.num_envs

    @property
    def active_share(self) -> float | None:
        """Share of the slot steps so far (warm-up included) whose agent was on the field; None if uncounted."""
        return self.active / self.slots if self.counts_active else None


HEADLINE = Case("ours", 256)
SUPERSUIT = Case("supersuit", SUPERSUIT_COPIES)
CASES = (
    *(Case("ours", k) for k in (1, 16, 64)),
    HEADLINE,
    Case("ours", 256, pheromone=False),
    Case("ours", 256, deposit="trail"),
    Case("ours", 256, deposit="path"),
    Case("ours", 256, options=(("patch_radius", 1),)),
    Case("ours", 256, options=(("patch_radius", 2), ("presence", True))),
    Case("ours", 256, options=(("target_visibility", "radius"), ("target_radius", 5))),
    SUPERSUIT,
)


def bench_case(case: Case, seconds: float, repeats: int) -> dict[str, Any]:
    """Measure one case; returns its table row (rates in agent-steps per second)."""
    env = case.make()
    driver = RandomDriver(env)
    rate = measure(driver, seconds, repeats)
    env.close()
    share = driver.active_share
    return {
        "path": case.path,
        "worlds": case.worlds,
        "agents": TASK["n_agents"],
        "slots": env.num_envs,
        "pheromone": case.pheromone,
        "deposit": case.deposit if case.pheromone else None,
        "options": " ".join(f"{k}={v}" for k, v in case.options) or None,
        "agent_steps_per_s": rate,
        "active_agent_steps_per_s": None if share is None else rate * share,
        "active_share": share,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks env``: ``--seconds`` and ``--repeats``."""
    add_timing_arguments(parser)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every case, print the table, return the JSON summary."""
    rows = {case: bench_case(case, args.seconds, args.repeats) for case in CASES}
    print(f"env throughput, agent-steps/s (median of {args.repeats} x {args.seconds:g} s, random actions)")
    print_table(list(rows.values()))
    head, theirs = rows[HEADLINE], rows[SUPERSUIT]
    ratio = head["agent_steps_per_s"] / theirs["agent_steps_per_s"]
    print(f"ours (K={HEADLINE.worlds}) / supersuit ({SUPERSUIT.worlds} copies): {ratio:.1f}x")
    return {
        "agent_steps_per_s": head["agent_steps_per_s"],
        "active_agent_steps_per_s": head["active_agent_steps_per_s"],
        "supersuit_agent_steps_per_s": theirs["agent_steps_per_s"],
        "vs_supersuit": ratio,
        "n_worlds": HEADLINE.worlds,
        "n_agents": TASK["n_agents"],
        "supersuit_copies": SUPERSUIT.worlds,
        "seconds": args.seconds,
        "repeats": args.repeats,
        "versions": {dist: version(dist) for dist in DISTRIBUTIONS},
        "cases": list(rows.values()),
    }


# ------------------------------------------------------------------------------------------ report
def section(r: dict[str, Any], results: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's section: the headline sentence and every case's row."""
    return [
        f"Headline: **{r['agent_steps_per_s']:,.0f} agent-steps/s** at {r['n_worlds']} worlds x {r['n_agents']} agents"
        f" (pheromone on, arrival deposit; active agents {r['active_agent_steps_per_s']:,.0f}/s), "
        f"**{r['vs_supersuit']:.1f}x** the SuperSuit path ({r['supersuit_copies']} one-world copies,"
        f" {r['supersuit_agent_steps_per_s']:,.0f} agent-steps/s). Median of {r['repeats']} x {r['seconds']:g} s,"
        " random actions, one process.",
        "",
        markdown_table(
            r["cases"],
            (
                "path",
                "worlds",
                "agents",
                "slots",
                "pheromone",
                "deposit",
                "options",
                "agent_steps_per_s",
                "active_agent_steps_per_s",
                "active_share",
            ),
        ),
    ]


DECLARATION = Declaration(
    order=10,
    quick_args=("--seconds", "0.05", "--repeats", "1"),
    title="Environment throughput against SuperSuit",
    section=section,
    targets=(
        Target(
            "agent-steps/s, 256 worlds x 4 agents, pheromone on",
            "agent_steps_per_s",
            ">=",
            1e6,
            "{:,.0f}",
            explain=lambda r: (
                "Absolute rates follow the machine's speed and load; they move by about 10% between runs on a"
                " shared machine, the ratio to SuperSuit much less."
            ),
        ),
        Target(
            "agent-steps/s against the SuperSuit path",
            "vs_supersuit",
            ">=",
            20.0,
            "{:.1f}x",
            explain=lambda r: (
                f"Ours {r['agent_steps_per_s']:,.0f} against SuperSuit's "
                f"{r['supersuit_agent_steps_per_s']:,.0f} agent-steps/s."
            ),
            load_note=False,
        ),
    ),
)
