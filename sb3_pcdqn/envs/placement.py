"""Where a field's starts and targets can go: the draws of one layout attempt, and the feasibility check.

A :class:`Placement` holds what laying out a field needs from its config alone (no world arrays):
the field's side, the agents, their targets and the least start distance. It draws whole attempts
(:meth:`Placement.draw_agents`) and target sets (:meth:`Placement.draw_targets`), counts the cells too
near a target (:meth:`Placement.near_count`), and decides once how the core draws starts: whole
layouts by rejection, or one start at a time on crowded fields, or not at all (a
:class:`~sb3_pcdqn.errors.SettingError` naming ``min_start_distance``). :func:`placement` caches one per
config, so checking a config's layout (:func:`check_placement`) builds no world, and the core that
later lays the field out reuses the same object. The rules: docs/environment.md, Field and placement.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sb3_pcdqn.envs import _rng
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.errors import SettingError

MIN_ACCEPT_RATE = 0.05
"""The least share of attempts that must succeed: of whole layouts for rejection, of single starts for
drawing one by one."""
PROBE_ATTEMPTS = 512  # attempts drawn to measure the acceptance rates (a fixed stream: the same answer every time)


class Placement:
    """The layout geometry of one config; raises ``SettingError`` for a field whose starts almost never fit.

    ``one_by_one``: starts are drawn one at a time (the field is too crowded for whole-layout
    rejection); ``attempts_per_round``: attempts drawn together per pending layout, sized so that
    about 99% of layouts finish in one round.
    """

    def __init__(self, config: MinefieldConfig) -> None:
        self.config = config
        self.S, self.N, self.T = config.size, config.n_agents, config.n_targets
        self.distance = config.min_start_distance
        self.agent_target = np.arange(self.N) % self.T  # agent i heads for target i mod T
        self.one_by_one, self.attempts_per_round = self._mode()

    def _mode(self) -> tuple[bool, int]:
        """Whole layouts are redrawn while at least 5% of them are valid (exactly uniform over valid
        layouts). Below that (large teams on small fields) each start that violates the distance or
        clashes is redrawn on its own; that mode in turn needs at least 5% of single draws to fit."""
        probe = _rng.hash_keys(0x5EED, np.arange(PROBE_ATTEMPTS, dtype=np.int64))
        rate = float(self.draw_agents(probe)[-1].mean())
        if rate < MIN_ACCEPT_RATE:
            targets, fits = self.draw_targets(probe)
            own = targets[:, self.agent_target[0]]
            cells = self.S * self.S
            far = (cells - self.near_count(own)[fits]).sum() / (fits.sum() * cells) if fits.any() else 0.0
            single = float(far) - (self.N + self.T) / (self.S * self.S)
            if fits.mean() < MIN_ACCEPT_RATE or single < MIN_ACCEPT_RATE:
                c = self.config
                raise SettingError(
                    f"min_start_distance={c.min_start_distance} cannot be met reliably on a {c.size}x{c.size} "
                    f"field with {c.n_agents} agents and {c.n_targets} targets ({max(single, 0.0):.1%} of "
                    f"single placements succeed; at least {MIN_ACCEPT_RATE:.0%} needed): lower min_start_distance",
                    keys=("min_start_distance", "size", "n_agents", "n_targets"), relational=True)
            return True, int(np.clip(np.ceil(np.log(0.01) / np.log(1.0 - fits.mean() + 1e-12)), 1, 64))
        per_round = np.log(0.01) / np.log(1.0 - rate) if rate < 1.0 else 1.0
        return False, int(np.clip(np.ceil(per_round), 1, 64))

    def draw_agents(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One attempt per key at starts (B, N) and targets (B, T) as flat cells, and whether it is valid.

        Valid: all N + T cells distinct and every start at least min_start_distance (Chebyshev)
        from its agent's target.
        """
        S, N = self.S, self.N
        cells = (_rng.hash_seq(keys, N + self.T) >> np.uint64(1)) % np.uint64(S * S)
        cells = cells.astype(np.int64)
        starts, targets = cells[:, :N], cells[:, N:]
        ordered = np.sort(cells, axis=1)
        distinct = (ordered[:, 1:] != ordered[:, :-1]).all(axis=1)
        own = targets[:, self.agent_target]
        cheb = np.maximum(np.abs(starts % S - own % S), np.abs(starts // S - own // S))
        ok = distinct & (cheb >= self.distance).all(axis=1)
        return starts, targets, ok

    def draw_targets(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, T) distinct target cells per key, uniformly drawn, and whether each set leaves every
        target at least as many free cells at min_start_distance as agents head for it."""
        S, T = self.S, self.T
        targets = np.argpartition(_rng.hash_seq(keys, S * S), T - 1, axis=1)[:, :T]
        room = S * S - self.near_count(targets) - T  # targets may fall in the ring
        need = np.bincount(self.agent_target, minlength=T)
        return targets, np.asarray((room >= need[None, :]).all(axis=1))

    def near_count(self, cells: np.ndarray) -> np.ndarray:
        """For each flat cell of ``cells`` (any shape), how many cells are nearer to it than
        min_start_distance (Chebyshev): a square around it, cut by the field's edge."""
        S, d = self.S, self.distance
        x, y = cells % S, cells // S
        wide = np.minimum(x + d - 1, S - 1) - np.maximum(x - d + 1, 0) + 1
        high = np.minimum(y + d - 1, S - 1) - np.maximum(y - d + 1, 0) + 1
        return np.maximum(wide, 0) * np.maximum(high, 0)


@lru_cache(maxsize=256)
def placement(config: MinefieldConfig) -> Placement:
    """The :class:`Placement` of ``config`` (one per config, cached; raises ``SettingError`` if the field
    cannot be laid out)."""
    return Placement(config)


def check_placement(config: MinefieldConfig) -> None:
    """Raise ``SettingError`` for a field too crowded to lay out (no world is built)."""
    placement(config)
