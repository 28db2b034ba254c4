"""Environment cost against worlds, agents and field size: microseconds per vector step and per agent-step.

Every case steps ``make_minefield_vec_env`` (pheromone on, arrival deposit, seed 0) with the ``env``
benchmark's driver: uniform random actions, pre-generated (numpy seed 0, 512 vector steps, cycled),
one single-threaded process, ``measure`` (median of ``--repeats`` x ``--seconds``). Three axes:

- worlds: K = 1, 16, 64, 256 worlds of the paper task (4 agents, 16x16, 15 mines, one-hot ids);
- agents: 4, 16, 64 agents per world at a fixed 1,024 slots (K = 256, 64, 16), 16x16, 15 mines;
- field: 16x16, 32x32, 64x64 at 256 worlds x 4 agents, with ``grids/scale.yaml``'s mine density and
  trial length (15, 60, 240 mines; 30, 60, 120 steps).

The agents and field axes use ``grids/scale.yaml``'s scalar agent id (a one-hot over 64 agents would
change the observation's width with the team), so their shared case (256 x 4 on 16x16) is measured
once and is not the worlds axis' K=256 case. ``us_per_step`` is one vector step (every slot),
``us_per_agent_step`` that divided by the slots (padding included, as in ``env``), and
``us_per_active_agent_step`` divided by the active slots only (agents on the field; larger teams on
a small field lose more agents early, so more of their slots are padding).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from benchmarks._common import (
    Declaration,
    add_timing_arguments,
    distribution_versions,
    markdown_table,
    measure,
    print_table,
)

SLOTS = 1024  # the agents axis' fixed number of slots (worlds x agents)
DISTRIBUTIONS = ("sb3-pcdqn", "numpy", "gymnasium")


@dataclass(frozen=True)
class Setup:
    """One environment configuration: K worlds of ``agents`` agents on a ``size`` x ``size`` field."""

    worlds: int
    agents: int
    size: int = 16
    mines: int = 15
    max_steps: int = 30
    id_encoding: str = "onehot"

    def make(self) -> Any:
        """The reset ``MinefieldVecEnv`` of this setup (pheromone on, arrival deposit, seed 0)."""
        import sb3_pcdqn

        env = sb3_pcdqn.make_minefield_vec_env(
            n_worlds=self.worlds,
            seed=0,
            n_agents=self.agents,
            size=self.size,
            n_mines=self.mines,
            max_steps=self.max_steps,
            id_encoding=self.id_encoding,
            pheromone=True,
            deposit="arrival",
        )
        env.reset()
        return env


#: the columns that name a case, first in the printed table and in the report
CASE_COLUMNS = ("worlds", "agents", "slots", "size", "mines", "max_steps")


def scale_field(size: int, worlds: int = 256, agents: int = 4) -> Setup:
    """``grids/scale.yaml``'s field of side ``size``: 15 mines and 30 steps per 16x16, scalar ids."""
    factor = size // 16
    return Setup(worlds, agents, size, 15 * factor * factor, 30 * factor, "scalar")


AXES: dict[str, tuple[Setup, ...]] = {
    "worlds": tuple(Setup(k, 4) for k in (1, 16, 64, 256)),
    "agents": tuple(scale_field(16, SLOTS // n, n) for n in (4, 16, 64)),
    "field": tuple(scale_field(size) for size in (16, 32, 64)),
}


def bench_setup(setup: Setup, seconds: float, repeats: int) -> dict[str, Any]:
    """Measure one setup; returns its figures (rates and costs)."""
    from benchmarks.env import RandomDriver

    env = setup.make()
    driver = RandomDriver(env)
    rate = measure(driver, seconds, repeats)  # slot steps per second
    slots, obs_dim = env.num_envs, int(env.observation_space.shape[0])
    share = driver.active_share
    env.close()
    return {
        "slots": slots,
        "obs_dim": obs_dim,
        "us_per_step": 1e6 * slots / rate,
        "us_per_agent_step": 1e6 / rate,
        "agent_steps_per_s": rate,
        "active_share": share,
        "us_per_active_agent_step": 1e6 / (rate * share) if share else None,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``python -m benchmarks scaling``: ``--seconds`` and ``--repeats``."""
    add_timing_arguments(parser, seconds=1.0, repeats=3)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure every axis, print one table each, return the JSON summary."""
    measured: dict[Setup, dict[str, Any]] = {}
    cases: list[dict[str, Any]] = []
    for axis, setups in AXES.items():
        for setup in setups:
            if setup not in measured:
                measured[setup] = bench_setup(setup, args.seconds, args.repeats)
            cases.append({"axis": axis, **asdict(setup), **measured[setup]})

    print(
        f"env cost by scale, microseconds (median of {args.repeats} x {args.seconds:g} s, random actions, pheromone on)"
    )
    columns = (
        *CASE_COLUMNS,
        "obs_dim",
        "us_per_step",
        "us_per_agent_step",
        "agent_steps_per_s",
        "active_share",
        "us_per_active_agent_step",
    )
    titles = {
        "worlds": "worlds (4 agents, 16x16, 15 mines, one-hot ids)",
        "agents": f"agents per world at {SLOTS:,} slots (16x16, 15 mines, scalar ids)",
        "field": "field size (256 worlds x 4 agents, scale.yaml mine density and trial length, scalar ids)",
    }
    for axis in AXES:
        print()
        print(f"by {titles[axis]}")
        print_table([{c: row[c] for c in columns} for row in cases if row["axis"] == axis])

    def cost(axis: str, index: int) -> float:
        return [row for row in cases if row["axis"] == axis][index]["us_per_agent_step"]

    ratios = {
        "worlds_1_vs_256": cost("worlds", 0) / cost("worlds", -1),
        "agents_64_vs_4": cost("agents", -1) / cost("agents", 0),
        "field_64_vs_16": cost("field", -1) / cost("field", 0),
    }
    print()
    print(
        f"cost per agent-step: 1 world / 256 worlds {ratios['worlds_1_vs_256']:.1f}x; "
        f"64 agents / 4 agents {ratios['agents_64_vs_4']:.2f}x; 64x64 / 16x16 {ratios['field_64_vs_16']:.2f}x"
    )
    return {
        "agent_step_cost_ratios": ratios,
        "slots_agents_axis": SLOTS,
        "seconds": args.seconds,
        "repeats": args.repeats,
        "versions": distribution_versions(*DISTRIBUTIONS),
        "cases": cases,
    }


# ------------------------------------------------------------------------------------------ report
SECTION_COLUMNS = (
    *CASE_COLUMNS,
    "us_per_step",
    "us_per_agent_step",
    "us_per_active_agent_step",
    "active_share",
)


def section(r: dict[str, Any], results: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's section: one table per axis, and the ``per`` benchmark's rows by capacity if it finished."""
    titles = {
        "worlds": "Worlds, 4 agents each (the paper task: 16x16, 15 mines, one-hot ids)",
        "agents": f"Agents per world at {r['slots_agents_axis']:,} slots (16x16, 15 mines, scalar ids)",
        "field": "Field size at 256 worlds x 4 agents (`grids/scale.yaml`'s mine density and trial length, scalar ids)",
    }
    ratios = r["agent_step_cost_ratios"]
    lines = [
        f"Environment cost in microseconds per vector step and per agent-step (median of {r['repeats']} x "
        f"{r['seconds']:g} s, random actions, pheromone on). Cost per agent-step: 1 world / 256 worlds "
        f"**{ratios['worlds_1_vs_256']:.1f}x**, 64 agents / 4 agents at equal slots "
        f"**{ratios['agents_64_vs_4']:.2f}x**, 64x64 / 16x16 **{ratios['field_64_vs_16']:.2f}x**.",
    ]
    for axis, title in titles.items():
        rows = [{c: case.get(c) for c in SECTION_COLUMNS} for case in r["cases"] if case["axis"] == axis]
        lines += ["", f"{title}:", "", markdown_table(rows)]
    per = results.get("per")
    if per is not None:
        smallest = {c["batch"]: c for c in per["cases"] if c["capacity"] == min(x["capacity"] for x in per["cases"])}
        rows = [
            {
                "capacity": c["capacity"],
                "batch": c["batch"],
                "ours_us": c["ours_us"],
                "cpprb_us": c["cpprb_us"],
                "ours_vs_smallest": c["ours_us"] / smallest[c["batch"]]["ours_us"],
                "cpprb_vs_smallest": c["cpprb_us"] / smallest[c["batch"]]["cpprb_us"],
            }
            for c in sorted(per["cases"], key=lambda c: (c["batch"], c["capacity"]))
        ]
        lines += [
            "",
            "Prioritized replay by capacity (the `per` rows above, by batch): microseconds per sample + update, "
            "and each against the smallest capacity's time:",
            "",
            markdown_table(rows),
        ]
    return lines


DECLARATION = Declaration(
    order=50,
    quick_args=("--seconds", "0.05", "--repeats", "1"),
    title="Scaling: worlds, agents, field size, replay capacity",
    section=section,
)
