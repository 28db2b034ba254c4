"""``minefield_v0``: the Minefield Navigation Environment as a PettingZoo environment module.

N agents (``agent_0`` .. ``agent_{N-1}``; 4 by default) start on a square field (16 x 16) with mines
(15) and each one must reach its target within ``max_steps`` steps (30). Every step all agents move
at once, one cell in one of 8 compass directions (``Discrete(8)``; with ``actions="turn5"``,
``Discrete(5)``: turn, then move one cell). An agent that arrives (+1), steps on a mine (-1) or lands
on the cell of another agent (-1 for both) leaves the field: it is *terminated*. The agents still on
the field at ``max_steps`` are *truncated* (*terminated*, with a failure's reward, under
``reward="shaped"``). On other steps an agent gets the paper's shaped reward
(eq. 11-14: turn, sonar-proximity, stop and range penalties, plus the pull of its pheromone
attractor). Each agent observes a float32 vector: sonar to mines and to other agents on 8 rays, the
offset to its target, the pheromone attractor it senses, its last move and its id (the table in
:mod:`sb3_pcdqn.envs.sim`). With ``pheromone=True`` (the default) arriving agents mark their target in
a digital pheromone medium that evaporates and diffuses (:mod:`sb3_pcdqn.envs.pheromone`).

PettingZoo's three constructors:

``parallel_env(**kwargs)``
    :class:`~sb3_pcdqn.envs.parallel_env.MinefieldParallelEnv`, the env's own API: all agents act at
    once. Its docstring says what ``step()`` accepts and what happens before ``reset()``.
``env(**kwargs)``
    the AEC API (one agent acts at a time, PettingZoo's ``agent_iter`` loop): ``raw_env`` with each
    action checked when it is given and PettingZoo's ``OrderEnforcingWrapper`` (``step()`` or
    ``observe()`` before ``reset()`` is an error). Use this one for the AEC API.
``raw_env(**kwargs)``
    the bare AEC env, PettingZoo's ``parallel_to_aec_wrapper`` over the parallel env: it passes the
    cycle's actions on when its last agent has acted, so an invalid action is only reported then.

Keywords, the same for all three: ``seed`` (keys the world's generator; ``reset(seed=...)`` changes
it), ``render_mode`` (None or ``"rgb_array"``), ``max_cycles`` (PettingZoo's usual name for the step
limit, another name for ``max_steps``; give at most one of them) and any knob of
:class:`~sb3_pcdqn.envs.config.MinefieldConfig` (``size``, ``n_agents``, ``n_mines``, ``actions``,
``pheromone``, the reward weights, ...), each validated before a world is built. docs/environment.md,
Knobs, lists every knob with its default and range.

An invalid action is a one-line ``ValueError`` naming the agent and the space in both APIs, e.g.
``agent_2: action 9 is not in Discrete(8) (an integer 0..7)``; numpy integer scalars and 0-d integer
arrays are valid actions.

The parallel API::

    from sb3_pcdqn.envs import minefield_v0

    env = minefield_v0.parallel_env(seed=0, n_agents=4, pheromone=True)
    observations, infos = env.reset()
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

The AEC API::

    env = minefield_v0.env(seed=0)
    env.reset()
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        action = None if termination or truncation else env.action_space(agent).sample()
        env.step(action)

For training with SB3, :func:`~sb3_pcdqn.envs.vec_env.make_minefield_vec_env` steps many worlds
at once and is the fast path; the parallel env also reaches SB3 through SuperSuit, with
``black_death_v3`` (``tests/test_pettingzoo.py`` runs that path).
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import BaseWrapper, OrderEnforcingWrapper

from sb3_pcdqn.envs.parallel_env import MinefieldParallelEnv, check_action
from sb3_pcdqn.errors import short_repr

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(**kwargs: Any) -> MinefieldParallelEnv:
    """The minefield as a PettingZoo ``ParallelEnv`` (keywords: see the module docstring)."""
    return MinefieldParallelEnv(**_knobs(kwargs))


def raw_env(**kwargs: Any) -> AECEnv:
    """The minefield as a bare PettingZoo ``AECEnv``, converted from :func:`parallel_env`."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> AECEnv:
    """The minefield as a PettingZoo ``AECEnv``, each action checked and calls kept in order.

    PettingZoo's own discrete envs check actions with its ``AssertOutOfBoundsWrapper``, a bare
    ``AssertionError`` (none at all under ``python -O``) that names neither the agent nor the space
    and takes ``True`` for 1; this env checks each action as the parallel env does.
    """
    return OrderEnforcingWrapper(_CheckedActions(raw_env(**kwargs)))


def _knobs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with PettingZoo's ``max_cycles`` renamed to the knob ``max_steps``."""
    if "max_cycles" not in kwargs:
        return kwargs
    if "max_steps" in kwargs:
        raise ValueError("give max_cycles or max_steps, not both (max_cycles is PettingZoo's name for max_steps)")
    knobs = dict(kwargs)
    knobs["max_steps"] = knobs.pop("max_cycles")
    return knobs


class _CheckedActions(BaseWrapper):
    """Checks each AEC action when it is given: the parallel env's ``ValueError`` for a live agent;
    a done agent's only valid action is None (as in every PettingZoo AEC env)."""

    def __init__(self, env: AECEnv) -> None:
        super().__init__(env)
        self._n_actions = int(env.action_space(env.possible_agents[0]).n)

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            if action is not None:
                raise ValueError(f"{agent} is done: its only valid action is None, got {short_repr(action)}")
        else:
            action = check_action(agent, action, self._n_actions)
        super().step(action)

    def __str__(self) -> str:
        return str(self.env)  # the env's name, as PettingZoo's checking wrappers print it
