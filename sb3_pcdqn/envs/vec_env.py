"""Shared-policy multiagent VecEnv: every agent of every world is one slot.

``num_envs = n_worlds * n_agents``; slot ``i`` is agent ``i % n_agents`` of world ``i // n_agents``.
One policy drives every slot (parameter sharing). The VecEnv holds the pheromone medium.

Slot life cycle
    - while its agent is on the field, a slot steps as in any VecEnv;
    - on the step its agent arrives, hits a mine, collides or times out, the slot returns
      ``done=True`` with ``infos[i]["terminal_observation"]``, ``infos[i]["outcome"]`` (one of
      ``"arrived"``, ``"hit_mine"``, ``"collision"``, ``"timeout"``), ``"TimeLimit.truncated"`` (True
      for a timeout under ``reward="paper"``, so SB3 bootstraps it; False under ``reward="shaped"``,
      where a time-out is a terminal failure), and Monitor-style ``"episode"`` and ``"is_success"``;
    - until its world's trial ends the slot is *padding*: its observation is all zeros, its action is
      ignored, its reward is 0 and ``infos[i]["padding"] = True``; padding steps return
      ``done=False``, except the last one (the step its world's trial ends), which returns
      ``done=True`` with an all-zero ``terminal_observation``. So the padding stretch is one
      zero-reward pseudo-episode ending in a terminal state, nothing bootstraps across trials, and
      SB3 counts at most two episodes per slot and trial. ``padding_mask`` tells a learner which
      slots' next transitions are padding (PCDQN never stores them);
    - a world restarts when all its agents are done or at ``max_steps``; then every slot of it
      observes the first state of the next trial.

``infos[w * n_agents]["trial"]`` on the step a trial of world w ends (once per trial, on the world's
first slot) is the world-level :class:`~sb3_pcdqn.envs.records.TrialRecord`; read them with
:func:`~sb3_pcdqn.envs.records.finished_trials`.

Episode statistics are built in: do not wrap this VecEnv in ``VecMonitor`` (it would count every
padding pseudo-episode as an episode). ``env_is_wrapped(Monitor)`` answers True, as for an env whose
every slot is Monitor-wrapped, so SB3's ``evaluate_policy`` and ``EvalCallback`` count the agents'
real episodes only (those whose ``info`` holds ``"episode"``).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import ARRIVED, OUTCOMES, TIMEOUT
from sb3_pcdqn.envs.records import TrialRecord
from sb3_pcdqn.envs.sim import MinefieldSim
from sb3_pcdqn.errors import short_repr


class MinefieldVecEnv(VecEnv):
    """K minefield worlds x N agents as K * N VecEnv slots sharing one policy.

    :param config: the task (see :class:`~sb3_pcdqn.envs.config.MinefieldConfig`).
    :param n_worlds: K, independent worlds stepped together.
    :param seed: keys every world's generator; ``seed()`` / ``reset()`` may change it later. A list of G
        seeds keys G equal groups of worlds, each drawing as it would alone with its seed (a pack of
        training seeds, :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`).
    :param render_mode: None or ``"rgb_array"``.
    """

    def __init__(self, config: MinefieldConfig, n_worlds: int = 1, seed: int | Sequence[int] | None = None,
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {short_repr(render_mode)}")
        self.config = config
        self.sim = MinefieldSim(config, n_worlds, seed)
        self.n_worlds, self.n_agents = self.sim.n_worlds, config.n_agents
        self.render_mode = render_mode
        observation_space = spaces.Box(-1.0, 1.0, shape=(config.obs_dim,), dtype=np.float32)
        action_space = spaces.Discrete(config.n_actions)
        super().__init__(self.n_worlds * self.n_agents, observation_space, action_space)
        K, N = self.n_worlds, self.n_agents
        self._actions = np.zeros((K, N), dtype=np.int64)
        self._agent_return = np.zeros((K, N), dtype=np.float64)
        self._agent_length = np.zeros((K, N), dtype=np.int64)
        self._team_return = np.zeros(K, dtype=np.float64)
        self._zero_obs = np.zeros(config.obs_dim, dtype=np.float32)
        self._zero_obs.flags.writeable = False
        self.trials_done = 0
        self._t_start = time.time()
        self._seed_next: int | Sequence[int] | None = seed

    # ------------------------------------------------------------------ VecEnv API
    @property
    def padding_mask(self) -> np.ndarray:
        """(num_envs,) True for slots whose current observation is padding (next action ignored)."""
        return ~self.sim.core.active.reshape(-1)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Key every world's generator with ``seed`` from the next ``reset()`` on."""
        self._seed_next = seed
        return [seed] * self.num_envs

    def reset(self, seed: int | None = None) -> VecEnvObs:
        """Start trial 0 of every world; ``seed`` (or the one given to ``seed()``) keys the worlds."""
        keys: int | Sequence[int] | None = seed
        if keys is None:
            keys = self._seeds[0] if self._seeds[0] is not None else self._seed_next
        self._seed_next = None
        obs = self.sim.reset(keys)
        self._reset_seeds()
        self._reset_options()
        self._agent_return[:] = 0.0
        self._agent_length[:] = 0
        self._team_return[:] = 0.0
        self.trials_done = 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.n_worlds, self.n_agents)

    def step_wait(self) -> VecEnvStepReturn:
        K, N, sim = self.n_worlds, self.n_agents, self.sim
        obs, reward, res = sim.step(self._actions)
        n = K * N
        obs = obs.reshape(n, -1)
        reward_flat = reward.reshape(n)
        was_active = res.was_active.reshape(n)
        outcome = res.outcome.reshape(n)
        finished = np.flatnonzero(outcome)  # slots whose agent left the field this step
        terminal = obs[finished]  # copies, taken before padding rows are zeroed
        obs[~sim.core.active.reshape(n)] = 0.0
        self._agent_return += reward
        self._agent_length += res.was_active
        self._team_return += reward.sum(axis=1)

        infos: list[dict[str, Any]] = [{"padding": True} if p else {} for p in (~was_active).tolist()]
        if finished.size:
            now = round(time.time() - self._t_start, 6)
            truncates = self.sim.core.timeout_truncates
            rets = self._agent_return.reshape(n)[finished].tolist()
            lens = self._agent_length.reshape(n)[finished].tolist()
            for j, (i, code) in enumerate(zip(finished.tolist(), outcome[finished].tolist())):
                infos[i] = {
                    "terminal_observation": terminal[j],
                    "outcome": OUTCOMES[code - 1],
                    "TimeLimit.truncated": code == TIMEOUT and truncates,
                    "is_success": code == ARRIVED,
                    "episode": {"r": rets[j], "l": lens[j], "t": now},
                }
        ended = np.flatnonzero(res.world_done)
        if ended.size:
            self._record_trials(ended, infos)
            fresh = sim.next_trial(ended)
            obs.reshape(K, N, -1)[ended] = fresh
            self._agent_return[ended] = 0.0
            self._agent_length[ended] = 0
            self._team_return[ended] = 0.0
        dones = np.zeros(n, dtype=bool)
        dones[finished] = True
        if ended.size:  # padding slots end their pseudo-episode with the trial
            slots = (ended[:, None] * N + np.arange(N))[~res.was_active[ended]]
            dones[slots] = True
            for slot in slots.tolist():
                infos[slot]["terminal_observation"] = self._zero_obs
        return obs, reward_flat, dones, infos

    def _record_trials(self, worlds: np.ndarray, infos: list[dict[str, Any]]) -> None:
        core = self.sim.core
        codes = core.outcome[worlds]  # (W, N), every agent has left the field
        counts = np.stack([(codes == k + 1).sum(axis=1) for k in range(4)], axis=1).tolist()
        rows = zip(worlds.tolist(), core.trial[worlds].tolist(), core.t[worlds].tolist(), codes.tolist(),
                   counts, self._team_return[worlds].tolist())
        for w, trial, steps, outcome, count, team_return in rows:
            infos[w * self.n_agents]["trial"] = TrialRecord(
                index=self.trials_done, world=w, world_trial=trial, steps=steps,
                outcomes=tuple([OUTCOMES[c - 1] for c in outcome]), arrived=count[0], hit_mine=count[1],
                collision=count[2], timeout=count[3], team_return=team_return,
            )
            self.trials_done += 1

    def close(self) -> None:
        pass

    # -- attribute access: the slots are views of this one object, so every index sees the same
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices) if isinstance(indices, Iterable) else [int(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)  # one object: call once
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """True for SB3's ``Monitor`` only: every slot reports Monitor-style ``infos[i]["episode"]`` itself.

        SB3's ``evaluate_policy`` (and so ``EvalCallback``) then counts an episode only where a slot's
        ``info`` holds ``"episode"``, that is an agent's real episode, never a padding pseudo-episode;
        and ``VecMonitor`` warns that it would overwrite these statistics.
        """
        from stable_baselines3.common.monitor import Monitor

        return [wrapper_class is Monitor for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        from sb3_pcdqn.envs.render import render_world

        return [render_world(self.sim, w) for w in range(self.n_worlds)]


def make_minefield_vec_env(n_worlds: int = 1, seed: int | Sequence[int] | None = None, render_mode: str | None = None,
                           **knobs: Any) -> MinefieldVecEnv:
    """Build a :class:`MinefieldVecEnv` from keyword knobs (see ``MinefieldConfig`` for every knob).

    >>> env = make_minefield_vec_env(n_agents=4, size=16, n_mines=15, pheromone=True, seed=0)
    >>> env.num_envs
    4
    """
    config = MinefieldConfig.from_kwargs(**knobs)
    return MinefieldVecEnv(config, n_worlds=n_worlds, seed=seed, render_mode=render_mode)
