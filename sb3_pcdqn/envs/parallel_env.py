"""PettingZoo view of one minefield world (``ParallelEnv``).

Agents are named ``agent_0`` .. ``agent_{N-1}``; every agent observes the float32 vector documented
in :mod:`sb3_pcdqn.envs.sim` and acts in ``Discrete(8)`` (``compass8``) or ``Discrete(5)``
(``turn5``). An agent that arrives, hits a mine or collides is *terminated*; at ``max_steps`` the
agents still on the field are *truncated* (``reward="paper"``) or *terminated* (``reward="shaped"``,
where a time-out is a failure that ends the agent's trial). Done agents leave ``env.agents``;
``infos[agent]["outcome"]`` names how each one ended. With ``pheromone=True`` (the default) the env
holds the pheromone medium exactly as :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` does.
``state()`` is every agent's observation stacked, in ``state_space``.

Actions
    ``step(actions)`` takes a dict with one action for every agent in ``env.agents``: a Python int, a
    numpy integer scalar or a 0-d integer array in ``0 .. n_actions - 1`` (what SB3 and SuperSuit
    pass). Each malformed input is a one-line ``ValueError``, raised before the world moves:

    - an action outside the space (negative, too large, a float, a string, None, a bool, an array of
      another shape) names the agent and the space: ``agent_2: action 9 is not in Discrete(8)``;
    - a key that is not in ``possible_agents`` is named (``unknown agent(s) 'agent_9' ...``);
    - a live agent without an action is named. No default is taken on its behalf: every action
      moves the agent (there is no "stay"), so a default would be a move the user never chose.
      PettingZoo's own parallel envs mostly fail there too (a ``KeyError`` from the ones converted
      from AEC; only its Atari envs take the no-op).

    An action for an agent that is done (in ``possible_agents``, no longer in ``env.agents``) is
    ignored without a check, as PettingZoo's parallel envs do: wrappers that keep a fixed set of
    slots (SuperSuit's vector envs) may still send one.

Order of calls
    ``step()`` before the first ``reset()`` is a ``RuntimeError``. Once every agent is done,
    ``step()`` returns five empty dicts and leaves the world as it is until ``reset()`` starts the next
    trial (SuperSuit's ``black_death_v3`` steps once more with no agents to see that the episode ended).
    ``reset()`` without a seed after the first starts the world's next trial from its own generator;
    ``reset(seed=s)`` restarts the world from trial 0 keyed by ``s``.

``sb3_pcdqn.envs.minefield_v0`` wraps this class in PettingZoo's module style (``env``, ``raw_env``,
``parallel_env``). The environment's rules: docs/environment.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import OUTCOMES, TIMEOUT
from sb3_pcdqn.envs.render import render_world
from sb3_pcdqn.envs.sim import MinefieldSim
from sb3_pcdqn.errors import short_repr

_LISTED = 5  # names an error message lists before it says how many more there are


def check_action(agent: str, action: Any, n_actions: int) -> int:
    """``action`` as an int in ``0 .. n_actions - 1``, or a one-line ``ValueError`` naming ``agent``.

    Valid: a Python int (not a bool), a numpy integer scalar, a 0-d numpy array of integers.
    """
    if type(action) is int:
        value = action
    elif isinstance(action, np.integer) or (
        isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu"
    ):
        value = int(action)
    else:
        raise ValueError(_not_in_space(agent, action, n_actions))
    if 0 <= value < n_actions:
        return value
    raise ValueError(_not_in_space(agent, action, n_actions))


def _not_in_space(agent: str, action: Any, n_actions: int) -> str:
    return f"{agent}: action {short_repr(action)} is not in Discrete({n_actions}) (an integer 0..{n_actions - 1})"


def _listed(names: list[Any]) -> str:
    """The first few names, then how many more there are."""
    shown = ", ".join(map(short_repr, names[:_LISTED]))
    return shown + (f" and {len(names) - _LISTED} more" if len(names) > _LISTED else "")


class MinefieldParallelEnv(ParallelEnv):
    """One minefield world as a PettingZoo ``ParallelEnv``.

    :param render_mode: None or ``"rgb_array"``.
    :param seed: keys the world's generator (``reset(seed=...)`` may change it).
    :param knobs: any knob of :class:`~sb3_pcdqn.envs.config.MinefieldConfig`.
    """

    metadata = {"name": "minefield_v0", "render_modes": ["rgb_array"], "is_parallelizable": True, "render_fps": 4}

    def __init__(self, render_mode: str | None = None, seed: int | None = None, **knobs: Any) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {short_repr(render_mode)}")
        self.config = MinefieldConfig.from_kwargs(**knobs)
        self.render_mode = render_mode
        self.sim = MinefieldSim(self.config, 1, seed)
        self.possible_agents = [f"agent_{i}" for i in range(self.config.n_agents)]
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self._live: dict[str, int] = {}  # the agents in self.agents -> their index
        n, d = self.config.n_agents, self.config.obs_dim
        self._obs_space = spaces.Box(-1.0, 1.0, shape=(d,), dtype=np.float32)
        self._act_space = spaces.Discrete(self.config.n_actions)
        self.state_space = spaces.Box(-1.0, 1.0, shape=(n * d,), dtype=np.float32)
        self._seed = seed
        self._started = False
        self._obs = np.zeros((n, d), dtype=np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None or not self._started:
            obs = self.sim.reset(seed if seed is not None else self._seed)
            self._started = True
        else:  # the world's next trial, from its own generator
            obs = self.sim.next_trial(np.array([0]))
        self._obs = obs[0]
        self.agents = self.possible_agents[:]
        self._live = dict(self._index)
        return {a: self._obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self._started:
            raise RuntimeError("step() before reset(): call env.reset() first")
        act = self._action_array(actions)
        acting = self.agents
        if not acting:  # the trial is over: nothing moves until reset()
            return {}, {}, {}, {}, {}
        obs, reward, res = self.sim.step(act)
        self._obs = obs[0]
        out = res.outcome[0]
        observations, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        truncates = self.sim.core.timeout_truncates
        for name in acting:
            i = self._index[name]
            code = int(out[i])
            observations[name] = self._obs[i]
            rewards[name] = float(reward[0, i])
            terms[name] = code != 0 and (code != TIMEOUT or not truncates)
            truncs[name] = code == TIMEOUT and truncates
            infos[name] = {"outcome": OUTCOMES[code - 1]} if code else {}
        self.agents = [a for a in acting if out[self._index[a]] == 0]
        self._live = {a: self._index[a] for a in self.agents}
        return observations, rewards, terms, truncs, infos

    def _action_array(self, actions: Any) -> np.ndarray:
        """The (1, N) action array of one step, or the ``ValueError`` the module docstring lists."""
        try:
            items = actions.items()
        except AttributeError:
            raise ValueError(f"actions must be a dict {{agent: action}}, got {short_repr(actions)}") from None
        n_actions, live = self.config.n_actions, self._live
        act = np.zeros((1, self.config.n_agents), dtype=np.int64)
        row = act[0]
        unknown = []
        given = 0
        for name, a in items:
            i = live.get(name)
            if i is None:  # a done agent's action is ignored; an unknown name is an error
                if name not in self._index:
                    unknown.append(name)
                continue
            row[i] = a if type(a) is int and 0 <= a < n_actions else check_action(name, a, n_actions)
            given += 1
        if unknown:
            n = len(self.possible_agents)
            known = "agent_0" if n == 1 else f"agent_0 .. agent_{n - 1}"
            raise ValueError(f"unknown agent(s) {_listed(unknown)} in actions: this env's agents are {known}")
        if given < len(live):
            missing = [a for a in self.agents if a not in actions]
            raise ValueError(f"no action for live agent(s) {_listed(missing)}: step() needs one for every "
                             f"agent in env.agents")
        return act

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return render_world(self.sim, 0)

    def state(self) -> np.ndarray:
        """All agents' observations stacked (N * D,)."""
        return self._obs.reshape(-1).copy()

    def close(self) -> None:
        pass
