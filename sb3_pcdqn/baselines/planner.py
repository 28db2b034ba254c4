"""The planner: a centralised team that sees the whole field, the ceiling a learner is measured against.

It is a baseline, not a learner: it learns nothing, has no network and ignores observations. Each step
it reads the world itself (mines, targets, every agent's cell and heading) from the
:class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` it plays, and moves every agent on the field under
the same rules as a learner's actions (docs/environment.md, Rules of a step):

1. **Distances.** At the start of every trial, for each target, the number of moves from every state
   to the target without touching a mine, by relaxation over the 8 moves (``compass8``; a move off
   the field keeps the agent where it is). With ``turn5`` a state is a cell and a heading, and a move
   is one of the 5 turns then a step along the new heading.
2. **Order.** The agents on the field are planned one after another, nearest to its own target
   first (ties by agent index).
3. **Move.** Each agent takes, among its actions, the one whose destination is no mine, is not a cell
   an agent planned before it will occupy (its own target excepted: arrivals never collide), and
   is nearest to its target; ties go to the lowest action. It then reserves that destination. When
   every destination is taken or mined it takes the nearest one that is not a mine, then any.

Swaps and moves onto a cell that another agent leaves are not collisions in this world, so the
reservations are enough to rule out collisions between agents that have a free move. ``learn`` plays
the trials a grid run asks for and reports them through the same callbacks as a learner's ``learn``,
so its run folder, ``trials.csv`` and report rows are a learner's. Its ``model.zip`` holds no network,
only what it is (``planner.json``); ``evaluate`` refuses it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_pcdqn.baselines.fixed import FixedRule
from sb3_pcdqn.envs.core import DX, DY, MinefieldCore
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv

UNREACHABLE = np.iinfo(np.int32).max // 2
MEMBER = "planner.json"
_TURNS = (np.arange(8)[:, None] + np.arange(-2, 3)[None, :]) % 8  # heading h turned by -90 .. +90 degrees


def distance_maps(core: MinefieldCore, world: int) -> np.ndarray:
    """Moves to each target of ``world`` from every state: (T, H, size, size) int32, indexed [t, h, y, x].

    H = 8 headings for ``turn5`` (the heading an agent has before the move), 1 for ``compass8``; mine
    cells and states that cannot reach the target are :data:`UNREACHABLE`.
    """
    S, T = core.S, core.T
    turn5 = core.config.actions == "turn5"
    H = 8 if turn5 else 1
    mine = np.zeros((S, S), dtype=bool)
    mine[core.mine_y[world], core.mine_x[world]] = True
    ys, xs = np.mgrid[0:S, 0:S]
    dest = []  # per direction: (flat destination index of every cell), a blocked move staying put
    for d in range(8):
        nx, ny = xs + DX[d], ys + DY[d]
        inside = (nx >= 0) & (nx < S) & (ny >= 0) & (ny < S)
        dest.append(np.where(inside, ny * S + nx, ys * S + xs).reshape(-1))
    out = np.empty((T, H, S, S), dtype=np.int32)
    for t in range(T):
        tx, ty = int(core.target_x[world, t]), int(core.target_y[world, t])
        D = np.full((H, S * S), UNREACHABLE, dtype=np.int64)
        D[:, ty * S + tx] = 0
        while True:
            # moved[d]: the distance after a move in direction d, from every cell (the heading is then d)
            moved = np.stack([D[d if turn5 else 0][dest[d]] for d in range(8)])
            if turn5:
                options = moved[_TURNS]  # (heading before, 5 turns, cells)
                new = np.minimum(options.min(axis=1) + 1, UNREACHABLE)
            else:
                new = np.minimum(moved.min(axis=0, keepdims=True) + 1, UNREACHABLE)
            new[:, ty * S + tx] = 0
            new[:, mine.reshape(-1)] = UNREACHABLE
            if np.array_equal(new, D):
                break
            D = new
        out[t] = D.reshape(H, S, S)
    return out


class Planner(FixedRule):
    """The planner baseline on a :class:`MinefieldVecEnv` (module docstring); built as a learner is.

    :param policy: ignored (the registry passes ``"MlpPolicy"``).
    :param env: the VecEnv it plays (it reads the world from ``env.sim``).
    :param seed: recorded; the planner draws nothing (the env's seed decides the layouts).
    """

    name = "planner"
    member = MEMBER
    note = "a planner baseline: no network, nothing learned"

    def __init__(self, policy: Any, env: MinefieldVecEnv, **kwargs: Any) -> None:
        super().__init__(policy, env, **kwargs)
        self._maps: dict[int, np.ndarray] = {}
        self._trial_of: dict[int, int] = {}

    def act(self, observation: np.ndarray | None = None) -> np.ndarray:
        """The planned action of every slot (the observation is not read: the planner reads the world)."""
        return self.actions()

    def actions(self) -> np.ndarray:
        """One action per slot (K * N): the plan of this step for every world."""
        core = self.env.sim.core
        K, N = core.n_worlds, core.N
        actions = np.zeros((K, N), dtype=np.int64)
        for w in range(K):
            if self._trial_of.get(w) != int(core.trial[w]):
                self._maps[w], self._trial_of[w] = distance_maps(core, w), int(core.trial[w])
            actions[w] = self._plan_world(core, w, self._maps[w])
        return actions.reshape(-1)

    def _plan_world(self, core: MinefieldCore, w: int, maps: np.ndarray) -> np.ndarray:
        S, N = core.S, core.N
        turn5 = core.config.actions == "turn5"
        moves = np.arange(5) - 2 if turn5 else np.arange(8)
        out = np.zeros(N, dtype=np.int64)
        on = np.flatnonzero(core.active[w])
        if on.size == 0:
            return out
        x, y, heading = core.x[w], core.y[w], core.heading[w]
        target = core.agent_target
        mine = np.zeros((S, S), dtype=bool)
        mine[core.mine_y[w], core.mine_x[w]] = True

        def layer(k: int, d: int) -> np.ndarray:
            return maps[target[k], d if turn5 else 0]

        now = np.array([layer(int(k), int(heading[k]))[y[k], x[k]] for k in on])
        reserved: set[tuple[int, int]] = set()
        for k in on[np.lexsort((on, now))].tolist():
            own = (int(core.own_target_x[w, k]), int(core.own_target_y[w, k]))
            best: tuple[int, int, int] | None = None
            for a, turn in enumerate(moves.tolist()):
                d = (int(heading[k]) + turn) % 8 if turn5 else turn
                nx, ny = int(x[k]) + int(DX[d]), int(y[k]) + int(DY[d])
                if not (0 <= nx < S and 0 <= ny < S):
                    nx, ny = int(x[k]), int(y[k])
                cell = (nx, ny)
                rank = 2 if mine[ny, nx] else (1 if cell in reserved and cell != own else 0)
                score = (rank, int(layer(k, d)[ny, nx]), a)
                if best is None or score < best:
                    best = score
                    chosen = (a, cell)
            out[k] = chosen[0]
            reserved.add(chosen[1])
        return out
