"""The sum tree of proportional prioritized replay (Schaul et al. 2016, appendix B.2.1).

One binary tree over ``capacity`` leaves (the priorities) in a single float64 array, searched and
updated for a whole batch in one call of a compiled loop (numba): the cost of a sample or an update is
then the batch's memory reads, not a numpy call per tree level. The loops (:func:`running_sums`,
:func:`leaf_of` and :func:`descend`, :func:`set_leaves`) take the nodes of S trees as the rows of one
(S, 2 leaf0) array, so :class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer` (one tree, S = 1;
:func:`set_tree_leaves` updates it alone) and a stacked replay (:class:`~sb3_pcdqn.dqn.replay.StackedReplay`,
the trees of S seeds in one array) run the same code; the stacked replay tells each tree when it wrote its
nodes with :meth:`SumTree.changed`.

The arithmetic is the one of the plain numpy tree these loops replaced, operation for operation in
float64 (no fast-math: nothing is reassociated), so every index, weight and node is bit-identical to it
(``tests/test_buffer_exact.py`` holds that tree as a frozen reference and compares).
"""

from __future__ import annotations

import numba
import numpy as np

ROW0 = np.zeros(1, dtype=np.int64)  # the ``rows`` argument of the loops for one tree alone


@numba.njit(cache=True, nogil=True)
def running_sums(nodes: np.ndarray, rows: np.ndarray, top: int, out: np.ndarray) -> None:  # pragma: no cover
    """``out[i] = cumsum(nodes[rows[i], top : 2 top])``, added left to right in float64 (what ``np.cumsum``
    does)."""
    for i in range(rows.shape[0]):
        line = nodes[rows[i]]
        acc = line[top]
        out[i, 0] = acc
        for k in range(1, top):
            acc += line[top + k]
            out[i, k] = acc


@numba.njit(cache=True, nogil=True)
def top_node(line: np.ndarray, running: np.ndarray, top: int, u: float) -> tuple[int, float]:  # pragma: no cover
    """The top-level node that holds mass u, by a binary search over the top level's running sum ``running`` (the
    first node whose running sum exceeds u, the last if none), and the mass left inside it."""
    lo, hi = 0, top
    while lo < hi:
        mid = (lo + hi) >> 1
        if running[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    node = min(lo, top - 1)
    u -= running[node] - line[top + node]
    if u < 0.0:  # the float difference can overshoot by an ulp
        u = 0.0
    return node, u


@numba.njit(cache=True, nogil=True)
def leaf_of(line: np.ndarray, running: np.ndarray, top: int, levels: int, u: float) -> int:  # pragma: no cover
    """The leaf of one tree's nodes ``line`` that holds mass u: :func:`top_node`, then ``levels`` steps down, going
    right, less the left child's sum, when u reaches it."""
    node, u = top_node(line, running, top, u)
    width = top
    for _ in range(levels):
        node += node
        width += width
        left = line[width + node]
        if u >= left:
            u -= left
            node += 1
    return node


@numba.njit(cache=True, nogil=True)
def descend(nodes: np.ndarray, rows: np.ndarray, prefix: np.ndarray, top: int, levels: int, mass: np.ndarray,
            out: np.ndarray) -> None:  # pragma: no cover
    """For each mass of ``mass[i]`` the leaf of tree ``rows[i]`` that holds it (:func:`leaf_of`), into ``out[i]``;
    ``prefix[i]`` is that tree's running sum over the top level."""
    for i in range(rows.shape[0]):
        line, running = nodes[rows[i]], prefix[i]
        for b in range(mass.shape[1]):
            out[i, b] = leaf_of(line, running, top, levels, mass[i, b])


@numba.njit(cache=True, nogil=True)
def _set_leaf(line: np.ndarray, node: int, value: float, levels: int) -> None:  # pragma: no cover
    line[node] = value
    for _ in range(levels):  # a node's last write comes after its children's last writes
        node >>= 1
        line[node] = line[2 * node] + line[2 * node + 1]


@numba.njit(cache=True, nogil=True)
def set_leaves(nodes: np.ndarray, rows: np.ndarray, leaves: np.ndarray, values: np.ndarray, leaf0: int,
               levels: int) -> None:  # pragma: no cover
    """Set leaf ``leaves[j]`` of tree ``rows[j]`` to ``values[j]`` and recompute each parent on its path as left +
    right child, ``levels`` levels up; for a repeated leaf the last write wins. Every index is checked before
    anything is written."""
    for j in range(leaves.shape[0]):
        if not (0 <= rows[j] < nodes.shape[0] and 0 <= leaves[j] < leaf0):
            raise IndexError("sum tree: a row or leaf index is out of range")
    for j in range(leaves.shape[0]):
        _set_leaf(nodes[rows[j]], leaf0 + leaves[j], values[j], levels)


@numba.njit(cache=True, nogil=True)
def set_tree_leaves(line: np.ndarray, leaves: np.ndarray, values: np.ndarray, leaf0: int,
                    levels: int) -> None:  # pragma: no cover
    """:func:`set_leaves` for the nodes ``line`` of one tree."""
    for j in range(leaves.shape[0]):
        if not 0 <= leaves[j] < leaf0:
            raise IndexError("sum tree: a leaf index is out of range")
    for j in range(leaves.shape[0]):
        _set_leaf(line, leaf0 + leaves[j], values[j], levels)


class SumTree:
    """A binary sum tree over ``capacity`` leaves in one float64 array, vectorised over batches.

    Heap layout: node k has children 2k and 2k + 1; leaf i is node ``leaf0 + i`` where ``leaf0`` is the smallest
    power of two >= capacity. A search starts with one binary search over the running sum of the *top level*
    (nodes ``top .. 2 top - 1``, at most 8192; rebuilt after an update, and after :meth:`changed` where the
    caller wrote ``nodes`` itself), then walks down the levels below. Parents are recomputed from their children
    on every update, so sums do not drift."""

    TOP_LEVEL_MAX = 8192

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.leaf0 = 1 << (self.capacity - 1).bit_length()
        # the top level's size is part of the arithmetic (see the module docstring): it stays what it was
        self.top = min(self.leaf0, max(self.leaf0 >> 6, 2048), self.TOP_LEVEL_MAX)
        self.levels_below_top = (self.leaf0 // self.top).bit_length() - 1
        self.nodes = np.zeros(2 * self.leaf0, dtype=np.float64)
        self._prefix: np.ndarray | None = None  # running sum over the top level, rebuilt lazily
        self._prefix_out = np.empty((1, self.top))  # the array it is rebuilt into (never one handed to the tree)

    def running_sum(self) -> np.ndarray:
        """The running sum over the top level (:func:`running_sums`), rebuilt into one array of the tree's when
        the nodes changed; read-only for the caller."""
        if self._prefix is None:
            out = self.__dict__.get("_prefix_out")
            if out is None or out.ndim != 2:  # trees pickled before the array was added (or was 1-d) get one
                out = self._prefix_out = np.empty((1, self.top))
            running_sums(self.nodes[None], ROW0, self.top, out)
            self._prefix = out[0]
        return self._prefix

    def changed(self) -> None:
        """Say that ``nodes`` were written from outside (a stacked replay's shared storage): the running sum
        over the top level is rebuilt on next use."""
        self._prefix = None

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self.running_sum()[-1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        return self.nodes[self.leaf0 + np.asarray(indices)]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``indices`` to ``values`` (for a repeated index the last write wins) and recompute their
        parents (:func:`set_leaves`)."""
        leaves = np.asarray(indices, np.int64).reshape(-1)  # reshape(-1): a contiguous view, or a copy
        values = np.asarray(values, np.float64).reshape(-1)
        if values.shape != leaves.shape:
            if values.size != 1:
                raise ValueError(f"sum tree: {values.size} values for {leaves.size} leaves")
            values = np.full(leaves.size, values[0])  # one value for every leaf
        set_tree_leaves(self.nodes, leaves, values, self.leaf0, self.levels_below_top)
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
        grows (:func:`descend`). ``prefix``: the top level's running sum where the caller has it (equal to the
        tree's own)."""
        prefix = self.running_sum() if prefix is None else prefix
        u = np.ascontiguousarray(mass, dtype=np.float64)
        out = np.empty(u.shape, dtype=np.int64)
        descend(self.nodes[None], ROW0, np.ascontiguousarray(prefix, np.float64)[None], self.top,
                self.levels_below_top, u.reshape(1, -1), out.reshape(1, -1))
        return out
