"""PCDQN: dueling heads, double-DQN targets and prioritized replay on SB3's DQN."""

from sb3_pcdqn.dqn.buffers import PrioritizedReplayBuffer
from sb3_pcdqn.dqn.engine import Engine
from sb3_pcdqn.dqn.packed import PackedPCDQN
from sb3_pcdqn.dqn.pcdqn import PCDQN
from sb3_pcdqn.dqn.policies import DuelingDQNPolicy
from sb3_pcdqn.dqn.sumtree import SumTree
from sb3_pcdqn.dqn.trials import TrialBudgetMixin

__all__ = [
    "PCDQN",
    "Engine",
    "PackedPCDQN",
    "DuelingDQNPolicy",
    "PrioritizedReplayBuffer",
    "SumTree",
    "TrialBudgetMixin",
]
