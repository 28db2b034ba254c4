"""Knobs of the Minefield Navigation Environment and its pheromone medium, validated once.

Every knob of the world and of the digital pheromone medium lives in one frozen dataclass,
:class:`MinefieldConfig`. ``validate()`` checks each knob against its allowed range and raises
``ValueError`` naming the knob and the range, so a bad value never reaches a world. The table of
every knob with its default and range is in docs/environment.md, Knobs.

The reward weights ``sigma``, ``lambda_`` and ``beta`` (eq. 12-14), the evaporation rate ``evaporation`` (rho),
the Gaussian width ``c`` and the turn and stop penalties default to the best trial of a 60-trial Optuna
study on the paper's task (``reports/tune/``: ``sb3-pcdqn tune reports/tune/tune-short.yaml --out
reports/tune --trials 60 --jobs 2``, 2 seeds x 800 training trials), rounded to 3 significant digits.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import reprlib
from dataclasses import dataclass
from typing import Any

import numpy as np

ACTION_SETS = ("compass8", "turn5")
# upper bounds that keep one world's arrays (the padded grid, the layout generator's draws over all
# size x size cells, the start placement of crowded fields) within memory; larger values are typos
MAX_SIZE = 256
MAX_AGENTS = 1024
MAX_SENSE_RANGE = 256
MAX_WORLD_CELLS = 1 << 26  # cells of all worlds' padded grids together (n_worlds x (size + 2 sense_range)^2)
MAX_PATH_CELLS = 1 << 25  # deposit="path" keeps every agent's path: n_worlds x n_agents x (max_steps + 1) cells
# the longest trial: an agent crosses the largest field (256 x 256) in at most 255 moves (Chebyshev
# distance; turn5 takes a few more to turn), and the shipped grids give 2 x size (grids/scale.yaml: 120
# steps on 64 x 64, so 512 on 256 x 256); 10000 leaves room for 20 times that, and keeps the time of one
# trial, and of every evaluation of a saved config (sb3_pcdqn/experiments/evaluate.py), bounded
MAX_STEPS = 10_000
ID_ENCODINGS = ("onehot", "scalar")
DEPOSIT_MODES = ("arrival", "trail", "path")
ATTRACTOR_RULES = ("argmax", "proportional")
ATTRACTOR_REWARDS = ("paper", "potential")
REWARDS = ("paper", "shaped")
SHAPED_MARGIN = 1e-3
"""The least margin, in units of the arrival reward (1), by which the shaped reward's two bounds must hold:
returns summed in float32 (about 7 digits) then still rank every arrival above every failure."""
TARGET_VISIBILITY = ("always", "radius", "never")
#: the paper's symbols for the knobs named otherwise (an unknown-knob error suggests the knob; tune files take them)
PAPER_SYMBOLS = {"rho": "evaporation", "kappa": "diffusion", "lambda": "lambda_"}


@dataclass(frozen=True)
class MinefieldConfig:
    """All knobs of one minefield task (world + reward + pheromone medium).

    :param size: side of the square field; cells (x, y) with 0 <= x, y < size; 2 to 256.
    :param n_agents: agents per world, 1 to 1024.
    :param n_mines: mines per world.
    :param n_targets: targets per world; agent i heads for target ``i % n_targets``.
    :param max_steps: a trial ends after this many steps (the survivors time out); 1 to 10000.
    :param sense_range: sonar ray length and radius of the attractor candidates, in cells; 1 to 256.
    :param actions: ``"compass8"`` (8 absolute moves N, NE, ..., NW) or ``"turn5"``
        (turn -90/-45/0/+45/+90 degrees, then move one cell).
    :param min_start_distance: least Chebyshev distance from a start to its agent's target.
    :param id_encoding: agent id in the observation, ``"onehot"`` over n_agents or one ``"scalar"``.
    :param turn_penalty: r_turn = -turn_penalty * (45-degree steps turned) / 4.
    :param stop_penalty: r_stop = -stop_penalty when a move left the agent on its cell.
    :param sigma: weight of r_close (eq. 12), in [0, 1].
    :param lambda_: weight of r_range (eq. 13), in [0, 1]; under ``reward="shaped"`` the scale of its
        potential, any value >= 0 that passes the shaped bounds.
    :param beta: weight of r_attractor (eq. 14), in [0, 1].
    :param pheromone: whether the view holds the pheromone medium (False is the ablation).
    :param deposit: ``"arrival"`` (targets of arriving agents), ``"trail"`` (cells of agents on the field) or
        ``"path"`` (on arrival, every cell of the path the agent walked in the trial, its start and target
        included: the return trail; docs/environment.md, Pheromone medium).
    :param evaporation: rho, the evaporation rate of eq. 9, in (0, 1].
    :param diffusion: kappa, the share each of the 4 neighbours passes on (the paper's Delta_diffuse).
    :param eps_0: pheromone deposited per node of D(t) (eq. 10).
    :param eps_min: lower bound of the pheromone level; a node is an attractor candidate above it.
    :param eps_max: upper bound of the pheromone level.
    :param gauss_a: peak of the Gaussian D (eq. 8).
    :param gauss_b: mean of the Gaussian D, on distance / sense_range.
    :param c: standard deviation of the Gaussian D, on distance / sense_range.
    :param attractor_rule: ``"argmax"`` (eq. 7) or ``"proportional"`` (sampling by eq. 6).
    :param attractor_reward: ``"paper"``: r_attractor of eq. 14, beta / max(1, d), paid every step
        an agent holds an attractor; ``"potential"``: the potential-based form
        ``potential_gamma * Phi(s') - Phi(s)`` with Phi = beta / max(1, d) (0 without an attractor or
        off the field), which cannot change which policy is optimal (see :mod:`.sim`).
    :param potential_gamma: the discount of the potential-based terms; set it to the learner's gamma (a grid
        run does, unless its ``env`` sets it).
    :param reward: ``"paper"``: eq. 11-14 as the paper writes them (r_attractor as ``attractor_reward`` says);
        ``"shaped"``: the form whose optimum is to arrive: a time-out is a failure that ends the agent's
        trial (``-timeout_penalty``, terminal, not a truncation), r_range and r_attractor are
        potential-based shaping with a potential of 0 on every agent's terminal step, and r_turn,
        r_close and r_stop are divided by ``max_steps``, so that their weights bound what a whole trial
        can cost (docs/environment.md, "The shaped reward"); ``attractor_reward`` is not read.
    :param timeout_penalty: under ``reward="shaped"``, the reward of a time-out is ``-timeout_penalty``,
        in [0, 1] (a mine or a collision is -1); not read under ``reward="paper"``.
    :param target_visibility: when an agent observes the offset to its own target (observation columns 16-17):
        ``"always"`` (the paper's task), ``"radius"`` (only within Euclidean distance ``target_radius`` of it) or
        ``"never"``; when not observed, both columns are 0 (docs/environment.md, Observation).
    :param target_radius: under ``target_visibility="radius"``, the largest distance, in cells, at which the
        target is observed; an integer 0 .. 256 (not read otherwise).
    :param presence: a second channel of the medium, the presence mark: every agent on the field marks its
        cell each step (level 1), and the mark fades by ``presence_evaporation`` a step, without diffusion;
        it is observed only through the patch, so it needs ``patch_radius >= 1`` (off with ``pheromone=False``).
    :param presence_evaporation: the evaporation rate of the presence channel, in (0, 1].
    :param patch_radius: 0, or the radius r of the egocentric patch: (2r + 1)^2 observation columns of the
        target-mark levels / eps_max around the agent, and as many of the presence channel with ``presence``;
        an integer 0 .. sense_range (docs/environment.md, Observation).
    :param observe_time: add one observation column, the steps of the trial so far / ``max_steps``
        (the last column; docs/environment.md, Observation). With a time-out that ends the trial, as
        under ``reward="shaped"``, it is what lets an agent tell how close the time limit is.
    """

    size: int = 16
    n_agents: int = 4
    n_mines: int = 15
    n_targets: int = 1
    max_steps: int = 30
    sense_range: int = 5
    actions: str = "compass8"
    min_start_distance: int = 4
    id_encoding: str = "onehot"
    # tuned: reports/tune/best.yaml (60-trial Optuna study, `sb3-pcdqn tune reports/tune/tune-short.yaml`),
    # rounded to 3 significant digits
    turn_penalty: float = 0.0538
    stop_penalty: float = 0.0624
    sigma: float = 0.0241
    lambda_: float = 0.268
    beta: float = 0.160
    pheromone: bool = True
    deposit: str = "arrival"
    evaporation: float = 0.862
    diffusion: float = 0.05
    eps_0: float = 1.0
    eps_min: float = 0.0
    eps_max: float = 10.0
    gauss_a: float = 1.0
    gauss_b: float = 0.0
    c: float = 0.232  # tuned (see turn_penalty)
    attractor_rule: str = "argmax"
    attractor_reward: str = "paper"
    potential_gamma: float = 0.99
    reward: str = "paper"
    timeout_penalty: float = 1.0
    observe_time: bool = False
    target_visibility: str = "always"
    target_radius: int = 5
    presence: bool = False
    presence_evaporation: float = 0.5
    patch_radius: int = 0

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> MinefieldConfig:
        """Build and validate a config; unknown knobs are a ``ValueError`` naming them, with the known knobs
        whose names are close (``difflib``) and where the whole list is."""
        known = sorted(f.name for f in dataclasses.fields(cls))
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            close = sorted({match for name in unknown if isinstance(name, str)
                            for match in ([PAPER_SYMBOLS[name]] if name in PAPER_SYMBOLS
                                          else difflib.get_close_matches(name[:100], known, n=3))})
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ValueError(f"unknown minefield knob(s) {', '.join(map(short_repr, unknown))}{hint} "
                             f"(the {len(known)} knobs: MinefieldConfig's fields, docs/environment.md, Knobs)")
        config = cls(**kwargs)
        config.validate()
        return config

    def replace(self, **changes: Any) -> MinefieldConfig:
        """A validated copy with some knobs changed."""
        return MinefieldConfig.from_kwargs(**{**dataclasses.asdict(self), **changes})

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    # ---------------------------------------------------------------- derived sizes
    @property
    def n_actions(self) -> int:
        return 8 if self.actions == "compass8" else 5

    @property
    def terminal_timeout(self) -> bool:
        """Whether a time-out ends an agent's trial as a terminal state (``reward="shaped"``: potential 0,
        no bootstrap) rather than as a truncation (``reward="paper"``)."""
        return self.reward == "shaped"

    @property
    def obs_dim(self) -> int:
        """Length of the observation vector (see ``sb3_pcdqn.envs.sim`` for the layout table)."""
        return 30 + self.id_dim + self.patch_dim + (1 if self.observe_time else 0)

    @property
    def id_dim(self) -> int:
        """Observation columns of the agent id."""
        return self.n_agents if self.id_encoding == "onehot" else 1

    @property
    def patch_cells(self) -> int:
        """Cells of the egocentric patch, (2 patch_radius + 1)^2, or 0 without one."""
        return (2 * self.patch_radius + 1) ** 2 if self.patch_radius else 0

    @property
    def patch_dim(self) -> int:
        """Observation columns of the patch: one channel, or two with ``presence``."""
        return self.patch_cells * (2 if self.presence else 1)

    # ---------------------------------------------------------------- validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the first knob outside its allowed range."""
        _int_in("size", self.size, 2, MAX_SIZE, f"[2, {MAX_SIZE}]")
        _int_in("n_agents", self.n_agents, 1, MAX_AGENTS, f"[1, {MAX_AGENTS}]")
        _int_at_least("n_mines", self.n_mines, 0)
        _int_in("n_targets", self.n_targets, 1, self.n_agents, "1..n_agents")
        _int_in("max_steps", self.max_steps, 1, MAX_STEPS, f"[1, {MAX_STEPS}]")
        _int_in("sense_range", self.sense_range, 1, MAX_SENSE_RANGE, f"[1, {MAX_SENSE_RANGE}]")
        _choice("actions", self.actions, ACTION_SETS)
        _int_in("min_start_distance", self.min_start_distance, 0, self.size - 1, "0..size-1")
        _choice("id_encoding", self.id_encoding, ID_ENCODINGS)
        cells = self.size * self.size
        if self.n_agents + self.n_targets > cells:
            raise ValueError(
                f"n_agents={self.n_agents} and n_targets={self.n_targets} cannot fit: a {self.size}x{self.size} "
                f"field has {cells} cells and needs n_agents + n_targets <= {cells}"
            )
        free = cells - self.n_agents - self.n_targets
        if self.n_mines > free:
            raise ValueError(
                f"n_mines={self.n_mines} cannot fit: a {self.size}x{self.size} field with "
                f"{self.n_agents} agents and {self.n_targets} targets holds at most {free} mines"
            )
        _real_in("turn_penalty", self.turn_penalty, 0.0, math.inf, "[0, inf)")
        _real_in("stop_penalty", self.stop_penalty, 0.0, math.inf, "[0, inf)")
        _real_in("sigma", self.sigma, 0.0, 1.0, "[0, 1]")
        if self.reward == "shaped":  # a potential's scale, not a per-step cost: bounded by the shaped bounds
            _real_in("lambda_", self.lambda_, 0.0, math.inf, "[0, inf) under reward='shaped'")
        else:
            _real_in("lambda_", self.lambda_, 0.0, 1.0, "[0, 1]")
        _real_in("beta", self.beta, 0.0, 1.0, "[0, 1]")
        if not isinstance(self.pheromone, bool):
            raise ValueError(f"pheromone must be true or false, got {short_repr(self.pheromone)}")
        _choice("deposit", self.deposit, DEPOSIT_MODES)
        _real_in("evaporation", self.evaporation, 0.0, 1.0, "(0, 1]", open_low=True)
        _real_in("diffusion", self.diffusion, 0.0, 1.0, "[0, 1]")
        _real_in("eps_min", self.eps_min, 0.0, math.inf, "[0, inf)")
        _real_in("eps_max", self.eps_max, self.eps_min, math.inf, "(eps_min, inf)", open_low=True)
        _real_in("eps_0", self.eps_0, 0.0, self.eps_max, "(0, eps_max]", open_low=True)
        _real_in("gauss_a", self.gauss_a, 0.0, math.inf, "(0, inf)", open_low=True)
        _real_in("gauss_b", self.gauss_b, -math.inf, math.inf, "a finite number")
        _real_in("c", self.c, 0.0, math.inf, "(0, inf)", open_low=True)
        _choice("attractor_rule", self.attractor_rule, ATTRACTOR_RULES)
        _choice("attractor_reward", self.attractor_reward, ATTRACTOR_REWARDS)
        _real_in("potential_gamma", self.potential_gamma, 0.0, 1.0, "[0, 1]")
        _choice("reward", self.reward, REWARDS)
        _real_in("timeout_penalty", self.timeout_penalty, 0.0, 1.0, "[0, 1]")
        if not isinstance(self.observe_time, bool):
            raise ValueError(f"observe_time must be true or false, got {short_repr(self.observe_time)}")
        _choice("target_visibility", self.target_visibility, TARGET_VISIBILITY)
        _int_in("target_radius", self.target_radius, 0, MAX_SENSE_RANGE, f"[0, {MAX_SENSE_RANGE}]")
        if not isinstance(self.presence, bool):
            raise ValueError(f"presence must be true or false, got {short_repr(self.presence)}")
        _real_in("presence_evaporation", self.presence_evaporation, 0.0, 1.0, "(0, 1]", open_low=True)
        _int_in("patch_radius", self.patch_radius, 0, self.sense_range, "0..sense_range")
        if self.presence and self.patch_radius == 0:
            raise ValueError("presence needs patch_radius >= 1: the presence channel is observed only through "
                             "the patch (set patch_radius, or presence: false)")
        if self.reward == "shaped":
            self._check_shaped_bounds()

    def _check_shaped_bounds(self) -> None:
        """The two inequalities that make arriving the best outcome of a trial under ``reward="shaped"``
        (derived in docs/environment.md, "The shaped reward"): the most a trial's step costs can add up
        to, ``turn_penalty + stop_penalty + sigma``, must stay below what separates the latest arrival
        from the mildest failure, a time-out at the last step (discounted), and below what separates
        arriving from failing once the potential terms' undiscounted slack is counted."""
        costs = self.turn_penalty + self.stop_penalty + self.sigma
        beta = self.beta if self.pheromone else 0.0
        gamma, steps, gap = self.potential_gamma, self.max_steps, 1.0 + self.timeout_penalty
        least_gap = gamma ** (steps - 1) * gap
        if not costs + SHAPED_MARGIN <= least_gap:
            raise ValueError(
                f"reward='shaped' needs turn_penalty + stop_penalty + sigma ({costs:.4g}, the most a trial's step "
                f"costs add up to) at least {SHAPED_MARGIN:g} below potential_gamma ** (max_steps - 1) * (1 + "
                f"timeout_penalty) ({least_gap:.4g}, what an arrival is worth against a time-out, both at the last "
                "step); lower those weights or max_steps, or raise potential_gamma or timeout_penalty"
            )
        slack = (1.0 - gamma) * (steps - 1) * (self.lambda_ + beta)
        if not costs + slack + SHAPED_MARGIN <= gap:
            raise ValueError(
                f"reward='shaped' needs turn_penalty + stop_penalty + sigma + (1 - potential_gamma) * (max_steps - 1)"
                f" * (lambda_ + beta) ({costs + slack:.4g}) at least {SHAPED_MARGIN:g} below 1 + timeout_penalty "
                f"({gap:.4g}), the gap between arriving and the mildest failure, so that no undiscounted trial sum "
                "of a failure beats an arrival; lower those weights or max_steps, or raise potential_gamma or "
                "timeout_penalty"
            )


def check_n_worlds(n_worlds: Any, config: MinefieldConfig) -> int:
    """``n_worlds`` as an int, or a ``ValueError``: an integer >= 1 whose padded grids fit in memory."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
        raise ValueError(f"n_worlds must be an integer >= 1, got {short_repr(n_worlds)}")
    side = config.size + 2 * config.sense_range
    if int(n_worlds) * side * side > MAX_WORLD_CELLS:
        raise ValueError(f"n_worlds must be at most {MAX_WORLD_CELLS // (side * side)} for a {config.size}x"
                         f"{config.size} field with sense_range {config.sense_range} (at most {MAX_WORLD_CELLS} "
                         f"padded cells in all worlds), got {short_repr(n_worlds)}")
    walked = config.n_agents * (config.max_steps + 1)
    if config.deposit == "path" and int(n_worlds) * walked > MAX_PATH_CELLS:
        raise ValueError(f"n_worlds must be at most {MAX_PATH_CELLS // walked} with deposit='path', {config.n_agents} "
                         f"agents and max_steps {config.max_steps} (the paths of all agents, at most {MAX_PATH_CELLS} "
                         f"cells), got {short_repr(n_worlds)}")
    return int(n_worlds)


def short_repr(value: Any, limit: int = 60) -> str:
    """A short one-line repr of ``value`` for error messages (long or nested values are cut)."""
    try:
        text = _SHORT.repr(value)
    except Exception:  # an int too long for repr, or an object whose repr fails
        text = f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else f"<{type(value).__name__}>"
    text = " ".join(text.splitlines())  # reprs of custom objects may span lines
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _repr_settings() -> reprlib.Repr:
    short = reprlib.Repr()
    short.maxlevel, short.maxdict, short.maxlist, short.maxtuple, short.maxset = 2, 4, 6, 6, 6
    short.maxstring, short.maxlong, short.maxother = 40, 40, 40
    return short


_SHORT = _repr_settings()


def _int_at_least(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {short_repr(value)}")


def _int_in(name: str, value: Any, low: int, high: int, text: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        here = "" if text == f"[{low}, {high}]" else f" (here {low}..{high})"
        raise ValueError(f"{name} must be an integer in {text}{here}, got {short_repr(value)}")


def _real_in(name: str, value: Any, low: float, high: float, text: str, open_low: bool = False) -> None:
    try:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    except OverflowError:  # an int beyond every float
        ok = False
    if ok:
        ok = (value > low if open_low else value >= low) and value <= high
    if not ok:
        raise ValueError(f"{name} must be a number in {text}, got {short_repr(value)}")


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {short_repr(value)}")
