"""The simulation both views share: the core world, the pheromone medium (when on) and observations.

Observation layout (float32, one row per agent, the same for every agent):

=========  =====================================================================================
columns    content
=========  =====================================================================================
0-7        obstacle sonar: 1/r to the first mine or field edge on rays N, NE, E, SE, S, SW, W, NW
8-15       agent sonar: 1/r to the first other agent still on the field, same rays
16-17      offset to the agent's own target: (tx - x) / (size - 1), (ty - y) / (size - 1)
18-19      offset to the attractor: (ax - x) / sense_range, (ay - y) / sense_range
20         the attractor's pheromone level / eps_max
21         1 when the agent has an attractor (columns 18-21 are 0 without one or with pheromone off)
22-29      last move direction, one-hot (all 0 before the first move)
30-        agent id: one-hot over n_agents (``id_encoding="onehot"``), or one column
           id / (n_agents - 1) (``"scalar"``, 0 for a single agent)
then       with ``patch_radius`` r >= 1 only: the (2r + 1)^2 target-mark levels / eps_max around the
           agent, node (x + dx, y + dy) at (dy + r)(2r + 1) + (dx + r); then, with ``presence``, the
           presence channel's levels in the same order (all 0 with pheromone off)
then       with ``observe_contested`` only: 8 columns, one per compass move N .. NW: 1 when an agent the
           agent sonar shows 1 or 2 cells away is on the move's destination or one step from it, else 0
last       with ``observe_time`` only: the steps of the trial so far / max_steps (0 on a trial's
           first observation)
=========  =====================================================================================

One step (:meth:`MinefieldSim.step`): the world moves and resolves outcomes (:mod:`.core`);
r_attractor = beta / max(1, distance from the new cell to the attractor the agent held when it
moved) is added for agents in the shaped branch of eq. 11; the step's deposits are made (``arrival``:
the target nodes of agents that arrived; ``trail``: the cells of agents still on the field; ``path``:
every cell of the path walked in the trial by each agent that arrived, start and target included); the
field evaporates and diffuses; attractors for the next observation are selected. With ``presence``, the
presence channel (a second field: level 1 on every cell with an agent still on the field, fading by
``presence_evaporation`` a step, no diffusion) is marked and steps likewise.

With ``attractor_reward="potential"`` the attractor term is instead the potential-based shaping
F = potential_gamma * Phi(s') - Phi(s) (Ng, Harada and Russell, 1999), Phi = beta / max(1, distance
from the agent's cell to the attractor it holds), 0 without one. Phi(s) uses the cell before the move
and the attractor held then; Phi(s') the new cell and the attractor selected after the step, 0 for an
agent that left the field (arrived, hit a mine, collided; under ``reward="shaped"`` also timed out,
since a time-out is terminal there). F is added for every agent that was on the
field, in either branch of eq. 11, since shaping leaves the optimal policy unchanged only when it
is paid on every transition. Eq. 14 as written pays beta / max(1, d) on every step near an
attractor, which can make staying near the medium worth more than arriving (see
``reports/paper/FINDINGS.md``); the potential form pays only for getting closer.

The rules in full: docs/environment.md, Observation; Rewards; Pheromone medium.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sb3_pcdqn.envs import _rng
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import ARRIVED, MinefieldCore, StepResult
from sb3_pcdqn.envs.neighbours import contested_moves
from sb3_pcdqn.envs.pheromone import PheromoneField

OBS_SONAR = slice(0, 16)
OBS_TARGET = slice(16, 18)
OBS_ATTRACTOR = slice(18, 22)
OBS_LAST_MOVE = slice(22, 30)
OBS_ID_START = 30


class MinefieldSim:
    """K worlds x N agents: core world + pheromone medium + observation builder.

    :param config: the task's knobs.
    :param n_worlds: K.
    :param seed: keys every world's generator (None: fresh entropy); a sequence of G seeds keys G equal
        groups of worlds, each as if alone (``MinefieldCore._set_seed``).
    """

    def __init__(self, config: MinefieldConfig, n_worlds: int = 1, seed: int | Sequence[int] | None = None) -> None:
        self.config = config  # valid by construction (MinefieldConfig.__post_init__)
        self.core = MinefieldCore(config, n_worlds, seed)
        K, N = self.core.n_worlds, config.n_agents
        self.n_worlds, self.n_agents = K, N
        self.field: PheromoneField | None = None
        self.presence: PheromoneField | None = None
        self._path: np.ndarray | None = None
        if config.pheromone:
            self.field = PheromoneField(
                K, config.size, rho=config.evaporation, kappa=config.diffusion, eps_0=config.eps_0,
                eps_min=config.eps_min, eps_max=config.eps_max, sense_range=config.sense_range,
                a=config.gauss_a, b=config.gauss_b, c=config.c, rule=config.attractor_rule,
            )
            if config.presence:
                self.presence = PheromoneField(K, config.size, rho=config.presence_evaporation, kappa=0.0,
                                               eps_0=1.0, eps_min=0.0, eps_max=1.0, sense_range=config.sense_range)
            if config.deposit == "path":  # flat cell y * size + x of every agent after each step of the trial
                self._path = np.zeros((K, N, config.max_steps + 1), dtype=np.int32)
        self._patch_start = OBS_ID_START + config.id_dim
        self._obs_dim = config.obs_dim
        # the attractor each agent holds (selected for its current observation)
        self.att_x = np.zeros((K, N), dtype=np.int64)
        self.att_y = np.zeros((K, N), dtype=np.int64)
        self.att_level = np.zeros((K, N), dtype=np.float64)
        self.att_has = np.zeros((K, N), dtype=bool)
        ids = np.arange(N)
        if config.id_encoding == "onehot":
            id_cols = (ids[None, :] == ids[:, None]).astype(np.float32)  # (id column, agent)
        else:
            id_cols = (ids / max(N - 1, 1)).astype(np.float32)[None, :]
        self._id_cols = id_cols[:, None, :]  # (id_dim, 1, N)
        self._dirs = np.arange(8)[:, None, None]
        self._attractor_keys = _rng.hash_keys(self.core.world_seeds, self.core.world_index, _rng.STREAM_ATTRACTOR)

    @property
    def obs_dim(self) -> int:
        return self.config.obs_dim

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | Sequence[int] | None = None) -> np.ndarray:
        """Start trial 0 of every world; returns observations (K, N, D)."""
        self.core.reset(seed)
        self._attractor_keys = _rng.hash_keys(self.core.world_seeds, self.core.world_index, _rng.STREAM_ATTRACTOR)
        self._start_medium(None)
        return self.observe()

    def next_trial(self, worlds: np.ndarray) -> np.ndarray:
        """Start the next trial of ``worlds``; returns their observations (len(worlds), N, D)."""
        self.core.next_trial(worlds)
        self._start_medium(worlds)
        return self.observe(worlds)

    def set_layout(self, world: int, mines: list[tuple[int, int]], starts: list[tuple[int, int]],
                   targets: list[tuple[int, int]]) -> np.ndarray:
        """Put a hand-drawn layout into one world (:meth:`MinefieldCore.set_layout`) and restart its trial with
        an empty medium; returns the world's observations (1, N, D)."""
        self.core.set_layout(world, mines, starts, targets)
        worlds = np.array([world])
        self._start_medium(worlds)
        return self.observe(worlds)

    def _start_medium(self, worlds: np.ndarray | None) -> None:
        """The medium of ``worlds``' new trials (all when None): both fields empty, no attractors held, and
        the paths started at the agents' starts."""
        sel = slice(None) if worlds is None else worlds
        if self.field is not None:
            self.field.reset(worlds)
        if self.presence is not None:
            self.presence.reset(worlds)
        if self._path is not None:
            core = self.core
            self._path[sel, :, 0] = core.y[sel] * core.S + core.x[sel]
        self.att_has[sel] = False

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, StepResult]:
        """One step of every world: (observations (K, N, D), rewards (K, N) float32, core result).

        A world whose trial ended is not restarted here (see :meth:`next_trial`); the observation of
        an agent that left the field is its last one, at its final cell.
        """
        c, core = self.config, self.core
        held_x, held_y, held_has = self.att_x, self.att_y, self.att_has
        form = core.reward_form
        potential = self.field is not None and c.beta > 0.0 and form.potential_attractor(c)
        if potential:
            before = np.where(held_has, c.beta / np.maximum(1.0, np.hypot(core.x - held_x, core.y - held_y)), 0.0)
        res = core.step(actions)
        reward = res.reward
        if self.field is not None:
            if c.beta > 0.0 and not potential:
                gets = res.otherwise & held_has
                if gets.any():
                    d = np.hypot(core.x - held_x, core.y - held_y)
                    reward = reward + np.where(gets, c.beta / np.maximum(1.0, d), 0.0).astype(np.float32)
            if c.deposit == "arrival":
                w, k = np.nonzero(res.outcome == ARRIVED)
                self.field.deposit(w, core.own_target_x[w, k], core.own_target_y[w, k])
            elif c.deposit == "trail":
                w, k = np.nonzero(res.otherwise)
                self.field.deposit(w, core.x[w, k], core.y[w, k])
            else:
                self._deposit_paths(res)
            self.field.step()
            if self.presence is not None:
                w, k = np.nonzero(res.otherwise)
                self.presence.deposit(w, core.x[w, k], core.y[w, k])
                self.presence.step()
            self._select(res.otherwise)
            if potential:
                # Phi(s') = 0 off the field; a terminal time-out has left it, a truncated one has not
                has = self.att_has & (core.active if form.terminal_timeout else res.otherwise)
                d = np.hypot(core.x - self.att_x, core.y - self.att_y)
                after = np.where(has, c.beta / np.maximum(1.0, d), 0.0)
                shaping = np.where(res.was_active, c.potential_gamma * after - before, 0.0)
                reward = (reward + shaping).astype(np.float32)
        return self.observe(sonar=res.sonar), reward, res

    def _deposit_paths(self, res: StepResult) -> None:
        """``deposit="path"``: record every agent's new cell, then put the whole path walked in this trial
        (start to target) of each agent that arrived into D(t)."""
        assert self.field is not None and self._path is not None
        core, S = self.core, self.core.S
        t = np.minimum(core.t, self.config.max_steps)  # a finished world stepped again stays in bounds
        self._path[np.arange(self.n_worlds), :, t] = core.y * S + core.x
        w, k = np.nonzero(res.outcome == ARRIVED)
        if w.size:
            walked = np.arange(self._path.shape[2])[None, :] <= t[w][:, None]
            row, step = np.nonzero(walked)
            cells = self._path[w[row], k[row], step]
            self.field.deposit(w[row], cells % S, cells // S)

    def _select(self, who: np.ndarray) -> None:
        assert self.field is not None
        uniforms = None
        if self.config.attractor_rule == "proportional":
            core = self.core
            counter = (core.trial[:, None] << 24) + (core.t[:, None] << 12) + np.arange(self.n_agents)[None, :]
            uniforms = _rng.uniform(_rng.hash_counter(self._attractor_keys[:, None], counter))
        self.att_x, self.att_y, self.att_level, self.att_has = self.field.select_attractors(
            self.core.x, self.core.y, who, uniforms
        )

    # ------------------------------------------------------------------ observations
    def observe(self, worlds: np.ndarray | None = None, sonar: np.ndarray | None = None) -> np.ndarray:
        """Observations (K', N, D) float32 of the given worlds (all when None), laid out as the table above."""
        c, core = self.config, self.core
        sel = slice(None) if worlds is None else worlds
        if sonar is None:
            sonar = core.sonar(None if worlds is None else np.asarray(worlds))
        x, y = core.x[sel], core.y[sel]
        n_w = x.shape[0]
        cols = np.empty((self._obs_dim, n_w, self.n_agents), dtype=np.float32)  # feature-major, transposed once
        cols[OBS_SONAR] = sonar
        scale = 1.0 / (c.size - 1)
        dx, dy = core.own_target_x[sel] - x, core.own_target_y[sel] - y
        if c.target_visibility == "always":
            cols[16], cols[17] = dx * scale, dy * scale
        elif c.target_visibility == "radius":
            seen = dx * dx + dy * dy <= c.target_radius * c.target_radius
            cols[16], cols[17] = np.where(seen, dx * scale, 0.0), np.where(seen, dy * scale, 0.0)
        else:
            cols[16:18] = 0.0
        has = self.att_has[sel]
        if self.field is not None and has.any():
            inv_r = 1.0 / c.sense_range
            cols[18] = np.where(has, (self.att_x[sel] - x) * inv_r, 0.0)
            cols[19] = np.where(has, (self.att_y[sel] - y) * inv_r, 0.0)
            cols[20] = np.where(has, self.att_level[sel] / c.eps_max, 0.0)
            cols[21] = has
        else:
            cols[OBS_ATTRACTOR] = 0.0
        cols[OBS_LAST_MOVE] = core.last_dir[sel][None] == self._dirs
        cols[OBS_ID_START : OBS_ID_START + len(self._id_cols)] = self._id_cols
        if c.patch_radius:
            self._observe_patch(cols, x, y, None if worlds is None else np.asarray(worlds))
        if c.observe_contested:
            start = self._patch_start + c.patch_dim
            cols[start : start + 8] = contested_moves(sonar[8:16])
        if c.observe_time:
            cols[-1] = (core.t[sel] / c.max_steps)[:, None]
        return cols.transpose(1, 2, 0).copy()

    def _observe_patch(self, cols: np.ndarray, x: np.ndarray, y: np.ndarray, worlds: np.ndarray | None) -> None:
        """Fill the patch columns of ``cols`` (feature-major): target-mark levels / eps_max, then presence."""
        c, start, n = self.config, self._patch_start, self.config.patch_cells
        if self.field is None:
            cols[start : start + c.patch_dim] = 0.0
            return
        cols[start : start + n] = np.moveaxis(self.field.patch(x, y, c.patch_radius, worlds), -1, 0) / c.eps_max
        if self.presence is not None:
            cols[start + n : start + 2 * n] = np.moveaxis(self.presence.patch(x, y, c.patch_radius, worlds), -1, 0)
