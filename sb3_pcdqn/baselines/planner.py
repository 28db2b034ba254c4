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

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger, configure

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


class Planner:
    """The planner baseline on a :class:`MinefieldVecEnv` (module docstring); built as a learner is.

    :param policy: ignored (the registry passes ``"MlpPolicy"``).
    :param env: the VecEnv it plays (it reads the world from ``env.sim``).
    :param seed: recorded; the planner draws nothing (the env's seed decides the layouts).
    """

    def __init__(self, policy: Any, env: MinefieldVecEnv, seed: int | None = None, device: str = "cpu",
                 policy_kwargs: dict[str, Any] | None = None, tensorboard_log: str | None = None,
                 verbose: int = 0) -> None:
        if not isinstance(env, MinefieldVecEnv):
            raise TypeError(f"the planner plays a MinefieldVecEnv, got {type(env).__name__}")
        del policy, policy_kwargs, tensorboard_log
        self.env, self.seed, self.verbose = env, seed, verbose
        self.device = "cpu"
        self.num_timesteps = 0
        self.trials_done = 0
        self._total_trials: int | None = None
        self._maps: dict[int, np.ndarray] = {}
        self._trial_of: dict[int, int] = {}
        self._logger: Logger = configure(folder=None, format_strings=[])

    # ------------------------------------------------------------------ what callbacks read
    @property
    def total_trials(self) -> int | None:
        """The value of ``trials_done`` at which the current (or last) ``learn`` stops."""
        return self._total_trials

    def get_env(self) -> MinefieldVecEnv:
        return self.env

    @property
    def logger(self) -> Logger:
        return self._logger

    # ------------------------------------------------------------------ playing
    def predict(self, observation: Any = None, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The planned action of every slot of the env (the observation is not read)."""
        return self.actions(), None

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

    def learn(self, total_trials: int, callback: BaseCallback | list[BaseCallback] | None = None,
              tb_log_name: str = "planner", progress_bar: bool = False) -> Planner:
        """Play ``total_trials`` trials (counted as a learner counts them: world-episodes that ended),
        calling ``callback`` as SB3's ``learn`` does (``locals["infos"]`` after every step)."""
        del tb_log_name, progress_bar
        callbacks = callback if isinstance(callback, list) else [callback] if callback is not None else []
        listener = CallbackList(callbacks)
        self._total_trials = self.trials_done + int(total_trials)
        listener.init_callback(self)  # type: ignore[arg-type]  # the attributes callbacks read are here
        self.env.reset()
        listener.on_training_start({"total_timesteps": None}, {})
        from sb3_pcdqn.envs.records import finished_trials

        while self.trials_done < self._total_trials:
            _, _, dones, infos = self.env.step(self.actions())
            self.num_timesteps += self.env.num_envs
            listener.update_locals({"infos": infos, "dones": dones})
            if not listener.on_step():
                break
            self.trials_done += len(finished_trials(infos))
        listener.on_training_end()
        return self

    # ------------------------------------------------------------------ saving
    def save(self, path: str | Path | io.BufferedIOBase) -> None:
        """A zip with ``planner.json`` only: the planner has no parameters to save."""
        data = {"learner": "planner", "network": None, "note": "a planner baseline: no network, nothing learned"}
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr(MEMBER, json.dumps(data, indent=2) + "\n")
