"""The Minefield Navigation Environment: batched core, pheromone medium, VecEnv and PettingZoo views.

Each name is imported on first use, so that reading the config or the trial records (``envs.config``,
``envs.records``) does not load Stable-Baselines3 and PettingZoo, which the views need.
"""

import typing as _typing

if _typing.TYPE_CHECKING:
    from sb3_pcdqn.envs import minefield_v0
    from sb3_pcdqn.envs.config import MinefieldConfig
    from sb3_pcdqn.envs.core import OUTCOMES, MinefieldCore
    from sb3_pcdqn.envs.parallel_env import MinefieldParallelEnv
    from sb3_pcdqn.envs.pheromone import PheromoneField, gaussian_d
    from sb3_pcdqn.envs.records import TrialRecord, finished_trials, outcome_rates
    from sb3_pcdqn.envs.sim import MinefieldSim
    from sb3_pcdqn.envs.vec_env import MinefieldVecEnv, make_minefield_vec_env

_WHERE = {
    "minefield_v0": None, "MinefieldConfig": "config", "OUTCOMES": "core", "MinefieldCore": "core",
    "MinefieldParallelEnv": "parallel_env", "PheromoneField": "pheromone", "gaussian_d": "pheromone",
    "TrialRecord": "records", "finished_trials": "records", "outcome_rates": "records", "MinefieldSim": "sim",
    "MinefieldVecEnv": "vec_env", "make_minefield_vec_env": "vec_env",
}


def __getattr__(name: str) -> object:
    if name not in _WHERE:
        raise AttributeError(f"module 'sb3_pcdqn.envs' has no attribute {name!r}")
    import importlib

    module = importlib.import_module(f"sb3_pcdqn.envs.{_WHERE[name] or name}")
    value = module if _WHERE[name] is None else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})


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
