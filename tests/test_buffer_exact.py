"""PrioritizedReplayBuffer and SumTree are bit-identical to a frozen reference implementation.

``ReferenceSumTree`` and ``ReferenceBuffer`` below are verbatim copies (trimmed to the prioritized,
1-step paths) of the sum tree and sampling code as it was before the per-call cost was cut. For the same
seed and the same calls the buffer must return the same indices, weights and rows, and leave the same
tree nodes, running sum and ``max_priority``: training runs are byte-identical across the change only
then. Every comparison is exact (``assert_array_equal`` on float64 / float32 values, never a tolerance).
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer, PrioritizedReplayBufferSamples, SumTree

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
OBS_DIM = 3
# top level = the whole tree (<= 2048 leaf slots), 2048 top nodes with 1..6 levels below, 4096 and 8192 top nodes
CAPACITIES = [1, 2, 5, 100, 2048, 2049, 5000, 20000, 100_000]
LARGE_CAPACITIES = [200_000, 300_000, 1_000_000]
BATCH_SIZES = [1, 7, 32, 64, 128, 256]
BETAS = [0.0, 0.4, 0.5, 1.0, 2.0]  # 0, 0.5, 1 and 2 are the exponents numpy's ``**`` special-cases
ALPHAS = [0.0, 0.5, 0.6, 1.0, 2.0]


# ================================================================================ frozen reference
class ReferenceSumTree:
    """REFERENCE: ``SumTree`` as it was (np.cumsum over the top level, a numpy op per level and step)."""

    TOP_LEVEL_MAX = 8192

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.leaf0 = 1 << (self.capacity - 1).bit_length()
        self.top = min(self.leaf0, max(self.leaf0 >> 6, 2048), self.TOP_LEVEL_MAX)
        self.levels_below_top = (self.leaf0 // self.top).bit_length() - 1
        self.nodes = np.zeros(2 * self.leaf0, dtype=np.float64)
        self._prefix: np.ndarray | None = None

    def _top_prefix(self) -> np.ndarray:
        if self._prefix is None:
            self._prefix = np.cumsum(self.nodes[self.top : 2 * self.top])
        return self._prefix

    @property
    def total(self) -> float:
        return float(self._top_prefix()[-1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        return self.nodes[self.leaf0 + np.asarray(indices)]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        node = self.leaf0 + np.asarray(indices, dtype=np.int64)
        nodes = self.nodes
        nodes[node] = values
        for _ in range(self.levels_below_top):
            node >>= 1
            nodes[node] = nodes[2 * node] + nodes[2 * node + 1]
        self._prefix = None

    def update_range(self, start: int, values: np.ndarray) -> None:
        lo = self.leaf0 + int(start)
        hi = lo + len(values)
        if hi - lo == 0:
            return
        nodes = self.nodes
        nodes[lo:hi] = values
        for _ in range(self.levels_below_top):
            lo, hi = lo >> 1, ((hi - 1) >> 1) + 1
            nodes[lo:hi] = nodes[2 * lo : 2 * hi : 2] + nodes[2 * lo + 1 : 2 * hi : 2]
        self._prefix = None

    def find(self, mass: np.ndarray) -> np.ndarray:
        prefix = self._top_prefix()
        u = np.array(mass, dtype=np.float64, copy=True)
        first = np.minimum(np.searchsorted(prefix, u, side="right"), self.top - 1)
        u -= prefix[first] - self.nodes[self.top + first]
        np.maximum(u, 0.0, out=u)
        node = self.top + first
        nodes = self.nodes
        for _ in range(self.levels_below_top):
            left = 2 * node
            left_sum = nodes[left]
            right = u >= left_sum
            u -= left_sum * right
            node = left + right
        return node - self.leaf0


class ReferenceBuffer:
    """REFERENCE: ``PrioritizedReplayBuffer``'s storage, ``sample`` and ``update_priorities`` as they were."""

    def __init__(self, capacity: int, alpha: float, prio_eps: float, seed: int) -> None:
        C = self.buffer_size = capacity
        self.alpha, self.prio_eps = alpha, prio_eps
        self.observations = np.zeros((C, OBS_DIM), dtype=np.float32)
        self.next_observations = np.zeros((C, OBS_DIM), dtype=np.float32)
        self.actions = np.zeros((C, 1), dtype=np.int64)
        self.rewards = np.zeros(C, dtype=np.float32)
        self.dones = np.zeros(C, dtype=np.float32)
        self.discounts = np.zeros(C, dtype=np.float32)
        self.tree = ReferenceSumTree(C)
        self.max_priority = 1.0
        self.rng = np.random.default_rng(seed)
        self.pos, self.full = 0, False

    def size(self) -> int:
        return self.buffer_size if self.full else self.pos

    def add_transitions(self, obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                        dones: np.ndarray, discounts: np.ndarray) -> None:
        m = len(actions)
        if m == 0:
            return
        C = self.buffer_size
        if m > C:
            obs, next_obs, actions, rewards, dones, discounts = (
                a[-C:] for a in (obs, next_obs, actions, rewards, dones, discounts)
            )
            m = C
        idx = (self.pos + np.arange(m)) % C
        head = min(m, C - self.pos)
        self.tree.update_range(self.pos, np.full(head, self.max_priority))
        self.tree.update_range(0, np.full(m - head, self.max_priority))
        self.observations[idx] = obs
        self.next_observations[idx] = next_obs
        self.actions[idx, 0] = actions
        self.rewards[idx] = rewards
        self.dones[idx] = dones
        self.discounts[idx] = discounts
        self.full = self.full or self.pos + m >= C
        self.pos = int((self.pos + m) % C)

    def sample(self, batch_size: int, beta: float, env: Any = None,
               prioritized: bool = True) -> PrioritizedReplayBufferSamples:
        size = self.size()
        if not prioritized:
            indices = self.rng.integers(0, size, size=batch_size)
            return self._get_samples(indices, np.ones(batch_size, dtype=np.float32), env)
        indices, probs = self._sample_proportional(batch_size)
        raw = (size * probs) ** (-beta)
        weights = (raw / raw.max()).astype(np.float32)
        return self._get_samples(indices, weights, env)

    def _sample_proportional(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        total = self.tree.total
        mass = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        indices = self.tree.find(np.minimum(mass, np.nextafter(total, 0.0)))
        priorities = self.tree.get(indices)
        bad = (priorities <= 0.0) | (indices >= self.size())
        for _ in range(64):
            if not bad.any():
                break
            indices[bad] = self.tree.find(self.rng.random(int(bad.sum())) * total)
            priorities = self.tree.get(indices)
            bad = (priorities <= 0.0) | (indices >= self.size())
        return indices, priorities / total

    def _get_samples(self, batch_inds: np.ndarray, weights: np.ndarray,
                     env: Any = None) -> PrioritizedReplayBufferSamples:
        # SB3's BaseBuffer._normalize_obs / _normalize_reward, which the buffer called
        obs, next_obs = self.observations[batch_inds], self.next_observations[batch_inds]
        rewards = self.rewards[batch_inds]
        if env is not None:
            obs, next_obs = env.normalize_obs(obs), env.normalize_obs(next_obs)
            rewards = env.normalize_reward(rewards).astype(np.float32)
        scalars = np.empty((len(batch_inds), 4), dtype=np.float32)
        scalars[:, 0] = rewards
        scalars[:, 1] = self.dones[batch_inds]
        scalars[:, 2] = self.discounts[batch_inds]
        scalars[:, 3] = weights
        columns = th.as_tensor(scalars, device="cpu")
        return PrioritizedReplayBufferSamples(
            observations=th.as_tensor(obs, device="cpu"),
            actions=th.as_tensor(self.actions[batch_inds], device="cpu"),
            next_observations=th.as_tensor(next_obs, device="cpu"),
            dones=columns[:, 1:2],
            rewards=columns[:, 0:1],
            discounts=columns[:, 2:3],
            weights=columns[:, 3:4],
            indices=batch_inds,
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        td = np.abs(np.asarray(td_errors, dtype=np.float64).reshape(-1))
        if not np.isfinite(td).all():
            raise ValueError("non-finite TD error")
        priorities = (td + self.prio_eps) ** self.alpha
        self.tree.update(np.asarray(indices), priorities)
        self.max_priority = max(self.max_priority, float(priorities.max()))


# ================================================================================ helpers
def make_pair(capacity: int, alpha: float, prio_eps: float, seed: int,
              prioritized: bool = True) -> tuple[PrioritizedReplayBuffer, ReferenceBuffer]:
    """Our buffer and the reference, of the same capacity, settings and seed, both empty."""
    ours = PrioritizedReplayBuffer(capacity, spaces.Box(-1e4, 1e4, (OBS_DIM,), np.float32), spaces.Discrete(6),
                                   device="cpu", alpha=alpha, prio_eps=prio_eps, seed=seed, prioritized=prioritized)
    return ours, ReferenceBuffer(capacity, alpha, prio_eps, seed)


def random_rows(rng: np.random.Generator, m: int) -> tuple[np.ndarray, ...]:
    return (rng.standard_normal((m, OBS_DIM)).astype(np.float32), rng.standard_normal((m, OBS_DIM)).astype(np.float32),
            rng.integers(0, 6, m), rng.standard_normal(m).astype(np.float32),
            (rng.random(m) < 0.1).astype(np.float32), np.full(m, 0.99, np.float32) ** rng.integers(1, 4, m))


def random_td(rng: np.random.Generator, batch: int) -> np.ndarray:
    """|TD| errors over many magnitudes (and some exact zeros), so that sums round in every way."""
    td = rng.standard_normal(batch) * 10.0 ** rng.integers(-6, 4, batch)
    td[rng.random(batch) < 0.1] = 0.0
    return td


def assert_same_tensor(a: th.Tensor, b: th.Tensor) -> None:
    assert (a.dtype, a.shape, a.stride(), a.device) == (b.dtype, b.shape, b.stride(), b.device)
    np.testing.assert_array_equal(a.numpy(), b.numpy())


def assert_same_samples(ours: PrioritizedReplayBufferSamples, ref: PrioritizedReplayBufferSamples) -> None:
    assert isinstance(ours, PrioritizedReplayBufferSamples)
    assert ours.indices.dtype == ref.indices.dtype
    np.testing.assert_array_equal(ours.indices, ref.indices)
    for name in ("observations", "actions", "next_observations", "dones", "rewards", "discounts", "weights"):
        assert_same_tensor(getattr(ours, name), getattr(ref, name))


def assert_same_state(ours: PrioritizedReplayBuffer, ref: ReferenceBuffer) -> None:
    assert ours.tree is not None
    np.testing.assert_array_equal(ours.tree.nodes, ref.tree.nodes)
    assert ours.tree.total == ref.tree.total
    np.testing.assert_array_equal(ours.tree._prefix, ref.tree._top_prefix())  # the running sum itself
    assert ours.max_priority == ref.max_priority and (ours.pos, ours.full) == (ref.pos, ref.full)
    # the generators are at the same point of their streams
    assert ours.rng.bit_generator.state == ref.rng.bit_generator.state


def run_sequence(capacity: int, batch: int, alpha: float, beta: float, seed: int, steps: int) -> None:
    """Fill, then steps of sample + update_priorities with adds in between, comparing everything at every step."""
    rng = np.random.default_rng(seed + 1)
    ours, ref = make_pair(capacity, alpha, 1e-6, seed)
    first = random_rows(rng, int(rng.integers(1, min(capacity, 3 * batch) + 1)))
    ours.add_transitions(*first)
    ref.add_transitions(*first)
    for step in range(steps):
        samples, expected = ours.sample(batch, beta=beta), ref.sample(batch, beta=beta)
        assert_same_samples(samples, expected)
        td = random_td(rng, batch)
        if step % 3 == 2:
            td = td[:, None]  # the (B, 1) column a loss gives
        ours.update_priorities(samples.indices, td)
        ref.update_priorities(expected.indices, td)
        if step % 2 == 1:  # new rows (at the running max priority), sometimes wrapping round
            rows = random_rows(rng, int(rng.integers(0, max(2, capacity // 3))))
            ours.add_transitions(*rows)
            ref.add_transitions(*rows)
        assert_same_state(ours, ref)


# ================================================================================ tests
@SETTINGS
@given(capacity=st.sampled_from(CAPACITIES), batch=st.sampled_from(BATCH_SIZES), alpha=st.sampled_from(ALPHAS),
       beta=st.sampled_from(BETAS), seed=st.integers(0, 2**31 - 1))
def test_sample_and_update_match_the_reference(capacity: int, batch: int, alpha: float, beta: float, seed: int) -> None:
    run_sequence(capacity, batch, alpha, beta, seed, steps=12)


@pytest.mark.parametrize("capacity", LARGE_CAPACITIES)
@pytest.mark.parametrize("batch", [32, 64, 128])
def test_large_capacities_match_the_reference(capacity: int, batch: int) -> None:
    run_sequence(capacity, batch, 0.6, 0.4, seed=capacity + batch, steps=6)


def test_full_buffer_beta_annealed_matches_the_reference() -> None:
    """The benchmark's setting (a full buffer, alpha 0.6) with beta annealed to 1 over the steps."""
    rng = np.random.default_rng(3)
    ours, ref = make_pair(20000, 0.6, 1e-6, 0)
    rows = random_rows(rng, 20000)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    for step, beta in enumerate(np.linspace(0.4, 1.0, 40)):
        batch = (32, 64, 128, 256)[step % 4]
        samples, expected = ours.sample(batch, beta=float(beta)), ref.sample(batch, beta=float(beta))
        assert_same_samples(samples, expected)
        td = np.abs(rng.standard_normal(batch))
        ours.update_priorities(samples.indices, td)
        ref.update_priorities(expected.indices, td)
        assert_same_state(ours, ref)


def test_redraws_match_the_reference() -> None:
    """A leaf beyond the stored rows with a priority (only reachable by writing the tree directly) makes the
    first draw hit rows that are not stored: the redraws come from the same stream and end the same way."""
    for capacity, size, stray in [(10, 5, 7), (5000, 300, 4000), (20000, 1000, 19999)]:
        rng = np.random.default_rng(capacity)
        ours, ref = make_pair(capacity, 1.0, 1e-6, 5)
        rows = random_rows(rng, size)
        ours.add_transitions(*rows)
        ref.add_transitions(*rows)
        assert ours.tree is not None
        ours.tree.update(np.array([stray]), np.array([size / 20.0]))
        ref.tree.update(np.array([stray]), np.array([size / 20.0]))
        probe, redrawn = np.random.default_rng(5), 0  # the stream without redraws
        for batch in (1, 4, 32, 64):
            samples, expected = ours.sample(batch, beta=0.4), ref.sample(batch, beta=0.4)
            np.testing.assert_array_equal(samples.indices, expected.indices)
            assert_same_tensor(samples.weights, expected.weights)
            assert_same_state(ours, ref)
            probe.random(batch)
            redrawn += probe.bit_generator.state != ours.rng.bit_generator.state
            probe.bit_generator.state = ours.rng.bit_generator.state
        assert redrawn > 0  # the redraw path ran
        ours.tree.update(np.array([stray]), np.array([1e9]))  # the stray leaf holds nearly all the mass:
        ref.tree.update(np.array([stray]), np.array([1e9]))  # all 64 redraws fail, as before
        samples, expected = ours.sample(8, beta=0.4), ref.sample(8, beta=0.4)
        np.testing.assert_array_equal(samples.indices, expected.indices)
        assert (samples.indices == stray).any()
        assert_same_state(ours, ref)


class RiggedDraws:
    """Stands in for the buffers' generator: ``random`` hands out the extreme uniforms 0 and 1 - 2 ** -53 (the
    largest below 1), so the last stratified mass rounds up to the total and must be clipped below it."""

    def random(self, size: int) -> np.ndarray:
        draws = np.full(size, 1.0 - 2.0**-53)
        draws[::3] = 0.0
        return draws


@pytest.mark.parametrize("capacity", [7, 3000, 20000, 300_000])
def test_extreme_draws_match_the_reference(capacity: int) -> None:
    rng = np.random.default_rng(capacity)
    ours, ref = make_pair(capacity, 0.6, 1e-6, 0)
    rows = random_rows(rng, capacity)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    ours.rng = ref.rng = RiggedDraws()  # type: ignore[assignment]
    for batch in (1, 2, 3, 32, 64):
        total = ref.tree.total
        assert (batch - 1 + (1.0 - 2.0**-53)) * (total / batch) >= np.nextafter(total, 0.0)  # the clip is needed
        samples, expected = ours.sample(batch, beta=0.4), ref.sample(batch, beta=0.4)
        assert_same_samples(samples, expected)
        td = random_td(rng, batch)
        ours.update_priorities(samples.indices, td)
        ref.update_priorities(expected.indices, td)
        assert ours.tree is not None
        np.testing.assert_array_equal(ours.tree.nodes, ref.tree.nodes)
        assert ours.max_priority == ref.max_priority


def test_update_priorities_errors_and_no_write_match_the_reference() -> None:
    ours, ref = make_pair(100, 0.6, 1e-6, 0)
    rows = random_rows(np.random.default_rng(0), 50)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="non-finite TD error at 1 of 3"):
            ours.update_priorities(np.array([0, 1, 2]), np.array([1.0, bad, 2.0]))
        assert_same_state(ours, ref)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_priority_formula_matches_the_reference_per_element(alpha: float) -> None:
    """(|td| + eps) ** alpha element by element, max_priority included, over many magnitudes."""
    rng = np.random.default_rng(int(alpha * 10))
    ours, ref = make_pair(4096, alpha, 1e-6, 0)
    rows = random_rows(rng, 4096)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    for _ in range(20):
        indices, td = rng.integers(0, 4096, 256), random_td(rng, 256) * 1e3
        ours.update_priorities(indices, td)
        ref.update_priorities(indices, td)
        assert_same_state(ours, ref)


class HalvingNormalizer:
    """Stands in for a ``VecNormalize``: what ``sample(env=...)`` calls of it (obs / 2 + 1, reward * 3 in float64)."""

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        return obs / 2.0 + 1.0

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return reward.astype(np.float64) * 3.0


@pytest.mark.parametrize("prioritized", [True, False])
def test_normalized_and_uniform_samples_match_the_reference(prioritized: bool) -> None:
    rng = np.random.default_rng(4)
    ours, ref = make_pair(3000, 0.6, 1e-6, 9, prioritized=prioritized)
    rows = random_rows(rng, 2500)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    for step in range(10):
        env = HalvingNormalizer() if step % 2 else None
        samples = ours.sample(32, env=env, beta=0.4)  # type: ignore[arg-type]
        expected = ref.sample(32, 0.4, env=env, prioritized=prioritized)
        assert_same_samples(samples, expected)
        if prioritized:
            td = random_td(rng, 32)
            ours.update_priorities(samples.indices, td)
            ref.update_priorities(expected.indices, td)
            assert_same_state(ours, ref)
        else:
            ours.update_priorities(samples.indices, random_td(rng, 32))  # a no-op
            assert ours.tree is None
            assert ours.rng.bit_generator.state == ref.rng.bit_generator.state


def test_pickled_buffers_and_older_trees_match_the_reference() -> None:
    """A buffer saved and loaded mid-run (SB3 pickles replay buffers), and a tree pickled before the running
    sum had an array of its own (``_prefix_out`` absent), go on exactly as the reference."""
    rng = np.random.default_rng(6)
    ours, ref = make_pair(20000, 0.6, 1e-6, 2)
    rows = random_rows(rng, 15000)
    ours.add_transitions(*rows)
    ref.add_transitions(*rows)
    for step in range(12):
        if step == 4:
            ours = pickle.loads(pickle.dumps(ours))
        if step == 8:
            ours = copy.deepcopy(ours)
            assert ours.tree is not None
            del ours.tree.__dict__["_prefix_out"]
            ours.tree._prefix = None
        samples, expected = ours.sample(64, beta=0.5), ref.sample(64, beta=0.5)
        assert_same_samples(samples, expected)
        td = random_td(rng, 64)
        ours.update_priorities(samples.indices, td)
        ref.update_priorities(expected.indices, td)
        assert_same_state(ours, ref)


# -------------------------------------------------------------------------------- the tree alone
@st.composite
def tree_case(draw: st.DrawFn) -> tuple[int, int]:
    return draw(st.sampled_from(CAPACITIES + [8192, 8193, 40000, 600_000])), draw(st.integers(0, 2**31 - 1))


@SETTINGS
@given(case=tree_case())
def test_tree_update_and_find_match_the_reference(case: tuple[int, int]) -> None:
    """Random update / update_range sequences (zeros, dyadic ties and wide magnitudes, repeated indices),
    then find at random masses and at every exact prefix boundary: nodes, totals and leaves all equal."""
    capacity, seed = case
    rng = np.random.default_rng(seed)
    tree, ref = SumTree(capacity), ReferenceSumTree(capacity)
    for _ in range(6):
        m = int(rng.integers(0, min(capacity, 700) + 1))
        if rng.random() < 0.5:
            values = rng.integers(0, 65, m) / 8.0
        else:
            values = rng.lognormal(0.0, 3.0, m) * (rng.random(m) > 0.2)
        if rng.random() < 0.6:
            indices = rng.integers(0, capacity, m)
            tree.update(indices, values)
            ref.update(indices, values)
        else:
            start = int(rng.integers(0, capacity - m + 1))
            tree.update_range(start, values)
            ref.update_range(start, values)
        np.testing.assert_array_equal(tree.nodes, ref.nodes)
        assert tree.total == ref.total
        total = ref.total
        if total > 0.0:
            # random masses, the top level's running sums, and the leaves' own running sums with their float
            # neighbours (where the rounding of u - prefix decides between two leaves)
            edges = np.cumsum(ref.get(np.arange(capacity)))[rng.integers(0, capacity, 64)]
            masses = np.concatenate([rng.random(64) * total, ref._top_prefix()[:: max(1, ref.top // 64)],
                                     edges, np.nextafter(edges, 0.0), np.nextafter(edges, np.inf),
                                     [0.0, np.nextafter(total, 0.0), total]])
            masses = np.minimum(masses, total)
            np.testing.assert_array_equal(tree.find(masses), ref.find(masses))
            before = masses.copy()
            tree.find(masses)
            np.testing.assert_array_equal(masses, before)  # find leaves its argument alone


def test_tree_rebuilds_its_running_sum_after_direct_writes() -> None:
    """The packed replay writes ``tree.nodes`` itself and sets ``tree._prefix = None``, or hands the tree a
    running sum of its own: both must be honoured."""
    tree, ref = SumTree(20000), ReferenceSumTree(20000)
    rng = np.random.default_rng(1)
    values = rng.random(20000)
    tree.update_range(0, values)
    ref.update_range(0, values)
    masses = rng.random(100) * ref.total
    np.testing.assert_array_equal(tree.find(masses), ref.find(masses))
    for t in (tree, ref):  # leaf 5 raised as the packed replay does it: nodes written, running sum dropped
        node = t.leaf0 + 5
        t.nodes[node] = 1e3
        for _ in range(t.levels_below_top):
            node >>= 1
            t.nodes[node] = t.nodes[2 * node] + t.nodes[2 * node + 1]
        t._prefix = None
    assert tree.total == ref.total
    np.testing.assert_array_equal(tree.find(masses), ref.find(masses))
    handed = np.cumsum(ref.nodes[ref.top : 2 * ref.top])
    tree._prefix = handed
    np.testing.assert_array_equal(tree.find(masses), ref.find(masses))
    shared = np.zeros((2, tree.nodes.size))  # nodes replaced by a row of a larger array (the packed layout)
    shared[1] = tree.nodes
    tree.nodes = shared[1]
    tree._prefix = None
    tree.update(np.array([7, 19999]), np.array([2.5, 0.25]))
    ref.update(np.array([7, 19999]), np.array([2.5, 0.25]))
    np.testing.assert_array_equal(shared[1], ref.nodes)
    np.testing.assert_array_equal(tree.find(masses), ref.find(masses))


@pytest.mark.parametrize("n", [1, 2, 4, 1024, 2048, 4096, 8192])
def test_running_sum_is_numpys_cumsum(n: int) -> None:
    """The top level's running sum is exactly ``np.cumsum`` (left to right, in float64) of the top nodes."""
    rng = np.random.default_rng(n)
    for values in (rng.random(n), rng.lognormal(0.0, 6.0, n), rng.integers(0, 9, n) / 3.0,
                   rng.random(n) * (rng.random(n) > 0.5) * 1e300):
        tree = SumTree(n if n <= 2048 else n * 64)
        assert tree.top == n
        tree.nodes[tree.top : 2 * tree.top] = values
        tree._prefix = None
        assert tree.total == float(np.cumsum(values)[-1])
        tree.find(np.array([0.0]))
        np.testing.assert_array_equal(tree._prefix, np.cumsum(values))
