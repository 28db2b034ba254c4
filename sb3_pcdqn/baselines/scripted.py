"""The scripted baseline: each agent acts by a fixed rule of its own current observation vector.

It sees what a learner sees, no more (:mod:`.scripted_policy` holds the rule and says what it reads): the
reference of what a learner's inputs allow, as the planner (:mod:`.planner`), which sees the whole field,
is the reference of what the task allows. It learns nothing and saves no parameters; its run folder is a
learner's (:mod:`.fixed`). docs/baselines.md describes both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_pcdqn.baselines.fixed import FixedRule
from sb3_pcdqn.baselines.scripted_policy import ObservationLayout, scripted_actions
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv

MEMBER = "scripted.json"


class ScriptedPolicy(FixedRule):
    """The scripted baseline on a :class:`MinefieldVecEnv`: :func:`scripted_actions` of every slot's row."""

    name = "scripted"
    member = MEMBER
    note = "a scripted baseline: a fixed rule of each agent's own observation; no network, nothing learned"

    def __init__(self, policy: Any, env: MinefieldVecEnv, **kwargs: Any) -> None:
        super().__init__(policy, env, **kwargs)
        self.layout = ObservationLayout.of(env.config)

    def act(self, observation: np.ndarray) -> np.ndarray:
        """The rule's action for each row of ``observation`` (one row per slot; padding rows are ignored
        by the env)."""
        return scripted_actions(observation, self.layout)
