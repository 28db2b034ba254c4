"""PettingZoo view of one minefield world (``ParallelEnv``).

Agents are named ``agent_0`` .. ``agent_{N-1}``; every agent observes the float32 vector documented
in :mod:`sb3_pcdqn.envs.sim` and acts in ``Discrete(8)`` (``compass8``) or ``Discrete(5)``
(``turn5``). An agent that arrives, hits a mine or collides is *terminated*; at ``max_steps`` the
agents still on the field are *truncated*. Done agents leave ``env.agents``; ``infos[agent]["outcome"]``
names how each one ended. With ``pheromone=True`` (the default) the env holds the pheromone medium
exactly as :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_pcdqn.envs.config import MinefieldConfig, short_repr
from sb3_pcdqn.envs.core import OUTCOMES, TIMEOUT
from sb3_pcdqn.envs.render import render_world
from sb3_pcdqn.envs.sim import MinefieldSim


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
        self._obs_space = spaces.Box(-1.0, 1.0, shape=(self.config.obs_dim,), dtype=np.float32)
        self._act_space = spaces.Discrete(self.config.n_actions)
        self._seed = seed
        self._started = False
        self._obs = np.zeros((self.config.n_agents, self.config.obs_dim), dtype=np.float32)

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
        return {a: self._obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        acting = self.agents
        act = np.zeros((1, self.config.n_agents), dtype=np.int64)
        for name, a in actions.items():
            if name in self._index:
                act[0, self._index[name]] = int(a)
        obs, reward, res = self.sim.step(act)
        self._obs = obs[0]
        out = res.outcome[0]
        observations, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for name in acting:
            i = self._index[name]
            code = int(out[i])
            observations[name] = self._obs[i]
            rewards[name] = float(reward[0, i])
            terms[name] = code != 0 and code != TIMEOUT
            truncs[name] = code == TIMEOUT
            infos[name] = {"outcome": OUTCOMES[code - 1]} if code else {}
        self.agents = [a for a in acting if out[self._index[a]] == 0]
        return observations, rewards, terms, truncs, infos

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return render_world(self.sim, 0)

    def state(self) -> np.ndarray:
        """All agents' observations stacked (N * D,)."""
        return self._obs.reshape(-1).copy()

    def close(self) -> None:
        pass
