"""sb3-pcdqn: Pheromone Collaborative DQN for multiagent minefield navigation, as a Stable-Baselines3 plugin."""

from sb3_pcdqn.dqn import PCDQN, DuelingDQNPolicy, PrioritizedReplayBuffer
from sb3_pcdqn.envs import (
    MinefieldConfig,
    MinefieldParallelEnv,
    MinefieldVecEnv,
    PheromoneField,
    gaussian_d,
    make_minefield_vec_env,
)

__version__ = "0.1.0"

__all__ = [
    "PCDQN",
    "DuelingDQNPolicy",
    "PrioritizedReplayBuffer",
    "MinefieldConfig",
    "MinefieldParallelEnv",
    "MinefieldVecEnv",
    "PheromoneField",
    "__version__",
    "gaussian_d",
    "make_minefield_vec_env",
]
