"""The replay buffer's compiled loops (numba): rows gathered by index, and stratified proportional draws with
their rows in one pass.

:class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer` (one buffer) and
:class:`~sb3_pcdqn.dqn.replay.StackedReplay` (the buffers of S seeds in shared (S, C, ...) storage) call
the same two loops: the storage is passed as S x C rows, ``rows[i] * capacity + index`` the row of index
``index`` of buffer ``rows[i]``. The search is the sum tree's own (:func:`~sb3_pcdqn.dqn.sumtree.leaf_of`,
level by level).
"""

from __future__ import annotations

import numba
import numpy as np

from sb3_pcdqn.dqn.sumtree import top_node


@numba.njit(cache=True, nogil=True)
def _copy_row(k: int, j: int, observations: np.ndarray, next_observations: np.ndarray, actions: np.ndarray,
              rewards: np.ndarray, dones: np.ndarray, discounts: np.ndarray, obs: np.ndarray, next_obs: np.ndarray,
              acts: np.ndarray, scalars: np.ndarray) -> None:  # pragma: no cover
    for d in range(observations.shape[1]):
        obs[j, d] = observations[k, d]
        next_obs[j, d] = next_observations[k, d]
    acts[j, 0] = actions[k, 0]
    scalars[j, 0] = rewards[k]
    scalars[j, 1] = dones[k]
    scalars[j, 2] = discounts[k]


@numba.njit(cache=True, nogil=True)
def gather_rows(observations: np.ndarray, next_observations: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                dones: np.ndarray, discounts: np.ndarray, indices: np.ndarray, obs: np.ndarray, next_obs: np.ndarray,
                acts: np.ndarray, scalars: np.ndarray) -> None:  # pragma: no cover
    """Rows ``indices`` of the storage ((N, D) observations, (N, 1) actions, (N,) scalars) into ``obs``, ``next_obs``
    ((B, D)), ``acts`` ((B, 1)) and the first three columns of ``scalars`` ((B, 4) float32: reward, done,
    discount; the fourth, the weight, is the caller's). Every index is checked first."""
    for b in range(indices.shape[0]):
        if not 0 <= indices[b] < observations.shape[0]:
            raise IndexError("replay buffer: a sampled index is out of range")
    for b in range(indices.shape[0]):
        _copy_row(indices[b], b, observations, next_observations, actions, rewards, dones, discounts, obs, next_obs,
                  acts, scalars)


@numba.njit(cache=True, nogil=True)
def draw_rows(nodes: np.ndarray, rows: np.ndarray, prefix: np.ndarray, top: int, levels: int, leaf0: int,
              draws: np.ndarray, sizes: np.ndarray, capacity: int, observations: np.ndarray,
              next_observations: np.ndarray, actions: np.ndarray, rewards: np.ndarray, dones: np.ndarray,
              discounts: np.ndarray, indices: np.ndarray, scaled: np.ndarray, obs: np.ndarray, next_obs: np.ndarray,
              acts: np.ndarray, scalars: np.ndarray) -> int:  # pragma: no cover
    """Stratified proportional draws from the sum trees ``nodes[rows[i]]`` and their rows, in one pass.

    Draw b of B from tree ``rows[i]`` (running sum ``prefix[i]``, total its last entry) takes the leaf of mass
    (U_b + b) * (total / B), kept below the total, with the uniforms ``draws[i]`` (the steps of
    :func:`~sb3_pcdqn.dqn.sumtree.leaf_of`, each level for all draws at once, so that their memory reads
    overlap); it writes the leaf to ``indices[i, b]``, its probability times the
    buffer's size, (p / total) * ``sizes[i]``, to ``scaled[i, b]`` (the base of its importance weight) and row
    ``rows[i] * capacity + leaf`` of the storage (as :func:`gather_rows`) to row ``i * B + b`` of the outputs.
    Returns how many draws reached a leaf that holds no row (priority 0, or index >= ``sizes[i]``); those rows
    are not gathered: the caller draws them again and gathers."""
    for i in range(rows.shape[0]):
        if not (0 <= rows[i] < nodes.shape[0] and (rows[i] + 1) * capacity <= observations.shape[0]):
            raise IndexError("replay buffer: a row is out of range")
    R, B = draws.shape
    for i in range(R):  # the top level (a binary search in a running sum that stays in cache)
        line, running = nodes[rows[i]], prefix[i]
        total = running[top - 1]
        below, step = np.nextafter(total, 0.0), total / B
        for b in range(B):
            u = (draws[i, b] + b) * step
            if u > below:
                u = below
            indices[i, b], scaled[i, b] = top_node(line, running, top, u)  # the node and the mass left in it
    width = top
    for _ in range(levels):  # one level for every draw before the next: the reads of a level are independent
        width += width
        for i in range(R):
            line = nodes[rows[i]]
            for b in range(B):
                node, u = indices[i, b] * 2, scaled[i, b]
                left = line[width + node]
                go = u >= left
                scaled[i, b] = u - left if go else u
                indices[i, b] = node + 1 if go else node
    bad = 0
    for i in range(R):
        line, total, base = nodes[rows[i]], prefix[i, top - 1], rows[i] * capacity
        for b in range(B):
            leaf = indices[i, b]
            priority = line[leaf0 + leaf]
            scaled[i, b] = (priority / total) * sizes[i]
            if priority <= 0.0 or leaf >= sizes[i]:
                bad += 1
            else:
                _copy_row(base + leaf, i * B + b, observations, next_observations, actions, rewards, dones, discounts,
                          obs, next_obs, acts, scalars)
    return bad
