"""SB3's ``DQN`` with a trial budget and a replay buffer without padding rows."""

from __future__ import annotations

from stable_baselines3 import DQN

from sb3_pcdqn.baselines.flat_replay import FlatReplayMixin
from sb3_pcdqn.dqn.trials import TrialBudgetMixin


class TrialDQN(TrialBudgetMixin, FlatReplayMixin, DQN):
    """SB3's ``DQN`` with ``learn(total_trials=...)`` and a replay buffer without padding rows
    (:class:`~sb3_pcdqn.baselines.flat_replay.FlatReplayMixin`); the algorithm itself is SB3's, unchanged."""
