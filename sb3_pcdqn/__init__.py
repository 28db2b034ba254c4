"""sb3-pcdqn: Pheromone Collaborative DQN for multiagent minefield navigation, as a Stable-Baselines3 plugin.

The public names, all importable from here:

- the learner: :class:`PCDQN` (dueling + double + prioritized DQN), its :class:`DuelingDQNPolicy` and
  :class:`PrioritizedReplayBuffer`, and the :class:`DivergenceError` a diverging run stops with;
- the environment: :func:`make_minefield_vec_env` / :class:`MinefieldVecEnv` (every agent of every
  world a VecEnv slot, one shared policy), :class:`MinefieldParallelEnv` and the PettingZoo-style
  module :mod:`minefield_v0` (``env()``, ``parallel_env()``), :class:`MinefieldConfig` (every knob),
  :class:`PheromoneField` and :func:`gaussian_d` (the medium, eq. 6-10);
- trials, the paper's unit: the :class:`TrialRecord` a VecEnv step reports when a trial ends,
  :func:`finished_trials` (a step's records), :func:`outcome_rates` and greedy :func:`run_trials`.
"""

from sb3_pcdqn.lifeline import bind_to_parent as _bind_to_parent

_bind_to_parent()  # first: a grid or tune worker is tied to its parent before the imports below (seconds)

import typing as _typing

if _typing.TYPE_CHECKING:  # for type checkers; at run time each name is imported when first used (below)
    from sb3_pcdqn.dqn import PCDQN, DuelingDQNPolicy, PrioritizedReplayBuffer
    from sb3_pcdqn.envs import (
        MinefieldConfig,
        MinefieldParallelEnv,
        MinefieldVecEnv,
        PheromoneField,
        gaussian_d,
        make_minefield_vec_env,
        minefield_v0,
    )
    from sb3_pcdqn.envs.records import TrialRecord, finished_trials, outcome_rates
    from sb3_pcdqn.errors import DivergenceError
    from sb3_pcdqn.rollouts import run_trials

#: where each public name lives: imported on first use, so that a command that reads files (``report``,
#: ``compare``) does not load torch and Stable-Baselines3
_WHERE = {
    "PCDQN": "sb3_pcdqn.dqn", "DuelingDQNPolicy": "sb3_pcdqn.dqn", "PrioritizedReplayBuffer": "sb3_pcdqn.dqn",
    "MinefieldConfig": "sb3_pcdqn.envs.config", "MinefieldParallelEnv": "sb3_pcdqn.envs.parallel_env",
    "MinefieldVecEnv": "sb3_pcdqn.envs.vec_env", "PheromoneField": "sb3_pcdqn.envs.pheromone",
    "gaussian_d": "sb3_pcdqn.envs.pheromone", "make_minefield_vec_env": "sb3_pcdqn.envs.vec_env",
    "minefield_v0": "sb3_pcdqn.envs", "TrialRecord": "sb3_pcdqn.envs.records",
    "finished_trials": "sb3_pcdqn.envs.records", "outcome_rates": "sb3_pcdqn.envs.records",
    "DivergenceError": "sb3_pcdqn.errors", "run_trials": "sb3_pcdqn.rollouts",
}


def __getattr__(name: str) -> object:
    if name not in _WHERE:
        raise AttributeError(f"module 'sb3_pcdqn' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})


__version__ = "0.1.0"

__all__ = [
    "PCDQN",
    "DivergenceError",
    "DuelingDQNPolicy",
    "MinefieldConfig",
    "MinefieldParallelEnv",
    "MinefieldVecEnv",
    "PheromoneField",
    "PrioritizedReplayBuffer",
    "TrialRecord",
    "__version__",
    "finished_trials",
    "gaussian_d",
    "make_minefield_vec_env",
    "minefield_v0",
    "outcome_rates",
    "run_trials",
]
