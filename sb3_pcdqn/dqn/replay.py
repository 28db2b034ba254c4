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
from sb3_pcdqn.dqn.heads import Batch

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
            self._flat_nodes = self.nodes.reshape(-1)
            self._offsets = (np.arange(len(buffers), dtype=np.int64) * self.nodes.shape[1])[:, None]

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
        flat = self._flat_nodes
        offsets = self._offsets[:, 0][seed_of]
        node = self.leaf0 + where
        flat[offsets + node] = values
        for _ in range(self.levels):
            node = node >> 1
            flat[offsets + node] = flat[offsets + 2 * node] + flat[offsets + 2 * node + 1]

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
        if self.trees is None:
            indices = np.stack([self.buffers[r].rng.integers(0, int(size), size=batch_size)
                                for r, size in zip(rows, sizes)])
            weights = np.ones(indices.shape, dtype=np.float32)
        else:
            indices, probs = self._proportional(rows, batch_size, sizes)
            raw = (sizes[:, None] * probs) ** (-np.asarray(betas, dtype=np.float64)[:, None])
            weights = (raw / raw.max(axis=1, keepdims=True)).astype(np.float32)
        return self._batch(rows, indices, weights), indices

    def _proportional(self, rows: list[int], batch_size: int, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each buffer's ``_sample_proportional``, the descent through the trees done for all rows at once."""
        assert self.trees is not None
        top, lines = self.top, np.asarray(rows)[:, None]
        prefix = np.cumsum(self.nodes[lines, np.arange(top, 2 * top)], axis=1)
        totals = prefix[:, -1]
        draws = np.empty((len(rows), batch_size))
        for i, r in enumerate(rows):
            self.buffers[r].rng.random(out=draws[i])
        mass = (np.arange(batch_size) + draws) * (totals / batch_size)[:, None]
        u = np.minimum(mass, np.nextafter(totals, 0.0)[:, None])
        first = np.empty(u.shape, dtype=np.int64)
        for i in range(len(rows)):
            first[i] = np.searchsorted(prefix[i], u[i], side="right")
        np.minimum(first, top - 1, out=first)
        u = u - (prefix[np.arange(len(rows))[:, None], first] - self.nodes[lines, top + first])
        np.maximum(u, 0.0, out=u)
        node = top + first
        flat, offsets = self._flat_nodes, self._offsets[rows]
        for _ in range(self.levels):
            left = 2 * node
            left_sum = flat[offsets + left]
            right = u >= left_sum
            u -= left_sum * right
            node = left + right
        indices = node - self.leaf0
        priorities = flat[offsets + self.leaf0 + indices]
        bad = (priorities <= 0.0) | (indices >= sizes[:, None])
        for i in np.flatnonzero(bad.any(axis=1)).tolist():  # rare: the buffer's own redraws, from its own generator
            tree = self.trees[rows[i]]
            assert tree is not None
            for _ in range(64):
                wrong = bad[i]
                if not wrong.any():
                    break
                draws_again = self.buffers[rows[i]].rng.random(int(wrong.sum())) * totals[i]
                indices[i, wrong] = tree.find(draws_again, prefix[i])
                priorities[i] = tree.get(indices[i])
                bad[i] = (priorities[i] <= 0.0) | (indices[i] >= sizes[i])
        return indices, priorities / totals[:, None]

    def _batch(self, rows: list[int], indices: np.ndarray, weights: np.ndarray) -> Batch:
        a, (S, B) = self.arrays, indices.shape
        flat = (np.asarray(rows, dtype=np.int64)[:, None] * self.buffers[0].buffer_size + indices).reshape(-1)
        scalars = np.empty((S, B, 4), dtype=np.float32)
        scalars[..., 0] = a["rewards"].reshape(-1).take(flat).reshape(S, B)
        scalars[..., 1] = a["dones"].reshape(-1).take(flat).reshape(S, B)
        scalars[..., 2] = a["discounts"].reshape(-1).take(flat).reshape(S, B)
        scalars[..., 3] = weights
        columns = th.as_tensor(scalars, device=self.device)

        def rows_of(name: str) -> th.Tensor:
            array = a[name]
            taken = array.reshape(-1, *array.shape[2:]).take(flat, axis=0)
            return th.as_tensor(taken.reshape(S, B, *array.shape[2:]), device=self.device)

        return Batch(rows_of("observations"), rows_of("actions"), rows_of("next_observations"),
                     columns[..., 0:1], columns[..., 1:2], columns[..., 2:3], columns[..., 3:4])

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
        flat, offsets = self._flat_nodes, self._offsets[rows]
        node = self.leaf0 + np.asarray(indices, dtype=np.int64)
        flat[offsets + node] = priorities
        for _ in range(self.levels):
            node >>= 1
            flat[offsets + node] = flat[offsets + 2 * node] + flat[offsets + 2 * node + 1]
        peaks = priorities.max(axis=1)
        for i, r in enumerate(rows):
            buffer = self.buffers[r]
            buffer.max_priority = max(buffer.max_priority, float(peaks[i]))
            buffer.tree.changed()  # type: ignore[union-attr]
