"""SumTree of the prioritized replay buffer (README, PCDQN): totals and prefix-sum search.

Expectations are hand-computed literals or an independent numpy oracle (``np.cumsum`` + ``np.searchsorted``
over a plain mirror of the leaves); the tree's own arithmetic is never used as the oracle.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_pcdqn.dqn.buffers import SumTree

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# capacities below, at and above the 8192-node top level, so that the descent below the top runs 0..3 levels
CAPACITIES = [1, 2, 3, 5, 8, 100, 1000, 8192, 8193, 9000, 20000, 40000]


# ---------------------------------------------------------------------------- hand examples
def test_hand_example_five_leaves() -> None:
    tree = SumTree(5)
    tree.update(np.array([0, 1, 2, 3, 4]), np.array([1.0, 2.0, 3.0, 4.0, 0.0]))
    assert tree.total == 10.0
    # prefixes 0, 1, 3, 6, 10: leaf i holds [prefix(i), prefix(i) + p_i)
    masses = np.array([0.0, 0.99, 1.0, 2.999, 3.0, 5.999, 6.0, 9.5, 9.999])
    expected = np.array([0, 0, 1, 1, 2, 2, 3, 3, 3])
    np.testing.assert_array_equal(tree.find(masses), expected)
    np.testing.assert_array_equal(tree.get(np.array([4, 0, 3])), [0.0, 1.0, 4.0])


def test_find_accepts_a_batch_in_any_order() -> None:
    tree = SumTree(5)
    tree.update(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 0.0]))
    np.testing.assert_array_equal(tree.find(np.array([9.5, 0.0, 3.0, 1.0])), [3, 0, 2, 1])


def test_capacity_one() -> None:
    tree = SumTree(1)
    assert tree.total == 0.0
    tree.update(np.array([0]), np.array([2.5]))
    assert tree.total == 2.5
    np.testing.assert_array_equal(tree.find(np.array([0.0, 1.0, 2.4999])), [0, 0, 0])
    tree.update_range(0, np.array([0.75]))
    assert tree.total == 0.75
    np.testing.assert_array_equal(tree.get(np.array([0])), [0.75])


def test_capacity_one_is_the_minimum() -> None:
    with pytest.raises(ValueError):
        SumTree(0)


def test_capacity_not_a_power_of_two() -> None:
    tree = SumTree(6)
    tree.update_range(0, np.array([0.5, 0.25, 2.0, 1.0, 0.125, 3.0]))
    assert tree.total == 6.875
    # prefixes 0, 0.5, 0.75, 2.75, 3.75, 3.875, 6.875
    masses = np.array([0.0, 0.4999, 0.5, 0.7499, 0.75, 2.7499, 2.75, 3.75, 3.8749, 3.875, 6.8749])
    np.testing.assert_array_equal(tree.find(masses), [0, 0, 1, 1, 2, 2, 3, 4, 4, 5, 5])


def test_zero_priority_leaves_never_found() -> None:
    tree = SumTree(7)
    tree.update(np.arange(7), np.array([0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0]))
    assert tree.total == 3.0
    # leaf 0 has [0, 0): u = 0 belongs to leaf 1; u = 1 skips the empty leaves 2, 3; leaves 5, 6 unreachable
    masses = np.array([0.0, 0.5, 0.999, 1.0, 1.5, 2.999])
    np.testing.assert_array_equal(tree.find(masses), [1, 1, 1, 4, 4, 4])
    rng = np.random.default_rng(0)
    found = tree.find(rng.random(10_000) * 3.0)
    assert set(np.unique(found).tolist()) == {1, 4}


def test_zero_priority_leaf_not_found_at_float_boundary_multilevel() -> None:
    # 9000 leaves: top level of 8192 nodes with two leaves each, so find descends one level.
    # Leaves 0.1, 0.2, 0, 0.3: in float64 the prefix of leaf 3 is 0.1 + 0.2 = 0.30000000000000004 (leaf 2 is
    # empty), so u = 0.1 + 0.2 satisfies prefix(3) <= u < prefix(3) + 0.3 and must give leaf 3, never the
    # zero leaf 2.
    tree = SumTree(9000)
    tree.update(np.array([0, 1, 3]), np.array([0.1, 0.2, 0.3]))
    u = 0.1 + 0.2
    found = tree.find(np.array([u, np.nextafter(u, 1.0), 0.45]))
    assert tree.get(found).min() > 0.0, f"find returned zero-priority leaf/leaves {found.tolist()}"
    np.testing.assert_array_equal(found, [3, 3, 3])


def test_update_repeated_index_last_write_wins() -> None:
    tree = SumTree(4)
    tree.update(np.array([2, 1, 2, 2]), np.array([5.0, 1.0, 7.0, 3.0]))
    np.testing.assert_array_equal(tree.get(np.arange(4)), [0.0, 1.0, 3.0, 0.0])
    assert tree.total == 4.0


def test_overwrite_does_not_drift() -> None:
    tree = SumTree(3)
    tree.update(np.array([0, 1, 2]), np.array([0.1, 0.2, 0.3]))
    for _ in range(1000):
        tree.update(np.array([1]), np.array([1e6]))
        tree.update(np.array([1]), np.array([0.2]))
    tree.update(np.array([0, 1, 2]), np.array([1.0, 2.0, 4.0]))
    assert tree.total == 7.0


def test_update_range_hand_example_large_tree() -> None:
    # 20000 leaves: 32768 leaf slots, top level 8192, two levels of descent below it
    tree = SumTree(20000)
    tree.update_range(19990, np.full(10, 2.0))
    tree.update(np.array([3, 12345]), np.array([1.0, 4.0]))
    assert tree.total == 25.0
    # prefixes: leaf 3 [0, 1), leaf 12345 [1, 5), leaves 19990.. [5 + 2j, 7 + 2j)
    masses = np.array([0.0, 0.999, 1.0, 4.999, 5.0, 6.999, 7.0, 24.999])
    np.testing.assert_array_equal(tree.find(masses), [3, 3, 12345, 12345, 19990, 19990, 19991, 19999])


def test_update_range_empty_is_a_no_op() -> None:
    tree = SumTree(5)
    tree.update_range(0, np.array([1.0, 2.0]))
    tree.update_range(3, np.array([]))
    assert tree.total == 3.0


# ---------------------------------------------------------------------------- properties
@st.composite
def tree_ops(draw: st.DrawFn, dyadic: bool) -> tuple[int, list[tuple[str, int, np.ndarray, np.ndarray]], int]:
    """A capacity and a sequence of update / update_range calls (values drawn from a seeded generator)."""
    capacity = draw(st.sampled_from(CAPACITIES) | st.integers(1, 20000))
    n_ops = draw(st.integers(1, 8))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    ops = []
    for _ in range(n_ops):
        kind = draw(st.sampled_from(["update", "range"]))
        length = draw(st.integers(0, min(capacity, 600)) | st.just(capacity))
        if dyadic:  # multiples of 1/8 below 8: every sum is exact, so boundaries can be checked exactly
            values = rng.integers(0, 65, size=length) / 8.0
        else:
            values = rng.lognormal(0.0, 2.0, size=length) * (rng.random(length) > 0.2)  # ~20% zeros
        if kind == "update":  # random indices, with repeats when length is large relative to capacity
            indices = rng.integers(0, capacity, size=length)
            ops.append(("update", 0, indices, values))
        else:
            start = int(rng.integers(0, capacity - length + 1))
            ops.append(("range", start, np.empty(0, dtype=np.int64), values))
    return capacity, ops, int(rng.integers(0, 2**32 - 1))


def _apply(capacity: int, ops: list[tuple[str, int, np.ndarray, np.ndarray]]) -> tuple[SumTree, np.ndarray]:
    tree = SumTree(capacity)
    mirror = np.zeros(capacity, dtype=np.float64)
    for kind, start, indices, values in ops:
        if kind == "update":
            tree.update(indices, values)
            for i, v in zip(indices.tolist(), values.tolist()):  # sequential writes: last one wins
                mirror[i] = v
        else:
            tree.update_range(start, values)
            mirror[start : start + len(values)] = values
    return tree, mirror


@SETTINGS
@given(tree_ops(dyadic=True))
def test_tree_matches_numpy_mirror_exactly(case: tuple) -> None:
    capacity, ops, seed = case
    tree, mirror = _apply(capacity, ops)
    np.testing.assert_array_equal(tree.get(np.arange(capacity)), mirror)
    assert tree.total == mirror.sum()
    if mirror.sum() == 0.0:
        return
    cums = np.cumsum(mirror)
    total = cums[-1]
    rng = np.random.default_rng(seed)
    # random masses, 0, every prefix boundary below the total and the largest float below it
    masses = np.concatenate([rng.random(500) * total, [0.0, np.nextafter(total, 0.0)], np.unique(cums[cums < total])])
    expected = np.searchsorted(cums, masses, side="right")
    found = tree.find(masses)
    np.testing.assert_array_equal(found, expected)
    assert (mirror[found] > 0).all()


@SETTINGS
@given(tree_ops(dyadic=False))
def test_tree_matches_numpy_mirror_float_values(case: tuple) -> None:
    capacity, ops, seed = case
    tree, mirror = _apply(capacity, ops)
    total = mirror.sum()
    assert tree.total == pytest.approx(total, rel=1e-9, abs=0.0)
    if total == 0.0:
        return
    cums = np.cumsum(mirror)
    rng = np.random.default_rng(seed)
    masses = rng.random(2000) * tree.total
    found = tree.find(masses)
    assert ((found >= 0) & (found < capacity)).all()
    assert (mirror[found] > 0).all(), "find returned a zero-priority leaf"
    expected = np.searchsorted(cums, masses, side="right")
    mismatch = found != expected
    if mismatch.any():  # only rounding right at a leaf boundary may disagree with the oracle
        tol = 1e-9 * total
        m = masses[mismatch]
        lo, hi = (cums - mirror)[found[mismatch]], cums[found[mismatch]]
        assert ((lo <= m + tol) & (m < hi + tol)).all()
        nearest_boundary = np.abs(cums[None, :] - m[:, None]).min(axis=1)
        assert (nearest_boundary <= tol).all()


def test_out_of_range_indices_raise_before_anything_is_written() -> None:
    """The compiled loops check every index first: a leaf past the tree, or a row past the buffer, is an IndexError
    and leaves the nodes and the outputs as they were (never a write outside the arrays)."""
    from sb3_pcdqn.dqn.gather import gather_rows

    tree = SumTree(5)
    tree.update(np.arange(5), np.arange(1.0, 6.0))
    before = tree.nodes.copy()
    for leaves in ([0, tree.leaf0], [-1], [2, 3, 10**9]):
        with pytest.raises(IndexError, match="out of range"):
            tree.update(np.array(leaves), np.ones(len(leaves)))
        np.testing.assert_array_equal(tree.nodes, before)
    with pytest.raises(ValueError, match="2 values for 3 leaves"):
        tree.update(np.array([0, 1, 2]), np.ones(2))
    store = np.arange(12, dtype=np.float32).reshape(4, 3)
    outs = (np.zeros((2, 3), np.float32), np.zeros((2, 3), np.float32), np.zeros((2, 1), np.int64),
            np.zeros((2, 4), np.float32))
    for bad in ([0, 4], [-1, 0]):
        with pytest.raises(IndexError, match="out of range"):
            gather_rows(store, store, np.zeros((4, 1), np.int64), np.zeros(4, np.float32), np.zeros(4, np.float32),
                        np.zeros(4, np.float32), np.array(bad, np.int64), *outs)
        assert not any(o.any() for o in outs)
