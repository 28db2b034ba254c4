"""The trial record: what the VecEnv reports when a trial (one world-episode) ends.

On the step a trial of world ``w`` ends, :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` puts one
:class:`TrialRecord` in ``infos[w * n_agents]["trial"]`` (the world's first slot; once per trial).
Everything downstream (trial budgets, progress, the runner's ``trials.csv``, tuning, greedy
evaluation) reads trials through :func:`finished_trials` and rates through :func:`outcome_rates`, so
the record's layout is defined here alone.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from sb3_pcdqn.envs.core import OUTCOMES

RATE_COLUMNS = ("success", "collision", "hit_mine", "timeout")
"""The four outcome rates as a grid's ``intervals.csv`` names them (``arrived`` is ``success`` there): the
rates ``sb3-pcdqn compare --metric`` takes."""


@dataclass(frozen=True, slots=True)
class TrialRecord:
    """One finished trial of one world.

    :param index: trials finished before this one, over all worlds (in order of world within a step).
    :param world: the world it ran in (``0 .. n_worlds - 1``).
    :param world_trial: trials that world had finished before this one.
    :param steps: steps the trial lasted.
    :param outcomes: each agent's outcome, one of :data:`~sb3_pcdqn.envs.core.OUTCOMES`, by agent.
    :param arrived: agents that reached their target.
    :param hit_mine: agents that stepped onto a mine.
    :param collision: agents that collided with another agent.
    :param timeout: agents still on the field at ``max_steps``.
    :param team_return: the sum over agents of the rewards of the trial.
    """

    index: int
    world: int
    world_trial: int
    steps: int
    outcomes: tuple[str, ...]
    arrived: int
    hit_mine: int
    collision: int
    timeout: int
    team_return: float

    @property
    def n_agents(self) -> int:
        return len(self.outcomes)

    @property
    def success(self) -> float:
        """The share of the trial's agents that arrived."""
        return self.arrived / len(self.outcomes)


def finished_trials(infos: Sequence[dict[str, Any]]) -> list[TrialRecord]:
    """The records of the trials that ended on a VecEnv step, in world order (its ``index`` order)."""
    return [info["trial"] for info in infos if info and "trial" in info]


def outcome_rates(records: Iterable[TrialRecord]) -> dict[str, float]:
    """Each outcome's share of all agents over ``records`` (the four rates add up to 1)."""
    counts = dict.fromkeys(OUTCOMES, 0)
    for record in records:
        for name in OUTCOMES:
            counts[name] += getattr(record, name)
    total = sum(counts.values())
    if total == 0:
        raise ValueError("outcome_rates needs at least one trial record")
    return {name: counts[name] / total for name in OUTCOMES}
