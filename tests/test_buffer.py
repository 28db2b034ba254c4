"""PrioritizedReplayBuffer (README, PCDQN): storage, n-step folding, proportional sampling, IS weights.

Every expectation is a hand-computed literal (returns, discounts, probabilities, weights); the buffer's
own code is never re-used as the oracle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium import spaces
from scipy.stats import chisquare

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer, PrioritizedReplayBufferSamples

OBS_SPACE = spaces.Box(-1e4, 1e4, shape=(2,), dtype=np.float32)
ACT_SPACE = spaces.Discrete(10)
TINY = 1e-12  # prio_eps small enough that (|td| + eps) ** 1 == td for the literals below


def make_buffer(capacity: int, **kwargs) -> PrioritizedReplayBuffer:
    kwargs.setdefault("device", "cpu")
    return PrioritizedReplayBuffer(capacity, OBS_SPACE, ACT_SPACE, **kwargs)


def ob(v: float) -> np.ndarray:
    """A distinct observation per value v: (v, -v)."""
    return np.array([v, -v], dtype=np.float32)


def add_rows(buf: PrioritizedReplayBuffer, rewards: list[float]) -> None:
    """add_transitions of rows identified by their reward r: obs (r, -r), next_obs (r + 0.5, ...), action r % 10."""
    r = np.asarray(rewards, dtype=np.float64)
    obs = np.stack([ob(v) for v in r]) if len(r) else np.zeros((0, 2), np.float32)
    nxt = np.stack([ob(v + 0.5) for v in r]) if len(r) else np.zeros((0, 2), np.float32)
    buf.add_transitions(obs, nxt, (r.astype(np.int64) % 10), r.astype(np.float32),
                        np.zeros(len(r), np.float32), np.full(len(r), 0.99, np.float32))


def stored(buf: PrioritizedReplayBuffer) -> list[tuple]:
    """Stored rows (first obs value, action, return, next obs value, done, discount) in storage order."""
    n = buf.size()
    return [
        (float(buf.observations[i, 0]), int(buf.actions[i, 0]), float(buf.rewards[i]),
         float(buf.next_observations[i, 0]), float(buf.dones[i]), float(buf.discounts[i]))
        for i in range(n)
    ]


def count_samples(buf: PrioritizedReplayBuffer, n_batches: int, batch_size: int, **kwargs) -> np.ndarray:
    counts = np.zeros(buf.size(), dtype=np.int64)
    for _ in range(n_batches):
        idx = buf.sample(batch_size, **kwargs).indices
        counts += np.bincount(idx, minlength=buf.size())
    return counts


# ---------------------------------------------------------------------------- capacity and priorities of new rows
def test_capacity_counts_transitions_with_wraparound() -> None:
    buf = make_buffer(5, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [1, 2, 3, 4])
    assert (buf.pos, buf.full, buf.size()) == (4, False, 4)
    np.testing.assert_array_equal(buf.tree.get(np.arange(5)), [1.0, 1.0, 1.0, 1.0, 0.0])
    buf.update_priorities(np.array([0, 1, 2, 3]), np.array([4.0, -0.5, 0.25, 2.0]))
    assert buf.max_priority == pytest.approx(4.0)
    add_rows(buf, [5, 6, 7])  # one call that wraps: row 5 at index 4, rows 6, 7 at 0, 1
    assert (buf.pos, buf.full, buf.size()) == (2, True, 5)
    np.testing.assert_array_equal(buf.rewards, [6, 7, 3, 4, 5])  # rows 1 and 2 (the oldest) overwritten
    np.testing.assert_array_equal(buf.observations[:, 0], [6, 7, 3, 4, 5])
    np.testing.assert_array_equal(buf.actions[:, 0], [6, 7, 3, 4, 5])
    # overwritten leaves 0, 1 and the new leaf 4 at the running max 4; leaves 2, 3 keep 0.25, 2
    np.testing.assert_allclose(buf.tree.get(np.arange(5)), [4.0, 4.0, 0.25, 2.0, 4.0], rtol=1e-9)
    assert buf.tree.total == pytest.approx(14.25, rel=1e-9)


def test_capacity_sequential_single_rows() -> None:
    buf = make_buffer(5)
    for r in range(1, 8):
        add_rows(buf, [r])
    assert (buf.pos, buf.full, buf.size()) == (2, True, 5)
    np.testing.assert_array_equal(buf.rewards, [6, 7, 3, 4, 5])


def test_more_rows_than_capacity_in_one_call_keeps_the_newest() -> None:
    buf = make_buffer(5)
    add_rows(buf, [1, 2, 3, 4, 5, 6, 7])
    assert buf.full and buf.size() == 5
    assert sorted(buf.rewards.tolist()) == [3, 4, 5, 6, 7]
    assert buf.rewards[buf.pos] == 3  # the next write replaces the oldest surviving row
    add_rows(buf, [8])
    assert sorted(buf.rewards.tolist()) == [4, 5, 6, 7, 8]


def test_new_rows_get_running_max_priority() -> None:
    buf = make_buffer(8, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [1, 2, 3])
    assert buf.max_priority == 1.0
    np.testing.assert_array_equal(buf.tree.get(np.arange(3)), [1.0, 1.0, 1.0])
    buf.update_priorities(np.array([0, 2]), np.array([2.5, -0.5]))
    assert buf.max_priority == pytest.approx(2.5)
    add_rows(buf, [4, 5])
    np.testing.assert_allclose(buf.tree.get(np.arange(5)), [2.5, 1.0, 0.5, 2.5, 2.5], rtol=1e-9)
    # lowering every priority keeps the running max: a later row still enters at 2.5
    buf.update_priorities(np.arange(5), np.full(5, 0.1))
    add_rows(buf, [6])
    assert buf.tree.get(np.array([5]))[0] == pytest.approx(2.5)
    assert buf.tree.total == pytest.approx(5 * 0.1 + 2.5)


def test_update_priorities_formula_with_alpha() -> None:
    buf = make_buffer(4, alpha=0.5, prio_eps=0.01)
    add_rows(buf, [1, 2, 3, 4])
    buf.update_priorities(np.array([0, 1, 2, 3]), np.array([0.99, -3.99, 0.0, 8.99]))
    # (|td| + 0.01) ** 0.5: 1, 2, 0.1, 3
    np.testing.assert_allclose(buf.tree.get(np.arange(4)), [1.0, 2.0, 0.1, 3.0], rtol=1e-12)
    assert buf.max_priority == pytest.approx(3.0)


# ---------------------------------------------------------------------------- add(): padding, timeouts, n = 1
def test_add_drops_padding_and_bootstraps_timeouts() -> None:
    buf = make_buffer(16, n_envs=3, gamma=0.9)
    # step 1: slot 0 running, slot 1 padding, slot 2 terminal
    buf.add(np.stack([ob(1), ob(2), ob(3)]), np.stack([ob(11), ob(12), ob(13)]), np.array([1, 2, 3]),
            np.array([0.5, 0.0, -1.0]), np.array([False, False, True]), [{}, {"padding": True}, {}])
    # step 2: slot 0 truncated by the time limit, slot 1 padding (done flag set, still dropped), slot 2 running
    buf.add(np.stack([ob(4), ob(5), ob(6)]), np.stack([ob(14), ob(15), ob(16)]), np.array([4, 5, 6]),
            np.array([2.0, 0.0, 3.0]), np.array([True, True, False]),
            [{"TimeLimit.truncated": True}, {"padding": True}, {}])
    assert buf.size() == 4
    assert stored(buf) == [
        (1.0, 1, 0.5, 11.0, 0.0, pytest.approx(0.9)),
        (3.0, 3, -1.0, 13.0, 1.0, pytest.approx(0.9)),  # terminal: done 1
        (4.0, 4, 2.0, 14.0, 0.0, pytest.approx(0.9)),  # timeout: bootstraps, done 0
        (6.0, 6, 3.0, 16.0, 0.0, pytest.approx(0.9)),
    ]
    for v in (2.0, 5.0):  # padding observations never stored
        assert v not in buf.observations[: buf.size(), 0]


def test_add_all_padding_stores_nothing() -> None:
    buf = make_buffer(4, n_envs=2)
    buf.add(np.stack([ob(1), ob(2)]), np.stack([ob(3), ob(4)]), np.array([0, 0]), np.zeros(2), np.zeros(2, bool),
            [{"padding": True}, {"padding": True}])
    assert buf.size() == 0 and buf.pos == 0 and buf.tree.total == 0.0
    with pytest.raises(ValueError):
        buf.sample(4)


# ---------------------------------------------------------------------------- n-step folding
def _step(buf: PrioritizedReplayBuffer, t: float, a: int, r: float, done: bool = False, info: dict | None = None,
          nxt: float | None = None) -> None:
    """One single-slot step: obs (t, -t), next obs (t + 1, ...) unless given, action a, reward r."""
    buf.add(ob(t)[None], ob(t + 1 if nxt is None else nxt)[None], np.array([a]), np.array([r]),
            np.array([done]), [info or {}])


def test_nstep_terminal_episode_hand_computed() -> None:
    buf = make_buffer(32, n_steps=3, gamma=0.5)
    rewards = [1.0, 2.0, 3.0, 4.0, 5.0]
    for t in range(1, 6):  # obs of step t is (t, -t); the terminal observation after step 5 is (6, -6)
        _step(buf, t, a=t, r=rewards[t - 1], done=(t == 5))
        if t == 2:
            assert buf.size() == 0  # nothing folded before n rewards or an episode end
    # (first obs, action, R, next obs, done, discount)
    expected = [
        (1.0, 1, 1 + 0.5 * 2 + 0.25 * 3, 4.0, 0.0, 0.125),  # 2.75
        (2.0, 2, 2 + 0.5 * 3 + 0.25 * 4, 5.0, 0.0, 0.125),  # 4.5
        (3.0, 3, 3 + 0.5 * 4 + 0.25 * 5, 6.0, 1.0, 0.125),  # 6.25, reaches the terminal step
        (4.0, 4, 4 + 0.5 * 5, 6.0, 1.0, 0.25),  # 6.5, k = 2
        (5.0, 5, 5.0, 6.0, 1.0, 0.5),  # k = 1
    ]
    assert [e[2] for e in expected] == [2.75, 4.5, 6.25, 6.5, 5.0]
    assert stored(buf) == expected
    np.testing.assert_array_equal(buf.observations[:5, 1], [-1, -2, -3, -4, -5])
    np.testing.assert_array_equal(buf.next_observations[:5, 1], [-4, -5, -6, -6, -6])
    # a new episode in the same slot starts with an empty queue
    _step(buf, 10, a=0, r=7.0)
    _step(buf, 11, a=1, r=1.0, done=True)
    assert stored(buf)[5:] == [(10.0, 0, 7.5, 12.0, 1.0, 0.25), (11.0, 1, 1.0, 12.0, 1.0, 0.5)]


def test_nstep_timeout_episode_bootstraps() -> None:
    buf = make_buffer(16, n_steps=3, gamma=0.5)
    _step(buf, 1, a=1, r=4.0)
    _step(buf, 2, a=2, r=8.0, done=True, info={"TimeLimit.truncated": True})
    # flushed at the timeout, done flag 0 (bootstrap from next obs), discount gamma ** k
    assert stored(buf) == [
        (1.0, 1, 4 + 0.5 * 8, 3.0, 0.0, 0.25),  # 8.0
        (2.0, 2, 8.0, 3.0, 0.0, 0.5),
    ]


def test_nstep_one_step_episode() -> None:
    buf = make_buffer(8, n_steps=4, gamma=0.5)
    _step(buf, 1, a=3, r=2.0, done=True)
    assert stored(buf) == [(1.0, 3, 2.0, 2.0, 1.0, 0.5)]


def test_nstep_two_slots_interleaved_with_padding() -> None:
    buf = make_buffer(32, n_envs=2, n_steps=3, gamma=0.5)
    pad = {"padding": True}
    trunc = {"TimeLimit.truncated": True}
    # slot 0: obs 100+t, rewards 1, 2, (padding), 4, 8, terminal at step 5
    # slot 1: obs 200+t, rewards 10, 20 terminal at step 2, padding at step 3, new episode 40, 80 truncated at 5
    steps = [  # (rewards, dones, infos)
        ([1.0, 10.0], [False, False], [{}, {}]),
        ([2.0, 20.0], [False, True], [{}, {}]),
        ([0.0, 0.0], [False, False], [pad, pad]),
        ([4.0, 40.0], [False, False], [{}, {}]),
        ([8.0, 80.0], [True, True], [{}, trunc]),
    ]
    sizes = []
    for t, (rew, done, infos) in enumerate(steps, start=1):
        obs = np.stack([ob(100 + t), ob(200 + t)])
        nxt = np.stack([ob(100 + t + 0.5), ob(200 + t + 0.5)])
        buf.add(obs, nxt, np.array([t, t + 4]), np.array(rew), np.array(done), infos)
        sizes.append(buf.size())
    assert sizes == [0, 2, 2, 3, 8]
    expected = {
        # slot 1, first episode, flushed at its terminal step 2
        (201.0, 5, 10 + 0.5 * 20, 202.5, 1.0, 0.25),  # 20
        (202.0, 6, 20.0, 202.5, 1.0, 0.5),
        # slot 0: the padding step 3 neither adds a reward nor uses up one of the n steps
        (101.0, 1, 1 + 0.5 * 2 + 0.25 * 4, 104.5, 0.0, 0.125),  # 3.0, emitted at step 4
        (102.0, 2, 2 + 0.5 * 4 + 0.25 * 8, 105.5, 1.0, 0.125),  # 6.0
        (104.0, 4, 4 + 0.5 * 8, 105.5, 1.0, 0.25),  # 8.0
        (105.0, 5, 8.0, 105.5, 1.0, 0.5),
        # slot 1, second episode, flushed at the timeout: done 0
        (204.0, 8, 40 + 0.5 * 80, 205.5, 0.0, 0.25),  # 80
        (205.0, 9, 80.0, 205.5, 0.0, 0.5),
    }
    rows = stored(buf)
    assert len(rows) == 8 and set(rows) == expected
    # arrival order: slot 1's first episode (step 2), then slot 0's first row (step 4), then the step-5 rows
    assert [r[0] for r in rows[:3]] == [201.0, 202.0, 101.0]
    for v in (103.0, 203.0):
        assert v not in buf.observations[:8, 0]


# ---------------------------------------------------------------------------- sampled batches
def test_sample_shapes_and_contents() -> None:
    buf = make_buffer(16, alpha=1.0, prio_eps=TINY, seed=3)
    add_rows(buf, [1, 2, 3, 4, 5, 6, 7, 8, 9, 10])
    s = buf.sample(32, beta=0.4)
    assert isinstance(s, PrioritizedReplayBufferSamples)
    assert s.observations.shape == (32, 2) and s.next_observations.shape == (32, 2)
    for field in (s.actions, s.dones, s.rewards, s.discounts, s.weights):
        assert tuple(field.shape) == (32, 1)
    assert isinstance(s.indices, np.ndarray) and s.indices.shape == (32,)
    assert ((s.indices >= 0) & (s.indices < 10)).all()  # never an unfilled slot of a non-full buffer
    r = s.rewards.numpy()[:, 0]
    np.testing.assert_array_equal(r, s.indices + 1)
    np.testing.assert_array_equal(s.observations.numpy()[:, 0], r)
    np.testing.assert_array_equal(s.next_observations.numpy()[:, 0], r + 0.5)
    np.testing.assert_array_equal(s.actions.numpy()[:, 0], (s.indices + 1) % 10)
    np.testing.assert_allclose(s.discounts.numpy(), 0.99, rtol=1e-6)


# ---------------------------------------------------------------------------- sampling frequencies
N_BATCHES, BATCH = 782, 256  # 200,192 draws


def test_proportional_sampling_frequencies() -> None:
    buf = make_buffer(10, alpha=1.0, prio_eps=TINY, seed=12345)
    add_rows(buf, list(range(1, 11)))
    buf.update_priorities(np.arange(10), np.arange(1.0, 11.0))  # p_i = i + 1
    assert buf.tree.total == pytest.approx(55.0)
    counts = count_samples(buf, N_BATCHES, BATCH, beta=0.4)
    total = N_BATCHES * BATCH
    probs = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10]) / 55.0
    assert chisquare(counts, probs * total).pvalue > 1e-3
    assert chisquare(counts, np.full(10, total / 10)).pvalue < 1e-6  # the test can fail


def test_proportional_sampling_with_alpha() -> None:
    buf = make_buffer(4, alpha=0.5, prio_eps=TINY, seed=7)
    add_rows(buf, [1, 2, 3, 4])
    buf.update_priorities(np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]))  # p = 1, 2, 3, 4
    counts = count_samples(buf, 400, 250)
    assert chisquare(counts, np.array([1, 2, 3, 4]) / 10.0 * 100_000).pvalue > 1e-3


def test_alpha_zero_is_uniform() -> None:
    buf = make_buffer(10, alpha=0.0, seed=2024)
    add_rows(buf, list(range(1, 11)))
    buf.update_priorities(np.arange(10), np.arange(1.0, 11.0))  # (|td| + eps) ** 0 = 1 for every row
    np.testing.assert_array_equal(buf.tree.get(np.arange(10)), np.ones(10))
    counts = count_samples(buf, N_BATCHES, BATCH)
    total = N_BATCHES * BATCH
    assert chisquare(counts, np.full(10, total / 10)).pvalue > 1e-3
    wrong = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10]) / 55.0 * total
    assert chisquare(counts, wrong).pvalue < 1e-6


def test_uniform_mode_frequencies() -> None:
    buf = make_buffer(12, prioritized=False, seed=99)
    assert buf.tree is None
    add_rows(buf, list(range(1, 11)))  # 10 of 12 slots filled
    counts = count_samples(buf, N_BATCHES, BATCH)
    assert counts.size == 10  # only filled rows are drawn
    total = N_BATCHES * BATCH
    assert chisquare(counts, np.full(10, total / 10)).pvalue > 1e-3
    assert chisquare(counts, np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10]) / 55.0 * total).pvalue < 1e-6


def test_uniform_mode_update_priorities_is_a_no_op() -> None:
    a = make_buffer(10, prioritized=False, seed=5)
    b = make_buffer(10, prioritized=False, seed=5)
    for buf in (a, b):
        add_rows(buf, list(range(1, 11)))
    a.update_priorities(np.arange(10), np.arange(1.0, 11.0) * 100)
    assert a.tree is None and a.max_priority == b.max_priority == 1.0
    for _ in range(5):
        sa, sb = a.sample(64, beta=0.5), b.sample(64, beta=0.5)
        np.testing.assert_array_equal(sa.indices, sb.indices)
        np.testing.assert_array_equal(sa.weights.numpy(), np.ones((64, 1), np.float32))


# ---------------------------------------------------------------------------- importance-sampling weights
# 4 rows with priorities 1, 4, 9, 16 (sum 30): N * P(i) = 4 * p_i / 30 = 2/15, 8/15, 18/15, 32/15
RAW_BETA_HALF = {  # (N * P(i)) ** -0.5, by hand: sqrt(15/2) / sqrt(p_i)
    0: math.sqrt(15 / 2),
    1: math.sqrt(15 / 8),
    2: math.sqrt(15 / 18),
    3: math.sqrt(15 / 32),
}


def _weights_buffer(seed: int) -> PrioritizedReplayBuffer:
    buf = make_buffer(4, alpha=1.0, prio_eps=TINY, seed=seed)
    add_rows(buf, [1, 2, 3, 4])
    buf.update_priorities(np.arange(4), np.array([1.0, 4.0, 9.0, 16.0]))
    return buf


@pytest.mark.parametrize("batch_size", [1, 2, 3, 64])
def test_importance_weights_hand_computed(batch_size: int) -> None:
    assert RAW_BETA_HALF[0] == pytest.approx(2.7386127875)
    for seed in range(5):
        buf = _weights_buffer(seed)
        s = buf.sample(batch_size, beta=0.5)
        raw = np.array([RAW_BETA_HALF[int(i)] for i in s.indices])
        np.testing.assert_allclose(s.weights.numpy()[:, 0], raw / raw.max(), rtol=1e-6)
        assert s.weights.numpy().max() == pytest.approx(1.0)


def test_importance_weights_large_batch_literals() -> None:
    # with 64 strata of width 30/64 < 1 the first draw always lands in row 0, the batch's largest weight;
    # w_i = sqrt(p_0 / p_i) = 1, 1/2, 1/3, 1/4
    s = _weights_buffer(0).sample(64, beta=0.5)
    assert 0 in s.indices.tolist() and set(s.indices.tolist()) == {0, 1, 2, 3}
    lit = {0: 1.0, 1: 0.5, 2: 1 / 3, 3: 0.25}
    np.testing.assert_allclose(s.weights.numpy()[:, 0], [lit[int(i)] for i in s.indices], rtol=1e-6)


def test_importance_weights_beta_one() -> None:
    s = _weights_buffer(1).sample(64, beta=1.0)
    lit = {0: 1.0, 1: 0.25, 2: 1 / 9, 3: 1 / 16}  # p_0 / p_i
    np.testing.assert_allclose(s.weights.numpy()[:, 0], [lit[int(i)] for i in s.indices], rtol=1e-6)


def test_importance_weights_beta_zero_are_one() -> None:
    s = _weights_buffer(2).sample(64, beta=0.0)
    np.testing.assert_array_equal(s.weights.numpy(), np.ones((64, 1), np.float32))


def test_uniform_mode_weights_are_one() -> None:
    buf = make_buffer(4, prioritized=False, seed=0)
    add_rows(buf, [1, 2, 3, 4])
    s = buf.sample(32, beta=0.5)
    np.testing.assert_array_equal(s.weights.numpy(), np.ones((32, 1), np.float32))


# ---------------------------------------------------------------------------- update_priorities edge cases
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_update_priorities_rejects_non_finite(bad: float) -> None:
    buf = make_buffer(4, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [1, 2, 3, 4])
    with pytest.raises(ValueError, match="non-finite"):
        buf.update_priorities(np.array([0, 1, 2]), np.array([0.5, bad, 1.0]))
    np.testing.assert_array_equal(buf.tree.get(np.arange(4)), np.ones(4))  # nothing written
    assert buf.max_priority == 1.0


def test_update_priorities_repeated_indices_accepted() -> None:
    buf = make_buffer(4, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [1, 2, 3, 4])
    buf.update_priorities(np.array([1, 1, 2, 1]), np.array([0.5, 3.0, 2.0, 0.25]))
    # last write wins at leaf 1
    np.testing.assert_allclose(buf.tree.get(np.arange(4)), [1.0, 0.25, 2.0, 1.0], rtol=1e-9)
    assert buf.tree.total == pytest.approx(4.25)
    assert 1.0 <= buf.max_priority


def test_update_priorities_accepts_column_td_errors() -> None:
    buf = make_buffer(4, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [1, 2, 3, 4])
    buf.update_priorities(np.array([0, 3]), np.array([[2.0], [-0.5]]))  # (B, 1) as a loss produces
    np.testing.assert_allclose(buf.tree.get(np.arange(4)), [2.0, 1.0, 1.0, 0.5], rtol=1e-9)


# ---------------------------------------------------------------------------- seeding
def _seeded(seed: int | None, prioritized: bool = True) -> PrioritizedReplayBuffer:
    buf = make_buffer(64, seed=seed, prioritized=prioritized, alpha=1.0, prio_eps=TINY)
    add_rows(buf, [float(i) for i in range(50)])
    if prioritized:
        buf.update_priorities(np.arange(50), np.linspace(0.1, 5.0, 50))
    return buf


@pytest.mark.parametrize("prioritized", [True, False])
def test_same_seed_same_indices_different_seed_differs(prioritized: bool) -> None:
    a, b, c = _seeded(7, prioritized), _seeded(7, prioritized), _seeded(8, prioritized)
    ia = [a.sample(32).indices for _ in range(5)]
    ib = [b.sample(32).indices for _ in range(5)]
    ic = [c.sample(32).indices for _ in range(5)]
    for x, y in zip(ia, ib):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, z) for x, z in zip(ia, ic))


def test_seed_method_resets_the_sampling_stream() -> None:
    a, b = _seeded(None), _seeded(None)
    a.seed(42)
    b.seed(42)
    first = a.sample(32).indices
    np.testing.assert_array_equal(first, b.sample(32).indices)
    a.seed(42)
    np.testing.assert_array_equal(first, a.sample(32).indices)


def test_sampling_is_stratified() -> None:
    # equal priorities: with B = 10 the j-th of 10 equal segments of the cumulative sum is row j
    buf = make_buffer(10, alpha=1.0, prio_eps=TINY, seed=11)
    add_rows(buf, list(range(1, 11)))
    for _ in range(20):
        np.testing.assert_array_equal(buf.sample(10).indices, np.arange(10))
        np.testing.assert_array_equal(np.sort(buf.sample(20).indices), np.repeat(np.arange(10), 2))
