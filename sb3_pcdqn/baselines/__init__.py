"""External baselines with trial budgets: SB3's ``DQN`` and sb3-contrib's ``QRDQN``, their algorithms unchanged.

Each is the library's own class with :class:`~sb3_pcdqn.dqn.trials.TrialBudgetMixin` (``learn(total_trials=N)``)
and :class:`~sb3_pcdqn.baselines.flat_replay.FlatReplayMixin` (a replay buffer that never stores the
VecEnv's padding rows). This package, not :mod:`sb3_pcdqn.dqn`, is where sb3-contrib is imported.
"""

from sb3_pcdqn.baselines.dqn import TrialDQN
from sb3_pcdqn.baselines.flat_replay import FlatReplayMixin
from sb3_pcdqn.baselines.qrdqn import TrialQRDQN

__all__ = ["FlatReplayMixin", "TrialDQN", "TrialQRDQN"]
