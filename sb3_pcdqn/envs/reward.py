"""The reward forms: what an agent is paid each step, whether a time-out ends its trial, and what a form allows.

A config's ``reward`` names one :class:`RewardForm` of :data:`REWARD_FORMS`
(``MinefieldConfig.reward_form``), and every rule that depends on the form lives in it:

- :meth:`RewardForm.step_reward`, the step's reward before the terminal rewards (+1 arrived, -1 mine or
  collision, which every form shares), called by the core;
- :attr:`RewardForm.terminal_timeout`, whether a time-out is a terminal failure (no bootstrap) or a
  truncation;
- :meth:`RewardForm.potential_attractor`, whether r_attractor is paid as potential-based shaping;
- :meth:`RewardForm.check`, the bounds on the weights that the form needs;
- :attr:`RewardForm.discount_follows_learner`, whether the potential terms' ``potential_gamma`` is the
  learner's gamma unless a config sets it (:func:`with_learner_gamma`).

``"paper"`` is eq. 11-14 as the paper writes them; ``"shaped"`` is the form whose optimum is to arrive
(docs/environment.md, "The shaped reward").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from sb3_pcdqn.errors import SettingError, short_repr

SHAPED_MARGIN = 1e-3
"""The least margin, in units of the arrival reward (1), by which the shaped reward's two bounds must hold:
returns summed in float32 (about 7 digits) then still rank every arrival above every failure."""


class Knobs(Protocol):
    """The knobs a reward form reads (:class:`sb3_pcdqn.envs.config.MinefieldConfig` has them all; the
    config module imports this one, so this one names its type by what it reads)."""

    @property
    def max_steps(self) -> int: ...
    @property
    def turn_penalty(self) -> float: ...
    @property
    def stop_penalty(self) -> float: ...
    @property
    def sigma(self) -> float: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def pheromone(self) -> bool: ...
    @property
    def attractor_reward(self) -> str: ...
    @property
    def potential_gamma(self) -> float: ...
    @property
    def timeout_penalty(self) -> float: ...


class World(Protocol):
    """The world state a step reward reads (:class:`sb3_pcdqn.envs.core.MinefieldCore` after its move)."""

    @property
    def config(self) -> Knobs: ...
    @property
    def x(self) -> np.ndarray: ...
    @property
    def y(self) -> np.ndarray: ...
    @property
    def target_x(self) -> np.ndarray: ...
    @property
    def target_y(self) -> np.ndarray: ...
    @property
    def own_target_x(self) -> np.ndarray: ...
    @property
    def own_target_y(self) -> np.ndarray: ...
    @property
    def active(self) -> np.ndarray: ...
    @property
    def turn_coef(self) -> float: ...
    @property
    def range_coef(self) -> float: ...


class RewardForm:
    """One reward form (a stateless object; :data:`REWARD_FORMS` holds one of each)."""

    name = ""
    terminal_timeout = False
    discount_follows_learner = False

    def potential_attractor(self, config: Knobs) -> bool:
        """Whether r_attractor is the potential-based ``potential_gamma * Phi(s') - Phi(s)`` rather than
        the paper's beta / max(1, d) paid every step an agent holds an attractor."""
        raise NotImplementedError

    def check(self, config: Knobs) -> None:
        """Raise ``SettingError`` (relational) for weights the form does not allow with the config's others."""
        raise NotImplementedError

    def step_reward(self, core: World, x0: np.ndarray, y0: np.ndarray, was_active: np.ndarray,
                    still: np.ndarray, timed_out: np.ndarray, turn_steps: np.ndarray, stopped: np.ndarray,
                    sonar: np.ndarray) -> np.ndarray:
        """The step's reward (K, N) float32 without the terminal +1 / -1, after the core moved its agents:
        ``x0``, ``y0`` their cells before the move, ``was_active`` on the field before it, ``still`` on the
        field after it (time-outs included), ``timed_out`` leaving at the time limit now, ``turn_steps``
        the 45-degree steps turned, ``stopped`` a move not made, ``sonar`` (16, K, N) at the new cells."""
        raise NotImplementedError


class PaperReward(RewardForm):
    """Eq. 11-13: r_range (the team's mean distance to the nearest target), r_turn, r_close and r_stop,
    paid to every agent still on the field; a time-out is a truncation; r_attractor as ``attractor_reward``
    says. ``lambda_`` is a weight in [0, 1]."""

    name = "paper"

    def potential_attractor(self, config: Knobs) -> bool:
        return config.attractor_reward == "potential"

    def check(self, config: Knobs) -> None:
        if not config.lambda_ <= 1.0:
            raise SettingError(f"lambda_ must be a number in [0, 1], got {short_repr(config.lambda_)}",
                               keys=("lambda_", "reward"), relational=True)

    def step_reward(self, core: World, x0: np.ndarray, y0: np.ndarray, was_active: np.ndarray,
                    still: np.ndarray, timed_out: np.ndarray, turn_steps: np.ndarray, stopped: np.ndarray,
                    sonar: np.ndarray) -> np.ndarray:
        c = core.config
        dx = core.x[:, :, None] - core.target_x[:, None, :]
        dy = core.y[:, :, None] - core.target_y[:, None, :]
        near = np.sqrt((dx * dx + dy * dy).min(axis=2))  # (K, N) distance to the nearest target
        n_on = np.maximum(still.sum(axis=1), 1)
        r_range = core.range_coef * (near * still).sum(axis=1) / n_on  # (K,)
        shaped = r_range[:, None] + core.turn_coef * turn_steps - c.sigma * sonar.max(axis=0)
        if c.stop_penalty:
            shaped -= c.stop_penalty * stopped
        return np.where(still, shaped, 0.0).astype(np.float32)


class ShapedReward(RewardForm):
    """The form whose optimum is to arrive: a time-out is a terminal failure (``-timeout_penalty``),
    r_range and r_attractor are potential-based shaping with a potential of 0 on every agent's terminal
    step, and r_turn, r_close and r_stop are divided by ``max_steps``. ``lambda_`` is a potential's scale
    (any value >= 0), and the weights must pass the two bounds of :meth:`check`."""

    name = "shaped"
    terminal_timeout = True
    discount_follows_learner = True

    def potential_attractor(self, config: Knobs) -> bool:
        return True  # attractor_reward is not read

    def check(self, config: Knobs) -> None:
        """The two inequalities that make arriving the best outcome of a trial (derived in
        docs/environment.md, "The shaped reward"): the most a trial's step costs can add up to,
        ``turn_penalty + stop_penalty + sigma``, must stay below what separates the latest arrival from
        the mildest failure, a time-out at the last step (discounted), and below what separates arriving
        from failing once the potential terms' undiscounted slack is counted."""
        c = config
        costs = c.turn_penalty + c.stop_penalty + c.sigma
        beta = c.beta if c.pheromone else 0.0
        gamma, steps, gap = c.potential_gamma, c.max_steps, 1.0 + c.timeout_penalty
        keys = ("turn_penalty", "stop_penalty", "sigma", "max_steps", "potential_gamma", "timeout_penalty")
        least_gap = gamma ** (steps - 1) * gap
        if not costs + SHAPED_MARGIN <= least_gap:
            raise SettingError(
                f"reward='shaped' needs turn_penalty + stop_penalty + sigma ({costs:.4g}, the most a trial's step "
                f"costs add up to) at least {SHAPED_MARGIN:g} below potential_gamma ** (max_steps - 1) * (1 + "
                f"timeout_penalty) ({least_gap:.4g}, what an arrival is worth against a time-out, both at the last "
                "step); lower those weights or max_steps, or raise potential_gamma or timeout_penalty",
                keys=("reward", *keys), relational=True)
        slack = (1.0 - gamma) * (steps - 1) * (c.lambda_ + beta)
        if not costs + slack + SHAPED_MARGIN <= gap:
            raise SettingError(
                f"reward='shaped' needs turn_penalty + stop_penalty + sigma + (1 - potential_gamma) * (max_steps - 1)"
                f" * (lambda_ + beta) ({costs + slack:.4g}) at least {SHAPED_MARGIN:g} below 1 + timeout_penalty "
                f"({gap:.4g}), the gap between arriving and the mildest failure, so that no undiscounted trial sum "
                "of a failure beats an arrival; lower those weights or max_steps, or raise potential_gamma or "
                "timeout_penalty", keys=("reward", *keys, "lambda_", "beta"), relational=True)

    def step_reward(self, core: World, x0: np.ndarray, y0: np.ndarray, was_active: np.ndarray,
                    still: np.ndarray, timed_out: np.ndarray, turn_steps: np.ndarray, stopped: np.ndarray,
                    sonar: np.ndarray) -> np.ndarray:
        """The step costs of the agents in the otherwise branch (``still``: on the field after the move,
        time-outs included), divided by ``max_steps``, plus F_range = potential_gamma Phi(s') - Phi(s) for
        every agent that was on the field, Phi = -lambda_ * (distance to its own target) / (size sqrt 2),
        and Phi(s') = 0 on an agent's terminal step; a time-out costs ``timeout_penalty``."""
        c = core.config
        costs = core.turn_coef * turn_steps - c.sigma * sonar.max(axis=0)
        if c.stop_penalty:
            costs = costs - c.stop_penalty * stopped
        before = core.range_coef * np.hypot(x0 - core.own_target_x, y0 - core.own_target_y)
        after = core.range_coef * np.hypot(core.x - core.own_target_x, core.y - core.own_target_y)
        shaping = c.potential_gamma * np.where(core.active, after, 0.0) - before
        reward = np.where(still, costs / c.max_steps, 0.0) + np.where(was_active, shaping, 0.0)
        reward = reward.astype(np.float32)
        reward[timed_out] -= c.timeout_penalty  # a time-out is a failure under the shaped form
        return reward


REWARD_FORMS: dict[str, RewardForm] = {form.name: form for form in (PaperReward(), ShapedReward())}
"""Every reward form by its name (a config's ``reward``)."""


def with_learner_gamma(env: Mapping[str, Any], gamma: float) -> dict[str, Any]:
    """The env knobs ``env`` with ``potential_gamma`` set to the learner's ``gamma`` where the form's
    potential terms follow the learner's discount (``"shaped"``: shaping keeps the optimum only at the
    learner's gamma) and ``env`` does not set it; otherwise ``env`` unchanged."""
    if "potential_gamma" in env or not discount_follows_learner(env):
        return dict(env)
    return {**env, "potential_gamma": gamma}


def discount_follows_learner(env: Mapping[str, Any]) -> bool:
    """Whether the reward form ``env`` names (``"paper"`` when it names none) takes the learner's gamma as
    its ``potential_gamma``; False for a name that is no form (validation says so)."""
    name = env.get("reward", "paper")
    form = REWARD_FORMS.get(name) if isinstance(name, str) else None
    return form is not None and form.discount_follows_learner

