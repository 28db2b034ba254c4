"""The replay buffers of S models with their storage shared: storing, sampling and priority updates for
all of them in a few array operations, each model's numbers exactly those of its own buffer.

:class:`StackedReplay` is the replay side of :class:`~sb3_pcdqn.dqn.engine.Engine`, for one model
(S = 1) as for a pack of seeds. It moves the arrays of S :class:`~sb3_pcdqn.dqn.buffers.PrioritizedReplayBuffer`
objects (observations, actions, rewards, ..., the sum trees' nodes) into (S, ...) arrays and leaves
each buffer a view of its row, so every buffer still works alone (``add``, ``sample``, saving). Its
:meth:`~StackedReplay.sample` draws from each seed's own generator, in the order the buffer's
``sample`` draws, and computes the same indices, weights and rows; :meth:`~StackedReplay.update_priorities`
writes what each buffer's ``update_priorities`` writes. The sum-tree search and update are the
buffer's (:class:`~sb3_pcdqn.dqn.buffers.SumTree`), run on all trees at once with each tree's nodes
at its own offset.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch as th

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer
from sb3_pcdqn.dqn.gather import draw_rows, gather_rows
from sb3_pcdqn.dqn.heads import Batch
from sb3_pcdqn.dqn.sumtree import running_sums, set_leaves

_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "discounts", "timeouts")


class StackedReplay:
    """S buffers of one configuration (capacity, spaces, prioritized, alpha, prio_eps) with shared storage.

    With one buffer (S = 1) nothing is moved: every call is the buffer's own (``add``, ``sample``,
    ``update_priorities``), whose results the S > 1 code reproduces bit for bit.
    """

    def __init__(self, buffers: Sequence[PrioritizedReplayBuffer]) -> None:
        first = buffers[0]
        shape = (first.buffer_size, first.obs_shape, first.prioritized, first.alpha, first.prio_eps, first.device)
        for buffer in buffers:
            if (buffer.buffer_size, buffer.obs_shape, buffer.prioritized, buffer.alpha, buffer.prio_eps,
                    buffer.device) != shape:
                raise ValueError("stacked replay buffers need the same capacity, spaces and priority settings")
        self.buffers = list(buffers)
        self.device = first.device
        self.single = first if len(buffers) == 1 else None
        if self.single is not None:
            return
        self.arrays = {}
        for name in _ARRAYS:  # zeros are mapped lazily; only the rows a buffer holds are copied
            shape, dtype = getattr(first, name).shape, getattr(first, name).dtype
            self.arrays[name] = np.zeros((len(buffers), *shape), dtype=dtype)
        for row, buffer in enumerate(buffers):
            used = buffer.size()
            for name in _ARRAYS:
                self.arrays[name][row, :used] = getattr(buffer, name)[:used]
                setattr(buffer, name, self.arrays[name][row])
        self.trees = [b.tree for b in buffers] if first.prioritized else None
        if self.trees is not None:
            self.nodes = np.stack([tree.nodes for tree in self.trees])  # type: ignore[union-attr]
            for row, tree in enumerate(self.trees):
                tree.nodes = self.nodes[row]  # type: ignore[union-attr]
            tree0 = self.trees[0]
            assert tree0 is not None
            self.leaf0, self.top, self.levels = tree0.leaf0, tree0.top, tree0.levels_below_top

    def store(self, rows: Sequence[int], obs: np.ndarray, next_obs: np.ndarray, actions: np.ndarray,
              rewards: np.ndarray, dones: np.ndarray, infos: Sequence[dict]) -> None:
        """One VecEnv step of the S models, stored as each buffer's ``add`` stores its seed's slots.

        ``obs`` ... ``infos`` cover all S x n slots (seed s: slots ``s * n .. s * n + n - 1``), and
        ``next_obs`` already holds each done slot's terminal observation (as SB3's ``_store_transition``
        passes it); only the seeds ``rows`` store. Padding slots are dropped and a timeout is not terminal.
        """
        first = self.buffers[0]
        if self.single is not None or first.n_steps != 1:  # one buffer, or n-step queues: each buffer adds its own
            n = first.n_envs
            for r in rows:
                part = slice(r * n, (r + 1) * n)
                self.buffers[r].add(obs[part], next_obs[part], actions[part], rewards[part], dones[part],
                                    list(infos[part]))
            return
        n, C = first.n_envs, first.buffer_size
        real = np.zeros(len(infos), dtype=bool)
        timeout = np.zeros(len(infos), dtype=bool)
        for r in rows:
            for i in range(r * n, (r + 1) * n):
                info = infos[i]
                if not info:
                    real[i] = True
                elif not info.get("padding"):
                    real[i] = True
                    timeout[i] = bool(first.handle_timeout_termination and info.get("TimeLimit.truncated"))
        slots = np.flatnonzero(real)
        if slots.size == 0:
            return
        seed_of = slots // n
        counts = np.bincount(seed_of, minlength=len(self.buffers))
        starts = np.array([b.pos for b in self.buffers], dtype=np.int64)
        rank = np.arange(slots.size) - np.repeat(np.cumsum(counts) - counts, counts)[: slots.size]
        where = (starts[seed_of] + rank) % C
        a = self.arrays
        a["observations"][seed_of, where] = np.asarray(obs).reshape(len(infos), -1)[slots]
        a["next_observations"][seed_of, where] = np.asarray(next_obs).reshape(len(infos), -1)[slots]
        a["actions"][seed_of, where, 0] = np.asarray(actions).reshape(-1)[slots]
        a["rewards"][seed_of, where] = np.asarray(rewards, dtype=np.float64).reshape(-1)[slots].astype(np.float32)
        done = np.asarray(dones, dtype=bool).reshape(-1)[slots]
        a["dones"][seed_of, where] = (done & ~timeout[slots]).astype(np.float32)
        a["discounts"][seed_of, where] = np.float32(first.gamma)
        if self.trees is not None:
            peaks = np.array([b.max_priority for b in self.buffers])
            self._set_leaves(seed_of, where, peaks[seed_of])
        for r in np.flatnonzero(counts).tolist():
            buffer, m = self.buffers[r], int(counts[r])
            buffer.full = buffer.full or buffer.pos + m >= C
            buffer.pos = int((buffer.pos + m) % C)
            if buffer.tree is not None:
                buffer.tree.changed()

    def _set_leaves(self, seed_of: np.ndarray, where: np.ndarray, values: np.ndarray) -> None:
        """Set leaf ``where[i]`` of tree ``seed_of[i]`` to ``values[i]`` and recompute the parents above them."""
        set_leaves(self.nodes, np.ascontiguousarray(seed_of, np.int64), np.ascontiguousarray(where, np.int64),
                   np.ascontiguousarray(values, np.float64), self.leaf0, self.levels)

    def sample(self, rows: Sequence[int], batch_size: int, betas: np.ndarray) -> tuple[Batch, np.ndarray]:
        """Minibatches of the buffers ``rows`` (beta ``betas[i]`` for ``rows[i]``): a Batch of (len(rows), B, ...)
        tensors and the (len(rows), B) buffer indices, as each buffer's ``sample`` gives them."""
        rows = list(rows)
        if not rows:
            raise ValueError("sample needs at least one row")
        if self.single is not None:
            data = self.single.sample(batch_size, beta=float(betas[0]))
            batch = Batch(*(t.unsqueeze(0) for t in (data.observations, data.actions, data.next_observations,
                                                     data.rewards, data.dones, data.discounts, data.weights)))
            return batch, data.indices[None, :]
        sizes = np.array([self.buffers[r].size() for r in rows], dtype=np.int64)
        if (sizes == 0).any():
            raise ValueError("cannot sample from an empty replay buffer")
        R, B, first = len(rows), batch_size, self.buffers[0]
        lines = np.asarray(rows, dtype=np.int64)
        obs = np.empty((R * B, *first.obs_shape), first.observations.dtype)
        next_obs, actions = np.empty_like(obs), np.empty((R * B, 1), np.int64)
        scalars = np.empty((R * B, 4), np.float32)
        outputs = (obs.reshape(R * B, -1), next_obs.reshape(R * B, -1), actions, scalars)
        storage = self._storage()

        def gather(indices: np.ndarray) -> None:  # rows ``indices`` of buffers ``rows`` into the outputs
            gather_rows(*storage, (lines[:, None] * first.buffer_size + indices).reshape(-1), *outputs)

        if self.trees is None:
            indices = np.stack([self.buffers[r].rng.integers(0, int(size), size=batch_size)
                                for r, size in zip(rows, sizes)])
            gather(indices)
            scalars[:, 3] = 1.0
        else:
            prefix = np.empty((R, self.top))
            running_sums(self.nodes, lines, self.top, prefix)
            draws = np.empty((R, B))
            for i, r in enumerate(rows):  # each seed's own generator, as its buffer's sample draws
                self.buffers[r].rng.random(out=draws[i])
            indices, scaled = np.empty((R, B), np.int64), np.empty((R, B))
            bad = draw_rows(self.nodes, lines, prefix, self.top, self.levels, self.leaf0, draws, sizes,
                            first.buffer_size, *storage, indices, scaled, *outputs)
            if bad:  # rare: each buffer's own redraws, from its own generator, then every row gathered
                for i in range(R):
                    indices[i], probs = self.buffers[rows[i]].redraw(indices[i], int(sizes[i]), prefix[i])
                    scaled[i] = sizes[i] * probs
                gather(indices)
            raw = scaled ** (-np.asarray(betas, dtype=np.float64)[:, None])  # (size * P(i)) ** -beta
            scalars[:, 3] = (raw / raw.max(axis=1, keepdims=True)).reshape(-1)
        t = th.from_numpy if self.device == th.device("cpu") else (lambda a: th.as_tensor(a, device=self.device))
        shape = (R, B)
        columns = t(scalars).view(*shape, 4)
        batch = Batch(t(obs).view(*shape, *first.obs_shape), t(actions).view(*shape, 1),
                      t(next_obs).view(*shape, *first.obs_shape), columns[..., 0:1], columns[..., 1:2],
                      columns[..., 2:3], columns[..., 3:4])
        return batch, indices

    def _storage(self) -> tuple[np.ndarray, ...]:
        """The shared storage as the row kernels read it: S x C rows."""
        a, n = self.arrays, len(self.buffers) * self.buffers[0].buffer_size
        return (a["observations"].reshape(n, -1), a["next_observations"].reshape(n, -1), a["actions"].reshape(n, 1),
                a["rewards"].reshape(n), a["dones"].reshape(n), a["discounts"].reshape(n))

    def update_priorities(self, rows: Sequence[int], indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Each buffer's ``update_priorities`` for its row of ``indices`` and ``td_errors`` ((len(rows), B))."""
        rows = list(rows)
        if self.single is not None:
            if rows:
                self.single.update_priorities(indices[0], td_errors[0])
            return
        if self.trees is None:
            return
        td = np.abs(np.asarray(td_errors, dtype=np.float64))
        if not np.isfinite(td).all():  # the buffer's own error, for the first buffer that has one
            i = int(np.flatnonzero(~np.isfinite(td).all(axis=1))[0])
            self.buffers[rows[i]].update_priorities(indices[i], td[i])
        first = self.buffers[rows[0]]
        priorities = (td + first.prio_eps) ** first.alpha
        leaves = np.asarray(indices, dtype=np.int64)
        set_leaves(self.nodes, np.repeat(np.asarray(rows, np.int64), leaves.shape[1]), leaves.reshape(-1),
                   priorities.reshape(-1), self.leaf0, self.levels)
        peaks = priorities.max(axis=1)
        for i, r in enumerate(rows):
            buffer = self.buffers[r]
            buffer.max_priority = max(buffer.max_priority, float(peaks[i]))
            buffer.tree.changed()  # type: ignore[union-attr]
