"""Drawing worlds: one world as an RGB array (field, mines, targets, agents, pheromone level), and an
animated GIF of trials of one world of a VecEnv (the agents' paths and crashes on top, a caption).

This is the one place that draws the minefield; ``MinefieldVecEnv.render`` and ``sb3-pcdqn evaluate
--gif`` both draw through it.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from sb3_pcdqn.envs.core import OUTCOMES
from sb3_pcdqn.envs.records import TrialRecord, finished_trials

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


SHADE_DECADES = 6
"""Decades of pheromone level the blue shade spans: eps_max is full blue, eps_max / 10**6 barely tinted."""


def pheromone_shade(eps: np.ndarray, eps_min: float, eps_max: float) -> np.ndarray:
    """The share of blue of each node: ``1 + log10(eps / eps_max) / SHADE_DECADES``, clipped to [0, 1], and 0
    at eps_min or below. On a log scale, because every level above eps_min makes a node an attractor
    candidate: the faint tails that diffusion spreads steer agents as surely as the mark itself."""
    eps = np.asarray(eps, dtype=np.float64)
    above = eps > eps_min
    with np.errstate(divide="ignore"):
        shade = 1.0 + np.log10(np.where(above, eps, 1.0) / eps_max) / SHADE_DECADES
    return np.where(above, np.clip(shade, 0.0, 1.0), 0.0)


def render_world(sim: MinefieldSim, world: int = 0, cell: int = 16) -> np.ndarray:
    """(size * cell, size * cell, 3) uint8 image of ``world``, north up.

    Pheromone shades the background blue by :func:`pheromone_shade` (a log scale of the level); mines
    are dark squares, agents on the field coloured discs (agent i gets colour i mod 8), targets rings:
    green for a shared target, else in the colour of the first agent heading for it.
    """
    core, S = sim.core, sim.config.size
    level = np.zeros((S, S))
    if sim.field is not None:
        level = pheromone_shade(sim.field.eps[world], sim.config.eps_min, sim.config.eps_max)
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


# ---------------------------------------------------------------------------- the GIF of trials
GIF_TRIALS = 3
"""Trials of one world drawn in a GIF (fewer when fewer are given)."""
GIF_MAX_FRAMES = 600
"""Most frames of a GIF (fewer for large fields, see :data:`GIF_MAX_PIXELS`)."""
GIF_MAX_PIXELS = 1 << 26
"""Most pixels of all frames together (held as RGB until the GIF is encoded: 192 MiB)."""
_GIF_FRAME_MS = 250  # 4 fps
_GIF_TRIAL_END_MS = 1000  # the last frame of a trial stays longer
_GIF_CELL = 24  # pixels per cell, fewer on fields wider than _GIF_MAX_SIDE pixels
_GIF_MAX_SIDE = 1024
_GIF_BANNER = 14  # pixels of the caption above each frame
_CRASHES = (OUTCOMES.index("hit_mine") + 1, OUTCOMES.index("collision") + 1)  # outcome codes marked x


class FilmedEnv(Protocol):
    """What :func:`trials_gif` steps: a VecEnv over a :class:`~sb3_pcdqn.envs.sim.MinefieldSim`
    (:class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv`, which draws through this module, is one)."""

    sim: MinefieldSim
    n_agents: int

    def reset(self, seed: int | None = None) -> Any: ...

    def step(self, actions: np.ndarray) -> Any: ...


class _Film:
    """The frames of one world of a VecEnv: the field, the paths of its agents, a caption."""

    def __init__(self, env: FilmedEnv, world: int) -> None:
        self.sim, self.world, S = env.sim, world, env.sim.config.size
        self.cell = c = max(2, min(_GIF_CELL, _GIF_MAX_SIDE // S))
        self.size = (S * c, S * c)
        self.max_frames = max(2, min(GIF_MAX_FRAMES, GIF_MAX_PIXELS // (S * c * (S * c + _GIF_BANNER))))
        self.frames: list[Any] = []
        self.durations: list[int] = []
        self.n_agents = env.n_agents
        self.start_trial()

    @property
    def full(self) -> bool:
        return len(self.frames) >= self.max_frames

    def start_trial(self) -> None:
        """Clear the paths: the next frame is the first of a trial."""
        from PIL import Image, ImageDraw

        self.overlay = Image.new("RGBA", self.size, (0, 0, 0, 0))  # paths and crash marks of this trial
        self.pen = ImageDraw.Draw(self.overlay)
        self.last: list[tuple[int, int] | None] = [None] * self.n_agents
        self.marked: set[int] = set()

    def _centre(self, xy: tuple[int, int]) -> tuple[float, float]:
        c, S = self.cell, self.sim.config.size
        return xy[0] * c + (c - 1) / 2, (S - 1 - xy[1]) * c + (c - 1) / 2

    def draw(self, caption: str, moved: np.ndarray, duration: int = _GIF_FRAME_MS) -> None:
        """The frame of the world as it is; ``moved``: its agents that were on the field before this
        step (their paths extend to their cells; those that hit a mine or collided get an x there)."""
        from PIL import Image, ImageDraw

        core, w, c = self.sim.core, self.world, self.cell
        for k in np.flatnonzero(moved).tolist():
            xy = (int(core.x[w, k]), int(core.y[w, k]))
            colour = (*(int(v) for v in _AGENTS[k % len(_AGENTS)]), 255)
            before = self.last[k]
            if before is not None:
                self.pen.line([self._centre(before), self._centre(xy)], fill=colour, width=max(2, c // 8))
            self.last[k] = xy
            if int(core.outcome[w, k]) in _CRASHES and k not in self.marked:
                (x0, y0), r = self._centre(xy), c * 0.35
                self.pen.line([(x0 - r, y0 - r), (x0 + r, y0 + r)], fill=colour, width=3)
                self.pen.line([(x0 - r, y0 + r), (x0 + r, y0 - r)], fill=colour, width=3)
                self.marked.add(k)
        field = Image.fromarray(render_world(self.sim, w, cell=c)).convert("RGBA")
        img = Image.alpha_composite(field, self.overlay).convert("RGB")
        framed = Image.new("RGB", (img.width, img.height + _GIF_BANNER), (255, 255, 255))
        framed.paste(img, (0, _GIF_BANNER))
        ImageDraw.Draw(framed).text((3, 1), caption, fill=(0, 0, 0))
        self.frames.append(framed)
        self.durations.append(duration)

    def gif(self) -> bytes:
        out = io.BytesIO()
        self.frames[0].save(out, format="GIF", save_all=True, append_images=self.frames[1:],
                            duration=self.durations, loop=0)
        return out.getvalue()


def trials_gif(act: Callable[[np.ndarray], np.ndarray], env: FilmedEnv, records: Sequence[TrialRecord],
               seed: int) -> tuple[bytes, list[dict[str, Any]]]:
    """An animated GIF of the first (up to :data:`GIF_TRIALS`) trials of one world among ``records``,
    replayed on ``env``; and the trials drawn to their end, ``{"trial", "world", "outcomes"}`` each, as
    the replay's records give them.

    :param act: the actions of a batch of observations (one row per agent slot), e.g. a policy's greedy
        ``predict(obs, deterministic=True)[0]``.
    :param env: a fresh VecEnv of the rollout's config and number of worlds; it is reset with ``seed``.
    :param records: the rollout's records (reset with ``seed``, stepped by ``act``); the world drawn is
        0 if any of them is of world 0, else the first record's.

    The replay steps the VecEnv as :func:`sb3_pcdqn.rollouts.run_trials` does (the same batches, so the
    same actions); the world's last state of each trial is drawn just before the VecEnv restarts it.
    Each frame is captioned with the trial's ``index``, its world and the step; at most
    :data:`GIF_MAX_FRAMES` frames are drawn (fewer for large fields), and a trial cut short there is
    not among those returned. A replay that does not meet ``records`` is a ``RuntimeError``.
    """
    world = 0 if any(r.world == 0 for r in records) else int(records[0].world)
    wanted = [r for r in records if r.world == world][:GIF_TRIALS]  # its first trials: world_trial 0, 1, ..
    sim, film = env.sim, _Film(env, world)
    drawn: list[dict[str, Any]] = []
    step, moved, ended = 0, sim.core.active[world].copy(), False

    def caption() -> str:
        return f"trial {wanted[len(drawn)].index}  world {world}  step {step}"

    restart = sim.next_trial

    def next_trial(worlds: np.ndarray) -> np.ndarray:  # the VecEnv restarts the worlds whose trial ended
        nonlocal ended
        if world in np.asarray(worlds).tolist():
            film.draw(caption(), moved, _GIF_TRIAL_END_MS)
            ended = True
        return restart(worlds)

    sim.next_trial = next_trial  # type: ignore[method-assign]
    obs = np.asarray(env.reset(seed=seed))
    film.draw(caption(), moved)
    while len(drawn) < len(wanted) and not film.full:
        step, moved, ended = step + 1, sim.core.active[world].copy(), False
        step_obs, _, _, infos = env.step(act(obs))
        obs = np.asarray(step_obs)
        if not ended:
            film.draw(caption(), moved)
            continue
        record = next(r for r in finished_trials(infos) if r.world == world)
        expected = wanted[len(drawn)]
        if (record.index, record.outcomes) != (expected.index, expected.outcomes):
            raise RuntimeError(f"the GIF's replay of trial {expected.index} (world {world}) ended as trial "
                               f"{record.index} with outcomes {record.outcomes}, the rollout's with "
                               f"{expected.outcomes}: the rollout is not reproducible")
        drawn.append({"trial": record.index, "world": world, "outcomes": record.outcomes})
        step = 0
        if len(drawn) < len(wanted) and not film.full:
            film.start_trial()
            film.draw(caption(), sim.core.active[world])
    return film.gif(), drawn
