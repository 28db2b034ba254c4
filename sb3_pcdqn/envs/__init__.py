"""The Minefield Navigation Environment: batched core, pheromone medium, VecEnv and PettingZoo views."""

from sb3_pcdqn.envs import minefield_v0
from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.envs.core import OUTCOMES, MinefieldCore
from sb3_pcdqn.envs.parallel_env import MinefieldParallelEnv
from sb3_pcdqn.envs.pheromone import PheromoneField, gaussian_d
from sb3_pcdqn.envs.records import TrialRecord, finished_trials, outcome_rates
from sb3_pcdqn.envs.sim import MinefieldSim
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv, make_minefield_vec_env

__all__ = [
    "OUTCOMES",
    "MinefieldConfig",
    "MinefieldCore",
    "MinefieldParallelEnv",
    "MinefieldSim",
    "MinefieldVecEnv",
    "PheromoneField",
    "TrialRecord",
    "finished_trials",
    "gaussian_d",
    "make_minefield_vec_env",
    "minefield_v0",
    "outcome_rates",
]
