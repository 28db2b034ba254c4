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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_pcdqn.envs.reward import REWARD_FORMS, RewardForm
from sb3_pcdqn.errors import SettingError, short_repr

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
# trial, and of every evaluation of a saved config (sb3_pcdqn/experiments/evaluation/evaluate.py), bounded
MAX_STEPS = 10_000
ID_ENCODINGS = ("onehot", "scalar")
DEPOSIT_MODES = ("arrival", "trail", "path")
ATTRACTOR_RULES = ("argmax", "proportional")
ATTRACTOR_REWARDS = ("paper", "potential")
REWARDS = tuple(REWARD_FORMS)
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
    :param observe_contested: add 8 observation columns, one per compass move: 1 when an agent the agent
        sonar shows 1 or 2 cells away is on the move's destination or one step from it (it could step onto
        it this step), else 0. They are a function of the agent sonar columns, so they add no information;
        they give the network the collision risk of each move as one input (docs/environment.md,
        Observation; reports/diagnosis/).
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
    observe_contested: bool = False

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
            raise SettingError(f"unknown minefield knob(s) {', '.join(map(short_repr, unknown))}{hint} "
                               f"(the {len(known)} knobs: MinefieldConfig's fields, docs/environment.md, Knobs)",
                               keys=tuple(str(name) for name in unknown))
        return cls(**kwargs)  # validated by __post_init__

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
    def obs_dim(self) -> int:
        """Length of the observation vector (see ``sb3_pcdqn.envs.sim`` for the layout table)."""
        extra = (8 if self.observe_contested else 0) + (1 if self.observe_time else 0)
        return 30 + self.id_dim + self.patch_dim + extra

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

    @property
    def reward_form(self) -> RewardForm:
        """The :class:`~sb3_pcdqn.envs.reward.RewardForm` that ``reward`` names (its step reward, time-out
        rule and bounds)."""
        return REWARD_FORMS[self.reward]

    # ---------------------------------------------------------------- validation
    def __post_init__(self) -> None:
        self.validate()  # every MinefieldConfig is valid: a world never re-checks its config

    def validate(self) -> None:
        """Raise :class:`~sb3_pcdqn.errors.SettingError` for the first knob outside its own range (in field
        order), then for the first limit between knobs that fails (``relational``)."""
        for f in dataclasses.fields(self):
            if f.name not in _BOUNDED_BY_OTHERS:
                check_knob(f.name, getattr(self, f.name))
        # knobs whose range another knob bounds: the message gives the whole range; relational if the value
        # is within the knob's own range (so another config may allow it)
        _bounded(_int_in, "n_targets", self.n_targets, 1, self.n_agents, "1..n_agents", ("n_agents",))
        _bounded(_int_in, "min_start_distance", self.min_start_distance, 0, self.size - 1, "0..size-1", ("size",))
        _bounded(_real_in, "eps_max", self.eps_max, self.eps_min, math.inf, "(eps_min, inf)", ("eps_min",), True)
        _bounded(_real_in, "eps_0", self.eps_0, 0.0, self.eps_max, "(0, eps_max]", ("eps_max",), True)
        _bounded(_int_in, "patch_radius", self.patch_radius, 0, self.sense_range, "0..sense_range", ("sense_range",))
        cells = self.size * self.size
        if self.n_agents + self.n_targets > cells:
            raise SettingError(
                f"n_agents={self.n_agents} and n_targets={self.n_targets} cannot fit: a {self.size}x{self.size} "
                f"field has {cells} cells and needs n_agents + n_targets <= {cells}",
                keys=("n_agents", "n_targets", "size"), relational=True)
        free = cells - self.n_agents - self.n_targets
        if self.n_mines > free:
            raise SettingError(
                f"n_mines={self.n_mines} cannot fit: a {self.size}x{self.size} field with "
                f"{self.n_agents} agents and {self.n_targets} targets holds at most {free} mines",
                keys=("n_mines", "size", "n_agents", "n_targets"), relational=True)
        if self.presence and self.patch_radius == 0:
            raise SettingError("presence needs patch_radius >= 1: the presence channel is observed only through "
                               "the patch (set patch_radius, or presence: false)",
                               keys=("presence", "patch_radius"), relational=True)
        self.reward_form.check(self)


def check_knob(name: str, value: Any) -> None:
    """Raise :class:`~sb3_pcdqn.errors.SettingError` (not relational) if ``value`` is outside what knob
    ``name`` allows on its own, whatever the other knobs: its type, its choices, its absolute range. The
    limits between knobs (``n_targets <= n_agents``, the shaped reward's bounds) are checked by
    :meth:`MinefieldConfig.validate`."""
    if name not in _OWN:
        raise SettingError(f"unknown minefield knob {short_repr(name)}", keys=(str(name),))
    _OWN[name](name, value)


_BOUNDED_BY_OTHERS = ("n_targets", "min_start_distance", "eps_max", "eps_0", "patch_radius")


def _bounded(check: Callable[..., None], name: str, value: Any, low: Any, high: Any, text: str,
             others: tuple[str, ...], open_low: bool = False) -> None:
    """``check`` (:func:`_int_in` or :func:`_real_in`) of a knob whose range ``others`` bound: a value
    outside the knob's own range is its own fault, one inside it the relation's."""
    try:
        check_knob(name, value)
    except SettingError:
        others = ()
    if check is _real_in:
        _real_in(name, value, low, high, text, open_low, others, relational=bool(others))
    else:
        _int_in(name, value, low, high, text, others, relational=bool(others))


def _own_int(low: int, high: int | None = None) -> Callable[[str, Any], None]:
    if high is None:
        return lambda name, value: _int_at_least(name, value, low)
    return lambda name, value: _int_in(name, value, low, high, f"[{low}, {high}]")


def _own_real(low: float, high: float, text: str, open_low: bool = False) -> Callable[[str, Any], None]:
    return lambda name, value: _real_in(name, value, low, high, text, open_low)


def _own_choice(allowed: tuple[str, ...]) -> Callable[[str, Any], None]:
    return lambda name, value: _choice(name, value, allowed)


def _own_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise SettingError(f"{name} must be true or false, got {short_repr(value)}", keys=(name,))


_OWN: dict[str, Callable[[str, Any], None]] = {
    "size": _own_int(2, MAX_SIZE),
    "n_agents": _own_int(1, MAX_AGENTS),
    "n_mines": _own_int(0),
    "n_targets": _own_int(1),
    "max_steps": _own_int(1, MAX_STEPS),
    "sense_range": _own_int(1, MAX_SENSE_RANGE),
    "actions": _own_choice(ACTION_SETS),
    "min_start_distance": _own_int(0),
    "id_encoding": _own_choice(ID_ENCODINGS),
    "turn_penalty": _own_real(0.0, math.inf, "[0, inf)"),
    "stop_penalty": _own_real(0.0, math.inf, "[0, inf)"),
    "sigma": _own_real(0.0, 1.0, "[0, 1]"),
    "lambda_": _own_real(0.0, math.inf, "[0, inf) ([0, 1] under reward='paper')"),
    "beta": _own_real(0.0, 1.0, "[0, 1]"),
    "pheromone": _own_bool,
    "deposit": _own_choice(DEPOSIT_MODES),
    "evaporation": _own_real(0.0, 1.0, "(0, 1]", open_low=True),
    "diffusion": _own_real(0.0, 1.0, "[0, 1]"),
    "eps_0": _own_real(0.0, math.inf, "(0, eps_max]", open_low=True),
    "eps_min": _own_real(0.0, math.inf, "[0, inf)"),
    "eps_max": _own_real(0.0, math.inf, "(eps_min, inf)", open_low=True),
    "gauss_a": _own_real(0.0, math.inf, "(0, inf)", open_low=True),
    "gauss_b": _own_real(-math.inf, math.inf, "a finite number"),
    "c": _own_real(0.0, math.inf, "(0, inf)", open_low=True),
    "attractor_rule": _own_choice(ATTRACTOR_RULES),
    "attractor_reward": _own_choice(ATTRACTOR_REWARDS),
    "potential_gamma": _own_real(0.0, 1.0, "[0, 1]"),
    "reward": _own_choice(REWARDS),
    "timeout_penalty": _own_real(0.0, 1.0, "[0, 1]"),
    "observe_time": _own_bool,
    "target_visibility": _own_choice(TARGET_VISIBILITY),
    "target_radius": _own_int(0, MAX_SENSE_RANGE),
    "presence": _own_bool,
    "presence_evaporation": _own_real(0.0, 1.0, "(0, 1]", open_low=True),
    "patch_radius": _own_int(0, MAX_SENSE_RANGE),
    "observe_contested": _own_bool,
}
"""Each knob's own check: its type and the range it allows whatever the other knobs are."""


def check_n_worlds(n_worlds: Any, config: MinefieldConfig) -> int:
    """``n_worlds`` as an int, or a ``SettingError``: an integer >= 1 whose padded grids fit in memory."""
    if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
        raise SettingError(f"n_worlds must be an integer >= 1, got {short_repr(n_worlds)}", keys=("n_worlds",))
    side = config.size + 2 * config.sense_range
    if int(n_worlds) * side * side > MAX_WORLD_CELLS:
        raise SettingError(f"n_worlds must be at most {MAX_WORLD_CELLS // (side * side)} for a {config.size}x"
                           f"{config.size} field with sense_range {config.sense_range} (at most {MAX_WORLD_CELLS} "
                           f"padded cells in all worlds), got {short_repr(n_worlds)}",
                           keys=("n_worlds", "size", "sense_range"), relational=True)
    walked = config.n_agents * (config.max_steps + 1)
    if config.deposit == "path" and int(n_worlds) * walked > MAX_PATH_CELLS:
        raise SettingError(f"n_worlds must be at most {MAX_PATH_CELLS // walked} with deposit='path', "
                           f"{config.n_agents} agents and max_steps {config.max_steps} (the paths of all agents, at "
                           f"most {MAX_PATH_CELLS} cells), got {short_repr(n_worlds)}",
                           keys=("n_worlds", "deposit", "n_agents", "max_steps"), relational=True)
    return int(n_worlds)


def _int_at_least(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SettingError(f"{name} must be an integer >= {low}, got {short_repr(value)}", keys=(name,))


def _int_in(name: str, value: Any, low: int, high: int, text: str, others: tuple[str, ...] = (),
            relational: bool = False) -> None:
    """``others``: the knobs the bounds come from."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        here = "" if text == f"[{low}, {high}]" else f" (here {low}..{high})"
        raise SettingError(f"{name} must be an integer in {text}{here}, got {short_repr(value)}",
                           keys=(name, *others), relational=relational)


def _real_in(name: str, value: Any, low: float, high: float, text: str, open_low: bool = False,
             others: tuple[str, ...] = (), relational: bool = False) -> None:
    """``others``: the knobs the bounds come from."""
    try:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    except OverflowError:  # an int beyond every float
        ok = False
    if ok:
        ok = (value > low if open_low else value >= low) and value <= high
    if not ok:
        raise SettingError(f"{name} must be a number in {text}, got {short_repr(value)}",
                           keys=(name, *others), relational=relational)


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in allowed:
        raise SettingError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {short_repr(value)}",
                           keys=(name,))
