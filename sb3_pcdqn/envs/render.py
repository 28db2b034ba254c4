"""Drawing one world as an RGB array: field, mines, targets, agents and the pheromone level."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sb3_pcdqn.envs.sim import MinefieldSim

_BACKGROUND = np.array([245, 245, 240], dtype=np.float64)
_PHEROMONE = np.array([70, 120, 230], dtype=np.float64)
_GRID = np.array([210, 210, 205], dtype=np.uint8)
_MINE = np.array([40, 40, 40], dtype=np.uint8)
_TARGET = np.array([40, 170, 70], dtype=np.uint8)
_AGENTS = np.array(
    [[228, 26, 28], [255, 127, 0], [152, 78, 163], [166, 86, 40], [247, 129, 191], [0, 150, 150],
     [200, 180, 0], [100, 100, 100]],
    dtype=np.uint8,
)


def render_world(sim: MinefieldSim, world: int = 0, cell: int = 16) -> np.ndarray:
    """(size * cell, size * cell, 3) uint8 image of ``world``, north up.

    Pheromone shades the background blue by sqrt(eps / eps_max); mines are dark squares, agents on
    the field coloured discs (agent i gets colour i mod 8), targets rings: green for a shared target,
    else in the colour of the first agent heading for it.
    """
    core, S = sim.core, sim.config.size
    level = np.zeros((S, S))
    if sim.field is not None:
        level = np.sqrt(np.clip(sim.field.eps[world] / sim.config.eps_max, 0.0, 1.0))  # faint traces show
    rgb = _BACKGROUND[None, None] * (1 - level[..., None]) + _PHEROMONE[None, None] * level[..., None]
    img = np.repeat(np.repeat(rgb[::-1], cell, axis=0), cell, axis=1).astype(np.uint8)  # row 0 = north
    img[::cell, :] = _GRID
    img[:, ::cell] = _GRID
    yy, xx = np.mgrid[0:cell, 0:cell]
    r = np.hypot(yy - (cell - 1) / 2, xx - (cell - 1) / 2)
    square = (np.abs(yy - (cell - 1) / 2) <= cell * 0.35) & (np.abs(xx - (cell - 1) / 2) <= cell * 0.35)
    ring = (r <= cell * 0.45) & (r >= cell * 0.3)
    disc = r <= cell * 0.33

    def paint(x: int, y: int, mask: np.ndarray, colour: np.ndarray) -> None:
        row, col = (S - 1 - y) * cell, x * cell
        img[row : row + cell, col : col + cell][mask] = colour

    for x, y in zip(core.mine_x[world].tolist(), core.mine_y[world].tolist()):
        if x >= 0:
            paint(x, y, square, _MINE)
    several = core.T > 1  # one target per group: ring in the colour of agent j (target j's first agent)
    for j, (x, y) in enumerate(zip(core.target_x[world].tolist(), core.target_y[world].tolist())):
        paint(x, y, ring, _AGENTS[j % len(_AGENTS)] if several else _TARGET)
    for k in np.flatnonzero(core.active[world]).tolist():
        paint(int(core.x[world, k]), int(core.y[world, k]), disc, _AGENTS[k % len(_AGENTS)])
    return img
