"""The sum tree of proportional prioritized replay (Schaul et al. 2016, appendix B.2.1).

One binary tree over ``capacity`` leaves (the priorities) in a single float64 array, searched and
updated for a whole batch at once: a Python loop over its levels, never over the batch.
:class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer` keeps one; a stacked replay
(:class:`~sb3_pcdqn.dqn.replay.StackedReplay`) writes the nodes of several at once and tells each tree
with :meth:`SumTree.changed`.
"""

from __future__ import annotations

import numpy as np
import torch as th


class SumTree:
    """A binary sum tree over ``capacity`` leaves in one float64 array, vectorised over batches.

    Heap layout: node k has children 2k and 2k + 1; leaf i is node ``leaf0 + i`` where ``leaf0`` is the smallest
    power of two >= capacity. A search starts with one binary search over the running sum of the *top level*
    (nodes ``top .. 2 top - 1``, at most 8192; rebuilt after an update, and after :meth:`changed` where the
    caller wrote ``nodes`` itself), then walks down the levels below, six array operations a level for the whole
    batch, as an update. Parents are recomputed from their children on every update, so sums do not drift."""

    TOP_LEVEL_MAX = 8192

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.leaf0 = 1 << (self.capacity - 1).bit_length()
        # a level of descent costs about as much as a running sum over ~2000 top nodes
        self.top = min(self.leaf0, max(self.leaf0 >> 6, 2048), self.TOP_LEVEL_MAX)
        self.levels_below_top = (self.leaf0 // self.top).bit_length() - 1
        self.nodes = np.zeros(2 * self.leaf0, dtype=np.float64)
        self._prefix: np.ndarray | None = None  # running sum over the top level, rebuilt lazily
        self._prefix_out = np.empty(self.top)  # the array it is rebuilt into (never one handed to the tree)

    def _top_prefix(self) -> np.ndarray:
        """``np.cumsum(nodes[top : 2 * top])``, rebuilt into one array of the tree's; past 4096 top nodes by torch's
        ``cumsum``, faster, adding in the same order in float64 (tests/test_buffer_exact.py pins the numbers)."""
        if self._prefix is None:  # (trees pickled before the array was added get one here)
            out = self._prefix = self.__dict__.setdefault("_prefix_out", np.empty(self.top))
            top_level = self.nodes[self.top : 2 * self.top]
            if self.top > 4096:
                th.cumsum(th.from_numpy(top_level), 0, out=th.from_numpy(out))
            else:
                np.add.accumulate(top_level, out=out)  # what np.cumsum calls
        return self._prefix

    def changed(self) -> None:
        """Say that ``nodes`` were written from outside (a stacked replay's shared storage): the running sum
        over the top level is rebuilt on next use."""
        self._prefix = None

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._top_prefix()[-1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        return self.nodes[self.leaf0 + np.asarray(indices)]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``indices`` to ``values`` (for a repeated index the last write wins); each parent on their
        paths becomes node + sibling (node ^ 1), which is exactly left child + right child."""
        nodes, node = self.nodes, np.asarray(indices, np.int64) + self.leaf0  # a new array: shifted in place
        nodes[node] = values
        node = node.reshape(-1)
        for _ in range(self.levels_below_top):
            pair_sum = nodes[node] + nodes[node ^ _ONE]
            node >>= _ONE
            nodes[node] = pair_sum
        self._prefix = None

    def update_range(self, start: int, values: np.ndarray) -> None:
        """Set the leaves ``start, start + 1, ...`` (no wrap-around) to ``values``, with slices."""
        lo = self.leaf0 + int(start)
        hi = lo + len(values)  # exclusive
        if hi - lo == 0:
            return
        nodes = self.nodes
        nodes[lo:hi] = values
        for _ in range(self.levels_below_top):
            lo, hi = lo >> 1, ((hi - 1) >> 1) + 1
            nodes[lo:hi] = nodes[2 * lo : 2 * hi : 2] + nodes[2 * lo + 1 : 2 * hi : 2]
        self._prefix = None

    def find(self, mass: np.ndarray, prefix: np.ndarray | None = None) -> np.ndarray:
        """Leaf index i for each ``mass`` u in [0, total): prefix(i) <= u < prefix(i) + p_i; it never decreases as u
        grows. The walk down keeps node indices relative to their level (the leaves' are the leaf indices).
        ``prefix``: the top level's running sum where the caller has it (equal to the tree's own)."""
        prefix = self._top_prefix() if prefix is None else prefix
        width, nodes = self.top, self.nodes
        u = np.array(mass, dtype=np.float64, ndmin=1)  # a copy
        node = prefix.searchsorted(u, "right")
        np.minimum(node, width - 1, out=node)
        u -= prefix[node] - nodes[width:][node]  # mass left inside the chosen top node
        np.maximum(u, _ZERO, out=u)  # the float difference can overshoot by an ulp
        for _ in range(self.levels_below_top):  # u >= the left child's sum: go right, less that sum
            node += node
            width += width
            left_sum = nodes[width:][node]
            right = u >= left_sum
            left_sum *= right
            u -= left_sum
            node += right
        return node.reshape(np.shape(mass))


_ZERO, _ONE = np.zeros(()), np.ones((), dtype=np.int64)  # 0-d: faster operands
