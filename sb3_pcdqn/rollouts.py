"""Greedy rollouts of a policy on the minefield VecEnv, counted in trials (the paper's unit).

For a saved model's zip, see :func:`sb3_pcdqn.experiments.evaluation.evaluate.evaluate`, which builds the env and
the network from the zip's config and then calls :func:`run_trials`.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from sb3_pcdqn.envs.records import TrialRecord, finished_trials
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv


class Predictor(Protocol):
    """What :func:`run_trials` needs of a model: SB3's ``predict``."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, Any]: ...


def run_trials(model: Predictor, env: MinefieldVecEnv, n_trials: int, deterministic: bool = True,
               seed: int | None = None) -> list[TrialRecord]:
    """Run ``model`` on ``env`` until ``n_trials`` trials have finished; their records in finishing order.

    ``seed`` (if given) reseeds the env first, so the same seed replays the same trials.
    """
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    obs = np.asarray(env.reset(seed=seed) if seed is not None else env.reset())
    records: list[TrialRecord] = []
    while len(records) < n_trials:
        actions, _ = model.predict(obs, deterministic=deterministic)
        step_obs, _, _, infos = env.step(actions)
        obs = np.asarray(step_obs)
        records.extend(finished_trials(infos))
    return records[:n_trials]
