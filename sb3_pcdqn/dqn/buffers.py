"""Flat replay storage with proportional prioritized replay (Schaul et al. 2016) and n-step returns.

Transitions from every VecEnv slot are stored flat, one row each, in arrival order; ``buffer_size``
counts transitions (not steps x slots). Padding transitions (``infos[i]["padding"]``) are never stored.

Prioritized mode (the proportional variant):

- priority p_i = (|delta_i| + prio_eps) ** alpha; a new transition gets the running max priority;
- sampling P(i) = p_i / sum_k p_k, stratified: draw j of a batch of B falls in the j-th of B equal
  segments of the cumulative sum (Schaul et al., appendix B.2.1);
- importance weights w_i = (N * P(i)) ** -beta, divided by the batch's largest weight;
- one sum tree in a single numpy array; updates and searches walk its levels for the whole batch at
  once (a Python loop over the ~log2(capacity) levels, never over the batch).

Uniform mode (``prioritized=False``) samples uniformly with weights 1 on the same layout, so plain DQN
and PCDQN differ only in what the flags switch.

n-step returns (``n_steps > 1``) are folded at insertion, per slot: a row holds the first state and
action, R = sum_{i<k} gamma^i r_i over the k <= n rewards up to the episode's end, the state after
them, whether that state is terminal (a timeout is not: it bootstraps) and the bootstrap discount
gamma^k. The learner's target is ``R + discount * (1 - done) * Q(next)``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize


@contextmanager
def sb3_n_step_warning_ignored() -> Iterator[None]:
    """Silence SB3's "``n_steps=N`` is ignored" warning, which ``OffPolicyAlgorithm._setup_model`` gives for
    ``n_steps > 1`` with a replay buffer class of the user's: :class:`PrioritizedReplayBuffer` folds the
    n-step returns itself (from the ``n_steps`` and ``gamma`` kwargs this package's algorithms pass it)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored", category=UserWarning)
        yield


class PrioritizedReplayBufferSamples(NamedTuple):
    """A sampled batch: SB3's ``ReplayBufferSamples`` fields plus IS ``weights`` and buffer ``indices``."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor
    indices: np.ndarray


class SumTree:
    """A binary sum tree over ``capacity`` leaves in one float64 array, vectorised over batches.

    Heap layout: node k has children 2k and 2k + 1; leaf i is node ``leaf0 + i`` where ``leaf0`` is
    the smallest power of two >= capacity. Only the levels from the leaves up to the *top level*
    (nodes ``top .. 2 top - 1``, at most 8192 of them) are kept: a search starts with one binary search
    over the top level's running sum, then walks down the ``levels_below_top = log2(leaf0 / top)``
    remaining levels, six array operations a level for the whole batch (an update too). Parents are
    recomputed from their children on every update (never adjusted by differences), so sums do not drift.

    The running sum over the top level (``_prefix``) is rebuilt lazily, after an update, always into the
    same array; code that writes ``nodes`` itself sets ``_prefix = None`` (or hands the tree a running sum
    of its own, which the tree never writes).
    """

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
        self._prefix_out: np.ndarray | None = None  # the array it is rebuilt into, allocated once

    def _top_prefix(self) -> np.ndarray:
        """The running sum over the top level, ``np.cumsum(nodes[top : 2 * top])``: element k is top node
        0 + ... + top node k, added left to right in float64.

        Over more than 4096 top nodes it is computed by torch's CPU ``cumsum``, which adds in the same order
        in a float64 accumulator (the same numbers: ``tests/test_buffer_exact.py`` pins them) about three
        times faster; below that, numpy's call costs less than torch's.
        """
        if self._prefix is None:
            out = getattr(self, "_prefix_out", None)  # absent from trees pickled before it existed
            if out is None:
                out = self._prefix_out = np.empty(self.top, dtype=np.float64)
            top_level = self.nodes[self.top : 2 * self.top]
            if self.top > _TORCH_CUMSUM_FROM:
                th.cumsum(th.from_numpy(top_level), 0, out=th.from_numpy(out))
            else:
                np.add.accumulate(top_level, out=out)  # what np.cumsum calls
            self._prefix = out
        return self._prefix

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._top_prefix()[-1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        """The priorities of leaves ``indices``."""
        return self.nodes[self.leaf0 + np.asarray(indices)]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``indices`` to ``values`` (for a repeated index the last write wins).

        Each parent on the leaves' paths up to the top level is recomputed as the sum of its children,
        one level at a time: a node on the path plus its sibling (node ^ 1), which is left child + right
        child exactly (float addition is commutative).
        """
        node = np.asarray(indices, np.int64) + _int_scalar(self.leaf0)
        nodes = self.nodes
        nodes[node] = values
        if self.levels_below_top:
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

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index i for each ``mass`` u in [0, total): prefix(i) <= u < prefix(i) + p_i."""
        u = np.array(mass, dtype=np.float64, copy=True)
        if u.ndim == 0:
            return self.find_in_place(u.reshape(1)).reshape(())
        return self.find_in_place(u)

    def find_in_place(self, u: np.ndarray, below_total: bool = False) -> np.ndarray:
        """:meth:`find` for a float64 array ``u`` of masses (at least 1-D) that it overwrites with what is left
        of each mass inside its leaf, saving the copy; ``below_total`` promises every u < total (skips a clip).

        The first top node whose running sum exceeds u is found by binary search; u less the mass before
        that node then walks down: at each level, u >= left child's sum goes right, less that sum. The leaf
        found never decreases as u grows.
        """
        prefix = self._prefix
        if prefix is None:
            prefix = self._top_prefix()
        top, nodes = self.top, self.nodes
        node = prefix.searchsorted(u, "right")
        if not below_total:  # u >= total would find the node past the last
            np.minimum(node, top - 1, out=node)
        u -= prefix[node] - nodes[top : 2 * top][node]  # mass left inside the chosen top node
        np.maximum(u, _ZERO, out=u)  # the float difference can overshoot by an ulp
        node += _int_scalar(top)
        for _ in range(self.levels_below_top):
            node += node  # the left child
            left_sum = nodes[node]
            right = u >= left_sum
            left_sum *= right
            u -= left_sum
            node += right
        node -= _int_scalar(self.leaf0)
        return node


# Array operands as 0-d arrays, which numpy takes faster than Python scalars (no weak-scalar promotion).
_ZERO = np.zeros((), dtype=np.float64)
_ONE = np.ones((), dtype=np.int64)
for _constant in (_ZERO, _ONE):
    _constant.flags.writeable = False


@lru_cache(maxsize=64)
def _int_scalar(n: int) -> np.ndarray:
    """``n`` as a read-only 0-d int64 array."""
    scalar = np.full((), n, dtype=np.int64)
    scalar.flags.writeable = False
    return scalar


@lru_cache(maxsize=16)
def _counting(n: int) -> np.ndarray:
    """0.0, 1.0, ..., n - 1 in float64 (read-only): the stratified draws' segment numbers."""
    counting = np.arange(n, dtype=np.float64)
    counting.flags.writeable = False
    return counting


_CPU = th.device("cpu")
_TORCH_CUMSUM_FROM = 4096  # top levels larger than this take torch's cumsum


class PrioritizedReplayBuffer(ReplayBuffer):
    """Flat, vectorised replay buffer; proportional PER when ``prioritized`` (see the module docstring).

    :param buffer_size: capacity in transitions.
    :param observation_space: observation space.
    :param action_space: action space (``Discrete``).
    :param device: torch device of sampled batches.
    :param n_envs: number of VecEnv slots feeding the buffer.
    :param optimize_memory_usage: not supported (must be False).
    :param handle_timeout_termination: treat ``TimeLimit.truncated`` as non-terminal (bootstrap).
    :param prioritized: proportional prioritized sampling; False samples uniformly with weights 1.
    :param alpha: priority exponent (0 = uniform).
    :param prio_eps: added to |delta| so that no transition has priority 0.
    :param n_steps: n of the n-step return.
    :param gamma: discount factor used for n-step returns and bootstrap discounts.
    :param seed: seeds the buffer's sampling generator (see :meth:`seed`).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        prioritized: bool = True,
        alpha: float = 0.6,
        prio_eps: float = 1e-6,
        n_steps: int = 1,
        gamma: float = 0.99,
        seed: int | None = None,
    ) -> None:
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        if optimize_memory_usage:
            raise ValueError("optimize_memory_usage is not supported by PrioritizedReplayBuffer; use False")
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"PrioritizedReplayBuffer needs a Discrete action space, got {action_space}")
        if not alpha >= 0.0:
            raise ValueError(f"alpha must be >= 0, got {alpha!r}")
        if not prio_eps > 0.0:
            raise ValueError(f"prio_eps must be > 0, got {prio_eps!r}")
        if int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        self.buffer_size = int(buffer_size)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.prioritized, self.alpha, self.prio_eps = bool(prioritized), float(alpha), float(prio_eps)
        self.n_steps, self.gamma = int(n_steps), float(gamma)
        C, obs_shape = self.buffer_size, self.obs_shape
        self.observations = np.zeros((C, *obs_shape), dtype=observation_space.dtype)
        self.next_observations = np.zeros((C, *obs_shape), dtype=observation_space.dtype)
        self.actions = np.zeros((C, 1), dtype=np.int64)
        self.rewards = np.zeros(C, dtype=np.float32)
        self.dones = np.zeros(C, dtype=np.float32)  # terminal (not timed out)
        self.discounts = np.zeros(C, dtype=np.float32)
        self.timeouts = np.zeros(C, dtype=np.float32)  # kept for SB3 compatibility; folded into dones
        self.tree = SumTree(C) if self.prioritized else None
        self.max_priority = 1.0
        self.rng = np.random.default_rng(seed)
        self._pending = _NStepFolder(self.n_steps, self.gamma, n_envs, obs_shape, observation_space.dtype)

    def seed(self, seed: int | None) -> None:
        """Reseed the sampling generator (PCDQN calls this with the model's seed)."""
        self.rng = np.random.default_rng(seed)

    def size(self) -> int:
        return self.buffer_size if self.full else self.pos

    def to_torch(self, array: np.ndarray, copy: bool = False) -> th.Tensor:
        """Wrap a freshly gathered batch array (no copy on the CPU; SB3's default copies)."""
        return th.as_tensor(array, device=self.device)

    def reset(self) -> None:
        super().reset()
        if self.tree is not None:
            self.tree = SumTree(self.buffer_size)
        self.max_priority = 1.0
        self._pending.clear()

    # ------------------------------------------------------------------ storing
    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store one VecEnv step (SB3's signature): padding rows dropped, timeouts bootstrap, n-step folded."""
        n = self.n_envs
        real = np.ones(n, dtype=bool)
        timeout = np.zeros(n, dtype=bool)
        for i, info in enumerate(infos):
            if info:
                if info.get("padding"):
                    real[i] = False
                elif self.handle_timeout_termination and info.get("TimeLimit.truncated"):
                    timeout[i] = True
        done = np.asarray(done, dtype=bool).reshape(n)
        rows = self._pending.push(
            np.asarray(obs).reshape(n, *self.obs_shape), np.asarray(next_obs).reshape(n, *self.obs_shape),
            np.asarray(action).reshape(n), np.asarray(reward, dtype=np.float64).reshape(n), done, timeout, real,
        )
        if rows is not None:
            self.add_transitions(*rows)

    def add_transitions(self, obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                        dones: np.ndarray, discounts: np.ndarray) -> None:
        """Append m ready-made rows (already n-step folded) at the running max priority."""
        m = len(actions)
        if m == 0:
            return
        C = self.buffer_size
        if m > C:  # only the newest C rows can survive
            obs, next_obs, actions, rewards, dones, discounts = (
                a[-C:] for a in (obs, next_obs, actions, rewards, dones, discounts)
            )
            m = C
        idx = (self.pos + np.arange(m)) % C
        if self.tree is not None:  # new rows at the running max priority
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

    # ------------------------------------------------------------------ sampling
    def sample(self, batch_size: int, env: VecNormalize | None = None,  # type: ignore[override]
               beta: float = 1.0) -> PrioritizedReplayBufferSamples:
        """A batch of ``batch_size`` rows with IS weights for exponent ``beta`` (1 in uniform mode)."""
        size = self.buffer_size if self.full else self.pos
        if size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if self.tree is None:
            return self._get_samples(self.rng.integers(0, size, size=batch_size), env)
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1 in prioritized mode, got {batch_size}")
        indices, weights = self._sample_proportional(batch_size)
        # w_i = (N P(i)) ** -beta / max_j w_j, in place: the float64 operations of (size * probs) ** -beta
        # followed by raw / raw.max() (an in-place ** takes the same special cases as **)
        weights *= size
        weights **= -beta
        weights /= np.maximum.reduce(weights)
        return self._get_samples(indices, env, weights)

    def _sample_proportional(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """Stratified proportional draws: the leaf of mass (j + U_j) * total / B for each j < B (at most
        just below the total), each leaf that holds no row drawn again from the whole range (up to 64
        times); returns the indices and their probabilities P(i) = p_i / total (float64)."""
        tree = self.tree
        assert tree is not None
        prefix = tree._prefix
        if prefix is None:
            prefix = tree._top_prefix()
        total = float(prefix[-1])
        mass = self.rng.random(batch_size)
        mass += _counting(batch_size)
        mass *= total / batch_size
        below = math.nextafter(total, 0.0)
        if not mass[-1] <= below:  # the masses never decrease, so only then can one reach the total
            np.minimum(mass, below, out=mass)
        indices = tree.find_in_place(mass, 0.0 < total < math.inf)
        priorities = tree.nodes[tree.leaf0 :][indices]
        size = self.buffer_size if self.full else self.pos
        # nor do the leaves found, so the last index is the largest
        if not (indices[-1] < size and np.minimum.reduce(priorities) > 0.0):  # rare: a draw reached no row
            bad = (priorities <= 0.0) | (indices >= size)
            for _ in range(64):  # rounding at a segment edge can reach an empty leaf: draw those again
                if not bad.any():
                    break
                indices[bad] = tree.find(self.rng.random(int(bad.sum())) * total)
                priorities = tree.get(indices)
                bad = (priorities <= 0.0) | (indices >= size)
        priorities /= total
        return indices, priorities

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None,  # type: ignore[override]
                     weights: np.ndarray | None = None) -> PrioritizedReplayBufferSamples:
        """Rows ``batch_inds`` as tensors on the buffer's device, with IS ``weights`` (1 when None; cast to
        float32); observations and rewards normalised by ``env`` when it is given.

        The four per-row scalars (reward, done, discount, weight) travel to torch as one (B, 4) float32
        array, each field a (B, 1) view of its column. On the CPU the arrays are wrapped without a copy.
        """
        obs = self.observations.take(batch_inds, axis=0)
        next_obs = self.next_observations.take(batch_inds, axis=0)
        rewards = self.rewards[batch_inds]
        if env is not None:
            obs = self._normalize_obs(obs, env)  # type: ignore[assignment]
            next_obs = self._normalize_obs(next_obs, env)  # type: ignore[assignment]
            rewards = self._normalize_reward(rewards, env)
        scalars = np.empty((len(batch_inds), 4), np.float32)
        scalars[:, 0] = rewards
        scalars[:, 1] = self.dones[batch_inds]
        scalars[:, 2] = self.discounts[batch_inds]
        scalars[:, 3] = 1.0 if weights is None else weights
        actions = self.actions.take(batch_inds, axis=0)
        if self.device == _CPU and env is None:
            wrap = th.from_numpy
            return PrioritizedReplayBufferSamples(
                wrap(obs), wrap(actions), wrap(next_obs), wrap(scalars[:, 1:2]), wrap(scalars[:, 0:1]),
                wrap(scalars[:, 2:3]), wrap(scalars[:, 3:4]), batch_inds,
            )
        columns = self.to_torch(scalars)
        return PrioritizedReplayBufferSamples(
            observations=self.to_torch(obs),
            actions=self.to_torch(actions),
            next_observations=self.to_torch(next_obs),
            dones=columns[:, 1:2],
            rewards=columns[:, 0:1],
            discounts=columns[:, 2:3],
            weights=columns[:, 3:4],
            indices=batch_inds,
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Set p_i = (|delta_i| + prio_eps) ** alpha for the sampled rows (no-op in uniform mode)."""
        if self.tree is None:
            return
        priorities = np.abs(np.asarray(td_errors, np.float64).reshape(-1))
        priorities += self.prio_eps
        priorities **= self.alpha
        peak = np.maximum.reduce(priorities)
        # a NaN or infinite |td| makes its priority NaN or inf (alpha > 0), and max propagates both: only
        # then (or with alpha 0) are the TD errors themselves checked, before anything is written
        if not peak < math.inf or self.alpha == 0.0:
            td = np.abs(np.asarray(td_errors, np.float64).reshape(-1))
            finite = np.isfinite(td)
            if not finite.all():
                bad = np.flatnonzero(~finite)
                raise ValueError(
                    f"non-finite TD error at {bad.size} of {td.size} sampled transitions (first: batch row "
                    f"{bad[0]}, value {td[bad[0]]}); the Q-network has diverged: lower the learning rate"
                )
        self.tree.update(indices, priorities)
        if peak > self.max_priority:  # max(max_priority, peak), as before
            self.max_priority = float(peak)


class _NStepFolder:
    """Per-slot queues of up to n open transitions, folded into n-step rows (vectorised over slots).

    Open entry j of slot e holds its first observation and action, the return R accumulated so far and
    the number k of rewards in it. Each step appends an entry for every real slot, adds gamma^k r to
    every open entry, and emits: all open entries of slots whose episode ended (terminal or timeout),
    else the oldest entry of slots holding n.
    """

    def __init__(self, n: int, gamma: float, n_envs: int, obs_shape: tuple[int, ...], dtype: Any) -> None:
        self.n, self.gamma = n, gamma
        self.obs = np.zeros((n, n_envs, *obs_shape), dtype=dtype)
        self.act = np.zeros((n, n_envs), dtype=np.int64)
        self.ret = np.zeros((n, n_envs), dtype=np.float64)
        self.k = np.zeros((n, n_envs), dtype=np.int64)
        self.count = np.zeros(n_envs, dtype=np.int64)
        self._powers = gamma ** np.arange(n + 1, dtype=np.float64)

    def clear(self) -> None:
        self.count[:] = 0

    def push(self, obs: np.ndarray, next_obs: np.ndarray, act: np.ndarray, rew: np.ndarray, done: np.ndarray,
             timeout: np.ndarray, real: np.ndarray) -> tuple[np.ndarray, ...] | None:
        terminal = done & ~timeout
        if self.n == 1:  # nothing to fold: rows go straight through
            r = np.flatnonzero(real)
            if r.size == 0:
                return None
            return (obs[r], next_obs[r], act[r], rew[r].astype(np.float32), terminal[r].astype(np.float32),
                    np.full(r.size, self.gamma, dtype=np.float32))
        slots = np.flatnonzero(real)
        pos = self.count[slots]
        self.obs[pos, slots] = obs[slots]
        self.act[pos, slots] = act[slots]
        self.ret[pos, slots] = 0.0
        self.k[pos, slots] = 0
        self.count[slots] += 1
        open_ = np.arange(self.n)[:, None] < self.count[None, :]
        fold = open_ & real[None, :]
        self.ret += np.where(fold, self._powers[self.k] * rew[None, :], 0.0)
        self.k += fold
        ended = real & done
        full = real & ~done & (self.count == self.n)
        emit = open_ & ended[None, :]  # every open entry of a finished episode
        emit[0] |= full  # the oldest entry of a full queue
        j, e = np.nonzero(emit)
        if e.size == 0:
            return None
        order = np.lexsort((j, e))  # by slot, then age
        j, e = j[order], e[order]
        rows = (self.obs[j, e], next_obs[e], self.act[j, e], self.ret[j, e].astype(np.float32),
                terminal[e].astype(np.float32), self._powers[self.k[j, e]].astype(np.float32))
        self.count[ended] = 0
        if full.any():  # drop the emitted oldest entry: shift the queue left by one
            f = np.flatnonzero(full)
            for arr in (self.obs, self.act, self.ret, self.k):
                arr[:-1, f] = arr[1:, f]
            self.count[f] -= 1
        return rows
