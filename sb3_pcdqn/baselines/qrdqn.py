"""sb3-contrib's ``QRDQN`` with a trial budget and a replay buffer without padding rows."""

from __future__ import annotations

from sb3_contrib import QRDQN

from sb3_pcdqn.baselines.flat_replay import FlatReplayMixin
from sb3_pcdqn.dqn.trials import TrialBudgetMixin


class TrialQRDQN(TrialBudgetMixin, FlatReplayMixin, QRDQN):
    """sb3-contrib's ``QRDQN`` with ``learn(total_trials=...)`` and a replay buffer without padding rows
    (:class:`~sb3_pcdqn.baselines.flat_replay.FlatReplayMixin`); the algorithm itself is unchanged."""
