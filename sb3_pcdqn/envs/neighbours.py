"""What the agent sonar says about the neighbours' next moves: which compass moves a seen agent can reach.

Shared by the observation's ``observe_contested`` columns (:mod:`.sim`) and the scripted policy
(:mod:`sb3_pcdqn.baselines.scripted_policy`); it reads sonar values only, no world.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from sb3_pcdqn.envs.core import DX, DY

__all__ = ["agent_danger_tables", "contested_moves"]


@cache
def agent_danger_tables(sense_range: int) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, contested), each (8 moves, 8 rays, sense_range distances) bool: whether the agent the
    agent sonar shows on a ray, at a distance, is on the move's destination (occupied), or one step from it
    (contested: it could step onto it); made once per sense range."""
    r = np.arange(1, sense_range + 1)
    dirs = np.stack([DX, DY], axis=1)
    agent = dirs[None, :, None, :] * r[None, None, :, None]  # (1, ray, R, 2)
    dest = dirs[:, None, None, :]  # (move, 1, 1, 2)
    gap = np.abs(agent - dest).max(axis=-1)  # Chebyshev distance from the seen agent to the destination
    return gap == 0, gap == 1


@cache
def _reach() -> np.ndarray:
    """(8 moves, 8 rays, 2 distances) float32: a seen agent at r = 1 or 2 on the ray can reach the move's
    destination in one step (made once; read on every observation)."""
    occupied, contested = agent_danger_tables(2)
    return (occupied | contested).astype(np.float32)


def contested_moves(agent_sonar: np.ndarray) -> np.ndarray:
    """The ``observe_contested`` columns (8 moves, ...) float32 from the agent sonar (8 rays, ...) of 1/r:
    1 where an agent seen at r = 1 or 2 is on or next to the move's destination (agents farther away
    cannot reach it in one step)."""
    reach = _reach()
    near = np.stack([agent_sonar > 0.75, (agent_sonar > 0.4) & (agent_sonar < 0.6)], axis=-1)  # 1/1, 1/2
    hits = np.tensordot(reach, near.astype(np.float32), axes=([1, 2], [0, near.ndim - 1]))
    return (hits > 0).astype(np.float32)
