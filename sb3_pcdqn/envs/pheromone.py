"""The digital pheromone medium (paper section 3.2, eq. 6-10), batched over K worlds.

``eps`` has shape (K, size, size): one node per cell, indexed ``eps[world, y, x]``; it is a read-only
view (write levels by hand with :meth:`PheromoneField.set_levels`).

One update, :meth:`PheromoneField.step`, turns eps(t) into eps(t+1); both branches read eps(t):

- nodes in D(t) (the nodes passed to :meth:`PheromoneField.deposit` since the last step), eq. 10:
  ``eps_j(t+1) = eps_j(t) + eps_0`` (once per node, however many deposits name it);
- every other node, eq. 9: ``eps_i(t+1) = (eps_i(t) + kappa * sum of eps(t) over its 4 neighbours)
  * (1 - rho)``, neighbours up, down, left and right, none outside the field;
- then every node is clipped to [eps_min, eps_max].

Attractor selection, :meth:`PheromoneField.select_attractors`: the candidates of an agent at node i
are the nodes j with Euclidean distance d_ij <= sense_range and eps_j > eps_min (the agent's own node
included). With D the Gaussian of eq. 8 on d / sense_range, rule ``"argmax"`` (eq. 7) takes the
candidate with the largest D(d_ij) * eps_j, ties to the lowest (y, x); rule ``"proportional"`` draws j
with probability D(d_ij) * eps_j / sum over candidates (eq. 6).

The medium in full, and where it departs from the paper's text: docs/environment.md, Pheromone medium.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_pcdqn.envs.config import ATTRACTOR_RULES


def gaussian_d(d: np.ndarray | float, sense_range: float, a: float = 1.0, b: float = 0.0,
               c: float = 0.25) -> np.ndarray:
    """Eq. 8 on the normalised distance: ``a * exp(-(d / sense_range - b)**2 / (2 c**2))``."""
    if c <= 0:
        raise ValueError(f"c must be a number in (0, inf), got {c!r}")
    u = np.asarray(d, dtype=np.float64) / sense_range - b
    return a * np.exp(-(u * u) / (2.0 * c * c))


class PheromoneField:
    """Pheromone levels of K worlds, with deposit (eq. 10), evaporation + diffusion (eq. 9) and attractors.

    :param n_worlds: K.
    :param size: side of the field.
    :param rho: evaporation rate, in (0, 1].
    :param kappa: share of each of the 4 neighbours' level that diffuses into a node.
    :param eps_0: amount deposited per node of D(t).
    :param eps_min: lower bound; nodes above it are attractor candidates.
    :param eps_max: upper bound.
    :param sense_range: radius of the candidate disc (Euclidean, in cells).
    :param a, b, c: the Gaussian D of eq. 8 on distance / sense_range.
    :param rule: ``"argmax"`` (eq. 7) or ``"proportional"`` (eq. 6).
    :param seed: seeds the generator used by the proportional rule when no uniforms are given.
    """

    def __init__(self, n_worlds: int, size: int, *, rho: float, kappa: float = 0.05, eps_0: float = 1.0,
                 eps_min: float = 0.0, eps_max: float = 10.0, sense_range: int = 5, a: float = 1.0,
                 b: float = 0.0, c: float = 0.25, rule: str = "argmax", seed: int | None = None) -> None:
        if not 0.0 < rho <= 1.0:
            raise ValueError(f"rho must be a number in (0, 1], got {rho!r}")
        if not 0.0 <= kappa <= 1.0:
            raise ValueError(f"kappa must be a number in [0, 1], got {kappa!r}")
        if not 0.0 <= eps_min < eps_max:
            raise ValueError(f"eps_min, eps_max must satisfy 0 <= eps_min < eps_max, got {eps_min!r}, {eps_max!r}")
        if not 0.0 < eps_0 <= eps_max:
            raise ValueError(f"eps_0 must be a number in (0, eps_max], got {eps_0!r}")
        if rule not in ATTRACTOR_RULES:
            raise ValueError(f"rule must be one of {', '.join(map(repr, ATTRACTOR_RULES))}, got {rule!r}")
        if c <= 0:
            raise ValueError(f"c must be a number in (0, inf), got {c!r}")
        self.n_worlds, self.size, self.sense_range = int(n_worlds), int(size), int(sense_range)
        self.rho, self.kappa, self.eps_0 = float(rho), float(kappa), float(eps_0)
        self.eps_min, self.eps_max, self.rule = float(eps_min), float(eps_max), rule
        self.a, self.b, self.c = float(a), float(b), float(c)
        K, S, R = self.n_worlds, self.size, self.sense_range
        self.P = P = S + 2 * R
        # padded by R nodes of eps_min (never candidates); eps is the interior view
        self._pad = np.full((K, P, P), self.eps_min, dtype=np.float64)
        self._pad_flat = self._pad.reshape(-1)
        self._eps = self._pad[:, R : R + S, R : R + S]
        self.eps = self._pad[:, R : R + S, R : R + S]  # the public, read-only view
        self.eps.flags.writeable = False
        self._nb = np.empty((K, S, S), dtype=np.float64)
        self._world_base = (np.arange(K) * P * P).astype(np.int64)
        # candidate disc, ordered by (dy, dx) so that argmax's first hit is the lowest (y, x)
        dy, dx = np.mgrid[-R : R + 1, -R : R + 1]
        inside = dx * dx + dy * dy <= R * R
        self._disc_dx, self._disc_dy = dx[inside].astype(np.int64), dy[inside].astype(np.int64)
        self._disc = self._disc_dy * P + self._disc_dx
        self._disc_d = gaussian_d(np.hypot(self._disc_dx, self._disc_dy), R, self.a, self.b, self.c)
        # a world whose field is eps_min everywhere stays so when no deposit lands, if eps_min is a fixed
        # point of eq. 9 + clipping; such worlds are skipped (an exact shortcut)
        self._uniform_fixed = self.eps_min == 0.0 or (1.0 + 4.0 * self.kappa) * (1.0 - self.rho) <= 1.0
        self._live = np.full(K, not self._uniform_fixed)
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._rng = np.random.default_rng(seed)

    # ------------------------------------------------------------------ updates
    def set_levels(self, index: Any, values: Any) -> None:
        """Write levels by hand: ``set_levels(np.s_[w, y, x], v)`` does ``eps[w, y, x] = v``.

        ``eps`` itself is read-only, so that every write goes through here and the field knows which
        worlds hold pheromone (worlds at eps_min everywhere are skipped by :meth:`step`).
        """
        self._eps[index] = values
        self._live = np.logical_or((self._eps > self.eps_min).any(axis=(1, 2)), not self._uniform_fixed)

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Set the given worlds' fields (all when None) to eps_min everywhere and drop pending deposits there."""
        sel = slice(None) if worlds is None else np.asarray(worlds)
        self._eps[sel] = self.eps_min
        self._live[sel] = not self._uniform_fixed
        if worlds is None:
            self._pending.clear()
        elif self._pending:
            keep = []
            for w, y, x in self._pending:
                m = ~np.isin(w, worlds)
                keep.append((w[m], y[m], x[m]))
            self._pending = keep

    def deposit(self, worlds: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
        """Add nodes (world, x, y) to D(t); the next :meth:`step` deposits eps_0 on each once (eq. 10)."""
        w = np.asarray(worlds, dtype=np.int64).reshape(-1)
        xs = np.asarray(x, dtype=np.int64).reshape(-1)
        ys = np.asarray(y, dtype=np.int64).reshape(-1)
        if w.size:
            self._pending.append((w, ys, xs))
            self._live[w] = True

    def step(self) -> None:
        """eps(t) -> eps(t+1): eq. 10 on the nodes of D(t), eq. 9 on the others, then clip."""
        if self._pending:
            dw, dy, dx = (np.concatenate(parts) for parts in zip(*self._pending))
            self._pending = []
        else:
            dw = dy = dx = np.zeros(0, dtype=np.int64)
        eps = self._eps
        deposited = eps[dw, dy, dx] + self.eps_0  # eq. 10 reads eps(t)
        live = np.flatnonzero(self._live)
        if live.size == 0:
            return
        if live.size == self.n_worlds:
            self._evaporate(eps, self._nb)
        else:
            field = eps[live]
            self._evaporate(field, np.empty_like(field))
            eps[live] = field
        eps[dw, dy, dx] = np.minimum(deposited, self.eps_max)

    def _evaporate(self, eps: np.ndarray, nb: np.ndarray) -> None:
        """In place on ``eps`` (n, S, S): eq. 9 then clipping; ``nb`` is scratch of the same shape."""
        nb[:, 0, :] = 0.0
        nb[:, 1:, :] = eps[:, :-1, :]
        nb[:, :-1, :] += eps[:, 1:, :]
        nb[:, :, 1:] += eps[:, :, :-1]
        nb[:, :, :-1] += eps[:, :, 1:]
        nb *= self.kappa
        nb += eps
        nb *= 1.0 - self.rho
        np.clip(nb, self.eps_min, self.eps_max, out=eps)

    # ------------------------------------------------------------------ reading
    def patch(self, x: np.ndarray, y: np.ndarray, radius: int, worlds: np.ndarray | None = None) -> np.ndarray:
        """Levels on the (2 radius + 1)^2 nodes around every agent at (x, y), shaped (K', N, cells).

        Node (x + dx, y + dy) is at index (dy + radius) * (2 radius + 1) + (dx + radius); nodes off the field
        read eps_min. ``x``, ``y`` are (K', N) for the given worlds (all when None); radius <= sense_range.
        """
        if not 0 <= radius <= self.sense_range:
            raise ValueError(f"radius must be an integer in [0, sense_range={self.sense_range}], got {radius!r}")
        R, P = self.sense_range, self.P
        base = self._world_base if worlds is None else self._world_base[np.asarray(worlds)]
        side = np.arange(-radius, radius + 1, dtype=np.int64)
        offsets = (side[:, None] * P + side[None, :]).reshape(-1)
        cells = base[:, None] + (np.asarray(y, dtype=np.int64) + R) * P + (np.asarray(x, dtype=np.int64) + R)
        return self._pad_flat[cells[..., None] + offsets]

    # ------------------------------------------------------------------ attractors
    def select_attractors(self, x: np.ndarray, y: np.ndarray, mask: np.ndarray | None = None,
                          uniforms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Attractor of every agent at (x, y), arrays shaped (K, N).

        :param mask: (K, N) agents to serve (others get no attractor); all when None.
        :param uniforms: (K, N) numbers in [0, 1) for the proportional rule; drawn from the field's
            own generator when None.
        :return: attractor x, attractor y, its level eps_j, and whether the agent has one.
        """
        R, P = self.sense_range, self.P
        x = np.asarray(x, dtype=np.int64)
        y = np.asarray(y, dtype=np.int64)
        shape = x.shape
        ax = np.zeros(shape, dtype=np.int64)
        ay = np.zeros(shape, dtype=np.int64)
        level = np.zeros(shape, dtype=np.float64)
        has = np.zeros(shape, dtype=bool)
        serve = self._live[:, None] if mask is None else (mask & self._live[:, None])
        serve = np.broadcast_to(serve, shape)
        if not serve.any():
            return ax, ay, level, has
        w, k = np.nonzero(serve)
        cells = self._world_base[w] + (y[w, k] + R) * P + (x[w, k] + R)
        vals = self._pad_flat[cells[:, None] + self._disc[None, :]]  # (n, C)
        valid = vals > self.eps_min
        score = np.where(valid, vals * self._disc_d, -1.0)
        found = valid.any(axis=1)
        choice = score.argmax(axis=1)
        if self.rule == "proportional":
            u = self._rng.random(w.size) if uniforms is None else np.asarray(uniforms, dtype=np.float64)[w, k]
            weights = np.where(valid, vals * self._disc_d, 0.0)
            cum = np.cumsum(weights, axis=1)
            total = cum[:, -1]
            drawn = np.minimum((cum <= (u * total)[:, None]).sum(axis=1), weights.shape[1] - 1)
            choice = np.where(total > 0.0, drawn, choice)  # all weights underflowed: fall back to eq. 7
        rows = np.arange(w.size)
        found_w, found_k = w[found], k[found]
        ax[found_w, found_k] = x[found_w, found_k] + self._disc_dx[choice[found]]
        ay[found_w, found_k] = y[found_w, found_k] + self._disc_dy[choice[found]]
        level[found_w, found_k] = vals[rows[found], choice[found]]
        has[found_w, found_k] = True
        return ax, ay, level, has
