"""Flat replay storage with proportional prioritized replay (Schaul et al. 2016) and n-step returns.

Transitions from every VecEnv slot are stored flat, one row each, in arrival order; ``buffer_size``
counts transitions (not steps x slots). Padding transitions (``infos[i]["padding"]``) are never stored.

Prioritized mode (the proportional variant):

- priority p_i = (|delta_i| + prio_eps) ** alpha; a new transition gets the running max priority;
- sampling P(i) = p_i / sum_k p_k, stratified: draw j of a batch of B falls in the j-th of B equal
  segments of the cumulative sum (Schaul et al., appendix B.2.1);
- importance weights w_i = (N * P(i)) ** -beta, divided by the batch's largest weight;
- one sum tree in a single numpy array; a sample (search and gather) and a priority update are one
  compiled loop each over the batch (numba: :mod:`sb3_pcdqn.dqn.sumtree`, :mod:`sb3_pcdqn.dqn.gather`),
  in the arithmetic of the plain numpy implementation they replaced (tests/test_buffer_exact.py).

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
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_pcdqn.dqn.gather import draw_rows, gather_rows
from sb3_pcdqn.dqn.sumtree import ROW0, SumTree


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


_CPU = th.device("cpu")


def importance_weights(scaled: np.ndarray, beta: float) -> np.ndarray:
    """w_i = (size * P(i)) ** -beta / max_j w_j from ``scaled`` = size * P(i), in place (in-place ``**`` has the
    special cases of ``**``)."""
    scaled **= -beta
    scaled /= np.maximum.reduce(scaled)
    return scaled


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

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: th.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, prioritized: bool = True, alpha: float = 0.6,
                 prio_eps: float = 1e-6, n_steps: int = 1, gamma: float = 0.99, seed: int | None = None) -> None:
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
            obs, next_obs, actions, rewards, dones, discounts = (a[-C:] for a in (obs, next_obs, actions, rewards,
                                                                                  dones, discounts))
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
        if env is not None:
            indices, probs = self._sample_proportional(batch_size)
            return self._get_samples(indices, env, importance_weights(probs * size, beta))
        tree, B = self.tree, batch_size
        indices, scaled = np.empty((1, B), np.int64), np.empty((1, B))
        obs, next_obs, actions, scalars = self._outputs(B)
        obs_rows, next_obs_rows, storage = obs.reshape(B, -1), next_obs.reshape(B, -1), self._storage()
        bad = draw_rows(tree.nodes[None], ROW0, tree.running_sum()[None], tree.top, tree.levels_below_top,
                        tree.leaf0, self.rng.random(B)[None], np.array((size,)), self.buffer_size, *storage, indices,
                        scaled, obs_rows, next_obs_rows, actions, scalars)
        indices, scaled = indices[0], scaled[0]
        if bad:  # rare: draw those again, then gather every row
            indices, probs = self.redraw(indices, size)
            gather_rows(*storage, indices, obs_rows, next_obs_rows, actions, scalars)
            scaled = probs * size
        scalars[:, 3] = importance_weights(scaled, beta)
        return self._tensors(obs, next_obs, actions, scalars, indices)

    def _storage(self) -> tuple[np.ndarray, ...]:
        """The storage as :func:`gather_rows` reads it: (C, D) observations and next observations, the rest as is."""
        C = self.buffer_size
        return (self.observations.reshape(C, -1), self.next_observations.reshape(C, -1), self.actions, self.rewards,
                self.dones, self.discounts)

    def _outputs(self, B: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """New arrays for a batch of B rows: observations, next observations, actions and the (B, 4) scalars."""
        dtype = self.observations.dtype
        return (np.empty((B, *self.obs_shape), dtype), np.empty((B, *self.obs_shape), dtype),
                np.empty((B, 1), np.int64), np.empty((B, 4), np.float32))

    def _tensors(self, obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray, scalars: np.ndarray,
                 indices: np.ndarray) -> PrioritizedReplayBufferSamples:
        """The samples' tensors: on the CPU the arrays themselves (no copy), else copies on the device."""
        t = th.from_numpy if self.device == _CPU else self.to_torch
        return PrioritizedReplayBufferSamples(t(obs), t(actions), t(next_obs), t(scalars[:, 1:2]), t(scalars[:, 0:1]),
                                              t(scalars[:, 2:3]), t(scalars[:, 3:4]), indices)

    def _sample_proportional(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """For each j < B the leaf of mass (j + U_j) * total / B (kept below the total), leaves that hold no row
        drawn again (up to 64 times): the indices and their probabilities P(i) = p_i / total. (The path with a
        ``VecNormalize``; :meth:`sample` otherwise draws and gathers in one pass, with the same numbers.)"""
        tree, size = self.tree, self.size()
        assert tree is not None
        total = tree.total
        mass = (self.rng.random(batch_size) + np.arange(batch_size)) * (total / batch_size)
        np.minimum(mass, math.nextafter(total, 0.0), out=mass)
        return self.redraw(tree.find(mass), size)

    def redraw(self, indices: np.ndarray, size: int, prefix: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Draw again (up to 64 times, uniformly over the mass, from this buffer's generator) the ``indices`` that
        hold no row (priority 0, or >= ``size``): the indices and their probabilities p / total. ``prefix``: the
        tree's running sum where the caller has it."""
        tree = self.tree
        assert tree is not None
        prefix = tree.running_sum() if prefix is None else prefix
        total, priorities = float(prefix[-1]), tree.get(indices)
        bad = (priorities <= 0.0) | (indices >= size)
        for _ in range(64):  # rounding at a segment edge can reach an empty leaf: draw those again
            if not bad.any():
                break
            indices[bad] = tree.find(self.rng.random(int(bad.sum())) * total, prefix)
            priorities = tree.get(indices)
            bad = (priorities <= 0.0) | (indices >= size)
        return indices, priorities / total

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None,  # type: ignore[override]
                     weights: np.ndarray | None = None) -> PrioritizedReplayBufferSamples:
        """Rows ``batch_inds`` as tensors on the device with IS ``weights`` (1 if None), normalised by ``env``;
        the per-row scalars travel as one (B, 4) float32 array, each a (B, 1) view (no copy on the CPU)."""
        B = len(batch_inds)
        obs, next_obs, actions, scalars = self._outputs(B)
        gather_rows(*self._storage(), np.asarray(batch_inds, np.int64).reshape(-1), obs.reshape(B, -1),
                    next_obs.reshape(B, -1), actions, scalars)
        scalars[:, 3] = 1.0 if weights is None else weights
        if env is not None:
            obs, next_obs = self._normalize_obs(obs, env), self._normalize_obs(next_obs, env)  # type: ignore[assignment]
            scalars[:, 0] = self._normalize_reward(scalars[:, 0], env)
        return self._tensors(obs, next_obs, actions, scalars, batch_inds)

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Set p_i = (|delta_i| + prio_eps) ** alpha for the sampled rows (no-op in uniform mode)."""
        if self.tree is None:
            return
        td = np.abs(np.asarray(td_errors).reshape(-1), dtype=np.float64)
        priorities = td + self.prio_eps
        priorities **= self.alpha
        peak = np.maximum.reduce(priorities)  # NaN or inf if a |td| is (alpha > 0; max propagates both)
        if (not peak < math.inf or self.alpha == 0.0) and not (finite := np.isfinite(td)).all():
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
