"""The batched minefield world: K independent worlds x N agents as a few numpy arrays.

The core knows mines, agents and targets, moves agents, resolves outcomes, reads the sonar and
computes the shaped reward of eq. 11-13. It knows nothing of pheromone: r_attractor (eq. 14) and the
medium belong to the views over it (:mod:`sb3_pcdqn.envs.sim`).

Coordinates and directions
    A cell is (x, y) with 0 <= x, y < size; north is +y. Directions are numbered clockwise from
    north: 0 N (0, +1), 1 NE (+1, +1), 2 E (+1, 0), 3 SE (+1, -1), 4 S (0, -1), 5 SW (-1, -1),
    6 W (-1, 0), 7 NW (-1, +1).

Actions
    ``compass8``: action a moves one cell in direction a. ``turn5``: action a turns the heading by
    (a - 2) * 45 degrees (0 = -90, left; 4 = +90, right), then moves one cell along it. A turn5
    agent starts facing the compass direction nearest to its target. r_turn counts the 45-degree
    steps between a move's direction and the last move's (none on the first move); a move blocked
    by the edge still sets the direction. The agent sonar is not blocked by mines.

One step, for every world at once
    1. every agent on the field moves; a move that would leave the field is not made (the agent
       stays and gets r_stop);
    2. an agent on a mine has *hit a mine*; then an agent on its own target has *arrived*; then two
       or more of the remaining agents on one cell have *collided* (all of them);
    3. those agents leave the field; when a world reaches ``max_steps`` the rest *time out*;
    4. the sonar is read at the new positions, against the agents still on the field;
    5. reward (eq. 11): +1 arrived, -1 mine or collision, otherwise
       r_turn + r_close + r_stop + r_range (the view adds r_attractor).

Array shapes: K = n_worlds, N = n_agents, T = n_targets, S = size, R = sense_range,
P = S + 2R (the sonar grid is padded by R cells of wall on each side).

The rules in full: docs/environment.md, Field and placement; Rules of a step; Sonar; Rewards.

The module is longer than the others because it is one concern that reads best whole: the step's
rules share the arrays above, and each rule's code sits beside the rule it implements.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sb3_pcdqn.envs import _rng
from sb3_pcdqn.envs._rng import seed_groups
from sb3_pcdqn.envs.config import MinefieldConfig, check_n_worlds
from sb3_pcdqn.envs.placement import placement

DX = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
DY = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
DIRECTION_NAMES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")

ON_FIELD, ARRIVED, HIT_MINE, COLLISION, TIMEOUT = 0, 1, 2, 3, 4
OUTCOMES = ("arrived", "hit_mine", "collision", "timeout")  # codes 1..4

_WALL, _AGENT = np.uint8(1), np.uint8(2)
_MAX_PLACEMENT_ATTEMPTS = 1000
_STUCK_CHECK_ROUNDS = 16  # one-by-one start placement looks for layouts it cannot finish this often
_MINE_STREAM = 1 << 20  # attempt counter reserved for the mine draw


@dataclass
class StepResult:
    """What one core step produced; every array is shaped (K, N) unless noted.

    ``was_active``: on the field before the step. ``outcome``: the code reached this step (0 = still
    on the field). ``world_done`` (K,): the world's trial ended this step. ``reward``: eq. 11 without
    r_attractor (0 for agents not on the field). ``otherwise``: the agent got the shaped branch of
    eq. 11. ``sonar`` (16, K, N): obstacle then agent sonar at the new positions.
    """

    was_active: np.ndarray
    outcome: np.ndarray
    world_done: np.ndarray
    reward: np.ndarray
    otherwise: np.ndarray
    sonar: np.ndarray


class MinefieldCore:
    """K minefield worlds with N agents each, stepped together.

    State (all public, read-only for users): ``x``, ``y`` (K, N) agent cells; ``target_x``,
    ``target_y`` (K, T); ``own_target_x``, ``own_target_y`` (K, N) each agent's own target;
    ``mine_x``, ``mine_y`` (K, M); ``active`` (K, N) on the field; ``outcome`` (K, N) code of the
    current trial (0 while on the field); ``last_dir`` (K, N) last move direction (-1 before the
    first move); ``heading`` (K, N) turn5 heading; ``t`` (K,) steps taken in the current trial;
    ``trial`` (K,) trials started per world.
    """

    def __init__(self, config: MinefieldConfig, n_worlds: int = 1, seed: int | Sequence[int] | None = None) -> None:
        self.config = config  # valid by construction (MinefieldConfig.__post_init__)
        self.n_worlds = K = check_n_worlds(n_worlds, config)
        N, T, M, S, R = config.n_agents, config.n_targets, config.n_mines, config.size, config.sense_range
        self.N, self.T, self.M, self.S, self.R = N, T, M, S, R
        self.P = P = S + 2 * R
        self.agent_target = np.arange(N) % T  # agent i heads for target i mod T

        # sonar probes: flat offset of the r-th cell along direction d in the padded grid
        r = np.arange(1, R + 1)
        probe = r[:, None] * (DY[None, :] * P + DX[None, :])  # (R, 8)
        self._probe = probe.astype(np.int64).reshape(-1, 1)
        self._inv_r = (1.0 / r).astype(np.float32)[:, None, None, None]
        template = np.full((P, P), _WALL, dtype=np.uint8)
        template[R : R + S, R : R + S] = 0
        self._template = template
        self._grid = np.empty((K, P, P), dtype=np.uint8)  # bit 1 wall/mine, bit 2 agent on the field
        self._grid[:] = template
        self._grid_flat = self._grid.reshape(-1)
        self._world_base = (np.arange(K) * P * P).astype(np.int64)  # (K,)
        self._claim = np.zeros(K * P * P, dtype=np.int64)  # scratch for collision detection
        self._mark = np.zeros(K * P * P, dtype=bool)
        self._cell_base = (self._world_base + R * P + R)[:, None]  # flat index of (0, 0) per world
        self._cells = np.zeros((K, N), dtype=np.int64)  # flat padded index of every agent's cell
        self._own_target_cell = np.zeros((K, N), dtype=np.int64)
        self.reward_form = form = config.reward_form  # the step reward, and whether a time-out is terminal
        self.timeout_truncates = not form.terminal_timeout  # else a time-out is a terminal failure
        self._step_reward = form.step_reward
        self.turn_coef = -config.turn_penalty / 4.0  # r_turn per 45-degree step turned
        self.range_coef = -config.lambda_ / (S * np.sqrt(2.0))  # r_range (and the shaped potential) per cell
        self._slot_ids = np.arange(K * N, dtype=np.int64)

        self.x = np.zeros((K, N), dtype=np.int64)
        self.y = np.zeros((K, N), dtype=np.int64)
        self.target_x = np.zeros((K, T), dtype=np.int64)
        self.target_y = np.zeros((K, T), dtype=np.int64)
        self.own_target_x = np.zeros((K, N), dtype=np.int64)  # target_x of each agent's own target
        self.own_target_y = np.zeros((K, N), dtype=np.int64)
        self.mine_x = np.zeros((K, M), dtype=np.int64)
        self.mine_y = np.zeros((K, M), dtype=np.int64)
        self.active = np.zeros((K, N), dtype=bool)
        self.outcome = np.zeros((K, N), dtype=np.int8)
        self.last_dir = np.full((K, N), -1, dtype=np.int64)
        self.heading = np.zeros((K, N), dtype=np.int64)
        self.t = np.zeros(K, dtype=np.int64)
        self.trial = np.zeros(K, dtype=np.int64)
        # layouts generated ahead: trials [_stock_first[w], _stock_first[w] + _depth) of world w
        self._depth = int(np.clip(2**22 // (K * S * S), 1, 32))
        self._stock_first = np.full(K, -1, dtype=np.int64)
        self._stock_mines = np.zeros((K, self._depth, M), dtype=np.int64)
        self._stock_starts = np.zeros((K, self._depth, N), dtype=np.int64)
        self._stock_targets = np.zeros((K, self._depth, T), dtype=np.int64)
        self._set_seed(seed)
        self._placement = placement(config)  # how starts are drawn (raises SettingError for a field too crowded)

    # ------------------------------------------------------------------ placement
    def _draw_starts_one_by_one(self, keys: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(B, N) starts for crowded fields: every start that is too near its target or clashes with a
        target or another start is redrawn on its own (the lowest agent index keeps a contested cell).

        The draws are greedy, so the starts already placed can take every cell left at the distance of
        a pending agent's target; such a layout (checked every few rounds) starts over with fresh draws.
        """
        B, N, S = keys.size, self.N, self.S
        own = targets[:, self.agent_target]
        starts = np.full((B, N), -1, dtype=np.int64)
        pending = np.ones((B, N), dtype=bool)
        lower = np.tri(N, k=-1, dtype=bool)[None]  # lower[0, i, j]: j < i
        draw_keys = np.asarray(keys, dtype=np.uint64).copy()
        since = np.zeros((B, 1), dtype=np.int64)  # the round each layout (re)started at
        for r in range(_MAX_PLACEMENT_ATTEMPTS * 10):
            if not pending.any():
                return starts
            if r % _STUCK_CHECK_ROUNDS == _STUCK_CHECK_ROUNDS - 1:
                stuck = self._stuck(pending, starts, targets, own)
                if stuck.size:
                    starts[stuck], pending[stuck], since[stuck] = -1, True, r
                    draw_keys[stuck] = _rng.hash_keys(draw_keys[stuck], r)
            counter = (r - since) * N + np.arange(N)[None, :] + 1
            cand = (_rng.hash_counter(draw_keys[:, None], counter) >> np.uint64(1))
            cand = (cand % np.uint64(S * S)).astype(np.int64)
            far = np.maximum(np.abs(cand % S - own % S), np.abs(cand // S - own // S)) >= self.config.min_start_distance
            taken = (cand[:, :, None] == targets[:, None, :]).any(axis=2)
            taken |= (cand[:, :, None] == starts[:, None, :]).any(axis=2)
            ok = pending & far & ~taken
            clash = ((cand[:, :, None] == cand[:, None, :]) & ok[:, None, :] & lower).any(axis=2)
            ok &= ~clash
            starts[ok] = cand[ok]
            pending &= ~ok
        raise RuntimeError("one-by-one start placement did not finish")  # pragma: no cover

    def _stuck(self, pending: np.ndarray, starts: np.ndarray, targets: np.ndarray, own: np.ndarray) -> np.ndarray:
        """Rows of the layouts in which some pending agent has no free cell left at its distance."""
        rows = np.flatnonzero(pending.any(axis=1))
        S, d = self.S, self.config.min_start_distance
        o = own[rows]

        def far_count(cells: np.ndarray) -> np.ndarray:  # (b, N): of ``cells`` (b, M; -1 = none), those far from o
            cheb = np.maximum(np.abs(cells[:, None, :] % S - o[:, :, None] % S),
                              np.abs(cells[:, None, :] // S - o[:, :, None] // S))
            return ((cheb >= d) & (cells >= 0)[:, None, :]).sum(axis=2)

        free = S * S - self._placement.near_count(o) - far_count(targets[rows]) - far_count(starts[rows])
        return rows[(pending[rows] & (free <= 0)).any(axis=1)]

    def _draw_mines(self, keys: np.ndarray, taken: np.ndarray) -> np.ndarray:
        """(L, M) flat mine cells, distinct and off the ``taken`` cells: a uniformly drawn set per key.

        Each free cell gets a hashed random key; the cells of the M smallest keys are the mines.
        """
        S, M = self.S, self.M
        if M == 0:
            return np.zeros((keys.size, 0), dtype=np.int64)
        cell_keys = _rng.hash_seq(keys, S * S)
        np.put_along_axis(cell_keys, taken, np.uint64(np.iinfo(np.uint64).max), axis=1)
        return np.argpartition(cell_keys, M - 1, axis=1)[:, :M]

    def _generate(self, worlds: np.ndarray, trials: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Layouts of the (world, trial) pairs: mines (L, M), starts (L, N), targets (L, T) as flat cells.

        The layout is uniform over all valid layouts: starts and targets are drawn by rejection
        (attempt a of trial t in world w is a pure function of (seed, w, t, a), the first valid one is
        taken), then the mines uniformly among the remaining cells. Since every valid (starts, targets)
        leaves the same number of mine sets, this is the same law as rejecting whole layouts. On fields
        too crowded for that, starts are drawn one by one (see :class:`~sb3_pcdqn.envs.placement.Placement`).
        """
        A = self._placement.attempts_per_round
        L = worlds.size
        if self._placement.one_by_one:
            targets = np.empty((L, self.T), dtype=np.int64)
            keys = np.empty(L, dtype=np.uint64)
            pending = np.arange(L)
            first = 0
            while pending.size:  # targets by rejection (each needs room for its agents), then starts
                if first >= _MAX_PLACEMENT_ATTEMPTS:  # pragma: no cover - ruled out at construction
                    raise RuntimeError(f"target placement failed {first} times")
                counter = (trials[pending][:, None] << 21) + np.arange(first, first + A)[None, :]
                attempt_keys = _rng.hash_counter(self._world_keys[worlds[pending]][:, None], counter)
                tg, fits = self._placement.draw_targets(attempt_keys.reshape(-1))
                fits = fits.reshape(-1, A)
                found = fits.any(axis=1)
                pick = (np.arange(pending.size) * A + fits.argmax(axis=1))[found]
                targets[pending[found]] = tg[pick]
                keys[pending[found]] = attempt_keys.reshape(-1)[pick]
                pending = pending[~found]
                first += A
            starts = self._draw_starts_one_by_one(keys, targets)
            mine_keys = _rng.hash_counter(self._world_keys[worlds], (trials << 21) + _MINE_STREAM)
            return self._draw_mines(mine_keys, np.concatenate([starts, targets], axis=1)), starts, targets
        starts = np.empty((L, self.N), dtype=np.int64)
        targets = np.empty((L, self.T), dtype=np.int64)
        pending = np.arange(L)
        first = 0
        while pending.size:
            if first >= _MAX_PLACEMENT_ATTEMPTS:  # pragma: no cover - ruled out at construction
                raise RuntimeError(f"placement failed {first} times for worlds {worlds[pending].tolist()}")
            attempts = np.arange(first, first + A, dtype=np.int64)
            counter = (trials[pending][:, None] << 21) + attempts[None, :]  # attempts < 2**20
            keys = _rng.hash_counter(self._world_keys[worlds[pending]][:, None], counter)
            st, tg, ok = self._placement.draw_agents(keys.reshape(-1))
            ok = ok.reshape(-1, A)
            found = ok.any(axis=1)
            pick = (np.arange(pending.size) * A + ok.argmax(axis=1))[found]
            starts[pending[found]] = st[pick]
            targets[pending[found]] = tg[pick]
            pending = pending[~found]
            first += A
        mine_keys = _rng.hash_counter(self._world_keys[worlds], (trials << 21) + _MINE_STREAM)
        mines = self._draw_mines(mine_keys, np.concatenate([starts, targets], axis=1))
        return mines, starts, targets

    def _place(self, worlds: np.ndarray) -> None:
        """Lay out the given worlds' current trial (see :meth:`_generate`).

        Layouts are generated ahead, ``_depth`` trials per world at a time, and refills are batched over
        every world whose stock runs low, so that the per-call overhead is paid rarely. Since a layout
        is a pure function of (seed, world, trial), the refill schedule never changes a result.
        """
        S, depth = self.S, self._depth
        worlds = np.asarray(worlds, dtype=np.int64)
        offset = self.trial[worlds] - self._stock_first[worlds]
        missing = (self._stock_first[worlds] < 0) | (offset < 0) | (offset >= depth)
        if missing.any():
            upcoming = self.trial + 1  # worlds mid-trial need their next trial first
            upcoming[worlds] = self.trial[worlds]
            low = (self._stock_first < 0) | (self._stock_first + depth - upcoming <= depth // 2)
            low[worlds[missing]] = True
            refill = np.flatnonzero(low)
            first = upcoming[refill]
            pair_w = np.repeat(refill, depth)
            pair_t = (first[:, None] + np.arange(depth)[None, :]).reshape(-1)
            mines, starts, targets = self._generate(pair_w, pair_t)
            self._stock_mines[refill] = mines.reshape(refill.size, depth, -1)
            self._stock_starts[refill] = starts.reshape(refill.size, depth, -1)
            self._stock_targets[refill] = targets.reshape(refill.size, depth, -1)
            self._stock_first[refill] = first
            offset = self.trial[worlds] - self._stock_first[worlds]
        m = self._stock_mines[worlds, offset]
        s0 = self._stock_starts[worlds, offset]
        t0 = self._stock_targets[worlds, offset]
        self._set_layout(worlds, m % S, m // S, s0 % S, s0 // S, t0 % S, t0 // S)

    def _set_layout(self, w: np.ndarray, mx: np.ndarray, my: np.ndarray, sx: np.ndarray, sy: np.ndarray,
                    tx: np.ndarray, ty: np.ndarray) -> None:
        """Write a layout into worlds ``w`` and start their trial (agents on the field, t = 0)."""
        R, P = self.R, self.P
        self.mine_x[w], self.mine_y[w] = mx, my
        self.x[w], self.y[w] = sx, sy
        self.target_x[w], self.target_y[w] = tx, ty
        self._grid[w] = self._template
        base = self._world_base[w][:, None]
        mine_cells = base + (my + R) * P + (mx + R)
        self._grid_flat[mine_cells[mx >= 0]] = _WALL  # x = -1 marks a hand-drawn layout's unused mine
        starts = base + (sy + R) * P + (sx + R)
        self._grid_flat[starts] = _AGENT
        self._cells[w] = starts
        own_x, own_y = tx[:, self.agent_target], ty[:, self.agent_target]
        self.own_target_x[w], self.own_target_y[w] = own_x, own_y
        self._own_target_cell[w] = base + (own_y + R) * P + (own_x + R)
        self.active[w] = True
        self.outcome[w] = ON_FIELD
        self.last_dir[w] = -1
        if self.config.actions == "turn5":
            bearing = np.degrees(np.arctan2(own_x - sx, own_y - sy))  # clockwise from north
            self.heading[w] = np.rint(bearing / 45.0).astype(np.int64) % 8
        self.t[w] = 0

    def _set_seed(self, seed: int | Sequence[int] | None) -> None:
        """Key the worlds: one seed for all, or a sequence of G seeds for G equal groups of worlds.

        With G seeds, world ``g * K / G + w`` draws as world ``w`` of a ``K / G``-world core seeded with
        ``seed[g]``: seed groups packed into one core (several training seeds stepped together) see
        exactly the trials each would see alone.
        """
        seeds = seed_groups(seed, self.n_worlds)
        per_group = self.n_worlds // len(seeds)
        self.seed = seeds[0]
        self.world_seeds = np.repeat(np.array(seeds, dtype=np.uint64), per_group)
        self.world_index = np.tile(np.arange(per_group, dtype=np.int64), len(seeds))
        self._world_keys = _rng.hash_keys(self.world_seeds, self.world_index, _rng.STREAM_PLACEMENT)
        self._stock_first[:] = -1  # layouts generated ahead belong to the old seed

    def reset(self, seed: int | Sequence[int] | None = None) -> None:
        """Start trial 0 of every world; ``seed`` (None keeps the current one) keys every world's draws."""
        if seed is not None:
            self._set_seed(seed)
        self.trial[:] = 0
        self._place(np.arange(self.n_worlds))

    def next_trial(self, worlds: np.ndarray) -> None:
        """Start the next trial of the given worlds."""
        self.trial[worlds] += 1
        self._place(worlds)

    def set_layout(self, world: int, mines: list[tuple[int, int]], starts: list[tuple[int, int]],
                   targets: list[tuple[int, int]]) -> None:
        """Put a hand-drawn layout into one world (for tests and demonstrations).

        ``mines`` (M cells), ``starts`` (N cells), ``targets`` (T cells) as (x, y) tuples; fewer mines
        than ``n_mines`` are allowed (the missing ones are placed nowhere). The trial restarts at t = 0.
        """
        S = self.S
        cells = list(mines) + list(starts) + list(targets)
        if any(not (0 <= x < S and 0 <= y < S) for x, y in cells):
            raise ValueError(f"layout cells must lie in the {S}x{S} field, got {cells}")
        if len(starts) != self.N or len(targets) != self.T or len(mines) > self.M:
            raise ValueError(f"layout needs {self.N} starts, {self.T} targets and at most {self.M} mines")
        mine_arr = np.full((self.M, 2), -1, dtype=np.int64)
        mine_arr[: len(mines)] = np.array(mines, dtype=np.int64).reshape(-1, 2)
        st = np.array(starts, dtype=np.int64).reshape(self.N, 2)
        tg = np.array(targets, dtype=np.int64).reshape(self.T, 2)
        self._set_layout(np.array([world]), mine_arr[None, :, 0], mine_arr[None, :, 1], st[None, :, 0],
                         st[None, :, 1], tg[None, :, 0], tg[None, :, 1])

    # ------------------------------------------------------------------ sensing
    def flat_cells(self) -> np.ndarray:
        """(K, N) index of every agent's cell in the flattened padded grid."""
        return self._cell_base + self.y * self.P + self.x

    def sonar(self, worlds: np.ndarray | None = None, cells: np.ndarray | None = None) -> np.ndarray:
        """(16, K', N) float32: 1/r to the first obstacle on each of the 8 rays, then to the first agent.

        Ray order follows the direction numbering; r counts cells along the ray (1 = the adjacent
        cell) and the signal is 0 when nothing lies within sense_range. Obstacles are mines and the
        field's edge; agents are the other agents still on the field. Rays come first so that the
        reductions run over the leading axis.
        """
        if cells is None:
            cells = self.flat_cells() if worlds is None else self.flat_cells()[worlds]
        codes = self._grid_flat[self._probe + cells.reshape(1, -1)].reshape((self.R, 8) + cells.shape)
        out = np.empty((16,) + cells.shape, dtype=np.float32)
        np.max((codes & _WALL) * self._inv_r, axis=0, out=out[:8])
        np.max((codes >> 1) * self._inv_r, axis=0, out=out[8:])
        return out

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every world one step with ``actions`` (K, N); agents off the field ignore theirs."""
        c = self.config
        K, N, S, P = self.n_worlds, self.N, self.S, self.P
        actions = np.asarray(actions).reshape(K, N).astype(np.int64)
        was_active = self.active
        x0, y0 = self.x, self.y  # the cells before the move (the arrays are replaced, not written)

        # 1. move (simultaneously); off-field moves are not made
        if c.actions == "compass8":
            direction = actions
            prev = self.last_dir
            diff = np.abs(direction - prev)
            turn_steps = np.where(prev >= 0, np.minimum(diff, 8 - diff), 0)
        else:
            direction = (self.heading + actions - 2) % 8
            turn_steps = np.where(self.last_dir >= 0, np.abs(actions - 2), 0)  # no last move: no turn
            self.heading = np.where(was_active, direction, self.heading)
        nx = self.x + DX[direction]
        ny = self.y + DY[direction]
        inside = (nx.view(np.uint64) < S) & (ny.view(np.uint64) < S)  # -1 wraps to a huge value
        moves = inside & was_active
        stopped = was_active ^ moves
        old_cells = self._cells[was_active]
        self.x = np.where(moves, nx, self.x)
        self.y = np.where(moves, ny, self.y)
        self.last_dir = np.where(was_active, direction, self.last_dir)
        cells = self._cell_base + self.y * P + self.x
        self._cells = cells

        # 2. resolve: mine, then own target, then collisions among the rest
        hit = was_active & (self._grid_flat[cells] & _WALL).view(bool)
        arrived = was_active & (cells == self._own_target_cell) & ~hit
        rest = was_active & ~(hit | arrived)
        collided = np.zeros((K, N), dtype=bool)
        if N > 1:
            inner = cells[rest]
            ids = self._slot_ids[: inner.size]
            self._claim[inner] = ids
            clash = inner[self._claim[inner] != ids]
            if clash.size:
                self._mark[clash] = True
                collided[rest] = self._mark[inner]
                self._mark[clash] = False
        still = rest & ~collided

        # 3. outcomes, time limit
        self.t += 1
        timed_out = still & (self.t >= c.max_steps)[:, None]
        out = np.zeros((K, N), dtype=np.int8)
        out[arrived] = ARRIVED
        out[hit] = HIT_MINE
        out[collided] = COLLISION
        out[timed_out] = TIMEOUT
        self.outcome += out  # agents on the field had outcome 0
        self.active = still & ~timed_out
        world_done = np.logical_not(self.active.any(axis=1))

        # 4. sonar against the agents still on the field (timed-out agents are read as present)
        self._grid_flat[old_cells] = 0
        self._grid_flat[cells[still]] = _AGENT
        sonar = self.sonar(cells=cells)

        # 5. reward: the form's step reward (eq. 11-13 under reward="paper"), then the terminal rewards
        reward = self._step_reward(self, x0, y0, was_active, still, timed_out, turn_steps, stopped, sonar)
        reward[arrived] += 1.0
        reward[hit | collided] -= 1.0
        if timed_out.any():  # the survivors leave the field at the time limit
            self._grid_flat[cells[timed_out]] = 0
        return StepResult(was_active, out, world_done, reward, still, sonar)
