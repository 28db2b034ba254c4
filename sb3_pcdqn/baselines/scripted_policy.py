"""The scripted policy: a fixed rule from one agent's current observation vector to its action, and nothing else.

:func:`scripted_actions` maps a batch of observation rows (one per agent) to actions. It reads only those
rows, laid out as ``docs/environment.md``, Observation, says, and the config's static sizes that say where
each column is and how it is scaled (:class:`ObservationLayout`): no simulator, no memory, no other
agent's row. The same rows give the same actions in any world.

The rule, for each agent (the compass moves are scored, then a ``turn5`` agent turns towards the best):

1. **Where to go.** The own target when its offset is observed (columns 16-17, times ``size - 1``); else the
   attractor when one is held (columns 18-21: where the medium says arrivals were); else on along the last
   move (columns 22-29), a different first direction for each agent id, so that a team spreads out.
2. **What is unsafe.** A move onto an adjacent mine or the field's edge (obstacle sonar of 1); a move onto a
   cell another seen agent is on or could step onto this step (agent sonar: the nearest agent of each ray,
   at its distance; with the presence patch, also every agent within the patch, on a ray or not), unless
   the cell is the own target, where arrivals never collide.
3. **The choice.** The move that keeps clear of both, then the one that brings the goal nearest (Chebyshev,
   then Euclidean), then, among equal moves, the one clockwise of the goal's direction: two agents meeting
   head-on then pass on opposite sides.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import DX, DY
from sb3_pcdqn.envs.neighbours import agent_danger_tables

__all__ = ["ObservationLayout", "scripted_actions"]

_DIRS = np.stack([DX, DY], axis=1)  # (8, 2) the compass moves N, NE, ..., NW
_UNIT = _DIRS / np.linalg.norm(_DIRS, axis=1, keepdims=True)
_BEARING = np.arctan2(_DIRS[:, 0], _DIRS[:, 1])[None, :]  # each move's bearing, clockwise from north
#: penalties of a move, in cells of distance to the goal they outweigh
UNSAFE = 1000.0
CONTESTED = 4.0  # a cell a seen agent could step onto
OCCUPIED = 4.0  # the cell a seen agent is on (it may stay: blocked, or turned back)
#: exploring (no target, no attractor): how hard obstacles and agents at distance r (weight 1/r) push away
WALL_PUSH = 0.5
AGENT_PUSH = 0.5


@dataclass(frozen=True)
class ObservationLayout:
    """Where the scripted policy finds each input in an observation row, from the config's static sizes."""

    size: int
    sense_range: int
    n_actions: int
    id_start: int
    id_onehot: bool
    n_agents: int
    patch_radius: int = 0
    presence_start: int | None = None  # the first column of the presence patch, when observed

    @classmethod
    def of(cls, config: MinefieldConfig) -> ObservationLayout:
        presence = config.pheromone and config.presence and config.patch_radius > 0
        start = 30 + config.id_dim + config.patch_cells if presence else None
        return cls(config.size, config.sense_range, config.n_actions, 30, config.id_encoding == "onehot",
                   config.n_agents, config.patch_radius, start)


@cache
def _patch_table(radius: int) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, contested), each (patch cells, 8 moves) float: whether an agent on a patch cell is on the
    move's destination, or one step from it; made once per patch radius."""
    dy, dx = np.divmod(np.arange((2 * radius + 1) ** 2), 2 * radius + 1)
    spots = np.stack([dx - radius, dy - radius], axis=1)  # (cells, 2)
    gap = np.abs(spots[None, :, :] - _DIRS[:, None, :]).max(axis=2)  # (8 moves, cells)
    return (gap == 0).T.astype(np.float64), (gap == 1).T.astype(np.float64)


def scripted_actions(obs: np.ndarray, layout: ObservationLayout) -> np.ndarray:
    """The scripted action (int64) of every row of ``obs`` (B, D): the module docstring's rule."""
    obs = np.asarray(obs, dtype=np.float64).reshape(-1, obs.shape[-1])
    B, R = obs.shape[0], layout.sense_range
    # 1. the goal: the target, else the attractor, else on along the last move (by id before the first)
    target = np.rint(obs[:, 16:18] * (layout.size - 1))
    sees_target = np.any(obs[:, 16:18] != 0.0, axis=1)
    attractor = np.rint(obs[:, 18:20] * R)
    holds = obs[:, 21] > 0.5
    last = obs[:, 22:30]
    moved = last.max(axis=1) > 0.5
    if layout.id_onehot:
        agent_id = obs[:, layout.id_start: layout.id_start + layout.n_agents].argmax(axis=1)
    else:
        agent_id = np.rint(obs[:, layout.id_start] * max(layout.n_agents - 1, 1)).astype(np.int64)
    # before the first move: a turn5 agent faces the compass direction nearest its target (the core's rule,
    # from the same offset); an agent that sees no target heads out by its id, so that the team spreads
    facing = np.rint(np.degrees(np.arctan2(target[:, 0], target[:, 1])) / 45.0).astype(np.int64) % 8
    first = np.where(sees_target, facing, (2 * agent_id + 1) % 8)
    heading = np.where(moved, last.argmax(axis=1), first)
    # exploring: on along the heading, bent away from the obstacles and agents the sonar shows near
    near = obs[:, 0:8] * WALL_PUSH + obs[:, 8:16] * AGENT_PUSH  # (B, 8): 1/r of what each ray sees
    ahead = _DIRS[heading] - near @ _UNIT
    ahead = ahead * (R / np.maximum(np.abs(ahead).max(axis=1, keepdims=True), 1e-9))
    goal = np.where(sees_target[:, None], target, np.where(holds[:, None], attractor, ahead))
    # 2. what is unsafe: adjacent mines and edges, cells seen agents are on or could step onto
    blocked = obs[:, 0:8] >= 0.999  # 1/r with r = 1
    seen = obs[:, 8:16]
    dist = np.where(seen > 0, np.rint(1.0 / np.maximum(seen, 1e-9)), 0).astype(np.int64)  # 0: no agent seen
    occupied_table, contested_table = agent_danger_tables(R)
    occupied = np.zeros((B, 8))
    contested = np.zeros((B, 8))
    for e in range(8):  # the nearest agent of ray e, at its distance
        on = dist[:, e] > 0
        if not on.any():
            continue
        k = np.clip(dist[on, e] - 1, 0, R - 1)
        occupied[on] += occupied_table[:, e, :][:, k].T
        contested[on] += contested_table[:, e, :][:, k].T
    if layout.presence_start is not None:  # the presence patch: level 1 on every cell an agent is on now
        on_cell, next_to = _patch_table(layout.patch_radius)
        cells = on_cell.shape[0]
        here = obs[:, layout.presence_start: layout.presence_start + cells] >= 0.999
        here[:, cells // 2] = False  # the agent's own cell
        occupied = np.maximum(occupied, here @ on_cell)
        contested = np.maximum(contested, here @ next_to)
    dest = _DIRS[None, :, :]  # (1, 8, 2)
    arrives = sees_target[:, None] & np.all(dest == target[:, None, :], axis=2)
    # 3. the choice
    after = goal[:, None, :] - dest  # the goal's offset after each move
    cheb = np.abs(after).max(axis=2)
    euclid = np.sqrt((after * after).sum(axis=2))
    toward = np.arctan2(goal[:, 0], goal[:, 1])  # the goal's bearing, clockwise from north
    clockwise = np.mod(_BEARING - toward[:, None], 2 * np.pi)  # 0: straight at it, growing clockwise
    risk = np.where(arrives, 0.0, OCCUPIED * occupied + CONTESTED * contested)
    score = UNSAFE * blocked + risk + cheb + 0.1 * euclid + 1e-3 * clockwise
    if layout.n_actions == 8:
        return score.argmin(axis=1).astype(np.int64)
    # turn5: only the directions within 90 degrees of the heading; action a turns by (a - 2) eighths
    turns = (heading[:, None] + np.arange(-2, 3)[None, :]) % 8  # (B, 5) the direction of each action
    return np.take_along_axis(score, turns, axis=1).argmin(axis=1).astype(np.int64)
